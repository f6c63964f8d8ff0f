//! `spaghetti run`: a whole campaign from recordings to physics.
//!
//! Stages, in the order data flows:
//! 1. per run, in parallel: read and measure ([`crate::measure`]), fit each
//!    view's centreline on cantilever modes ([`crate::fit`]), and the
//!    bending energy of the 3-D centreline ([`crate::energy`]);
//! 2. the friction coefficient from the slow runs ([`crate::friction`]);
//! 3. per run: the bending length, dimensionless series, critical length;
//! 4. master curves and their collapse ([`crate::master`]), and the
//!    simulator at the campaign's settings, with kappa0 fitted to the
//!    critical lengths ([`crate::compare`]);
//! 5. outputs ([`crate::report`]).
//!
//! A run that fails is reported and the others go on.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::energy::{self, Energies};
use crate::fit::{self, ModeChoice, ModeFit};
use crate::friction::{self, FrictionFit};
use crate::master;
use crate::measure::{self, FrameMeasurement, MeasureSettings, RunMeasurement};
use crate::recording::Dataset;
use crate::simulate::{self, Space};

/// `pipeline.toml`. Unknown keys are refused: they are typos.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// The campaign (relative paths are relative to the config file's folder).
    pub data: PathBuf,
    /// The output folder (never inside the campaign).
    pub out: PathBuf,
    pub measure: MeasureSettings,
    pub modes: ModesConfig,
    pub friction: FrictionConfig,
    pub simulation: SimulationConfig,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            data: PathBuf::from("data-samples"),
            out: PathBuf::from("out"),
            measure: MeasureSettings::default(),
            modes: ModesConfig::default(),
            friction: FrictionConfig::default(),
            simulation: SimulationConfig::default(),
        }
    }
}

/// `[modes]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModesConfig {
    /// At most this many modes per view (1 to 10).
    pub max_modes: usize,
    /// `gcv`: chosen per frame by generalised cross-validation; `fixed`: always `max_modes`.
    pub choice: ModeChoice,
}

impl Default for ModesConfig {
    fn default() -> Self {
        Self {
            max_modes: 10,
            choice: ModeChoice::Bic,
        }
    }
}

/// `[friction]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionConfig {
    /// Run ids to fit zeta from; empty: every run at the slowest nominal speed.
    pub runs: Vec<String>,
    /// Use this zeta (Pa s) instead of fitting one.
    pub zeta_pa_s: Option<f64>,
    /// The fit window starts after the motor's ramp (s).
    pub min_time_s: f64,
    /// ... and where the wire is at least this long (mm).
    pub min_length_mm: f64,
    /// It ends at the first frame whose bending energy exceeds this (N mm):
    /// the wire is no longer straight.
    pub max_energy_n_mm: f64,
    /// Frames per bootstrap block.
    pub block_frames: usize,
    /// Bootstrap resamples.
    pub bootstrap_samples: usize,
    /// Seed of the bootstrap.
    pub seed: u64,
}

impl Default for FrictionConfig {
    fn default() -> Self {
        Self {
            runs: Vec::new(),
            zeta_pa_s: None,
            min_time_s: 0.2,
            min_length_mm: 30.0,
            max_energy_n_mm: 0.01,
            block_frames: 5,
            bootstrap_samples: 1000,
            seed: 1,
        }
    }
}

/// `[simulation]`: the model the campaign is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulationConfig {
    /// Initial curvature at t* = 1 (1/l): the paper's 0.001.
    pub kappa0: f64,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
    /// Time step (l/U) and nodes per l.
    pub dt: f64,
    pub resolution: f64,
    /// The rule on the mesh's intervals: "hermite-simpson" or "trapezoid".
    pub space: Space,
    /// Also fit kappa0 to the campaign's mean critical length.
    pub fit_kappa0: bool,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            kappa0: 0.001,
            drag_ratio: 2.0,
            dt: simulate::DEFAULT_DT,
            resolution: simulate::DEFAULT_RESOLUTION,
            space: simulate::DEFAULT_SPACE,
            fit_kappa0: true,
        }
    }
}

