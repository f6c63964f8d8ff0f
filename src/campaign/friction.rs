//! The longitudinal friction coefficient from the slow runs: before the
//! wire buckles, straight or naturally curved, the extrusion force is
//! `C0 = zeta U L(t)`, a line through the origin in `U L`.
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

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::campaign::scaling::ScaledRun;
use crate::config::FrictionConfig;

/// One frame's contribution: the product U L (mm^2/s) and the force (N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// U L (mm^2/s).
    pub u_l_mm2_s: f64,
    /// Extrusion force (N).
    pub force_n: f64,
}

/// The fit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrictionFit {
    /// zeta (Pa s = N s/m^2 = 1e-6 N s/mm^2).
    pub zeta_pa_s: f64,
    /// Standard error of the slope from the residuals, as if independent (Pa s).
    pub standard_error_pa_s: f64,
    /// 95 % bootstrap interval (Pa s).
    pub interval_95_pa_s: [f64; 2],
    /// Bootstrap resamples.
    pub bootstrap_samples: usize,
    /// Frames per bootstrap block.
    pub block_frames: usize,
    /// Frames used, over all runs.
    pub frames: usize,
    /// RMS of the force residuals (N).
    pub residual_rms_n: f64,
}

/// The slope of force against U L within runs (N s/mm^2): each run its own
/// offset, so a length bias constant over a run (where its tip is placed
/// in the blur, a tare error) does not bias zeta.
fn within_slope(groups: &[&[Point]]) -> Option<f64> {
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for g in groups.iter().filter(|g| g.len() >= 2) {
        let (mx, my) = means(g);
        for p in g.iter() {
            sxx += (p.u_l_mm2_s - mx).powi(2);
            sxy += (p.u_l_mm2_s - mx) * (p.force_n - my);
        }
    }
    (sxx > 0.0).then(|| sxy / sxx)
}

/// A run's mean U L (mm^2/s) and mean force (N); zeros when empty.
fn means(run: &[Point]) -> (f64, f64) {
    let n = run.len().max(1) as f64;
    (
        run.iter().map(|p| p.u_l_mm2_s).sum::<f64>() / n,
        run.iter().map(|p| p.force_n).sum::<f64>() / n,
    )
}

/// Pa s per N s/mm^2.
pub const PA_S_PER_N_S_MM2: f64 = 1e6;

/// Fit zeta over `runs` (each a run's frames in time order), whose speeds
/// have relative standard errors `speed_rel_se` (one per run; empty: none).
/// The bootstrap draws runs with replacement, frames in moving blocks, and
/// each drawn run's speed from its error, so the interval holds both.
pub fn fit(
    runs: &[Vec<Point>],
    speed_rel_se: &[f64],
    block_frames: usize,
    samples: usize,
    seed: u64,
) -> Option<FrictionFit> {
    let all: Vec<Point> = runs.iter().flatten().copied().collect();
    if all.len() < 3 {
        return None;
    }
    let groups: Vec<&[Point]> = runs.iter().map(|r| r.as_slice()).collect();
    let zeta = within_slope(&groups)?;
    // Residuals about each run's own line.
    let mut rss = 0.0;
    let mut sxx = 0.0;
    for g in &groups {
        let (mx, _) = means(g);
        for (p, r) in g.iter().zip(run_residuals(g, zeta)) {
            rss += r.powi(2);
            sxx += (p.u_l_mm2_s - mx).powi(2);
        }
    }
    let n = all.len();
    // One slope and one offset per run are fitted: that many fewer degrees of freedom.
    let fitted = 1 + groups.iter().filter(|g| !g.is_empty()).count();
    let se = (rss / n.saturating_sub(fitted).max(1) as f64 / sxx).sqrt();

    let block = block_frames.max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut estimates = Vec::with_capacity(samples);
    let mut resample = Vec::with_capacity(n);
    let mut bounds: Vec<usize> = Vec::with_capacity(runs.len() + 1);
    for _ in 0..samples {
        resample.clear();
        bounds.clear();
        bounds.push(0);
        for _ in 0..runs.len() {
            let i = rng.random_range(0..runs.len());
            let run = &runs[i];
            if run.is_empty() {
                continue;
            }
            // The run's speed as it might have been measured.
            let rel = speed_rel_se
                .get(i)
                .copied()
                .filter(|e| e.is_finite())
                .unwrap_or(0.0);
            let factor = 1.0 + rel * rng.sample::<f64, _>(rand_distr::StandardNormal);
            // Moving blocks of frames, as many as the run has frames.
            let b = block.min(run.len());
            let mut taken = 0;
            let from = resample.len();
            while taken < run.len() {
                let start = rng.random_range(0..=run.len() - b);
                let take = b.min(run.len() - taken);
                resample.extend_from_slice(&run[start..start + take]);
                taken += take;
            }
            for p in &mut resample[from..] {
                p.u_l_mm2_s *= factor;
            }
            bounds.push(resample.len());
        }
        let groups: Vec<&[Point]> = bounds.windows(2).map(|w| &resample[w[0]..w[1]]).collect();
        if let Some(z) = within_slope(&groups) {
            estimates.push(z);
        }
    }
    estimates.sort_by(f64::total_cmp);
    let at = |q: f64| estimates[((estimates.len() - 1) as f64 * q).round() as usize];
    let interval = if estimates.is_empty() {
        [f64::NAN; 2]
    } else {
        [at(0.025), at(0.975)]
    };
    Some(FrictionFit {
        zeta_pa_s: zeta * PA_S_PER_N_S_MM2,
        standard_error_pa_s: se * PA_S_PER_N_S_MM2,
        interval_95_pa_s: interval.map(|z| z * PA_S_PER_N_S_MM2),
        bootstrap_samples: estimates.len(),
        block_frames: block,
        frames: n,
        residual_rms_n: (rss / n as f64).sqrt(),
    })
}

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

