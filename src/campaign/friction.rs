//! The longitudinal friction coefficient from the slow runs: while the wire
//! stays straight, the extrusion force is `C0 = zeta U L(t)`, a line
//! through the origin in `U L`.
//!
//! The least-squares slope has a standard error from the residuals, but the
//! residuals of neighbouring frames are correlated (the same wire, the same
//! drift), so the interval reported is a bootstrap: repeats drawn with
//! replacement, and within each the frames in moving blocks.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::FrictionConfig;
use crate::physics::RunResult;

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

/// Slope through the origin (N s/mm^2).
fn slope(points: impl Iterator<Item = Point> + Clone) -> Option<f64> {
    let sxx: f64 = points.clone().map(|p| p.u_l_mm2_s * p.u_l_mm2_s).sum();
    let sxy: f64 = points.map(|p| p.u_l_mm2_s * p.force_n).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Pa s per N s/mm^2.
pub const PA_S_PER_N_S_MM2: f64 = 1e6;

/// Fit zeta over `runs` (each a run's frames in time order).
pub fn fit(
    runs: &[Vec<Point>],
    block_frames: usize,
    samples: usize,
    seed: u64,
) -> Option<FrictionFit> {
    let all: Vec<Point> = runs.iter().flatten().copied().collect();
    if all.len() < 3 {
        return None;
    }
    let zeta = slope(all.iter().copied())?;
    let rss: f64 = all
        .iter()
        .map(|p| (p.force_n - zeta * p.u_l_mm2_s).powi(2))
        .sum();
    let sxx: f64 = all.iter().map(|p| p.u_l_mm2_s.powi(2)).sum();
    let n = all.len();
    let se = (rss / (n - 1) as f64 / sxx).sqrt();

    let block = block_frames.max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut estimates = Vec::with_capacity(samples);
    let mut resample = Vec::with_capacity(n);
    for _ in 0..samples {
        resample.clear();
        for _ in 0..runs.len() {
            let run = &runs[rng.random_range(0..runs.len())];
            if run.is_empty() {
                continue;
            }
            // Moving blocks of frames, as many as the run has frames.
            let b = block.min(run.len());
            let mut taken = 0;
            while taken < run.len() {
                let start = rng.random_range(0..=run.len() - b);
                let take = b.min(run.len() - taken);
                resample.extend_from_slice(&run[start..start + take]);
                taken += take;
            }
        }
        if let Some(z) = slope(resample.iter().copied()) {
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
    /// Fit window per run: `[first, last]` time (s).
    pub windows_s: Vec<[f64; 2]>,
    /// The window's settings: start after this run time (s) ...
    pub min_time_s: f64,
    /// ... where the wire is at least this long (mm) ...
    pub min_length_mm: f64,
    /// ... and end at the first frame above this bending energy (N mm).
    pub max_energy_n_mm: f64,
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
            runs: vec![],
            windows_s: vec![],
            min_time_s: cfg.min_time_s,
            min_length_mm: cfg.min_length_mm,
            max_energy_n_mm: cfg.max_energy_n_mm,
            warnings: vec![],
        }
    }
}

/// Fit zeta from the slow runs: every run at the slowest nominal speed (or
/// those `cfg.runs` names), over its frames after `cfg.min_time_s`, at
/// least `cfg.min_length_mm` long, up to the first whose bending energy
/// exceeds `cfg.max_energy_n_mm`.
pub fn from_slow_runs(
    runs: &[&RunResult],
    cfg: &FrictionConfig,
) -> Result<FrictionReport, FrictionError> {
    let chosen: Vec<&RunResult> = if cfg.runs.is_empty() {
        let slowest = runs
            .iter()
            .map(|r| r.measurement.nominal_speed_mm_s)
            .fold(f64::INFINITY, f64::min);
        runs.iter()
            .copied()
            .filter(|r| r.measurement.nominal_speed_mm_s <= slowest * (1.0 + 1e-9))
            .collect()
    } else {
        runs.iter()
            .copied()
            .filter(|r| cfg.runs.contains(&r.measurement.run_id))
            .collect()
    };
    if chosen.is_empty() {
        return Err(FrictionError::NoSlowRun);
    }
    let mut points = Vec::new();
    let mut windows = Vec::new();
    let mut warnings = Vec::new();
    for r in &chosen {
        let m = &r.measurement;
        let Some(u) = m.measured_speed_mm_s else {
            warnings.push(format!(
                "run {}: no measured speed, left out of the friction fit",
                m.run_id
            ));
            continue;
        };
        let mut run_points = Vec::new();
        let (mut first, mut last) = (f64::NAN, f64::NAN);
        for f in &r.frames {
            let fm = &f.measurement;
            if fm.time_s < cfg.min_time_s {
                continue;
            }
            let Some(e) = f.energies else { continue };
            if e.energy_n_mm > cfg.max_energy_n_mm {
                warnings.push(format!(
                    "run {}: the wire bends from {:.3} s (energy {:.3} N mm): the friction window ends there",
                    m.run_id, fm.time_s, e.energy_n_mm
                ));
                break;
            }
            let (Some(l), Some(force)) = (fm.length_mm, fm.force_n) else {
                continue;
            };
            if l < cfg.min_length_mm {
                continue;
            }
            if first.is_nan() {
                first = fm.time_s;
            }
            last = fm.time_s;
            run_points.push(Point {
                u_l_mm2_s: u * l,
                force_n: force,
            });
        }
        windows.push([first, last]);
        points.push(run_points);
    }
    let fit = fit(&points, cfg.block_frames, cfg.bootstrap_samples, cfg.seed)
        .ok_or(FrictionError::TooFewFrames)?;
    Ok(FrictionReport {
        zeta_pa_s: fit.zeta_pa_s,
        source: ZetaSource::Fitted,
        fit: Some(fit),
        runs: chosen
            .iter()
            .map(|r| r.measurement.run_id.clone())
            .collect(),
        windows_s: windows,
        min_time_s: cfg.min_time_s,
        min_length_mm: cfg.min_length_mm,
        max_energy_n_mm: cfg.max_energy_n_mm,
        warnings,
    })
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
        let f = fit(&runs, 5, 400, 7).unwrap();
        assert!((f.zeta_pa_s - 6.12).abs() < 0.02, "{f:?}");
        assert!(
            f.interval_95_pa_s[0] < 6.12 && 6.12 < f.interval_95_pa_s[1],
            "{f:?}"
        );
        assert_eq!(f.frames, 130);
    }
}
