//! Least-squares fits of a view's centreline on cantilever modes.
//!
//! The lateral deflection `w(x)` (mm) on `[0, x_T]` is `sum a_n phi_n(x /
//! x_T)`: the modes vanish with their slope at the nozzle (the clamp) and
//! have no curvature at the tip, as the wire does. The fit is solved by a
//! Householder QR of the design matrix (never the normal equations, whose
//! condition number is the square), and the number of modes is chosen per
//! frame among the counts the frame supports (at least 8 traced rows per
//! mode), so a short wire gets few modes and a bent one up to ten: by
//! default by the Bayesian information criterion on the effective number
//! of independent rows ([`ModeChoice::Bic`]); generalised cross-validation,
//! `GCV(N) = m RSS / (m - N)^2`, or a fixed count on request.

use nalgebra::{DMatrix, DVector};

use crate::physics::modes::{self, Mode, MAX_MODES};

/// A fitted view.
#[derive(Debug, Clone)]
pub struct ModeFit {
    /// Visible length x_T (mm): the fit's domain is `[0, x_T]`.
    pub x_tip_mm: f64,
    /// Mode amplitudes (mm).
    pub amplitudes: Vec<f64>,
    modes: Vec<Mode>,
    /// RMS residual (mm).
    pub rms_mm: f64,
    /// Points fitted.
    pub points: usize,
    /// The lag-one correlation of the largest candidate fit's residuals, as
    /// measured (NaN for an exact fit): the tracer's noise where the modes
    /// follow the shape, more where they cannot.
    pub residual_correlation: f64,
}

/// Rows of data per mode a fit needs.
pub const ROWS_PER_MODE: usize = 8;

/// How the number of modes is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeChoice {
    /// Generalised cross-validation, up to `max_modes`.
    Gcv,
    /// The Bayesian information criterion `m' ln(RSS / m) + N ln m'`, up to
    /// `max_modes`, with `m'` the effective number of independent rows:
    /// neighbouring rows' errors are correlated (the tracer smooths over a
    /// pixel or two), with lag-one correlation `rho` measured on the
    /// residuals of the largest fit, and `m' = m (1 - rho) / (1 + rho)`.
    /// Counting correlated rows as independent keeps modes of noise.
    Bic,
    /// Exactly `max_modes` (fewer if the frame has too few rows).
    Fixed,
}

impl ModeFit {
    /// Number of modes used.
    pub fn modes(&self) -> usize {
        self.amplitudes.len()
    }

    /// `[w, dw/dx, d2w/dx2]` (mm, 1, 1/mm) at `x` (mm).
    pub fn eval(&self, x_mm: f64) -> [f64; 3] {
        let xi = x_mm / self.x_tip_mm;
        let mut values = [[0.0; 3]; MAX_MODES];
        let values = &mut values[..self.modes.len()];
        modes::eval_all(&self.modes, xi, values);
        let mut out = [0.0; 3];
        for (a, [p, d, c]) in self.amplitudes.iter().zip(values.iter()) {
            out[0] += a * p;
            out[1] += a * d / self.x_tip_mm;
            out[2] += a * c / self.x_tip_mm.powi(2);
        }
        out
    }
}

/// Nested least squares of `w` on the first `n` columns of `design`, for
/// every `n`, from one Householder QR: with `A = QR`, the fit on the first
/// `n` columns solves the leading `n x n` triangle of `R` against the first
/// `n` entries of `Q^T w`, and its residual is the rest of `Q^T w` plus the
/// part of `w` outside the columns' span.
struct NestedFits {
    r: DMatrix<f64>,
    qtw: DVector<f64>,
    outside: f64,
}