/// The window's passes at most (it converges in two or three).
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
}

/// Fit zeta from the slow runs: every run at the slowest nominal speed (or
/// those `cfg.runs` names), over the frames of the pre-buckling regime,
/// where `C0 = zeta U L` holds whether the wire is straight or naturally
/// curved: after `cfg.min_time_s` (the motor's ramp), between
/// `cfg.min_length_l` and `cfg.max_length_l` bending lengths, and before
/// the force peak of a run that buckles. The bending length needs zeta, so
/// the window is iterated from a first guess (the lengths up to half the
/// critical length, or half the longest), to a fixed point. Outliers
/// (beyond `OUTLIER_SIGMAS` robust sigmas of the force residual) are left
/// out; a run without a measured speed is left out.
pub fn from_slow_runs(
    runs: &[ScaledRun],
    b_n_mm2: f64,
    cfg: &FrictionConfig,
) -> Result<FrictionReport, FrictionError> {
    let mut warnings = Vec::new();
    let chosen = choose_runs(runs, cfg, &mut warnings);
    if chosen.is_empty() {
        return Err(FrictionError::NoSlowRun);
    }
    let candidates = candidates_of(&chosen, cfg, &mut warnings);
    let limits = settle_window(&candidates, b_n_mm2, cfg).ok_or(FrictionError::TooFewFrames)?;
    let (points, bent) = window_points(&candidates, &limits, Some((b_n_mm2, cfg.max_length_l)));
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
    let fit = fit(
        &kept,
        &rel_se,
        cfg.block_frames,
        cfg.bootstrap_samples,
        cfg.seed,
    )
    .ok_or(FrictionError::TooFewFrames)?;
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
    let shortening = window_shortening(&candidates, &limits, b_n_mm2);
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
        });
    }
    candidates
}

/// The length window (mm) of each run at the fixed point of: fit zeta on
/// the window, the window from the bending length that zeta gives. `None`
/// when a pass has fewer than 3 points.
fn settle_window(
    candidates: &[Candidates],
    b_n_mm2: f64,
    cfg: &FrictionConfig,
) -> Option<Vec<[f64; 2]>> {
    let mut limits: Vec<[f64; 2]> = candidates.iter().map(|c| c.first_guess_mm).collect();
    let mut settled_once = false;
    for _ in 0..MAX_PASSES {
        // The first guess is not from l: no frame is left out as bent.
        let steady = settled_once.then_some((b_n_mm2, cfg.max_length_l));
        let (points, _) = window_points(candidates, &limits, steady);
        let Some(zeta) = robust_slope(&points) else {
            break;
        };
        let new_limits: Vec<[f64; 2]> = candidates
            .iter()
            .map(|c| {
                let l = crate::campaign::master::bending_length_mm(b_n_mm2, zeta, c.speed_mm_s);
                [cfg.min_length_l * l, cfg.max_length_l * l]
            })
            .collect();
        let settled = new_limits == limits;
        limits = new_limits;
        settled_once = true;
        if settled {
            break;
        }
    }
    settled_once.then_some(limits)
}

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

