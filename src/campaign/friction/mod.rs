//! The longitudinal friction coefficient from the slow runs: before the
//! wire buckles the extrusion force is `C0 = zeta U L(t)`, a line through
//! the origin in `U L`; a naturally curved wire pulls a little less,
//! `zeta U L g(L / l)` with the factor `g` its natural curvature gives
//! (`campaign/pull.rs`).
//!
//! The fit gives each run its own offset and all one slope (the
//! within-run slope): a bias of the measured length that is constant over a
//! run (where the tip is placed in its blur, about a tenth of a pixel and
//! different with every run's optics and speed; a tare error) would
//! otherwise bias zeta by its ratio to the window's lengths, a few tenths
//! of a per cent, as large as the noise and the same in every frame of the
//! run. Over the slow-run campaigns of data-samples' rig (`synth --seed
//! 101..110` with one speed, 90 mm/s) the through-origin fit was off by
//! -0.10 % on average (RMS 0.23 %, its interval holding the truth in 8 of
//! 10); over seeds 101..130 the within-run fit is off by -0.01 % (RMS
//! 0.16 %, at most 0.38 %), its interval (mean half-width 0.40 %) holding
//! the truth in 27 of 30.
//!
//! The least-squares slope has a standard error from the residuals, but the
//! residuals of neighbouring frames are correlated (the same wire, the same
//! drift), so the interval reported is a bootstrap: repeats drawn with
//! replacement, within each the frames in moving blocks and the run's
//! speed from its standard error.

use crate::campaign::pull::PullFactor;
use crate::campaign::scaling::ScaledRun;
use crate::config::FrictionConfig;
use crate::model::ModelSettings;
use crate::physics::ArcChoice;

mod bootstrap;
mod curved;
pub use bootstrap::{fit, FrictionFit, Point};
use bootstrap::{run_residuals, within_slope};
pub use curved::CurvatureCorrection;
use curved::{correction, widen, Pull};

/// Pa s per N s/mm^2.
pub const PA_S_PER_N_S_MM2: f64 = 1e6;

/// Where the campaign's zeta came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ZetaSource {
    /// Fitted to the slow runs' straight frames.
    Fitted,
    /// Given as `friction.zeta_pa_s` in pipeline.toml.
    Given,
}

/// Why zeta cannot be fitted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrictionError {
    /// No run is at the slowest speed, or none of `friction.runs` exists.
    #[error(
        "no slow run to fit zeta from (set friction.runs or friction.zeta_pa_s in pipeline.toml)"
    )]
    NoSlowRun,
    /// The window holds fewer than 3 frames.
    #[error("fewer than 3 straight frames in the slow runs: cannot fit zeta")]
    TooFewFrames,
}

/// The friction coefficient of a campaign and where it came from
/// (`friction.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct FrictionReport {
    /// zeta (Pa s): fitted, or given in pipeline.toml.
    pub zeta_pa_s: f64,
    /// `fitted` or `given`.
    pub source: ZetaSource,
    /// The fit, when fitted.
    pub fit: Option<FrictionFit>,
    /// Runs used.
    pub runs: Vec<String>,
    /// Whether zeta is doubtful: the fit rests on fewer than
    /// [`MIN_TRUSTED_FRAMES`] frames, or the window's wire is bent beyond
    /// what its interval allows.
    pub doubtful: bool,
    /// Why, in a few words (empty when not doubtful).
    pub doubt: String,
    /// How the fit took the natural curvature of the runs that have one;
    /// `None` when every run's wire is straight (or zeta was given).
    pub curvature: Option<CurvatureCorrection>,
    /// Fit window per run: `[first, last]` time (s).
    pub windows_s: Vec<[f64; 2]>,
    /// Fit window per run: `[shortest, longest]` extruded length (mm).
    pub windows_mm: Vec<[f64; 2]>,
    /// The window's settings: after this run time (s) ...
    pub min_time_s: f64,
    /// ... from this many bending lengths ...
    pub min_length_l: f64,
    /// ... to this many.
    pub max_length_l: f64,
    /// Warnings (e.g. a slow run that buckles).
    pub warnings: Vec<String>,
}

