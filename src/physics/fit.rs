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
//!
//! By BIC, the modes alone compete with a uniform-curvature term `(x /
//! x_T)^2` beside them: it too is clamped (no deflection or slope at the
//! nozzle), but it keeps its curvature at the tip, where every
//! clamped-free mode has none, as a naturally curved wire's moment-free
//! tip does. It is kept when BIC prefers it and its amplitude stands
//! [`MODE_T_MIN`] standard errors out of the noise, like the highest mode.

use nalgebra::{DMatrix, DVector};

use std::sync::Arc;

use crate::physics::bent::BentModes;
use crate::physics::modes::{self, Mode, MAX_MODES};
use crate::stats::lag_one_correlation;

/// A fitted view.
#[derive(Debug, Clone)]
pub struct ModeFit {
    /// Visible length x_T (mm): the fit's domain is `[0, x_T]`.
    pub x_tip_mm: f64,
    /// Mode amplitudes (mm).
    pub amplitudes: Vec<f64>,
    /// The uniform-curvature term's amplitude (mm): `arc_mm h(x) / x_T^2`
    /// with [`arc_shape`]'s `h`, the projection of a circular arc of
    /// curvature `arc_kappa_per_mm` leaving the nozzle straight (a
    /// naturally curved wire's free end, moment-free, keeps its curvature,
    /// which no clamped-free mode has); 0 when the fit has none.
    pub arc_mm: f64,
    /// The arc's curvature (1/mm), 0 for a parabola.
    pub arc_kappa_per_mm: f64,
    modes: Vec<Mode>,
    /// The modes bent along the natural arc ([`BentModes`]) when the fit
    /// is the modes beside it ([`Families::natural`]); the plain modes
    /// otherwise.
    bent: Option<Arc<BentModes>>,
    /// RMS residual (mm).
    pub rms_mm: f64,
    /// Points fitted.
    pub points: usize,
    /// The lag-one correlation of the largest candidate fit's residuals, as
    /// measured (NaN for an exact fit): the tracer's noise where the modes
    /// follow the shape, more where they cannot.
    pub residual_correlation: f64,
    /// The fit's score (lower is better: BIC, or GCV), comparable with the
    /// view's other families' (its [`Families`]).
    pub score: f64,
    /// The covariance (mm^2) of the fit's parameters from the rows' noise:
    /// the arc's amplitude first when the fit has the arc (then `modes() +
    /// 1` parameters), then the modes' amplitudes.
    pub covariance_mm2: DMatrix<f64>,
}

