//! The simulator at the campaign's dimensionless settings, for comparison
//! with the master curves, and the initial curvature fitted to the measured
//! critical lengths (real wires differ in their imperfection; the critical
//! length falls as kappa0 grows).

use serde::Serialize;

use crate::campaign::master::{self, Curve, Master, MasterCurves};
use crate::campaign::scaling::ScaledRun;
use crate::config::SimulationConfig;
use crate::simulate::elastica::KAPPA;
use crate::simulate::{self, Scheme, SimError, SimParams, Space, StepRecord};

/// The simulator's discretisation and drag, all dimensionless.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelSettings {
    /// Spacing of the records (l/U), and the fixed time step without `tol`.
    pub dt: f64,
    /// Local error tolerance of adaptive steps; `None`: fixed steps.
    pub tol: Option<f64>,
    /// Nodes per bending length.
    pub resolution: f64,
    /// Rule on the mesh's intervals.
    pub space: Space,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
}

impl ModelSettings {
    /// The settings `[simulation]` gives.
    pub fn from_config(sim: &SimulationConfig) -> Self {
        Self {
            dt: sim.row_dt(),
            tol: sim.tol(),
            resolution: sim.resolution,
            space: sim.space,
            drag_ratio: sim.drag_ratio,
        }
    }
}

/// A simulated run.
#[derive(Debug, Clone)]
pub struct Model {
    /// Initial curvature at t* = 1 (1/l).
    pub kappa0: f64,
    /// Force*, energy*, base curvature* and tip per time step (t* from 1).
    pub records: Vec<StepRecord>,
    /// Length at the force peak (l), when it peaks and falls 2 % before `t_end`.
    pub critical_length_star: Option<f64>,
    /// Curvature along the beam at every `snapshot_every`-th step:
    /// `(t*, [(s*, kappa*)])`, s from the nozzle.
    pub curvature: Vec<(f64, Vec<(f64, f64)>)>,
}

/// Simulate from t* = 1 to `t_end`.
pub fn model(kappa0: f64, t_end: f64, settings: &ModelSettings) -> Result<Model, SimError> {
    let ModelSettings {
        dt,
        tol,
        resolution,
        space,
        drag_ratio,
    } = *settings;
    let params = SimParams {
        kappa0,
        // The paper's model: a straight wire, perturbed.
        natural_curvature: 0.0,
        t_end: t_end.max(1.0 + dt),
        dt,
        tol,
        scheme: Scheme::Bdf2,
        resolution,
        space,
        drag_ratio,
    };
    // A curvature profile every quarter bending length of growth: the first
    // state at or after each (with fixed steps, every round(0.25 / dt)-th).
    let every = match tol {
        None => ((0.25 / dt).round()).max(1.0) * dt,
        Some(_) => 0.25,
    };
    let mut curvature = Vec::new();
    let mut next_profile = 1.0;
    let records = simulate::simulate(&params, |_, state| {
        if state.time >= next_profile - 1e-9 * dt {
            next_profile += every;
            // Nodes, and Hermite-Simpson's midpoints between them (twice
            // the samples of a coarse mesh), from the nozzle out.
            let mut profile: Vec<(f64, f64)> = Vec::with_capacity(2 * state.s.len());
            for (i, (s, u)) in state.s.iter().zip(&state.nodes).enumerate() {
                profile.push((*s, u[KAPPA]));
                if let (Some(m), Some(next)) = (state.mid.get(i), state.s.get(i + 1)) {
                    profile.push((0.5 * (s + next), m[KAPPA]));
                }
            }
            profile.reverse();
            curvature.push((state.time, profile));
        }
    })?;
    let (critical, _) = crate::physics::buckling::critical_length(&records);
    Ok(Model {
        kappa0,
        records,
        critical_length_star: critical,
        curvature,
    })
}

/// The range of initial curvatures the kappa0 fit searches (1/l).
pub const KAPPA0_RANGE: [f64; 2] = [1e-6, 1.0];