impl FrictionReport {
    /// zeta (N s/mm^2), the unit of the pipeline's arithmetic.
    pub fn zeta_n_s_mm2(&self) -> f64 {
        self.zeta_pa_s / PA_S_PER_N_S_MM2
    }

    /// zeta as given in pipeline.toml (Pa s), with the window settings for the record.
    pub fn given(zeta_pa_s: f64, cfg: &FrictionConfig) -> Self {
        Self {
            zeta_pa_s,
            source: ZetaSource::Given,
            fit: None,
            doubtful: false,
            doubt: String::new(),
            curvature: None,
            runs: vec![],
            windows_s: vec![],
            windows_mm: vec![],
            min_time_s: cfg.min_time_s,
            min_length_l: cfg.min_length_l,
            max_length_l: cfg.max_length_l,
            warnings: vec![],
        }
    }
}

/// A campaign's friction window holds at least this many frames, or the
/// fit is made but called doubtful (a campaign-level problem: exit 2).
pub const MIN_TRUSTED_FRAMES: usize = 12;

/// A point whose force residual exceeds this many robust sigmas (1.4826
/// median absolute deviations) is an outlier: left out of the fit.
const OUTLIER_SIGMAS: f64 = 5.0;

/// The window's passes at most (it converges in a few).
const MAX_PASSES: usize = 20;

/// One slow run's candidates for the window: `(time (s), length (mm),
/// force (N))` per frame after `min_time_s`, and its speed (mm/s).
struct Candidates {
    run_id: String,
    speed_mm_s: f64,
    /// The speed's relative standard error.
    speed_rel_se: f64,
    /// The window's first guess, `[0, half the critical length]` (mm).
    first_guess_mm: [f64; 2],
    /// Per frame: time (s), length (mm), force (N), bending energy (N mm;
    /// NaN where not measured).
    frames: Vec<(f64, f64, f64, f64)>,
    /// The natural curvature its longer frames keep (1/mm) and its
    /// standard error (1/mm); `None` for a straight wire, or one that has
    /// let its arc go.
    natural_per_mm: Option<(f64, f64)>,
}

