//! The friction fit's naturally curved wires: each slow run's pull factor
//! simulated at its natural curvature as the window settles, and what the
//! factors did to zeta (`campaign/pull.rs`).

use rayon::prelude::*;

use super::{robust_slope, window_points, Candidates, FrictionFit, PA_S_PER_N_S_MM2};
use crate::campaign::master::bending_length_mm;
use crate::campaign::pull::PullFactor;
use crate::model::ModelSettings;

/// How the friction fit took the pull of naturally curved wires
/// (`campaign/pull.rs`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CurvatureCorrection {
    /// Per run (as the report's `runs`), the natural curvature (1/l) its
    /// pull factor was simulated at; 0: a straight wire.
    pub natural_curvature_star: Vec<f64>,
    /// The zeta (Pa s) the same window gives taken as straight wires'.
    pub uncorrected_zeta_pa_s: f64,
    /// How far zeta moves (Pa s) with every run's natural curvature one
    /// standard error larger; in the interval, in quadrature.
    pub curvature_shift_pa_s: f64,
}

/// What the friction fit needs to simulate a run's pull factor.
pub(super) struct Pull<'a> {
    /// Bending rigidity B (N mm^2).
    pub(super) b_n_mm2: f64,
    /// The window's upper end (l): how far to simulate.
    pub(super) max_length_l: f64,
    /// The simulator's settings, `[simulation]`'s.
    pub(super) sim: &'a ModelSettings,
}

impl Pull<'_> {
    /// Each run's pull factor at zeta (N s/mm^2), its natural curvature
    /// `shift` standard errors larger: a straight wire's where it has none,
    /// or where the simulation fails (said in the second list).
    pub(super) fn factors(
        &self,
        candidates: &[Candidates],
        zeta: f64,
        shift: f64,
    ) -> (Vec<PullFactor>, Vec<String>) {
        let results: Vec<Result<PullFactor, String>> = candidates
            .par_iter()
            .map(|c| {
                let Some((kappa, se)) = c.natural_per_mm else {
                    return Ok(PullFactor::straight());
                };
                let l = bending_length_mm(self.b_n_mm2, zeta, c.speed_mm_s);
                let kappa = kappa.abs() + shift * se;
                PullFactor::simulate(kappa, l, self.max_length_l, self.sim)
                    .map_err(|e| not_simulated(&c.run_id, &e))
            })
            .collect();
        let mut failures = Vec::new();
        let factors = results
            .into_iter()
            .map(|r| {
                r.unwrap_or_else(|e| {
                    failures.push(e);
                    PullFactor::straight()
                })
            })
            .collect();
        (factors, failures)
    }
}

/// Why run `run_id`'s pull was taken as a straight wire's.
fn not_simulated(run_id: &str, e: &crate::simulate::SimError) -> String {
    format!(
        "run {run_id}: the pull of its natural curvature could not be simulated ({e}): taken as a straight wire's"
    )
}

/// How the fit took the runs' natural curvature, the fit's zeta (N
/// s/mm^2) on `factors` given: zeta on the same window with every factor
/// a straight wire's, and with every run's curvature one standard error
/// larger (both said in `warnings`); `None` when every run's wire is
/// straight.
pub(super) fn correction(
    candidates: &[Candidates],
    (limits, factors): (&[[f64; 2]], &[PullFactor]),
    (pull, zeta): (&Pull, f64),
    warnings: &mut Vec<String>,
) -> Option<CurvatureCorrection> {
    if factors.iter().all(PullFactor::is_straight) {
        return None;
    }
    let steady = Some((pull.b_n_mm2, pull.max_length_l));
    let slope = |f: &[PullFactor]| robust_slope(&window_points(candidates, limits, f, steady).0);
    let uncorrected = slope(&vec![PullFactor::straight(); candidates.len()])?;
    let (larger, _) = pull.factors(candidates, zeta, 1.0);
    let shift = (slope(&larger)? - zeta).abs();
    let curved: Vec<f64> = factors.iter().map(|f| f.natural_curvature_star).collect();
    warnings.push(format!(
        "zeta is fitted to a naturally curved wire's pull, C0 = zeta U L g(L/l) (natural curvature {} /l in the slow runs): {:+.1} % on a straight wire's C0 = zeta U L, +/-{:.2} % from the curvature's standard error",
        curved.iter().map(|k| format!("{k:.3}")).collect::<Vec<_>>().join(", "),
        100.0 * (zeta / uncorrected - 1.0),
        100.0 * shift / zeta
    ));
    Some(CurvatureCorrection {
        natural_curvature_star: curved,
        uncorrected_zeta_pa_s: uncorrected * PA_S_PER_N_S_MM2,
        curvature_shift_pa_s: shift * PA_S_PER_N_S_MM2,
    })
}

/// The fit's 95 % interval widened by a one-sigma shift of zeta (Pa s)
/// its bootstrap does not draw, in quadrature.
pub(super) fn widen(fit: &mut FrictionFit, shift_pa_s: f64) {
    let d = 1.96 * shift_pa_s;
    let z = fit.zeta_pa_s;
    let [lo, hi] = fit.interval_95_pa_s;
    fit.interval_95_pa_s = [z - (z - lo).hypot(d), z + (hi - z).hypot(d)];
}