/// Why the pipeline cannot start (exit status 1).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Recording(#[from] crate::recording::RecordingError),
    #[error("{0}")]
    Refused(String),
}

impl PipelineConfig {
    /// Read `pipeline.toml`; relative paths become relative to its folder.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut cfg: Self = toml::from_str(&text).map_err(|e| ConfigError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().replace('\n', " "),
        })?;
        let base = path.parent().unwrap_or(Path::new(""));
        for p in [&mut cfg.data, &mut cfg.out] {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Check the settings.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if !(1..=crate::modes::MAX_MODES).contains(&self.modes.max_modes) {
            return Err(bad(format!(
                "modes.max_modes = {}: must be 1 to 10",
                self.modes.max_modes
            )));
        }
        if let Some(z) = self.friction.zeta_pa_s {
            if !(z.is_finite() && z > 0.0) {
                return Err(bad(format!("friction.zeta_pa_s = {z}: must be positive")));
            }
        }
        if !(self.simulation.kappa0.is_finite() && self.simulation.kappa0 != 0.0) {
            return Err(bad("simulation.kappa0 must be a non-zero number".into()));
        }
        Ok(())
    }
}

/// Refuse an output folder that is the dataset or inside it.
pub fn check_out_folder(data: &Path, out: &Path) -> Result<(), ConfigError> {
    let canon = |p: &Path| -> PathBuf {
        // The out folder may not exist yet: resolve its deepest existing ancestor.
        let mut existing = p.to_path_buf();
        let mut rest = Vec::new();
        while !existing.exists() {
            match (existing.parent(), existing.file_name()) {
                (Some(parent), Some(name)) => {
                    rest.push(name.to_os_string());
                    existing = parent.to_path_buf();
                }
                _ => break,
            }
        }
        let mut c = std::fs::canonicalize(&existing).unwrap_or(existing);
        for name in rest.iter().rev() {
            c.push(name);
        }
        c
    };
    let (d, o) = (canon(data), canon(out));
    if o.starts_with(&d) {
        return Err(ConfigError::Refused(format!(
            "the output folder {} is inside the dataset {}: the dataset is never written to",
            out.display(),
            data.display()
        )));
    }
    Ok(())
}

/// One frame's physics.
#[derive(Debug, Clone)]
pub struct FrameResult {
    pub measurement: FrameMeasurement,
    /// Modes used per view (setup order).
    pub modes_used: Vec<Option<usize>>,
    pub energies: Option<Energies>,
    /// Flags beyond the measurement's: `too_short` when a view has too few rows for one mode.
    pub too_short: bool,
}

impl FrameResult {
    /// The `flag` column.
    pub fn flag_text(&self) -> String {
        let mut f: Vec<&str> = self.measurement.flags.iter().map(|f| f.name()).collect();
        if self.too_short {
            f.push("too_short");
        }
        f.join(";")
    }
}

/// One run's results before scaling.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub measurement: RunMeasurement,
    pub frames: Vec<FrameResult>,
}