/// The kappa0 (1/l, positive) whose simulated critical length is `target`
/// (l): the root of `L_cr(log kappa0) - target` on [`KAPPA0_RANGE`] by the
/// Illinois method (regula falsi that halves a stuck end's weight; L_cr is
/// nearly linear in log kappa0, so six to eight trials, the two ends
/// included, instead of bisection's fifteen on the kappa0 fit test), to a
/// bracket of 1e-3 in log10 kappa0 or a critical length
/// within [`FIT_LENGTH_TOL`]. Each trial is simulated only to `target +
/// 1.5` l: one that has not buckled by then buckles later than the target,
/// whatever the campaign's own extent; adaptive trials at a tolerance of at
/// most [`FIT_TOL`]. `None` when the target lies outside what that range
/// gives (longer than the straightest wire's, or shorter than the most
/// curved one's).
pub fn fit_kappa0(target: f64, settings: &ModelSettings) -> Option<f64> {
    fit_from(target, &[], target + TRIAL_BEYOND, settings).0
}

/// A trial's simulation runs this far past the critical length it is
/// tried for (l).
const TRIAL_BEYOND: f64 = 1.5;

/// One trial of the kappa0 fit: log10 of kappa0 (1/l) and its simulated
/// records (empty when the simulation failed).
struct Trial {
    log_k: f64,
    records: Vec<StepRecord>,
}

impl Trial {
    /// The critical length (l) over the records up to `t_end`: what a
    /// simulation to `t_end` finds, to the simulator's tolerance (adaptive
    /// steps are spread evenly to a simulation's end, so the two take
    /// slightly different steps: 3e-5 l apart in the test, against the
    /// fit's 1e-3 l).
    fn critical_length(&self, t_end: f64) -> Option<f64> {
        let n = self.records.partition_point(|r| r.time <= t_end + 1e-9);
        crate::physics::buckling::critical_length(&self.records[..n]).0
    }
}

/// [`fit_kappa0`]'s root-finding for `target`, starting from the tightest
/// bracket the `known` trials give (simulated to at least `target +
/// TRIAL_BEYOND`: a trial is judged on its records up to there, whatever
/// its own horizon), the range's ends simulated only where they give none.
/// New trials are simulated to `horizon`. Returns the root and the trials
/// made.
fn fit_from(
    target: f64,
    known: &[Trial],
    horizon: f64,
    settings: &ModelSettings,
) -> (Option<f64>, Vec<Trial>) {
    let t_end = target + TRIAL_BEYOND;
    let trial_settings = ModelSettings {
        tol: settings.tol.map(|t| t.max(FIT_TOL)),
        ..*settings
    };
    let mut made: Vec<Trial> = Vec::new();
    let mut simulate = |log_k: f64| -> f64 {
        let records = model(10f64.powf(log_k), horizon, &trial_settings)
            .map(|m| m.records)
            .unwrap_or_default();
        let trial = Trial { log_k, records };
        let g = gap(&trial, target, t_end);
        made.push(trial);
        g
    };
    // Larger kappa0, earlier buckling: g falls from lo to hi.
    let (range_lo, range_hi) = (KAPPA0_RANGE[0].log10(), KAPPA0_RANGE[1].log10());
    let mut lo: Option<(f64, f64)> = None;
    let mut hi: Option<(f64, f64)> = None;
    for t in known {
        let g = gap(t, target, t_end);
        if g > 0.0 && lo.is_none_or(|(x, _)| t.log_k > x) {
            lo = Some((t.log_k, g));
        } else if g <= 0.0 && hi.is_none_or(|(x, _)| t.log_k < x) {
            hi = Some((t.log_k, g));
        }
    }
    if matches!((lo, hi), (Some((a, _)), Some((b, _))) if a >= b) {
        // Not monotone where it was tried: from the range's ends again.
        (lo, hi) = (None, None);
    }
    let (mut lo, mut g_lo) = lo.unwrap_or_else(|| (range_lo, simulate(range_lo)));
    let (mut hi, mut g_hi) = hi.unwrap_or_else(|| (range_hi, simulate(range_hi)));
    if !(g_hi <= 0.0 && 0.0 <= g_lo) {
        return (None, made);
    }
    let mut last_side = 0i8;
    let mut best = 0.5 * (lo + hi);
    for _ in 0..60 {
        if hi - lo < 1e-3 {
            best = 0.5 * (lo + hi);
            break;
        }
        // The secant through the bracket's ends, kept off them; bisection
        // while an end has not buckled (g infinite).
        let secant = lo + g_lo / (g_lo - g_hi) * (hi - lo);
        let margin = 1e-3 * (hi - lo);
        let x = if secant.is_finite() {
            secant.clamp(lo + margin, hi - margin)
        } else {
            0.5 * (lo + hi)
        };
        let gx = simulate(x);
        best = x;
        if gx.abs() <= FIT_LENGTH_TOL {
            break;
        }
        if gx > 0.0 {
            lo = x;
            g_lo = gx;
            if last_side == 1 {
                g_hi *= 0.5;
            }
            last_side = 1;
        } else {
            hi = x;
            g_hi = gx;
            if last_side == -1 {
                g_lo *= 0.5;
            }
            last_side = -1;
        }
    }
    (Some(10f64.powf(best)), made)
}