impl NestedFits {
    fn new(design: DMatrix<f64>, w: &DVector<f64>) -> Self {
        let n = design.ncols();
        let qr = design.qr();
        // Q^T w by the Householder reflections themselves (forming Q cost
        // as much as the factorisation): its first n entries are the
        // columns' part, the others the part of w outside their span.
        let mut qtw = w.clone();
        qr.q_tr_mul(&mut qtw);
        let outside = qtw.rows(n, qtw.len() - n).norm_squared();
        Self {
            r: qr.r(),
            qtw: qtw.rows(0, n).into_owned(),
            outside,
        }
    }

    /// Amplitudes and residual sum of squares on the first `n` columns; `None`
    /// when those columns are not independent on the points.
    fn solve(&self, n: usize) -> Option<(Vec<f64>, f64)> {
        let mut x = vec![0.0; n];
        let scale = self.r[(0, 0)].abs();
        for i in (0..n).rev() {
            let s = self.qtw[i] - (i + 1..n).map(|j| self.r[(i, j)] * x[j]).sum::<f64>();
            let pivot = self.r[(i, i)];
            if pivot.is_nan() || pivot.abs() <= 1e-10 * scale {
                return None;
            }
            x[i] = s / pivot;
        }
        let rss = self.outside + self.qtw.rows(n, self.qtw.len() - n).norm_squared();
        Some((x, rss))
    }
}

/// Fit `points` (`[x, w]`, mm; the nozzle `[0, 0]` may be among them) on
/// `[0, x_tip_mm]`, with up to `max_modes` modes chosen by `choice`.
/// `None` when there are too few points for one mode.
pub fn fit_modes(
    points: &[[f64; 2]],
    x_tip_mm: f64,
    max_modes: usize,
    choice: ModeChoice,
) -> Option<ModeFit> {
    fit_modes_correlated(points, x_tip_mm, max_modes, choice, 0.0)
}

/// The lag-one correlation of neighbouring rows' errors that a tracer
/// smoothing across rows by a Gaussian of `sigma_px` (px) makes at least:
/// white noise smoothed by it correlates as `exp(-k^2 / (4 sigma^2))` at
/// lag k.
pub fn smoothing_correlation(sigma_px: f64) -> f64 {
    if sigma_px > 0.0 {
        (-1.0 / (4.0 * sigma_px * sigma_px)).exp()
    } else {
        0.0
    }
}

/// [`fit_modes`], with the rows' lag-one error correlation taken as at
/// least `rho_floor` (see [`smoothing_correlation`]): the largest fit's
/// residuals alone understate it when that fit has followed correlated
/// noise (a few rows' sideways wander at the tip), and counting correlated
/// rows as independent keeps modes of noise.
pub fn fit_modes_correlated(
    points: &[[f64; 2]],
    x_tip_mm: f64,
    max_modes: usize,
    choice: ModeChoice,
    rho_floor: f64,
) -> Option<ModeFit> {
    fit_significant(points, x_tip_mm, max_modes, choice, rho_floor, MODE_T_MIN)
}

/// By BIC, the highest mode is kept only when its amplitude is at least
/// this many standard errors: BIC's penalty (`ln m'` per mode, a t of 1.7
/// on 20 effective rows) let noise through on short wires, where a
/// cantilever's third mode carries 300 times the first one's curvature per
/// unit amplitude (data-samples' u315_r01 frame 12, 1.1 l: 3 modes, 0.0071
/// B/l against a truth of 1e-5; a curved campaign's straight frames up to
/// 0.010 B/l). At 3, no straight frame of data-samples, a paper-like and a
/// curved campaign is above 0.001 B/l; at 2.5 two of the curved still were.
pub const MODE_T_MIN: f64 = 3.0;