/// Fit zeta from the slow runs: every run at the slowest nominal speed (or
/// those `cfg.runs` names), over the frames of the pre-buckling regime,
/// where `C0 = zeta U L` holds (times the pull factor of a naturally
/// curved wire): after `cfg.min_time_s` (the motor's ramp), between
/// `cfg.min_length_l` and `cfg.max_length_l` bending lengths, and before
/// the force peak of a run that buckles. The bending length needs zeta, so
/// the window is iterated from a first guess (the lengths up to half the
/// critical length, or half the longest), to a fixed point, and so is
/// the pull factor of a run whose wire keeps a natural arc (simulated at
/// `sim`'s settings). Outliers (beyond `OUTLIER_SIGMAS` robust sigmas of
/// the force residual) are left out; a run without a measured speed is
/// left out.
pub fn from_slow_runs(
    runs: &[ScaledRun],
    b_n_mm2: f64,
    cfg: &FrictionConfig,
    sim: &ModelSettings,
) -> Result<FrictionReport, FrictionError> {
    let mut warnings = Vec::new();
    let chosen = choose_runs(runs, cfg, &mut warnings);
    if chosen.is_empty() {
        return Err(FrictionError::NoSlowRun);
    }
    let candidates = candidates_of(&chosen, cfg, &mut warnings);
    let pull = Pull {
        b_n_mm2,
        max_length_l: cfg.max_length_l,
        sim,
    };
    let Window {
        limits,
        factors,
        failures,
    } = settle_window(&candidates, &pull, cfg).ok_or(FrictionError::TooFewFrames)?;
    warnings.extend(failures);
    let steady = Some((b_n_mm2, cfg.max_length_l));
    let (points, bent) = window_points(&candidates, &limits, &factors, steady);
    if bent > 0 {
        warnings.push(format!(
            "{bent} frame(s) of the friction window left out as bent (bending energy over {SHAPE_FACTOR} times the window's median and {SHAPE_FLOOR_STAR} B/l: an initial arc relaxing, or the bend before buckling)"
        ));
    }
    let kept = without_outliers(&points);
    let outliers: usize = points
        .iter()
        .zip(&kept)
        .map(|(p, k)| p.len() - k.len())
        .sum();
    if outliers > 0 {
        warnings.push(format!(
            "{outliers} frame(s) of the friction window left out as outliers (force more than {OUTLIER_SIGMAS} robust sigmas off the line)"
        ));
    }
    let rel_se: Vec<f64> = candidates.iter().map(|c| c.speed_rel_se).collect();
    let mut fit = fit(
        &kept,
        &rel_se,
        cfg.block_frames,
        cfg.bootstrap_samples,
        cfg.seed,
    )
    .ok_or(FrictionError::TooFewFrames)?;
    let zeta = fit.zeta_pa_s / PA_S_PER_N_S_MM2;
    let curvature = correction(
        &candidates,
        (&limits, &factors),
        (&pull, zeta),
        &mut warnings,
    );
    if let Some(c) = &curvature {
        widen(&mut fit, c.curvature_shift_pa_s);
    }
    // Why zeta is doubtful, in a few words; the warnings say it in full.
    let mut doubts = Vec::new();
    if fit.frames < MIN_TRUSTED_FRAMES {
        let few = format!(
            "only {} frames in the friction window (fewer than {MIN_TRUSTED_FRAMES})",
            fit.frames
        );
        warnings.push(format!("{few}: zeta is doubtful"));
        doubts.push(few);
    }
    let shortening = window_shortening(&candidates, (&limits, &factors), b_n_mm2);
    let half_width = 0.5 * (fit.interval_95_pa_s[1] - fit.interval_95_pa_s[0]) / fit.zeta_pa_s;
    let bent = 0.5 * shortening > half_width;
    if bent {
        warnings.push(format!(
            "the wire in the friction window is bent: as an arc of its bending energy its ends come {:.1} % closer than its length (the median frame), and a bent wire pulls below zeta U L by up to as much (half of it on a naturally curved synthetic wire): zeta may read low by {:.1} % or more, beyond its interval's +/-{:.2} %: zeta is doubtful",
            100.0 * shortening,
            50.0 * shortening,
            100.0 * half_width
        ));
        doubts.push(format!(
            "the wire in the friction window is bent (zeta may read low by {:.1} % or more)",
            50.0 * shortening
        ));
    }
    Ok(FrictionReport {
        zeta_pa_s: fit.zeta_pa_s,
        source: ZetaSource::Fitted,
        doubtful: !doubts.is_empty(),
        doubt: doubts.join("; "),
        curvature,
        fit: Some(fit),
        runs: candidates.iter().map(|c| c.run_id.clone()).collect(),
        windows_s: window_times(&candidates, &limits),
        windows_mm: limits,
        min_time_s: cfg.min_time_s,
        min_length_l: cfg.min_length_l,
        max_length_l: cfg.max_length_l,
        warnings,
    })
}

/// The runs to fit zeta from: those `cfg.runs` names, or every run at the
/// slowest nominal speed; a run a plausibility check caught is kept out
/// (said in `warnings`).
fn choose_runs<'a, 'r>(
    runs: &'a [ScaledRun<'r>],
    cfg: &FrictionConfig,
    warnings: &mut Vec<String>,
) -> Vec<&'a ScaledRun<'r>> {
    let plausible: Vec<&ScaledRun> = runs
        .iter()
        .filter(|r| {
            let m = &r.run.measurement;
            let named = cfg.runs.is_empty() || cfg.runs.contains(&m.run_id);
            if named && !m.implausible.is_empty() {
                warnings.push(format!(
                    "run {}: left out of the friction fit: {}",
                    m.run_id,
                    m.implausible.join("; ")
                ));
            }
            m.implausible.is_empty()
        })
        .collect();
    if cfg.runs.is_empty() {
        let slowest = plausible
            .iter()
            .map(|r| r.run.measurement.nominal_speed_mm_s)
            .fold(f64::INFINITY, f64::min);
        plausible
            .into_iter()
            .filter(|r| r.run.measurement.nominal_speed_mm_s <= slowest * (1.0 + 1e-9))
            .collect()
    } else {
        plausible
            .into_iter()
            .filter(|r| cfg.runs.contains(&r.run.measurement.run_id))
            .collect()
    }
}