/// A trial's critical length minus `target` (l), judged on its records up
/// to `t_end`; infinite when it has not buckled by then.
fn gap(trial: &Trial, target: f64, t_end: f64) -> f64 {
    trial
        .critical_length(t_end)
        .map_or(f64::INFINITY, |lc| lc - target)
}

/// The kappa0 fit stops when a trial's critical length is this close to
/// the target (l): a hundredth of what a campaign's standard error
/// usually is.
pub const FIT_LENGTH_TOL: f64 = 1e-3;
/// The loosest tolerance of the fit's trials: their critical length is
/// then some 1e-4 l from the converged one (`spaghetti bench sim`, the
/// peak's time), below [`FIT_LENGTH_TOL`].
pub const FIT_TOL: f64 = 1e-4;

/// The fit at `mean` (l), and how well the critical lengths pin kappa0:
/// the fits at `mean` plus and minus its `standard_error` (1/l; an end is
/// `None` where that bound lies outside what [`KAPPA0_RANGE`] gives), the
/// last two from the first's trials: every trial is simulated to the
/// longest critical length tried plus [`TRIAL_BEYOND`] and judged, for each
/// target, on its records up to that target's own horizon (what a trial
/// simulated for it alone finds, to the simulator's tolerance), so that
/// the interval's fits start from the tightest bracket the main fit's
/// trials give instead of the whole range (the range's ends alone were
/// four of their simulations).
fn fit_with_interval(
    mean: f64,
    standard_error: f64,
    settings: &ModelSettings,
) -> (Option<f64>, [Option<f64>; 2]) {
    let horizon = mean + standard_error.abs() + TRIAL_BEYOND;
    let (k, trials) = fit_from(mean, &[], horizon, settings);
    if k.is_none() {
        return (None, [None, None]);
    }
    // A longer critical length is a smaller kappa0.
    let (a, b) = rayon::join(
        || fit_from(mean + standard_error, &trials, horizon, settings).0,
        || fit_from(mean - standard_error, &trials, horizon, settings).0,
    );
    (k, [a, b])
}