/// A circular arc of curvature `kappa` (1/mm) leaving the nozzle along the
/// axis, seen in a plane holding the axis: `h(x) = 2 (1 - sqrt(1 - (kappa
/// x)^2)) / kappa^2`, and its first two derivatives (mm, 1, 1/mm); `x^2`
/// for `kappa = 0`. Its projection on any view's plane is a multiple of
/// it, so one column fits either view; its second derivative at the nozzle
/// is 2.
pub fn arc_shape(x_mm: f64, kappa: f64) -> [f64; 3] {
    let u = kappa * x_mm;
    if u.abs() < 1e-4 {
        // The series, free of cancellation: x^2 (1 + u^2 / 4 + ...).
        let x2 = x_mm * x_mm;
        return [
            x2 * (1.0 + 0.25 * u * u),
            2.0 * x_mm * (1.0 + 0.5 * u * u),
            2.0 * (1.0 + 1.5 * u * u),
        ];
    }
    let c = (1.0 - u * u).max(1e-12).sqrt();
    [
        2.0 * (1.0 - c) / (kappa * kappa),
        2.0 * x_mm / c,
        2.0 / (c * c * c),
    ]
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

    /// Each mode's `[shape, slope, curvature]` (1, 1/mm, 1/mm^2 per mm of
    /// amplitude) at `x` (mm) into `out`, one per mode.
    fn basis(&self, x_mm: f64, out: &mut [[f64; 3]]) {
        match &self.bent {
            Some(bent) => bent.eval_all(x_mm, out),
            None => {
                let x_t = self.x_tip_mm;
                modes::eval_all(&self.modes, x_mm / x_t, out);
                for v in out.iter_mut() {
                    *v = [v[0], v[1] / x_t, v[2] / (x_t * x_t)];
                }
            }
        }
    }

    /// `[w, dw/dx, d2w/dx2]` (mm, 1, 1/mm) at `x` (mm).
    pub fn eval(&self, x_mm: f64) -> [f64; 3] {
        let mut values = [[0.0; 3]; MAX_MODES];
        let values = &mut values[..self.modes.len()];
        self.basis(x_mm, values);
        let h = arc_shape(x_mm, self.arc_kappa_per_mm);
        let scale = self.arc_mm / self.x_tip_mm.powi(2);
        let mut out = [scale * h[0], scale * h[1], scale * h[2]];
        for (a, [p, d, c]) in self.amplitudes.iter().zip(values.iter()) {
            out[0] += a * p;
            out[1] += a * d;
            out[2] += a * c;
        }
        out
    }

    /// The second derivative (1/mm per mm of amplitude) at `x` (mm) of each
    /// parameter's shape, in [`Self::covariance_mm2`]'s order.
    pub fn parameter_curvatures(&self, x_mm: f64) -> DVector<f64> {
        let n = self.modes.len();
        let x2 = self.x_tip_mm.powi(2);
        let mut values = [[0.0; 3]; MAX_MODES];
        let values = &mut values[..n];
        self.basis(x_mm, values);
        let arc = self
            .has_arc_parameter()
            .then(|| arc_shape(x_mm, self.arc_kappa_per_mm)[2] / x2);
        DVector::from_iterator(
            self.covariance_mm2.nrows(),
            arc.into_iter().chain(values.iter().map(|v| v[2])),
        )
    }

    /// The fit's parameters in [`Self::covariance_mm2`]'s order (mm).
    pub fn parameters(&self) -> DVector<f64> {
        let arc = self.has_arc_parameter().then_some(self.arc_mm);
        DVector::from_iterator(
            self.covariance_mm2.nrows(),
            arc.into_iter().chain(self.amplitudes.iter().copied()),
        )
    }

    /// Whether the arc's amplitude is a fitted parameter (first in the
    /// covariance).
    pub(crate) fn has_arc_parameter(&self) -> bool {
        self.covariance_mm2.nrows() == self.amplitudes.len() + 1
    }
}

/// Nested least squares of `w` on the first `n` columns of `design`, for
/// every `n`, from one Householder QR: with `A = QR`, the fit on the first
/// `n` columns solves the leading `n x n` triangle of `R` against the first
/// `n` entries of `Q^T w`, and its residual is the rest of `Q^T w` plus the
/// part of `w` outside the columns' span.
pub(crate) struct NestedFits {
    r: DMatrix<f64>,
    qtw: DVector<f64>,
    outside: f64,
}

impl NestedFits {
    /// Whether the first amplitude of the fit on the first
    /// `amplitudes.len()` columns stands `t_min` standard errors out of
    /// the noise, `unit_se` (mm) being the standard error of a column whose
    /// pivot is 1: its standard error is that times the norm of the first
    /// row of the inverse of the leading triangle of R.
    fn first_stands_out(&self, amplitudes: &[f64], unit_se: f64, t_min: f64) -> bool {
        amplitudes[0].abs() >= t_min * unit_se * self.first_row_norm(amplitudes.len())
    }