/// Fit and energy of one measured frame.
pub fn frame_physics(
    f: FrameMeasurement,
    setup: &crate::format::Setup,
    modes: &ModesConfig,
) -> FrameResult {
    let blocked = f.flags.iter().any(|x| {
        matches!(
            x,
            measure::Flag::Overhang
                | measure::Flag::Flat
                | measure::Flag::LeavesRoi
                | measure::Flag::Unusable
                | measure::Flag::NoWire
        )
    });
    let fits: Vec<Option<ModeFit>> = if blocked {
        vec![None; f.centreline_mm.len()]
    } else {
        // The fit takes the rows as traced, before smoothing along the wire:
        // the modes do that smoothing, and their number is chosen on
        // independent errors.
        f.traces
            .iter()
            .zip(&setup.camera.view)
            .map(|(t, v)| {
                let tip_x = v.x_mm(t.tip_px?[1]);
                let points = crate::geometry::to_mm(v, &t.raw_points);
                fit::fit_modes(&points, tip_x, modes.max_modes, modes.choice)
            })
            .collect()
    };
    let front = setup.camera.front_view();
    let energies = match (fits.get(front), fits.get(1 - front)) {
        (Some(Some(a)), Some(Some(b))) => {
            Some(energy::energies(a, b, setup.wire.bending_rigidity_n_mm2))
        }
        _ => None,
    };
    let too_short = !blocked && energies.is_none();
    FrameResult {
        modes_used: fits
            .iter()
            .map(|x| x.as_ref().map(ModeFit::modes))
            .collect(),
        measurement: f,
        energies,
        too_short,
    }
}