/// Each chosen run's frames after `cfg.min_time_s` and before the peak of
/// a run that buckles, with its speed and the window's first guess; a run
/// without a measured speed is left out (said in `warnings`).
fn candidates_of(
    chosen: &[&ScaledRun],
    cfg: &FrictionConfig,
    warnings: &mut Vec<String>,
) -> Vec<Candidates> {
    let mut candidates = Vec::new();
    for r in chosen {
        let m = &r.run.measurement;
        let Some(u) = m.measured_speed_mm_s else {
            warnings.push(format!(
                "run {}: no measured speed, left out of the friction fit",
                m.run_id
            ));
            continue;
        };
        // Before the peak of a run that buckles: past it C0 = zeta U L fails.
        let end_s = r
            .scaled
            .peak
            .filter(|p| p.buckles)
            .map_or(f64::INFINITY, |p| p.time_s);
        let frames: Vec<(f64, f64, f64, f64)> = r
            .run
            .frames
            .iter()
            .filter(|f| f.measurement.time_s >= cfg.min_time_s && f.measurement.time_s <= end_s)
            .filter_map(|f| {
                let fm = &f.measurement;
                let energy = f.energies.map_or(f64::NAN, |e| e.energy_n_mm);
                Some((fm.time_s, fm.length_mm?, fm.force_n?, energy))
            })
            .collect();
        // First guess: half the critical length (or of the longest frame).
        let longest = frames.iter().map(|f| f.1).fold(0.0, f64::max);
        let first_guess_mm = [0.0, 0.5 * r.scaled.critical_length_mm().unwrap_or(longest)];
        candidates.push(Candidates {
            run_id: m.run_id.clone(),
            speed_mm_s: u,
            speed_rel_se: m.speed_se_mm_s.map_or(0.0, |se| se / u),
            first_guess_mm,
            frames,
            natural_per_mm: r.run.frames.iter().find_map(|f| match &f.arc {
                ArcChoice::Natural(a) => Some((a.kappa_per_mm, a.kappa_se_per_mm)),
                _ => None,
            }),
        });
    }
    candidates
}

/// The friction window at its fixed point: each run's length window (mm),
/// its pull factor, and the runs whose pull could not be simulated.
struct Window {
    limits: Vec<[f64; 2]>,
    factors: Vec<PullFactor>,
    failures: Vec<String>,
}

/// The length window (mm) of each run, and its pull factor, at the fixed
/// point of: fit zeta on the window, the window and the factor from the
/// bending length that zeta gives. `None` when a pass has fewer than 3
/// points.
fn settle_window(candidates: &[Candidates], pull: &Pull, cfg: &FrictionConfig) -> Option<Window> {
    let mut window = Window {
        limits: candidates.iter().map(|c| c.first_guess_mm).collect(),
        factors: vec![PullFactor::straight(); candidates.len()],
        failures: Vec::new(),
    };
    let mut settled_once = false;
    for _ in 0..MAX_PASSES {
        // The first guess is not from l: no frame is left out as bent.
        let steady = settled_once.then_some((pull.b_n_mm2, cfg.max_length_l));
        let (points, _) = window_points(candidates, &window.limits, &window.factors, steady);
        let Some(zeta) = robust_slope(&points) else {
            break;
        };
        let new_limits: Vec<[f64; 2]> = candidates
            .iter()
            .map(|c| {
                let l =
                    crate::campaign::master::bending_length_mm(pull.b_n_mm2, zeta, c.speed_mm_s);
                [cfg.min_length_l * l, cfg.max_length_l * l]
            })
            .collect();
        // The factors move zeta a little, which moves them less: the
        // lengths settle to rounding, not to the bit.
        let settled = new_limits
            .iter()
            .flatten()
            .zip(window.limits.iter().flatten())
            .all(|(a, b)| (a - b).abs() <= SETTLED * b.abs());
        (window.factors, window.failures) = pull.factors(candidates, zeta, 0.0);
        window.limits = new_limits;
        settled_once = true;
        if settled {
            break;
        }
    }
    settled_once.then_some(window)
}