/// The kappa0 fitted to the mean critical length (l), its interval from
/// the standard error, and why it could not be fitted or pinned.
fn kappa0_from(
    criticals: &[f64],
    lc_mean: Option<f64>,
    lc_std: Option<f64>,
    settings: &ModelSettings,
) -> (Option<f64>, [Option<f64>; 2], Option<String>) {
    let Some(lc) = lc_mean else {
        return (
            None,
            [None, None],
            Some("no run buckles: nothing to fit kappa0 to".into()),
        );
    };
    let se = lc_std.map(|sd| sd / (criticals.len() as f64).sqrt());
    let (k, interval) = match se {
        Some(se) => fit_with_interval(lc, se, settings),
        None => (fit_kappa0(lc, settings), [None, None]),
    };
    let Some(k) = k else {
        let note = format!(
            "no kappa0 in {:e}..{:e} /l buckles at the measured {lc:.3} l",
            KAPPA0_RANGE[0], KAPPA0_RANGE[1]
        );
        return (None, [None, None], Some(note));
    };
    let Some(se) = se else {
        let note = "one buckling run: no standard error, kappa0 not pinned".to_string();
        return (Some(k), [None, None], Some(note));
    };
    let pinned = matches!(interval, [Some(a), Some(b)] if b / a < 10.0);
    let note = (!pinned).then(|| {
        format!(
            "the critical lengths ({lc:.3} +/- {se:.3} l, standard error) do not pin kappa0 to within a factor of 10"
        )
    });
    (Some(k), interval, note)
}

/// The model against the campaign (`provenance.json`'s `comparison`).
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// The model's initial curvature (1/l), from `[simulation] kappa0`.
    pub kappa0: f64,
    /// The model's critical length (l).
    pub model_critical_length_star: Option<f64>,
    /// Mean of the buckling runs' critical lengths (l).
    pub measured_critical_length_star_mean: Option<f64>,
    /// Their sample standard deviation (l).
    pub measured_critical_length_star_std: Option<f64>,
    /// RMS of the master force curve minus the model's (B/l^2), over t* >= 1.
    pub force_rms_difference_star: Option<f64>,
    /// kappa0 (1/l) whose model buckles at the measured mean critical length.
    pub fitted_kappa0: Option<f64>,
    /// The kappa0 (1/l) at the mean critical length plus and minus its
    /// standard error: how well the data pin it.
    pub fitted_kappa0_interval: [Option<f64>; 2],
    /// Why kappa0 could not be fitted or pinned, when it could not.
    pub fitted_kappa0_note: Option<String>,
    /// The RMS force difference (B/l^2) of the model at the fitted kappa0.
    pub fitted_force_rms_difference_star: Option<f64>,
}

/// The models a campaign is compared with, and the comparison.
#[derive(Debug, Clone)]
pub struct ModelComparison {
    /// The model at `[simulation] kappa0`; `None` if it failed.
    pub model: Option<Model>,
    /// The model at the fitted kappa0.
    pub fitted: Option<Model>,
    /// The numbers.
    pub comparison: Comparison,
}

