//! Curvature and bending energy of the wire's 3-D centreline
//! `r(x) = (x, y(x), z(x))`, from the two fitted views paired on x (mm).
//!
//! `kappa = |r' x r''| / |r'|^3` and `K = B/2 * integral of kappa^2 ds` with
//! `ds = |r'| dx`, by composite Gauss-Legendre quadrature on `[0, x_T]`
//! (`x_T` the shorter view's visible length: the wire beyond has no
//! curvature at its free tip). Beside it, the paper's small-slope estimator
//! `B/2 * integral of (y''^2 + z''^2) dx`.
//!
//! A view whose shape ten modes cannot follow (a wire folded into more
//! than two waves: `basis_limited`) leaves a residual that is shape, not
//! noise. Its slope and curvature, by a local quadratic through the
//! residuals of the rows around each row ([`ResidualCurvature`]), are added
//! to the modes' before the energy is taken. On the exact centrelines of a
//! fast run at 9.7 to 10.4 l, ten modes alone give +5.6 to +16.6 %, ten
//! modes and the residual's curvature over 12 rows either side +1.2 to
//! -0.2 %.
//!
//! Beside each energy, its standard error from the views' fits' parameter
//! covariances ([`energy_standard_error`]).

use nalgebra::DMatrix;

use crate::physics::fit::ModeFit;
use crate::physics::modes::{composite_gauss, MAX_MODES};

/// Curvature (1/mm) of `r = (x, y, z)` from the derivatives of y and z.
pub fn curvature(dy: f64, ddy: f64, dz: f64, ddz: f64) -> f64 {
    // |r' x r''|^2 = |r'|^2 |r''|^2 - (r' . r'')^2 with r' = (1, y', z'), r'' = (0, y'', z'').
    let speed2 = 1.0 + dy * dy + dz * dz;
    let cross2 = speed2 * (ddy * ddy + ddz * ddz) - (dy * ddy + dz * ddz).powi(2);
    cross2.max(0.0).sqrt() / speed2.powf(1.5)
}

/// The bending energies of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energies {
    /// `B/2 * integral of kappa^2 ds` on the 3-D centreline (N mm).
    pub energy_n_mm: f64,
    /// Its standard error (N mm) from the views' rows' noise (see
    /// [`energy_standard_error`]); NaN when a view's fit has no covariance.
    pub energy_se_n_mm: f64,
    /// The paper's `B/2 * integral of (y''^2 + z''^2) dx` (N mm).
    pub energy_paper_n_mm: f64,
    /// Arc length of the fitted centreline over `[0, x_T]` (mm).
    pub arc_length_mm: f64,
    /// Curvature at the nozzle (1/mm).
    pub base_curvature_per_mm: f64,
}

/// Quadrature panels per fit of ten modes (8-point Gauss rules): 10 modes
/// have at most 10 half-waves, so 16 panels of 8 points resolve kappa^2 to
/// ~1e-8.
const PANELS: usize = 16;
const ORDER: usize = 8;
/// Fewest panels, whatever the modes.
const MIN_PANELS: usize = 8;

/// Panels for fits of at most `modes` modes: the integrand's shortest wave
/// is set by the highest mode's `beta_n`, so the panels scale with it, at
/// twice the density of [`PANELS`] at ten modes, between [`MIN_PANELS`]
/// and [`PANELS`] (at the same density, the error on steep shapes of five
/// modes rose from 1e-9 to 1e-6). Most frames hold one to three modes:
/// 8 or 9 panels.
fn panels_for(modes: usize) -> usize {
    let betas = crate::physics::modes::first_modes();
    let highest = betas[modes.clamp(1, MAX_MODES) - 1].beta;
    let panels = (2.0 * PANELS as f64 * highest / betas[MAX_MODES - 1].beta).ceil() as usize;
    panels.clamp(MIN_PANELS, PANELS)
}

/// A view's residual from its mode fit, smoothed along the wire: at each
/// fitted row, the slope (1) and curvature (1/mm) of the least-squares
/// quadratic through the residuals (mm) of the rows within `half_rows` of
/// it (fewer at the ends); linear between rows.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualCurvature {
    /// The rows' x (mm from the nozzle), increasing.
    x_mm: Vec<f64>,
    /// `[slope, curvature]` of the residual at each.
    derivatives: Vec<[f64; 2]>,
}