/// The window's lengths have settled when a pass moves none by more than
/// this fraction.
const SETTLED: f64 = 1e-9;

/// Per run, the times (s) of the first and last frame inside its window.
fn window_times(candidates: &[Candidates], limits: &[[f64; 2]]) -> Vec<[f64; 2]> {
    candidates
        .iter()
        .zip(limits)
        .map(|(c, lim)| {
            let inside: Vec<f64> = c
                .frames
                .iter()
                .filter(|f| f.1 >= lim[0] && f.1 <= lim[1])
                .map(|f| f.0)
                .collect();
            [
                inside.first().copied().unwrap_or(f64::NAN),
                inside.last().copied().unwrap_or(f64::NAN),
            ]
        })
        .collect()
}

/// The points of each run inside its length window `[lo, hi]` (mm), its
/// `U L` times its pull factor, and how many frames there were left out
/// as bent: with `steady` (B in
/// N mm^2 and the window's upper end in bending lengths, so that the
/// window gives l), those whose bending energy is over
/// [`SHAPE_FACTOR`] times the window's median and [`SHAPE_FLOOR_STAR`].
fn window_points(
    candidates: &[Candidates],
    limits: &[[f64; 2]],
    factors: &[PullFactor],
    steady: Option<(f64, f64)>,
) -> (Vec<Vec<Point>>, usize) {
    let mut bent = 0;
    let points = candidates
        .iter()
        .zip(limits)
        .zip(factors)
        .map(|((c, [lo, hi]), g)| {
            let inside: Vec<&(f64, f64, f64, f64)> = c
                .frames
                .iter()
                .filter(|f| f.1 >= *lo && f.1 <= *hi)
                .collect();
            let most = steady.map_or(f64::INFINITY, |(b, max_l)| {
                let energies: Vec<f64> = inside
                    .iter()
                    .map(|f| f.3)
                    .filter(|e| e.is_finite())
                    .collect();
                let floor = SHAPE_FLOOR_STAR * b / (hi / max_l);
                (SHAPE_FACTOR * crate::stats::median(&energies)).max(floor)
            });
            let kept: Vec<Point> = inside
                .iter()
                .filter(|f| f.3.is_nan() || f.3 <= most)
                .map(|f| Point {
                    u_l_mm2_s: c.speed_mm_s * f.1 * g.at_length_mm(f.1),
                    force_n: f.2,
                })
                .collect();
            bent += inside.len() - kept.len();
            kept
        })
        .collect();
    (points, bent)
}

/// The median over the friction window's frames of how much closer than
/// its length a wire's ends are (1), as an arc of the frame's bending
/// energy: `1 - sin(k L) / (k L)` is `(k L)^2 / 6 = E L / (3 B)` for `E =
/// B k^2 L / 2` (B in N mm^2, E in N mm, L in mm). A wire's pull on the
/// nozzle is its drag along itself projected on the axis, which falls
/// with it: 0 for a straight wire. Runs whose pull factor takes their
/// natural arc are left out: their bend is in their fit.
fn window_shortening(
    candidates: &[Candidates],
    (limits, factors): (&[[f64; 2]], &[PullFactor]),
    b_n_mm2: f64,
) -> f64 {
    let shortening: Vec<f64> = candidates
        .iter()
        .zip(limits)
        .zip(factors)
        .filter(|(_, g)| g.is_straight())
        .flat_map(|((c, [lo, hi]), _)| {
            c.frames
                .iter()
                .filter(move |f| f.1 >= *lo && f.1 <= *hi && f.3.is_finite())
                .map(move |f| f.3 * f.1 / (3.0 * b_n_mm2))
        })
        .collect();
    if shortening.is_empty() {
        0.0
    } else {
        crate::stats::median(&shortening)
    }
}