/// RMS over t* >= 1 of the master force* curve minus the model's (B/l^2).
pub fn rms_difference(m: &Master, model: &Model) -> Option<f64> {
    let curve: Curve = model.records.iter().map(|r| (r.time, r.force)).collect();
    let diffs: Vec<f64> = m
        .grid
        .iter()
        .zip(&m.mean)
        .filter(|(t, _)| **t >= 1.0)
        .filter_map(|(t, v)| Some(v - master::interpolate(&curve, *t)?))
        .collect();
    (!diffs.is_empty())
        .then(|| (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt())
}

/// Simulate the campaign's extent at `[simulation]`'s settings, fit kappa0
/// to the runs' mean critical length when asked, and compare both models
/// with the master force* curve.
pub fn compare(
    runs: &[ScaledRun],
    curves: &MasterCurves,
    sim: &SimulationConfig,
) -> ModelComparison {
    let criticals: Vec<f64> = runs
        .iter()
        .filter_map(|p| p.scaled.critical_length_star())
        .collect();
    let (lc_mean, lc_std) = crate::stats::mean_std(&criticals);
    let settings = ModelSettings::from_config(sim);
    let t_star_max = curves.t_star_max;
    // The model at the configured kappa0 and the kappa0 fit are
    // independent: run side by side (the result is the same on any number
    // of threads).
    let (model, (fitted_kappa0, interval, note, fitted)) = rayon::join(
        || model(sim.kappa0, t_star_max.max(2.0), &settings).ok(),
        || {
            let (k, interval, note) = if sim.fit_kappa0 {
                kappa0_from(&criticals, lc_mean, lc_std, &settings)
            } else {
                (None, [None, None], None)
            };
            let fitted = k.and_then(|k| self::model(k, t_star_max.max(2.0), &settings).ok());
            (k, interval, note, fitted)
        },
    );
    let force_star = &curves.all[1];
    let comparison = Comparison {
        kappa0: sim.kappa0,
        model_critical_length_star: model.as_ref().and_then(|m| m.critical_length_star),
        measured_critical_length_star_mean: lc_mean,
        measured_critical_length_star_std: lc_std,
        force_rms_difference_star: model.as_ref().and_then(|m| rms_difference(force_star, m)),
        fitted_kappa0,
        fitted_kappa0_interval: interval,
        fitted_kappa0_note: note,
        fitted_force_rms_difference_star: fitted
            .as_ref()
            .and_then(|m| rms_difference(force_star, m)),
    };
    ModelComparison {
        model,
        fitted,
        comparison,
    }
}

/// The paper's trichocyst estimate: bending rigidity (N um^2) of a filament
/// that buckles at `critical_length_um` (um) when extruded against `zeta_u`
/// = zeta U (N/um), with L_cr / l = `ratio`: B = (L_cr / ratio)^3 zeta U.
pub fn rigidity_for(critical_length_um: f64, zeta_u_n_per_um: f64, ratio: f64) -> f64 {
    (critical_length_um / ratio).powi(3) * zeta_u_n_per_um
}

/// The inverse: the critical length (um) of a filament of rigidity `b` (N um^2).
pub fn critical_length_for(b_n_um2: f64, zeta_u_n_per_um: f64, ratio: f64) -> f64 {
    ratio * (b_n_um2 / zeta_u_n_per_um).cbrt()
}

/// What `predict` is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Given {
    /// A critical length (um): the rigidity is worked out.
    CriticalLengthUm(f64),
    /// A bending rigidity (N um^2): the critical length is worked out.
    RigidityNUm2(f64),
}

