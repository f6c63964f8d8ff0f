//! Curvature and bending energy of the wire's 3-D centreline
//! `r(x) = (x, y(x), z(x))`, from the two fitted views paired on x (mm).
//!
//! `kappa = |r' x r''| / |r'|^3` and `K = B/2 * integral of kappa^2 ds` with
//! `ds = |r'| dx`, by composite Gauss-Legendre quadrature on `[0, x_T]`
//! (`x_T` the shorter view's visible length: the wire beyond has no
//! curvature at its free tip). Beside it, the paper's small-slope estimator
//! `B/2 * integral of (y''^2 + z''^2) dx`.

use crate::physics::fit::ModeFit;
use crate::physics::modes::composite_gauss;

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
    /// The paper's `B/2 * integral of (y''^2 + z''^2) dx` (N mm).
    pub energy_paper_n_mm: f64,
    /// Arc length of the fitted centreline over `[0, x_T]` (mm).
    pub arc_length_mm: f64,
    /// Curvature at the nozzle (1/mm).
    pub base_curvature_per_mm: f64,
}

/// Quadrature panels per fit (8-point Gauss rules): 10 modes have at most
/// 10 half-waves, so 16 panels of 8 points resolve kappa^2 to ~1e-8.
const PANELS: usize = 16;
const ORDER: usize = 8;

/// Energies of the centreline given by the front fit `y(x)` and the mirror
/// fit `z(x)`, for bending rigidity `b_n_mm2` (N mm^2).
pub fn energies(front: &ModeFit, mirror: &ModeFit, b_n_mm2: f64) -> Energies {
    let x_t = front.x_tip_mm.min(mirror.x_tip_mm);
    let (mut k, mut paper, mut arc) = (0.0, 0.0, 0.0);
    for (x, w) in composite_gauss(0.0, x_t, PANELS, ORDER) {
        let [_, dy, ddy] = front.eval(x);
        let [_, dz, ddz] = mirror.eval(x);
        let speed = (1.0 + dy * dy + dz * dz).sqrt();
        k += w * curvature(dy, ddy, dz, ddz).powi(2) * speed;
        paper += w * (ddy * ddy + ddz * ddz);
        arc += w * speed;
    }
    let [_, dy0, ddy0] = front.eval(0.0);
    let [_, dz0, ddz0] = mirror.eval(0.0);
    Energies {
        energy_n_mm: 0.5 * b_n_mm2 * k,
        energy_paper_n_mm: 0.5 * b_n_mm2 * paper,
        arc_length_mm: arc,
        base_curvature_per_mm: curvature(dy0, ddy0, dz0, ddz0),
    }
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