/// A frame of the friction window whose bending energy is more than this
/// many times the window's median is not in the steady shape `C0 = zeta U
/// L` describes (an initial arc relaxing just past 1 l, the bend that
/// precedes buckling): left in, each run's own offset takes its force for
/// a tilt of the line (docs/pipeline.md, friction, for the figures).
const SHAPE_FACTOR: f64 = 2.0;
/// Frames whose bending energy is under this (B/l) are never left out as
/// bent: a straight wire's measured energy is noise, and a wire this
/// little bent pulls at the nozzle as a straight one does.
const SHAPE_FLOOR_STAR: f64 = 1e-3;

/// Each run's points without the outliers of the fit (each run its own
/// offset, one slope).
fn without_outliers(points: &[Vec<Point>]) -> Vec<Vec<Point>> {
    let groups: Vec<&[Point]> = points.iter().map(|r| r.as_slice()).collect();
    let Some(zeta) = within_slope(&groups) else {
        return points.to_vec();
    };
    let residuals: Vec<Vec<f64>> = points.iter().map(|r| run_residuals(r, zeta)).collect();
    let all: Vec<f64> = residuals.iter().flatten().copied().collect();
    let centre = crate::stats::median(&all);
    let sigma = crate::stats::robust_sigma(&all);
    if sigma.is_nan() || sigma <= 0.0 {
        return points.to_vec();
    }
    points
        .iter()
        .zip(&residuals)
        .map(|(run, res)| {
            run.iter()
                .zip(res)
                .filter(|(_, r)| (*r - centre).abs() <= OUTLIER_SIGMAS * sigma)
                .map(|(p, _)| *p)
                .collect()
        })
        .collect()
}

/// The fit's slope after outliers are left out (N s/mm^2); `None` with
/// fewer than 3 points.
fn robust_slope(points: &[Vec<Point>]) -> Option<f64> {
    let kept = without_outliers(points);
    if kept.iter().map(Vec::len).sum::<usize>() < 3 {
        return None;
    }
    let groups: Vec<&[Point]> = kept.iter().map(|r| r.as_slice()).collect();
    within_slope(&groups)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bent_window_is_doubted_unless_its_bend_is_a_natural_arc() {
        // A wire bent as an arc of 0.4 /l (l = 30 mm, B = 20 N mm^2), from
        // 40 to 100 mm: its energy B k^2 L / 2, its ends closer than its
        // length by (k L)^2 / 6, at the median frame (70 mm) 0.1452 by hand.
        let (b, k) = (20.0, 0.4 / 30.0);
        let frames: Vec<(f64, f64, f64, f64)> = (40..=100)
            .step_by(2)
            .map(|len| {
                let len = f64::from(len);
                (len / 90.0, len, 1e-3 * len, 0.5 * b * k * k * len)
            })
            .collect();
        let run = |natural_per_mm| Candidates {
            run_id: "u090_r01".into(),
            speed_mm_s: 90.0,
            speed_rel_se: 0.0,
            first_guess_mm: [0.0, 50.0],
            frames: frames.clone(),
            natural_per_mm,
        };
        let limits = [[30.0, 150.0]];
        let straight = [PullFactor::straight()];
        let s = window_shortening(&[run(None)], (&limits, &straight), b);
        assert!((s - 0.1452).abs() < 1e-4, "{s}");
        // The same bend as the run's natural arc, in its pull factor: not
        // a bend the fit leaves out.
        let sim = ModelSettings::from_config(&crate::config::SimulationConfig::default());
        let curved = [PullFactor::simulate(k, 30.0, 4.0, &sim).unwrap()];
        let s = window_shortening(&[run(Some((k, 0.0)))], (&limits, &curved), b);
        assert_eq!(s, 0.0);
    }
}