/// `spaghetti predict`'s answer in words: the rigidity from a critical
/// length or the inverse, with zeta U (N/um), at L_cr / l = `ratio` and
/// over `ratio` +/- `spread`; refused when the spread reaches the ratio.
pub fn predict(given: Given, zeta_u: f64, ratio: f64, spread: f64) -> Result<String, String> {
    if spread >= ratio {
        return Err(format!(
            "--critical-ratio-spread {spread} is not below --critical-ratio {ratio}: \
             the range's low end would be no length at all"
        ));
    }
    let (lo, hi) = (ratio - spread, ratio + spread);
    Ok(match given {
        Given::CriticalLengthUm(l) => {
            // A longer critical ratio means a longer bending length for the
            // same L_cr: a softer wire.
            let b = |c| rigidity_for(l, zeta_u, c);
            format!(
                "bending rigidity B = (L / c)^3 zeta U = {:.4e} N um^2, {:.4e} to {:.4e} for c = {lo} to {hi}  \
                 (L = {l} um, c = L_cr / l = {ratio} +/- {spread}, zeta U = {zeta_u:e} N/um)",
                b(ratio),
                b(hi),
                b(lo)
            )
        }
        Given::RigidityNUm2(b) => {
            let l = |c| critical_length_for(b, zeta_u, c);
            format!(
                "critical length L = c (B / (zeta U))^(1/3) = {:.4} um, {:.4} to {:.4} for c = {lo} to {hi}  \
                 (B = {b:e} N um^2, c = L_cr / l = {ratio} +/- {spread}, zeta U = {zeta_u:e} N/um)",
                l(ratio),
                l(lo),
                l(hi)
            )
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_trichocyst() {
        // L = 40 um, zeta U = 17.5e-12 N/um, L/l = 7: B = (40/7)^3 * 17.5e-12 = 3.27e-9 N um^2.
        let b = rigidity_for(40.0, 17.5e-12, 7.0);
        assert!((b - 3.265e-9).abs() < 0.005e-9, "{b}");
        assert!((critical_length_for(b, 17.5e-12, 7.0) - 40.0).abs() < 1e-9);
    }

    /// Coarse and quick, adaptive: the fits' tests.
    fn coarse() -> ModelSettings {
        ModelSettings {
            dt: 0.04,
            tol: Some(crate::simulate::DEFAULT_TOL),
            resolution: 3.0,
            space: Space::HermiteSimpson,
            drag_ratio: 2.0,
        }
    }

    #[test]
    fn kappa0_fit_recovers_a_simulated_critical_length() {
        let settings = coarse();
        // Straight to strongly curved wires, whatever extent the campaign has.
        for kappa0 in [1e-5, 0.01, 0.15, 0.4, 0.9] {
            let truth = model(kappa0, 14.0, &settings).unwrap();
            let lc = truth.critical_length_star.unwrap();
            let k = fit_kappa0(lc, &settings).unwrap();
            assert!(
                (k.log10() - kappa0.log10()).abs() < 0.05,
                "{kappa0}: {k} (lc {lc})"
            );
        }
        // Longer than the straightest wire's: no kappa0 gives it.
        assert_eq!(fit_kappa0(12.0, &settings), None);
    }

    #[test]
    fn the_interval_from_the_main_fit_s_trials_is_the_interval_and_costs_less() {
        let settings = coarse();
        let lc = model(0.05, 14.0, &settings)
            .unwrap()
            .critical_length_star
            .unwrap();
        let se = 0.15;
        let horizon = lc + se + TRIAL_BEYOND;
        let (k, trials) = fit_from(lc, &[], horizon, &settings);
        assert!((k.unwrap().log10() - 0.05f64.log10()).abs() < 0.05, "{k:?}");
        for target in [lc + se, lc - se] {
            let (seeded, made) = fit_from(target, &trials, horizon, &settings);
            let (alone, alone_made) = fit_from(target, &[], horizon, &settings);
            // The same root to the fit's tolerance (a bracket of 1e-3 in
            // log10 kappa0, or the critical length within 1e-3 l), in fewer
            // simulations: not the range's two ends again.
            let (seeded, alone) = (seeded.unwrap().log10(), alone.unwrap().log10());
            eprintln!(
                "target {target:.3} l: log10 kappa0 {seeded:.4} in {} trials, alone {alone:.4} in {}",
                made.len(),
                alone_made.len()
            );
            assert!(
                (seeded - alone).abs() < 2e-3,
                "{target}: {seeded} vs {alone}"
            );
            assert!(
                made.len() + 2 <= alone_made.len(),
                "{target}: {} trials seeded, {} alone",
                made.len(),
                alone_made.len()
            );
            // The critical length brackets move the right way.
            assert_eq!(seeded < k.unwrap().log10(), target > lc);
        }
        // A trial simulated further is judged on its records up to the
        // target's own horizon: what a simulation to there finds, to well
        // within the fit's tolerance (the steps differ: they are spread
        // evenly to each simulation's end).
        let short = model(
            10f64.powf(trials[2].log_k),
            lc + TRIAL_BEYOND,
            &ModelSettings {
                tol: settings.tol.map(|t| t.max(FIT_TOL)),
                ..settings
            },
        )
        .unwrap();
        let judged = trials[2].critical_length(lc + TRIAL_BEYOND);
        let (a, b) = (judged.unwrap(), short.critical_length_star.unwrap());
        assert!((a - b).abs() < 0.1 * FIT_LENGTH_TOL, "{a} vs {b}");
    }
}