impl ResidualCurvature {
    /// From the fitted `points` (`[x, w]`, mm, x increasing, as given to
    /// the fit) and their `fit`, over `half_rows` rows either side.
    pub fn new(points: &[[f64; 2]], fit: &ModeFit, half_rows: usize) -> Self {
        let residual: Vec<[f64; 2]> = points
            .iter()
            .filter(|p| p[0] > 0.0 && p[0] <= fit.x_tip_mm * (1.0 + 1e-9))
            .map(|p| [p[0], p[1] - fit.eval(p[0])[0]])
            .collect();
        let n = residual.len();
        let half = half_rows.max(2);
        let derivatives = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
                // Normal equations on x centred at the row: a few dozen
                // points about a pixel apart, well conditioned.
                let mut m = nalgebra::Matrix3::<f64>::zeros();
                let mut r = nalgebra::Vector3::<f64>::zeros();
                for q in &residual[a..b] {
                    let x = q[0] - residual[i][0];
                    let basis = nalgebra::Vector3::new(1.0, x, x * x);
                    m += basis * basis.transpose();
                    r += basis * q[1];
                }
                match m.lu().solve(&r) {
                    Some(c) if b - a >= 5 => [c[1], 2.0 * c[2]],
                    _ => [0.0, 0.0],
                }
            })
            .collect();
        Self {
            x_mm: residual.iter().map(|p| p[0]).collect(),
            derivatives,
        }
    }

    /// Rows it holds.
    pub fn rows(&self) -> usize {
        self.x_mm.len()
    }

    /// `[slope, curvature]` (1, 1/mm) at `x_mm`: linear between rows, the
    /// end rows' beyond them.
    pub fn at(&self, x_mm: f64) -> [f64; 2] {
        let n = self.x_mm.len();
        if n == 0 {
            return [0.0, 0.0];
        }
        let j = self.x_mm.partition_point(|&v| v < x_mm);
        if j == 0 || j == n {
            return self.derivatives[j.min(n - 1)];
        }
        let (x0, x1) = (self.x_mm[j - 1], self.x_mm[j]);
        let t = if x1 > x0 {
            (x_mm - x0) / (x1 - x0)
        } else {
            0.0
        };
        let (d0, d1) = (self.derivatives[j - 1], self.derivatives[j]);
        [d0[0] + t * (d1[0] - d0[0]), d0[1] + t * (d1[1] - d0[1])]
    }
}

/// Energies of the centreline given by the front fit `y(x)` and the mirror
/// fit `z(x)`, for bending rigidity `b_n_mm2` (N mm^2).
pub fn energies(front: &ModeFit, mirror: &ModeFit, b_n_mm2: f64) -> Energies {
    energies_with_residuals(front, mirror, [None, None], b_n_mm2)
}

/// [`energies`] with, in the views where one is given (front, mirror),
/// the residual's slope and curvature added to the fit's.
pub fn energies_with_residuals(
    front: &ModeFit,
    mirror: &ModeFit,
    residuals: [Option<&ResidualCurvature>; 2],
    b_n_mm2: f64,
) -> Energies {
    // A residual's curvature is linear between rows: a panel per two rows.
    let rows = residuals.iter().flatten().map(|r| r.rows()).max();
    let panels = panels_for(front.modes().max(mirror.modes())).max(rows.unwrap_or(0).div_ceil(2));
    energies_on(front, mirror, residuals, b_n_mm2, panels)
}

/// [`energies_with_residuals`] on `panels` panels.
fn energies_on(
    front: &ModeFit,
    mirror: &ModeFit,
    residuals: [Option<&ResidualCurvature>; 2],
    b_n_mm2: f64,
    panels: usize,
) -> Energies {
    let x_t = front.x_tip_mm.min(mirror.x_tip_mm);
    let eval = |fit: &ModeFit, residual: Option<&ResidualCurvature>, x: f64| {
        let [_, d, dd] = fit.eval(x);
        let [rd, rdd] = residual.map_or([0.0, 0.0], |r| r.at(x));
        [d + rd, dd + rdd]
    };
    let (mut k, mut paper, mut arc) = (0.0, 0.0, 0.0);
    for (x, w) in composite_gauss(0.0, x_t, panels, ORDER) {
        let [dy, ddy] = eval(front, residuals[0], x);
        let [dz, ddz] = eval(mirror, residuals[1], x);
        let speed = (1.0 + dy * dy + dz * dz).sqrt();
        k += w * curvature(dy, ddy, dz, ddz).powi(2) * speed;
        paper += w * (ddy * ddy + ddz * ddz);
        arc += w * speed;
    }
    // The modes' own: at the nozzle a residual's quadratic is one-sided,
    // its curvature several times noisier than inside.
    let [_, dy0, ddy0] = front.eval(0.0);
    let [_, dz0, ddz0] = mirror.eval(0.0);
    let (energy, energy_paper) = (0.5 * b_n_mm2 * k, 0.5 * b_n_mm2 * paper);
    let se_paper = energy_standard_error(&[front, mirror], x_t, panels, b_n_mm2);
    Energies {
        energy_n_mm: energy,
        // The 3-D energy's error in the small-slope energy's proportion.
        energy_se_n_mm: if energy_paper > 0.0 {
            se_paper * energy / energy_paper
        } else {
            se_paper
        },
        energy_paper_n_mm: energy_paper,
        arc_length_mm: arc,
        base_curvature_per_mm: curvature(dy0, ddy0, dz0, ddz0),
    }
}