/// [`fit_modes_correlated`] with the significance `t_min` of the highest
/// mode (BIC only).
fn fit_significant(
    points: &[[f64; 2]],
    x_tip_mm: f64,
    max_modes: usize,
    choice: ModeChoice,
    rho_floor: f64,
    t_min: f64,
) -> Option<ModeFit> {
    let data: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[0] > 0.0 && p[0] <= x_tip_mm * (1.0 + 1e-9))
        .collect();
    let m = data.len();
    let most = max_modes.min(MAX_MODES).min(m / ROWS_PER_MODE);
    if most == 0 || x_tip_mm.is_nan() || x_tip_mm <= 0.0 {
        return None;
    }
    let all = &modes::first_modes()[..most];
    let mut design = DMatrix::zeros(m, most);
    let mut values = [0.0; MAX_MODES];
    for (i, p) in data.iter().enumerate() {
        modes::values_all(p[0] / x_tip_mm, &mut values[..most]);
        for (j, &v) in values[..most].iter().enumerate() {
            design[(i, j)] = v;
        }
    }
    let w = DVector::from_iterator(m, data.iter().map(|p| p[1]));
    let candidates: Vec<usize> = match choice {
        ModeChoice::Gcv | ModeChoice::Bic => (1..=most).collect(),
        ModeChoice::Fixed => vec![most],
    };
    let fits = NestedFits::new(design.clone(), &w);
    // Effective sample size from the largest fit's residuals (their
    // correlation measured for any choice: the run compares it across
    // frames).
    let mut measured = f64::NAN;
    let m_eff = match fits.solve(most) {
        Some((amps, _)) => {
            let r = &w - &design * DVector::from_column_slice(&amps);
            let num: f64 = r.as_slice().windows(2).map(|p| p[0] * p[1]).sum();
            let den: f64 = r.norm_squared();
            let rho = if den > 0.0 {
                measured = num / den;
                measured.clamp(rho_floor.clamp(0.0, 0.95), 0.95)
            } else {
                0.0
            };
            if choice == ModeChoice::Bic {
                (m as f64 * (1.0 - rho) / (1.0 + rho)).max(most as f64 + 2.0)
            } else {
                m as f64
            }
        }
        None => m as f64,
    };
    let mut best: Option<(f64, Vec<f64>, f64)> = None;
    for n in candidates {
        let Some((amps, rss)) = fits.solve(n) else {
            continue;
        };
        let score = match choice {
            ModeChoice::Bic => m_eff * (rss.max(1e-300) / m as f64).ln() + n as f64 * m_eff.ln(),
            _ => m as f64 * rss / ((m - n) as f64).powi(2),
        };
        if best.as_ref().is_none_or(|b| score < b.0) {
            best = Some((score, amps, rss));
        }
    }
    let (_, mut amplitudes, mut rss) = best?;
    if choice == ModeChoice::Bic {
        // The last mode must stand out of its own noise by `t_min` standard
        // errors (the residual's variance, inflated by the rows'
        // correlation, over the QR's last pivot squared), else it goes.
        while amplitudes.len() > 1 {
            let n = amplitudes.len();
            let pivot = fits.r[(n - 1, n - 1)].abs();
            let se = (rss / (m - n).max(1) as f64 * m as f64 / m_eff).sqrt() / pivot;
            if amplitudes[n - 1].abs() >= t_min * se {
                break;
            }
            let Some((a, r)) = fits.solve(n - 1) else {
                break;
            };
            amplitudes = a;
            rss = r;
        }
    }
    let n = amplitudes.len();
    Some(ModeFit {
        x_tip_mm,
        amplitudes,
        modes: all[..n].to_vec(),
        rms_mm: (rss / m as f64).sqrt(),
        points: m,
        residual_correlation: measured,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_combination_of_modes_is_fitted_exactly() {
        let all = modes::modes(6);
        let amps = [0.8, -0.3, 0.12, 0.05, -0.02, 0.01];
        let x_tip = 150.0;
        let points: Vec<[f64; 2]> = (1..=200)
            .map(|i| {
                let x = i as f64 * 0.75;
                let w: f64 = amps
                    .iter()
                    .zip(&all)
                    .map(|(a, m)| a * m.eval(x / x_tip)[0])
                    .sum();
                [x, w]
            })
            .collect();
        let fit = fit_modes(&points, x_tip, 6, ModeChoice::Fixed).unwrap();
        for (a, b) in fit.amplitudes.iter().zip(amps) {
            assert!((a - b).abs() < 1e-10, "{a} vs {b}");
        }
        assert!(fit.rms_mm < 1e-10);
        // GCV keeps what the data holds: all six, and nothing from a seventh.
        let gcv = fit_modes(&points, x_tip, 10, ModeChoice::Gcv).unwrap();
        assert!(gcv.modes() >= 6);
        let curvature = gcv.eval(60.0)[2];
        let exact: f64 = amps
            .iter()
            .zip(&all)
            .map(|(a, m)| a * m.eval(0.4)[2])
            .sum::<f64>()
            / x_tip.powi(2);
        assert!((curvature - exact).abs() < 1e-9 * exact.abs().max(1e-6));
    }

    #[test]
    fn a_short_wire_gets_few_modes() {
        let points: Vec<[f64; 2]> = (1..=20)
            .map(|i| [i as f64 * 0.7, 1e-3 * (i as f64).powi(2)])
            .collect();
        let fit = fit_modes(&points, 14.0, 10, ModeChoice::Gcv).unwrap();
        assert!(fit.modes() <= 2);
        assert!(fit_modes(&points[..5], 3.5, 10, ModeChoice::Gcv).is_none());
    }

    #[test]
    fn smoothed_noise_correlates_as_the_gaussian_says_and_the_floor_drops_noise_modes() {
        // exp(-1/4) for a 1 px Gaussian, by hand.
        assert!((smoothing_correlation(1.0) - 0.778_800_783).abs() < 1e-9);
        assert_eq!(smoothing_correlation(0.0), 0.0);
        // Straight wires traced with noise smoothed by that 1 px Gaussian
        // (so correlated as the floor says), 20 draws: counted as
        // independent rows the noise earns modes; with the floor it rarely does.
        use rand::{Rng, SeedableRng};
        let kernel: Vec<f64> = (-3..=3)
            .map(|k: i32| (-f64::from(k * k) / 2.0).exp())
            .collect();
        let norm: f64 = kernel.iter().sum();
        let (mut loose_extra, mut floored_extra, mut floored_one, mut tested_extra) = (0, 0, 0, 0);
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let white: Vec<f64> = (0..86)
                .map(|_| 0.03 * (rng.random::<f64>() - 0.5))
                .collect();
            let points: Vec<[f64; 2]> = (1..=80)
                .map(|i| {
                    let noise: f64 =
                        (0..7).map(|k| kernel[k] * white[i - 1 + k]).sum::<f64>() / norm;
                    [i as f64 * 0.75, noise]
                })
                .collect();
            // BIC alone (no significance test), without and with the floor;
            // then without the floor but with the significance test.
            let rho = smoothing_correlation(1.0);
            let loose = fit_significant(&points, 60.0, 10, ModeChoice::Bic, 0.0, 0.0).unwrap();
            let floored = fit_significant(&points, 60.0, 10, ModeChoice::Bic, rho, 0.0).unwrap();
            let tested =
                fit_significant(&points, 60.0, 10, ModeChoice::Bic, 0.0, MODE_T_MIN).unwrap();
            loose_extra += loose.modes() - 1;
            floored_extra += floored.modes() - 1;
            floored_one += usize::from(floored.modes() == 1);
            tested_extra += tested.modes() - 1;
        }
        eprintln!(
            "noise modes over 20 wires by BIC: {loose_extra} without the floor, {floored_extra} with it; {tested_extra} without it but with the significance test"
        );
        // Each guard alone drops noise modes BIC keeps.
        assert!(
            tested_extra < loose_extra,
            "{tested_extra} vs {loose_extra}"
        );
        assert!(
            floored_extra < loose_extra,
            "{floored_extra} vs {loose_extra}"
        );
        assert!(
            floored_one >= 17,
            "{floored_one} of 20 straight wires kept at one mode"
        );
    }
}