/// The points of each run inside its length window `[lo, hi]` (mm), and
/// how many frames there were left out as bent: with `steady` (B in
/// N mm^2 and the window's upper end in bending lengths, so that the
/// window gives l), those whose bending energy is over
/// [`SHAPE_FACTOR`] times the window's median and [`SHAPE_FLOOR_STAR`].
fn window_points(
    candidates: &[Candidates],
    limits: &[[f64; 2]],
    steady: Option<(f64, f64)>,
) -> (Vec<Vec<Point>>, usize) {
    let mut bent = 0;
    let points = candidates
        .iter()
        .zip(limits)
        .map(|(c, [lo, hi])| {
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
                    u_l_mm2_s: c.speed_mm_s * f.1,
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
/// with it: 0 for a straight wire.
fn window_shortening(candidates: &[Candidates], limits: &[[f64; 2]], b_n_mm2: f64) -> f64 {
    let shortening: Vec<f64> = candidates
        .iter()
        .zip(limits)
        .flat_map(|(c, [lo, hi])| {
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

/// Each run's residuals about its own line of slope `zeta` (N).
fn run_residuals(run: &[Point], zeta: f64) -> Vec<f64> {
    let (mx, my) = means(run);
    run.iter()
        .map(|p| p.force_n - my - zeta * (p.u_l_mm2_s - mx))
        .collect()
}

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
    fn a_straight_wire_gives_back_its_zeta() {
        // C0 = zeta U L with zeta = 6.12 Pa s = 6.12e-6 N s/mm^2 at 90 mm/s:
        // at L = 200 mm the force is 6.12e-6 * 90 * 200 = 0.110 N, by hand.
        let zeta = 6.12e-6;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let runs: Vec<Vec<Point>> = (0..2)
            .map(|_| {
                (10..75)
                    .map(|k| {
                        let l = 3.0 * k as f64;
                        let noise = 0.002 * (rng.random::<f64>() - 0.5);
                        Point {
                            u_l_mm2_s: 90.0 * l,
                            force_n: zeta * 90.0 * l + noise,
                        }
                    })
                    .collect()
            })
            .collect();
        assert!((zeta * 90.0 * 200.0 - 0.110).abs() < 5e-4);
        let f = fit(&runs, &[], 5, 400, 7).unwrap();
        assert!((f.zeta_pa_s - 6.12).abs() < 0.02, "{f:?}");
        assert!(
            f.interval_95_pa_s[0] < 6.12 && 6.12 < f.interval_95_pa_s[1],
            "{f:?}"
        );
        assert_eq!(f.frames, 130);
    }

    #[test]
    fn the_standard_error_is_the_spread_of_zeta_over_repeated_campaigns() {
        // Four runs of 8 frames with white force noise: 5 parameters (one
        // slope, four offsets), 27 degrees of freedom. Over 4000 campaigns
        // the mean squared standard error must match the variance of the
        // fitted zeta (n - 1 degrees of freedom would make it 13 % low).
        let zeta = 6.12e-6;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut estimates, mut se2) = (Vec::new(), 0.0);
        let trials = 4000;
        for _ in 0..trials {
            let runs: Vec<Vec<Point>> = (0..4)
                .map(|r| {
                    let offset = 0.01 * r as f64;
                    (0..8)
                        .map(|k| {
                            let ul = 90.0 * (30.0 + 20.0 * k as f64);
                            let noise: f64 = rng.sample(rand_distr::StandardNormal);
                            Point {
                                u_l_mm2_s: ul,
                                force_n: zeta * ul + offset + 0.002 * noise,
                            }
                        })
                        .collect()
                })
                .collect();
            let f = fit(&runs, &[], 1, 1, 1).unwrap();
            estimates.push(f.zeta_pa_s);
            se2 += f.standard_error_pa_s.powi(2) / trials as f64;
        }
        let (mean, sd) = crate::stats::mean_std(&estimates);
        let var = sd.unwrap().powi(2);
        assert!((mean.unwrap() / 6.12 - 1.0).abs() < 0.01);
        assert!(
            (se2 / var - 1.0).abs() < 0.07,
            "mean SE^2 / variance = {}",
            se2 / var
        );
    }
}