    /// The norm of the first row of the inverse of the leading `n x n`
    /// triangle of R: the standard error of the first column's amplitude
    /// in the fit on the first `n` columns, per unit of the rows' noise.
    pub(crate) fn first_row_norm(&self, n: usize) -> f64 {
        // The first row of R^-1: solve z^T R = e1^T, forward along the columns.
        let mut z = vec![0.0; n];
        for j in 0..n {
            let e = if j == 0 { 1.0 } else { 0.0 };
            let s: f64 = (0..j).map(|i| z[i] * self.r[(i, j)]).sum();
            z[j] = (e - s) / self.r[(j, j)];
        }
        z.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// The covariance (mm^2) of the amplitudes of the fit on the first `n`
    /// columns, for rows of independent noise of variance `noise` (mm^2):
    /// `noise R_n^-1 R_n^-T` (empty when the triangle is singular).
    fn covariance(&self, n: usize, noise: f64) -> DMatrix<f64> {
        let r = self.r.view((0, 0), (n, n));
        r.solve_upper_triangular(&DMatrix::identity(n, n))
            .map_or_else(
                || DMatrix::zeros(0, 0),
                |inv| &inv * inv.transpose() * noise,
            )
    }

    pub(crate) fn new(design: DMatrix<f64>, w: &DVector<f64>) -> Self {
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
    pub(crate) fn solve(&self, n: usize) -> Option<(Vec<f64>, f64)> {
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
    fit_modes_arc(points, x_tip_mm, (max_modes, choice), rho_floor, 0.0)
}

/// [`fit_modes_correlated`], the arc beside the modes (by BIC) of
/// curvature `arc_kappa` (1/mm; 0: a parabola, the small-slope arc). The
/// arc's curvature is the wire's, the same in both views: the run fits a
/// frame's views, takes it from their arcs' amplitudes, and fits them again
/// with it.
pub fn fit_modes_arc(
    points: &[[f64; 2]],
    x_tip_mm: f64,
    (max_modes, choice): (usize, ModeChoice),
    rho_floor: f64,
    arc_kappa: f64,
) -> Option<ModeFit> {
    fit_families(points, x_tip_mm, (max_modes, choice), rho_floor, arc_kappa)?.best()
}

/// Both families of [`fit_modes_arc`]: a frame's views choose one
/// together.
pub fn fit_families(
    points: &[[f64; 2]],
    x_tip_mm: f64,
    (max_modes, choice): (usize, ModeChoice),
    rho_floor: f64,
    arc_kappa: f64,
) -> Option<Families> {
    fit_significant(
        points,
        x_tip_mm,
        max_modes,
        choice,
        (rho_floor, MODE_T_MIN),
        (arc_kappa, None),
    )
}

/// [`fit_families`] with a third family, the modes beside a fixed arc: the
/// wire's natural curvature `natural = (c, kappa)`, `c h(x)` (mm, `c` in
/// 1/mm the arc's projection on the view, [`arc_shape`]'s `h` at `kappa`
/// 1/mm), whose amplitude is not fitted ([`Families::natural`], scored on
/// the modes' own effective rows, so it compares with them). The modes
/// beside it are bent along it ([`BentModes`]): the flow bends a curved
/// wire along the arc's normal, which the plain modes, functions of the
/// height, do not follow where the arc slopes.
pub fn fit_families_beside(
    points: &[[f64; 2]],
    x_tip_mm: f64,
    (max_modes, choice): (usize, ModeChoice),
    rho_floor: f64,
    natural: (f64, f64),
) -> Option<Families> {
    fit_significant(
        points,
        x_tip_mm,
        max_modes,
        choice,
        (rho_floor, MODE_T_MIN),
        (natural.1, Some(natural.0)),
    )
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
    (rho_floor, t_min): (f64, f64),
    (arc_kappa, natural): (f64, Option<f64>),
) -> Option<Families> {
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
    let w = DVector::from_iterator(m, data.iter().map(|p| p[1]));
    let design = |arc: Option<f64>, columns: usize| {
        let mut design = DMatrix::zeros(m, columns);
        let mut values = [0.0; MAX_MODES];
        let first = usize::from(arc.is_some());
        for (i, p) in data.iter().enumerate() {
            let xi = p[0] / x_tip_mm;
            modes::values_all(xi, &mut values[..columns - first]);
            if let Some(kappa) = arc {
                design[(i, 0)] = arc_shape(p[0], kappa)[0] / (x_tip_mm * x_tip_mm);
            }
            for (j, &v) in values[..columns - first].iter().enumerate() {
                design[(i, first + j)] = v;
            }
        }
        design
    };
    let settings = (choice, rho_floor, t_min);
    let plain = Candidates::choose(design(None, most), &w, settings, false, None);
    // The modes alone, or by BIC the arc beside them (as many columns in
    // all, the frame's rows support as many).
    let arc_columns = most.min(ARC_MAX_COLUMNS);
    let arc = (choice == ModeChoice::Bic)
        .then(|| {
            // Scored on the modes' own count of effective rows.
            let effective = plain.as_ref().map(|p| (p.m_eff, p.measured_correlation));
            Candidates::choose(
                design(Some(arc_kappa), arc_columns),
                &w,
                settings,
                true,
                effective,
            )
        })
        .flatten();
    let into_fit = |c: Candidates| {
        let (arc_mm, amplitudes) = if c.arc {
            (c.amplitudes[0], c.amplitudes[1..].to_vec())
        } else {
            (0.0, c.amplitudes)
        };
        let n = amplitudes.len();
        let fit = ModeFit {
            x_tip_mm,
            amplitudes,
            arc_mm,
            arc_kappa_per_mm: if c.arc { arc_kappa } else { 0.0 },
            modes: all[..n].to_vec(),
            bent: None,
            rms_mm: (c.rss / m as f64).sqrt(),
            points: m,
            residual_correlation: c.measured_correlation,
            score: c.score,
            covariance_mm2: c.covariance,
        };
        (fit, c.score)
    };
    // The modes beside the natural arc, bent along it: fitted to what the
    // arc leaves.
    let natural = natural.and_then(|c| {
        let effective = plain.as_ref().map(|p| (p.m_eff, p.measured_correlation));
        let bent = Arc::new(BentModes::new(arc_kappa, x_tip_mm, most));
        let mut design = DMatrix::zeros(m, most);
        let mut values = [[0.0; 3]; MAX_MODES];
        for (i, p) in data.iter().enumerate() {
            bent.eval_all(p[0], &mut values[..most]);
            for (j, v) in values[..most].iter().enumerate() {
                design[(i, j)] = v[0];
            }
        }
        let shape = |x: f64| c * arc_shape(x, arc_kappa)[0];
        let rest = DVector::from_iterator(m, data.iter().map(|p| p[1] - shape(p[0])));
        let fit = Candidates::choose(design, &rest, settings, false, effective);
        fit.map(into_fit).map(|(mut fit, score)| {
            fit.arc_mm = c * x_tip_mm * x_tip_mm;
            fit.arc_kappa_per_mm = arc_kappa;
            fit.bent = Some(bent);
            (fit, score)
        })
    });
    // The arc alone, whose amplitude measures the wire's curvature (beside
    // modes it trades amplitude with the first).
    let arc_alone_mm = (choice == ModeChoice::Bic)
        .then(|| NestedFits::new(design(Some(arc_kappa), 1), &w).solve(1))
        .flatten()
        .map(|(a, _)| a[0]);
    Some(Families {
        plain: plain.map(into_fit),
        arc: arc.map(into_fit),
        natural,
        arc_alone_mm,
        x_tip_mm,
    })
}

/// A view's best fit of each family, with its score (lower is better; the
/// two families' scores compare, and, by BIC, a frame's views' sum).
#[derive(Debug, Clone)]
pub struct Families {
    /// The modes alone.
    pub plain: Option<(ModeFit, f64)>,
    /// The arc beside them (by BIC only).
    pub arc: Option<(ModeFit, f64)>,
    /// The modes beside the natural arc, when [`fit_families_beside`]
    /// was given one: the arc's amplitude is not a parameter.
    pub natural: Option<(ModeFit, f64)>,
    /// The amplitude (mm) of the arc fitted alone (by BIC only).
    pub arc_alone_mm: Option<f64>,
    /// The view's visible length (mm).
    pub x_tip_mm: f64,
}

impl Families {
    /// The better of the two.
    pub fn best(self) -> Option<ModeFit> {
        match (self.plain, self.arc) {
            (Some(p), Some(a)) => Some(if a.1 < p.1 { a.0 } else { p.0 }),
            (p, a) => p.or(a).map(|x| x.0),
        }
    }
}

/// The effective number of independent rows and the measured lag-one
/// correlation of the residuals of the fit on every column of `design`
/// (NaN for an exact fit): `m (1 - rho) / (1 + rho)` by BIC, with `rho` at
/// least `rho_floor`; `m` otherwise.
fn effective_rows(
    design: &DMatrix<f64>,
    w: &DVector<f64>,
    fits: &NestedFits,
    choice: ModeChoice,
    rho_floor: f64,
) -> (f64, f64) {
    let (m, most) = design.shape();
    let mut measured = f64::NAN;
    let m_eff = match fits.solve(most) {
        Some((amps, _)) => {
            let r = w - design * DVector::from_column_slice(&amps);
            let rho = match lag_one_correlation(r.as_slice()) {
                Some(rho) => {
                    measured = rho;
                    measured.clamp(rho_floor.clamp(0.0, 0.95), 0.95)
                }
                None => 0.0,
            };
            if choice == ModeChoice::Bic {
                (m as f64 * (1.0 - rho) / (1.0 + rho)).max(most as f64 + 2.0)
            } else {
                m as f64
            }
        }
        None => m as f64,
    };
    (m_eff, measured)
}

/// The arc comes with at most this many columns in all (it and two
/// modes): the shape of a wire short enough for its tip's curvature to
/// matter; beside more modes it and the first ones trade large amplitudes
/// of opposite signs, their curvature noise.
const ARC_MAX_COLUMNS: usize = 3;

/// The best of the nested fits on the first columns of a design.
struct Candidates {
    /// Whether the first column is the arc.
    arc: bool,
    /// The score it was chosen by (BIC or GCV).
    score: f64,
    /// The columns' amplitudes (mm).
    amplitudes: Vec<f64>,
    /// The residual sum of squares (mm^2).
    rss: f64,
    /// The largest fit's residuals' lag-one correlation (NaN for an exact fit).
    measured_correlation: f64,
    /// The effective number of independent rows the score counted.
    m_eff: f64,
    /// The amplitudes' covariance (mm^2).
    covariance: DMatrix<f64>,
}

impl Candidates {
    /// The nested fits of `w` on the first columns of `design` (the first
    /// the arc when `arc`), scored by `choice`; by BIC, the last column
    /// must stand `t_min` standard errors out of the noise (the residual's
    /// variance, inflated by the rows' correlation, at least `rho_floor`),
    /// and so must the arc beside modes. `effective`: the rows' effective
    /// number and measured correlation, when another design's largest fit
    /// gave them (so that both designs' scores compare).
    fn choose(
        design: DMatrix<f64>,
        w: &DVector<f64>,
        (choice, rho_floor, t_min): (ModeChoice, f64, f64),
        arc: bool,
        effective: Option<(f64, f64)>,
    ) -> Option<Self> {
        let (m, most) = design.shape();
        let candidates: Vec<usize> = match choice {
            ModeChoice::Gcv | ModeChoice::Bic => (1..=most).collect(),
            ModeChoice::Fixed => vec![most],
        };
        let fits = NestedFits::new(design.clone(), w);
        let (m_eff, measured) =
            effective.unwrap_or_else(|| effective_rows(&design, w, &fits, choice, rho_floor));
        let score = |n: usize, rss: f64| match choice {
            ModeChoice::Bic => m_eff * (rss.max(1e-300) / m as f64).ln() + n as f64 * m_eff.ln(),
            _ => m as f64 * rss / ((m - n) as f64).powi(2),
        };
        let mut best: Option<(f64, Vec<f64>, f64)> = None;
        for n in candidates {
            let Some((amps, rss)) = fits.solve(n) else {
                continue;
            };
            let s = score(n, rss);
            if best.as_ref().is_none_or(|b| s < b.0) {
                best = Some((s, amps, rss));
            }
        }
        let (_, mut amplitudes, mut rss) = best?;
        if choice == ModeChoice::Bic {
            // The last column must stand out of its own noise by `t_min`
            // standard errors (the residual's variance, inflated by the
            // rows' correlation, over the QR's last pivot squared), else
            // it goes.
            let se = |n: usize, rss: f64, pivot: f64| {
                (rss / (m - n).max(1) as f64 * m as f64 / m_eff).sqrt() / pivot
            };
            while amplitudes.len() > 1 {
                let n = amplitudes.len();
                if amplitudes[n - 1].abs() >= t_min * se(n, rss, fits.r[(n - 1, n - 1)].abs()) {
                    break;
                }
                let Some((a, r)) = fits.solve(n - 1) else {
                    break;
                };
                amplitudes = a;
                rss = r;
            }
            // Beside modes, the arc must stand out too: it trades
            // amplitude with the first mode, so modes go first. Alone it
            // stays: the frame's views decide on it together.
            while arc
                && amplitudes.len() > 1
                && !fits.first_stands_out(&amplitudes, se(amplitudes.len(), rss, 1.0), t_min)
            {
                (amplitudes, rss) = fits.solve(amplitudes.len() - 1)?;
            }
        }
        let n = amplitudes.len();
        // The rows' noise from the chosen fit's own residual, its variance
        // inflated by their lag-one correlation (at least the tracer's,
        // `rho_floor`) as `(1 + rho) / (1 - rho)`. Not `m / m_eff`: for the
        // arc family that is the modes' count (to compare the scores),
        // and modes that cannot follow an arc leave a residual of shape.
        let residual = w - design.columns(0, n) * DVector::from_column_slice(&amplitudes);
        let rho = lag_one_correlation(residual.as_slice())
            .unwrap_or(0.0)
            .clamp(rho_floor.clamp(0.0, 0.95), 0.95);
        let noise_mm2 = rss / (m - n).max(1) as f64 * (1.0 + rho) / (1.0 - rho);
        Some(Self {
            arc,
            score: score(n, rss),
            covariance: fits.covariance(n, noise_mm2),
            amplitudes,
            rss,
            measured_correlation: measured,
            m_eff,
        })
    }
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
            let loose =
                fit_significant(&points, 60.0, 10, ModeChoice::Bic, (0.0, 0.0), (0.0, None))
                    .and_then(Families::best)
                    .unwrap();
            let floored =
                fit_significant(&points, 60.0, 10, ModeChoice::Bic, (rho, 0.0), (0.0, None))
                    .and_then(Families::best)
                    .unwrap();
            let tested = fit_significant(
                &points,
                60.0,
                10,
                ModeChoice::Bic,
                (0.0, MODE_T_MIN),
                (0.0, None),
            )
            .and_then(Families::best)
            .unwrap();
            // The shape's parameters: its modes, and the arc's where it
            // took one in their place.
            let terms = |f: &ModeFit| f.modes() + usize::from(f.arc_mm != 0.0);
            loose_extra += terms(&loose) - 1;
            floored_extra += terms(&floored) - 1;
            floored_one += usize::from(terms(&floored) == 1);
            tested_extra += terms(&tested) - 1;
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
            "{floored_one} of 20 straight wires kept at one term"
        );
    }

    #[test]
    fn the_arcs_shape_is_a_circle_and_its_derivatives_are_its_own() {
        // h = 2 (1 - sqrt(1 - (k x)^2)) / k^2: its graph, scaled by k / 2,
        // is the circle of radius 1 / k tangent to the axis at the origin.
        let k = 0.02;
        for x in [0.0, 5.0, 20.0, 45.0] {
            let [h, d, c] = arc_shape(x, k);
            let y = 0.5 * k * h;
            assert!(
                (x * x + (y - 1.0 / k).powi(2) - (1.0 / k).powi(2)).abs() < 1e-9,
                "{x}"
            );
            let e = 1e-4;
            let (hp, hm) = (arc_shape(x + e, k)[0], arc_shape((x - e).max(0.0), k)[0]);
            if x > 0.0 {
                assert!((d - (hp - hm) / (2.0 * e)).abs() < 1e-6, "{x}");
                let (dp, dm) = (arc_shape(x + e, k)[1], arc_shape(x - e, k)[1]);
                assert!((c - (dp - dm) / (2.0 * e)).abs() < 1e-5, "{x}");
            }
            // The plane curve's curvature (the graph's) is k everywhere.
            let curvature = 0.5 * k * c / (1.0 + (0.5 * k * d).powi(2)).powf(1.5);
            assert!((curvature - k).abs() < 1e-9 * k, "{x}: {curvature}");
        }
        assert_eq!(arc_shape(3.0, 0.0), [9.0, 6.0, 2.0]);
    }

    #[test]
    fn a_naturally_curved_wire_is_fitted_by_the_arc_and_its_energy_is_the_arcs() {
        // A circular arc of curvature k, seen in two orthogonal views at
        // 35 degrees to its plane, traced every 0.5 mm with 0.01 mm of noise:
        // the modes alone have no curvature at the tip and read the energy
        // low; with the arc (its curvature from the views' amplitudes, then
        // fitted again) it is the arc's, B/2 k^2 L.
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (k, length, b): (f64, f64, f64) = (0.012, 40.0, 22.0);
        let (c, s) = (35f64.to_radians().cos(), 35f64.to_radians().sin());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.01).unwrap();
        let x_tip = (k * length).sin() / k;
        let view = |scale: f64, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<[f64; 2]> {
            (1..=(x_tip / 0.5) as usize)
                .map(|i| {
                    let x = i as f64 * 0.5;
                    [x, scale * 0.5 * k * arc_shape(x, k)[0] + noise.sample(rng)]
                })
                .collect()
        };
        let (front, mirror) = (view(c, &mut rng), view(s, &mut rng));
        let truth = 0.5 * b * k * k * length;
        let fit = |pts: &[[f64; 2]], kappa| {
            fit_modes_arc(pts, x_tip, (10, ModeChoice::Bic), 0.0, kappa).unwrap()
        };
        let plain_energy = |pts: &[[f64; 2]]| {
            fit_families(pts, x_tip, (10, ModeChoice::Bic), 0.0, 0.0)
                .unwrap()
                .plain
                .unwrap()
                .0
        };
        let modes_only =
            crate::physics::energy::energies(&plain_energy(&front), &plain_energy(&mirror), b)
                .energy_n_mm;
        let alone = |pts: &[[f64; 2]], kappa| {
            fit_families(pts, x_tip, (10, ModeChoice::Bic), 0.0, kappa)
                .unwrap()
                .arc_alone_mm
                .unwrap()
                / x_tip.powi(2)
        };
        let mut kappa = 0.0;
        for _ in 0..3 {
            kappa = 2.0 * alone(&front, kappa).hypot(alone(&mirror, kappa));
        }
        assert!((kappa / k - 1.0).abs() < 0.01, "{kappa}");
        let (f, m) = (fit(&front, kappa), fit(&mirror, kappa));
        assert!(f.arc_mm != 0.0 && m.arc_mm != 0.0, "{f:?}\n{m:?}");
        let with_arc = crate::physics::energy::energies(&f, &m, b).energy_n_mm;
        assert!(
            (with_arc / truth - 1.0).abs() < 0.02,
            "{with_arc} against {truth}"
        );
        assert!(
            modes_only / truth - 1.0 < -0.04,
            "modes alone: {modes_only} against {truth}"
        );
    }
}