/// Measure and fit one run.
pub fn process_run(
    dataset: &Dataset,
    run_id: &str,
    cfg: &PipelineConfig,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<RunResult, measure::RunError> {
    let mut m = measure::measure_run(dataset, run_id, &cfg.measure, progress)?;
    let frames: Vec<FrameMeasurement> = std::mem::take(&mut m.frames);
    let results: Vec<FrameResult> = frames
        .into_par_iter()
        .map(|f| frame_physics(f, &dataset.setup, &cfg.modes))
        .collect();
    if results.iter().all(|r| r.energies.is_none()) {
        return Err(measure::RunError::Unusable(format!(
            "{}: no frame holds enough rows of wire for one mode ({} rows per mode)",
            dataset.run_dir(run_id).display(),
            fit::ROWS_PER_MODE
        )));
    }
    let mut warnings = dataset.setup_warnings.clone();
    warnings.append(&mut m.warnings);
    m.warnings = warnings;
    Ok(RunResult {
        measurement: m,
        frames: results,
    })
}

/// The friction fit and where it came from.
#[derive(Debug, Clone, Serialize)]
pub struct FrictionReport {
    /// zeta (Pa s): fitted, or given in pipeline.toml.
    pub zeta_pa_s: f64,
    /// `fitted` or `given`.
    pub source: &'static str,
    pub fit: Option<FrictionFit>,
    /// Runs used.
    pub runs: Vec<String>,
    /// Fit window per run: `[first, last]` time (s).
    pub windows_s: Vec<[f64; 2]>,
    pub min_time_s: f64,
    pub min_length_mm: f64,
    pub max_energy_n_mm: f64,
    /// Warnings (e.g. a slow run that buckles).
    pub warnings: Vec<String>,
}

/// Fit zeta from the slow runs.
pub fn friction_from(runs: &[&RunResult], cfg: &FrictionConfig) -> Result<FrictionReport, String> {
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
        return Err("no slow run to fit zeta from (set friction.runs or friction.zeta_pa_s in pipeline.toml)".into());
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
            run_points.push(friction::Point {
                u_l_mm2_s: u * l,
                force_n: force,
            });
        }
        windows.push([first, last]);
        points.push(run_points);
    }
    let fit = friction::fit(&points, cfg.block_frames, cfg.bootstrap_samples, cfg.seed)
        .ok_or("fewer than 3 straight frames in the slow runs: cannot fit zeta")?;
    Ok(FrictionReport {
        zeta_pa_s: fit.zeta_pa_s,
        source: "fitted",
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

/// A run on dimensionless axes.
#[derive(Debug, Clone)]
pub struct Scaled {
    /// The speed used (mm/s): measured, or nominal when it could not be measured.
    pub speed_mm_s: f64,
    pub speed_source: &'static str,
    pub bending_length_mm: f64,
    /// Time scale l/U (s), force scale B/l^2 (N), energy scale B/l (N mm).
    pub time_scale_s: f64,
    pub force_scale_n: f64,
    pub energy_scale_n_mm: f64,
    /// The force peak: run time (s) and force (N), from the DAQ at its rate.
    pub peak_time_s: f64,
    pub peak_force_n: f64,
    /// Whether the run buckles (the force peaks before the stop and falls
    /// by 2 % of the peak before it).
    pub buckles: bool,
    /// Extruded length at the peak (mm).
    pub peak_length_mm: Option<f64>,
}

impl Scaled {
    /// The critical length over l, for a run that buckles.
    pub fn critical_length_star(&self) -> Option<f64> {
        self.buckles
            .then_some(self.peak_length_mm? / self.bending_length_mm)
    }
}

/// Scale a run with zeta (N s/mm^2).
pub fn scale(r: &RunResult, zeta_n_s_mm2: f64, b_n_mm2: f64) -> Scaled {
    let m = &r.measurement;
    let (speed, source) = match m.measured_speed_mm_s {
        Some(u) if u.is_finite() && u > 0.0 => (u, "measured"),
        _ => (m.nominal_speed_mm_s, "nominal"),
    };
    let l = master::bending_length_mm(b_n_mm2, zeta_n_s_mm2, speed);
    // The peak of the force at the DAQ's rate, smoothed over 1 % of the
    // extrusion (at least 11 samples): the 2 % fall that says the run
    // buckled must not be the load cell's noise, which on a slow, long run
    // is a few % of the force.
    let f = &m.force_series;
    let half = ((f.len() as f64 / 200.0).round() as usize).max(5);
    let smooth: Vec<(f64, f64)> = (half..f.len().saturating_sub(half))
        .map(|i| {
            (
                f[i].0,
                f[i - half..=i + half].iter().map(|p| p.1).sum::<f64>() / (2 * half + 1) as f64,
            )
        })
        .collect();
    let (peak_i, peak) = smooth
        .iter()
        .enumerate()
        .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
        .map(|(i, p)| (i, *p))
        .unwrap_or((0, (0.0, 0.0)));
    let after_min = smooth[peak_i.min(smooth.len().saturating_sub(1))..]
        .iter()
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min);
    let buckles = !smooth.is_empty() && peak_i + 1 < smooth.len() && after_min <= 0.98 * peak.1;
    let lengths: Vec<(f64, f64)> = r
        .frames
        .iter()
        .filter_map(|f| Some((f.measurement.time_s, f.measurement.length_mm?)))
        .collect();
    Scaled {
        speed_mm_s: speed,
        speed_source: source,
        bending_length_mm: l,
        time_scale_s: l / speed,
        force_scale_n: b_n_mm2 / (l * l),
        energy_scale_n_mm: b_n_mm2 / l,
        peak_time_s: peak.0,
        peak_force_n: peak.1,
        buckles,
        peak_length_mm: master::interpolate(&lengths, peak.0),
    }
}

/// Timings of the stages (s).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageTimes {
    pub measure_and_fit_s: f64,
    pub friction_s: f64,
    pub scaling_s: f64,
    pub simulation_s: f64,
    pub outputs_s: f64,
}

/// Outcome of one run, for the summary.
pub enum RunOutcome {
    Ok(Box<RunResult>),
    Failed { run_id: String, message: String },
}

/// Measure every run in parallel, calling `progress` with frames done.
pub fn process_all(
    dataset: &Dataset,
    cfg: &PipelineConfig,
    progress: &(dyn Fn(usize) + Sync),
) -> Vec<RunOutcome> {
    dataset
        .run_ids
        .par_iter()
        .map(|id| match process_run(dataset, id, cfg, progress) {
            Ok(r) => RunOutcome::Ok(Box::new(r)),
            Err(e) => RunOutcome::Failed {
                run_id: id.clone(),
                message: e.to_string(),
            },
        })
        .collect()
}

/// Time since `start` (s).
pub fn since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64()
}