/// The standard error (N mm) of the small-slope energy `B/2 * integral of
/// (y''^2 + z''^2) dx` over `[0, x_t]` (mm) of `fits`' views, from their
/// parameters' covariances. Each view's energy is the quadratic form
/// `a^T Q a` of its parameters `a`, `Q = B/2 * integral of c c^T dx` with
/// `c` the parameters' shapes' second derivatives, and for Gaussian `a` of
/// covariance `C` its variance is `4 a^T Q C Q a + 2 tr(Q C Q C)`: the
/// second term keeps a straight wire's error (its `a` near 0) from
/// vanishing. The views' noises are independent. The error of the modes
/// the fit left out (below their significance) is not in it. NaN when a
/// view's fit has no covariance.
pub fn energy_standard_error(fits: &[&ModeFit], x_t: f64, panels: usize, b_n_mm2: f64) -> f64 {
    let mut variance = 0.0;
    for fit in fits {
        let (a, cov) = (fit.parameters(), &fit.covariance_mm2);
        if a.is_empty() {
            return f64::NAN;
        }
        let mut q = DMatrix::zeros(a.len(), a.len());
        for (x, w) in composite_gauss(0.0, x_t, panels, ORDER) {
            let c = fit.parameter_curvatures(x);
            q += &c * c.transpose() * (0.5 * b_n_mm2 * w);
        }
        let qa = &q * &a;
        let qc = &q * cov;
        let quad = qa.dot(&(cov * &qa));
        let trace = (&qc * &qc).trace();
        // The fitted `a` holds the noise too: `E[a^T M a] = a^T M a + tr(M
        // C)`, so `4 a^T QCQ a - 2 tr(QCQC)` is unbiased; it is at least
        // the noise's own `2 tr(QCQC)`.
        variance += (4.0 * quad - 2.0 * trace).max(2.0 * trace);
    }
    variance.max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mode_shape_has_its_analytic_energy() {
        // w = a phi_n(x / L) in the front view only: the small-slope
        // energy is B/2 a^2 beta_n^4 / L^3 exactly (integral of phi''^2 over
        // [0, 1] is beta^4), and the exact one a little less (ds, slopes).
        let (a, l, b) = (0.5, 200.0, 22.0);
        for n in [1, 3, 6] {
            let mode = crate::physics::modes::Mode::new(n);
            let pts: Vec<[f64; 2]> = (1..=300)
                .map(|i| i as f64 * l / 300.0)
                .map(|x| [x, a * mode.eval(x / l)[0]])
                .collect();
            let flat: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], 0.0]).collect();
            let front =
                crate::physics::fit::fit_modes(&pts, l, 10, crate::physics::fit::ModeChoice::Bic)
                    .unwrap();
            let mirror =
                crate::physics::fit::fit_modes(&flat, l, 10, crate::physics::fit::ModeChoice::Bic)
                    .unwrap();
            let e = energies(&front, &mirror, b);
            let exact = 0.5 * b * a * a * mode.beta.powi(4) / l.powi(3);
            assert!(
                (e.energy_paper_n_mm / exact - 1.0).abs() < 1e-9,
                "mode {n}: {} vs {exact}",
                e.energy_paper_n_mm
            );
            assert!(
                e.energy_n_mm < e.energy_paper_n_mm && e.energy_n_mm > 0.99 * e.energy_paper_n_mm
            );
        }
    }

    /// The energy's standard error against the scatter of the energy
    /// itself over 1500 noisy copies of one wire (two modes a view, rows
    /// 0.73 mm apart, 0.03 mm of independent noise, two modes fitted):
    /// bent, where the error is the amplitudes' (`4 a^T Q C Q a`), and
    /// straight, where it is the noise's own energy (`2 tr(QCQC)`).
    #[test]
    fn the_energy_standard_error_is_the_energys_scatter() {
        use crate::physics::fit::{fit_modes_correlated, ModeChoice};
        use crate::physics::modes::Mode;
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (x_t, b, sigma) = (40.0, 22.0, 0.03);
        let (m1, m2) = (Mode::new(1), Mode::new(2));
        let noise = Normal::new(0.0, sigma).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (front_amps, mirror_amps) in [([0.9, -0.2], [0.4, 0.1]), ([0.0, 0.0], [0.0, 0.0])] {
            let mut energies_seen = Vec::new();
            let mut errors = Vec::new();
            for _ in 0..1500 {
                let mut view = |[a1, a2]: [f64; 2]| {
                    let pts: Vec<[f64; 2]> = (1..=54)
                        .map(|i| i as f64 * 0.73)
                        .map(|x| {
                            let xi = x / x_t;
                            [
                                x,
                                a1 * m1.eval(xi)[0] + a2 * m2.eval(xi)[0] + noise.sample(&mut rng),
                            ]
                        })
                        .collect();
                    fit_modes_correlated(&pts, x_t, 2, ModeChoice::Fixed, 0.0).unwrap()
                };
                let (front, mirror) = (view(front_amps), view(mirror_amps));
                let e = energies(&front, &mirror, b);
                energies_seen.push(e.energy_n_mm);
                errors.push(e.energy_se_n_mm);
            }
            let n = energies_seen.len() as f64;
            let mean = energies_seen.iter().sum::<f64>() / n;
            let scatter = (energies_seen
                .iter()
                .map(|e| (e - mean).powi(2))
                .sum::<f64>()
                / (n - 1.0))
                .sqrt();
            let stated = errors.iter().sum::<f64>() / n;
            // Straight, the noise's own 2 tr(QCQC) is the floor each copy's
            // estimate is held to, and the rows' measured correlation is
            // taken as 0 or more: the mean over copies lies above the
            // scatter (1.37 times here), on the safe side. Bent: 1.05.
            let band = if front_amps[0] == 0.0 {
                0.95..1.4
            } else {
                0.9..1.1
            };
            assert!(
                band.contains(&(stated / scatter)),
                "amplitudes {front_amps:?}: standard error {stated} N mm, scatter {scatter} N mm"
            );
        }
    }

    #[test]
    fn the_residual_curvature_restores_a_shape_beyond_ten_modes() {
        // w = a1 phi_1 + a12 phi_12 on [0, L]: ten modes see none of mode
        // 12 (the modes are orthogonal), whose energy is here mode 1's. Its
        // residual's curvature by a local quadratic over 12 rows either
        // side (rows 0.1 mm apart, mode 12's half-wave 17 mm) brings it back.
        let (l, b) = (200.0, 22.0);
        let (m1, m12) = (
            crate::physics::modes::Mode::new(1),
            crate::physics::modes::Mode::new(12),
        );
        let a1 = 1.0;
        let a12 = a1 * (m1.beta / m12.beta).powi(2);
        let pts: Vec<[f64; 2]> = (1..=2000)
            .map(|i| i as f64 * l / 2000.0)
            .map(|x| [x, a1 * m1.eval(x / l)[0] + a12 * m12.eval(x / l)[0]])
            .collect();
        let flat: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], 0.0]).collect();
        let fit = |p: &[[f64; 2]]| {
            crate::physics::fit::fit_modes(p, l, 10, crate::physics::fit::ModeChoice::Fixed)
                .unwrap()
        };
        let (front, mirror) = (fit(&pts), fit(&flat));
        // The small-slope energy is exact: B/2 sum a^2 beta^4 / L^3.
        let exact = b * a1 * a1 * m1.beta.powi(4) / l.powi(3);
        let plain = energies(&front, &mirror, b).energy_paper_n_mm;
        assert!((plain / exact - 0.5).abs() < 0.01, "{}", plain / exact);
        let residual = ResidualCurvature::new(&pts, &front, 12);
        let restored =
            energies_with_residuals(&front, &mirror, [Some(&residual), None], b).energy_paper_n_mm;
        assert!(
            (restored / exact - 1.0).abs() < 0.02,
            "{}",
            restored / exact
        );
        // A view whose residual is nothing but its fit's: nothing added.
        let none = ResidualCurvature::new(&flat, &mirror, 12);
        let same = energies_with_residuals(&front, &mirror, [None, Some(&none)], b);
        assert!((same.energy_paper_n_mm / plain - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_panels_scaled_to_the_modes_integrate_as_a_fine_quadrature_does() {
        // Random shapes of 1 to 10 modes in both views, up to slopes of 2.7
        // (a buckled wire): the energies and arc length on the panels the
        // modes ask for against 256 panels, within 2e-8.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (l, b) = (120.0, 22.0);
        let (mut worst, mut steepest): (f64, f64) = (0.0, 0.0);
        for n in 1..=MAX_MODES {
            for _ in 0..6 {
                let modes = &crate::physics::modes::first_modes()[..n];
                let view = |rng: &mut rand_chacha::ChaCha8Rng| {
                    let amps: Vec<f64> = (1..=n)
                        .map(|k| 0.8 * l * (rng.random::<f64>() - 0.5) / (k * k) as f64)
                        .collect();
                    let pts: Vec<[f64; 2]> = (1..=400)
                        .map(|i| i as f64 * l / 400.0)
                        .map(|x| {
                            let w = amps.iter().zip(modes).map(|(a, m)| a * m.eval(x / l)[0]);
                            [x, w.sum()]
                        })
                        .collect();
                    crate::physics::fit::fit_modes(
                        &pts,
                        l,
                        n,
                        crate::physics::fit::ModeChoice::Fixed,
                    )
                    .unwrap()
                };
                let (front, mirror) = (view(&mut rng), view(&mut rng));
                assert_eq!(front.modes().max(mirror.modes()), n);
                let slope = (0..=100)
                    .map(|i| front.eval(i as f64 * l / 100.0)[1].abs())
                    .fold(0.0, f64::max);
                assert!(slope < 8.0, "{slope}");
                steepest = steepest.max(slope);
                let fine = energies_on(&front, &mirror, [None, None], b, 256);
                let e = energies(&front, &mirror, b);
                let sixteen = energies_on(&front, &mirror, [None, None], b, PANELS);
                let error = |x: &Energies| {
                    [
                        (x.energy_n_mm, fine.energy_n_mm),
                        (x.energy_paper_n_mm, fine.energy_paper_n_mm),
                        (x.arc_length_mm, fine.arc_length_mm),
                    ]
                    .iter()
                    .map(|(got, want)| (got / want - 1.0).abs())
                    .fold(0.0, f64::max)
                };
                // No worse than sixteen panels (the quadrature for any
                // count before), or than 1e-9.
                let (scaled, before) = (error(&e), error(&sixteen));
                assert!(
                    scaled <= before.max(1e-9),
                    "{n} modes: {scaled:.1e} vs {before:.1e}"
                );
                worst = worst.max(scaled);
            }
        }
        eprintln!(
            "worst relative difference from 256 panels: {worst:.1e}, slopes to {steepest:.2}"
        );
        assert!(steepest > 2.0, "the shapes are steep: {steepest}");
        assert!(worst < 2e-8, "{worst}");
        // The panels grow with the highest mode, to 16 at ten.
        assert_eq!(panels_for(10), PANELS);
        assert_eq!(panels_for(1), MIN_PANELS);
        assert!((1..MAX_MODES).all(|n| panels_for(n) <= panels_for(n + 1)));
    }

    #[test]
    fn circle_and_helix() {
        // A circle of radius R in the x-y plane, y = R - sqrt(R^2 - x^2).
        let r: f64 = 50.0;
        for x in [0.0, 10.0, 30.0] {
            let s = (r * r - x * x).sqrt();
            let (dy, ddy) = (x / s, r * r / s.powi(3));
            assert!((curvature(dy, ddy, 0.0, 0.0) - 1.0 / r).abs() < 1e-14);
            // Tilted into the y-z plane by any angle: the same curvature.
            let (c, sn) = (0.6, 0.8);
            assert!((curvature(c * dy, c * ddy, sn * dy, sn * ddy) - 1.0 / r).abs() < 1e-14);
        }
        // A helix of radius a and pitch 2 pi c about the x axis:
        // y = a cos(x / c), z = a sin(x / c), kappa = a / (a^2 + c^2).
        let (a, c) = (3.0f64, 7.0f64);
        for x in [0.0, 1.3, 5.0] {
            let (s, co) = (x / c).sin_cos();
            let k = curvature(-a / c * s, -a / (c * c) * co, a / c * co, -a / (c * c) * s);
            assert!((k - a / (a * a + c * c)).abs() < 1e-14, "{k}");
        }
    }
}
