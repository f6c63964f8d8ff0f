//! `spaghetti run`: a whole campaign from recordings to physics, in one
//! function, [`run`], whose body is the stage list:
//!
//! 1. **check**: the output folder is not in the dataset, the dataset opens,
//!    the ROIs lie inside the frames ([`crate::config`], [`crate::recording`]);
//! 2. **measure and fit**, per run in parallel: read, sync and trace
//!    ([`crate::measure`]), fit each view's centreline on cantilever modes
//!    and take the bending energy of the 3-D centreline ([`crate::physics`]);
//! 3. **peaks**: per run the force peak, whether it buckles and where
//!    ([`crate::campaign::scaling`]; no zeta needed);
//! 4. **friction**: zeta from the slow runs' pre-buckling frames
//!    ([`crate::campaign::friction`]);
//! 5. **scaling and master curves**: per run the bending length and its
//!    interval, and the master curves with their collapse
//!    ([`crate::campaign::master`]);
//! 6. **model**: the simulator at the campaign's settings, kappa0 fitted to
//!    the critical lengths ([`crate::model`]);
//! 7. **provenance**: every input file's size and BLAKE3 hash.
//!
//! A stage that cannot be made (zeta, the model) is a `problem` of the
//! campaign, and every result before it is kept.
//!
//! It returns a [`Campaign`], which [`crate::outputs::write`] writes. A run
//! that fails is reported and the others go on.

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use crate::campaign::friction::{self, FrictionError, FrictionReport};
use crate::campaign::master::{self, MasterCurves};
use crate::campaign::scaling::{self, Scaled, ScaledRun, Scales};
use crate::config::{self, ConfigError, PipelineConfig};
use crate::measure::{self, RunError};
use crate::model::{self, ModelComparison};
use crate::physics::{self, RunResult};
use crate::recording::{self, Dataset, InputFile, RecordingError};

/// Where a long job reports how far it is. The pipeline calls it from
/// several threads at once.
pub trait Progress: Sync {
    /// A stage starts, with `total` units of work (frames), 0 if unknown.
    fn start(&self, stage: &str, total: u64);
    /// `n` more units are done.
    fn advance(&self, n: u64);
    /// What the stage is on now (a run's id, say).
    fn message(&self, _message: &str) {}
}

/// Progress that goes nowhere (tests, benchmarks).
pub struct Silent;

impl Progress for Silent {
    fn start(&self, _: &str, _: u64) {}
    fn advance(&self, _: u64) {}
}

/// Wall time of each stage (s).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageTimes {
    /// Checks, reading, measuring and fitting every run (from the start).
    pub measure_and_fit_s: f64,
    /// The friction fit.
    pub friction_s: f64,
    /// Scaling and master curves.
    pub scaling_s: f64,
    /// The model and the kappa0 fit.
    pub simulation_s: f64,
    /// Writing the figures and tables (filled in by the writer).
    pub outputs_s: f64,
}

/// One run's outcome.
#[derive(Debug)]
pub enum RunOutcome {
    /// Measured and fitted; `scaled` once its peak is found.
    Ok {
        /// The run's measurement and physics.
        run: Box<RunResult>,
        /// Its scales, force peak and critical length.
        scaled: Option<Scaled>,
    },
    /// The run could not be measured: why, naming the file and line or frame.
    Failed {
        /// The run's folder name.
        run_id: String,
        /// What went wrong.
        message: String,
    },
}

impl RunOutcome {
    /// The run's id.
    pub fn run_id(&self) -> &str {
        match self {
            RunOutcome::Ok { run, .. } => &run.measurement.run_id,
            RunOutcome::Failed { run_id, .. } => run_id,
        }
    }

    /// The run and its scales, when both exist.
    pub fn scaled(&self) -> Option<ScaledRun<'_>> {
        match self {
            RunOutcome::Ok {
                run,
                scaled: Some(s),
            } => Some(ScaledRun { run, scaled: s }),
            _ => None,
        }
    }
}

/// Everything `spaghetti run` found, for [`crate::outputs::write`].
#[derive(Debug)]
pub struct Campaign {
    /// The settings it ran with.
    pub config: PipelineConfig,
    /// The opened dataset (its setup and run ids).
    pub dataset: Dataset,
    /// One per run folder, in run-id order.
    pub outcomes: Vec<RunOutcome>,
    /// zeta, or why it could not be fitted; `None` when no run was measured.
    pub friction: Option<Result<FrictionReport, FrictionError>>,
    /// Master curves and collapse, once the runs are scaled.
    pub curves: Option<MasterCurves>,
    /// The model against the campaign (once zeta is known).
    pub model: Option<ModelComparison>,
    /// Campaign-level results that could not be made, and why.
    pub problems: Vec<String>,
    /// The dataset's files, with their sizes and BLAKE3 hashes.
    pub inputs: Vec<InputFile>,
    /// Wall time per stage (s).
    pub times: StageTimes,
    /// When the run started.
    pub started: Instant,
}

impl Campaign {
    /// Take in what the model stage made.
    fn add_model(&mut self, stage: ModelStage) {
        if let Some(model) = stage.model {
            if model.model.is_none() {
                self.problems
                    .push("the model could not be simulated at [simulation]'s settings".into());
            }
            self.model = Some(model);
        }
        self.inputs = stage.inputs;
        self.times.simulation_s = stage.seconds;
    }

    /// The runs that were measured, with their peaks (and scales once zeta
    /// is known), in run-id order.
    pub fn scaled_runs(&self) -> Vec<ScaledRun<'_>> {
        self.outcomes
            .iter()
            .filter_map(RunOutcome::scaled)
            .collect()
    }

    /// How many runs were measured.
    pub fn runs_ok(&self) -> usize {
        self.outcomes
            .iter()
            .filter(|o| matches!(o, RunOutcome::Ok { .. }))
            .count()
    }

    /// Runs measured and runs failed.
    pub fn counts(&self) -> Counts {
        let ok = self.runs_ok();
        Counts {
            ok,
            failed: self.outcomes.len() - ok,
        }
    }
}

/// How many runs were measured and how many failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    /// Runs measured.
    pub ok: usize,
    /// Runs that failed.
    pub failed: usize,
}

/// Why `spaghetti run` produced nothing, or not everything.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The configuration or the dataset's setup is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The dataset cannot be read.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// An output could not be written (its path and the I/O error).
    #[error(transparent)]
    Output(#[from] crate::outputs::OutputError),
}

/// Run every stage of `spaghetti run` on `cfg`. Only a wrong configuration
/// or an unreadable dataset is an error; a run that fails is an outcome.
pub fn run(cfg: &PipelineConfig, progress: &dyn Progress) -> Result<Campaign, PipelineError> {
    let mut campaign = measure_and_scale(cfg, progress)?;
    let stage = model_stage(&campaign, progress);
    campaign.add_model(stage);
    Ok(campaign)
}

/// [`run`], then [`outputs::write`](crate::outputs::write) into `folder`,
/// the model made while the runs' own files (which need no model) are
/// written: the kappa0 fit is one sequence of simulations, which left a
/// core idle for a tenth of the run. The campaign's figures are drawn as
/// soon as the model is made, beside the runs' files still to write: after
/// them, their four jobs of unequal size left a core idle. Returns the
/// campaign and the outputs' wall time (s).
pub fn run_and_write(
    cfg: &PipelineConfig,
    progress: &dyn Progress,
    folder: &crate::outputs::OutFolder,
) -> Result<(Campaign, f64), PipelineError> {
    let mut campaign = measure_and_scale(cfg, progress)?;
    let writer = crate::outputs::Writer::start(folder);
    let ((stage, figures), runs) = rayon::join(
        || {
            let stage = model_stage(&campaign, progress);
            let figures = writer.campaign_figures(&campaign, stage.model.as_ref());
            (stage, figures)
        },
        || writer.runs(&campaign),
    );
    campaign.add_model(stage);
    progress.start("writing outputs", 0);
    let written = writer.finish(&campaign, runs, figures)?;
    if let Some(e) = &written.run_file_failed {
        // Something was made (the exit status says so): the measured
        // campaign is not lost for one run's file.
        campaign.problems.push(crate::outputs::run_file_problem(e));
    }
    Ok((campaign, written.seconds))
}

/// What the model stage adds to a campaign.
#[derive(Debug)]
pub struct ModelStage {
    /// The model against the campaign; `None` without zeta.
    model: Option<ModelComparison>,
    /// The dataset's files, hashed.
    inputs: Vec<InputFile>,
    /// Its wall time (s).
    seconds: f64,
}

/// Stages 6, the model on dimensionless axes, and 7, provenance (the
/// inputs' hashes) beside it: the kappa0 fit is one sequence of
/// simulations, so a core is free for the hashing.
fn model_stage(campaign: &Campaign, progress: &dyn Progress) -> ModelStage {
    if campaign.curves.is_none() {
        // No run was measured: nothing to model or to hash for.
        return ModelStage {
            model: None,
            inputs: Vec::new(),
            seconds: 0.0,
        };
    }
    progress.start("model", 0);
    let t = Instant::now();
    let zeta_known = matches!(campaign.friction, Some(Ok(_)));
    let (model, inputs) = rayon::join(
        || match &campaign.curves {
            Some(curves) if zeta_known => Some(model::compare(
                &campaign.scaled_runs(),
                curves,
                &campaign.config.simulation,
            )),
            _ => None,
        },
        || {
            // The frames were hashed as they were decoded, daq.csv as it
            // was checked.
            let known = campaign
                .outcomes
                .iter()
                .filter_map(|o| match o {
                    RunOutcome::Ok { run, .. } => Some(&run.measurement.file_hashes),
                    RunOutcome::Failed { .. } => None,
                })
                .flatten()
                .cloned()
                .collect();
            recording::input_files(&campaign.dataset, &known)
        },
    );
    ModelStage {
        model,
        inputs,
        seconds: since(t),
    }
}

/// Stages 1 to 5: check, measure and fit every run, find the peaks, fit
/// zeta, scale (the master curves in `curves`).
fn measure_and_scale(
    cfg: &PipelineConfig,
    progress: &dyn Progress,
) -> Result<Campaign, PipelineError> {
    let started = Instant::now();
    // 1. Check.
    config::check_out_folder(&cfg.data, &cfg.out)?;
    let dataset = Dataset::open(&cfg.data)?;
    recording::check_rois_on_first_frame(&dataset)?;
    let mut campaign = Campaign {
        config: cfg.clone(),
        outcomes: Vec::new(),
        friction: None,
        curves: None,
        model: None,
        problems: Vec::new(),
        inputs: Vec::new(),
        times: StageTimes::default(),
        started,
        dataset,
    };

    // 2. Measure and fit.
    progress.start("measuring", campaign.dataset.frame_files());
    campaign.outcomes = process_all(&campaign.dataset, cfg, progress);
    campaign.times.measure_and_fit_s = since(started);
    if campaign.runs_ok() == 0 {
        return Ok(campaign);
    }

    // 3. Peaks: each run's force peak and buckling (no zeta needed).
    let b = campaign.dataset.setup.wire.bending_rigidity_n_mm2;
    let extrusion = campaign.dataset.setup.wire.extrusion_length_mm;
    for o in &mut campaign.outcomes {
        if let RunOutcome::Ok { run, scaled } = o {
            *scaled = Some(scaling::peak(run, extrusion));
        }
    }

    // 4. Friction.
    progress.start("friction fit", 0);
    let t = Instant::now();
    let friction = match cfg.friction.zeta_pa_s {
        Some(z) => Ok(FrictionReport::given(z, &cfg.friction)),
        None => friction::from_slow_runs(&campaign.scaled_runs(), b, &cfg.friction),
    };
    campaign.times.friction_s = since(t);
    let zeta = match &friction {
        Ok(f) => {
            if f.doubtful {
                campaign.problems.push(format!(
                    "zeta rests on only {} frames (fewer than {}): every dimensionless result is doubtful",
                    f.fit.as_ref().map_or(0, |x| x.frames),
                    friction::MIN_TRUSTED_FRAMES
                ));
            }
            Some(f.zeta_n_s_mm2())
        }
        Err(e) => {
            campaign.problems.push(format!(
                "zeta could not be fitted ({e}): no dimensionless result; give it as friction.zeta_pa_s in pipeline.toml to go on"
            ));
            None
        }
    };
    campaign.friction = Some(friction);

    // 5. Scaling, master curves.
    progress.start("master curves", 0);
    let t = Instant::now();
    if let (Some(zeta), Some(Ok(f))) = (zeta, &campaign.friction) {
        let interval = f.fit.as_ref().map_or([zeta; 2], |x| {
            x.interval_95_pa_s.map(|z| z / friction::PA_S_PER_N_S_MM2)
        });
        for o in &mut campaign.outcomes {
            if let RunOutcome::Ok {
                run,
                scaled: Some(s),
            } = o
            {
                let se = match s.speed_source {
                    scaling::SpeedSource::Measured => run.measurement.speed_se_mm_s.unwrap_or(0.0),
                    scaling::SpeedSource::Nominal => 0.0,
                };
                s.scales = Some(Scales::with_interval(b, zeta, interval, s.speed_mm_s, se));
            }
        }
    }
    campaign.curves = Some(master::curves(&campaign.scaled_runs()));
    campaign.times.scaling_s = since(t);
    Ok(campaign)
}

/// Measure and fit one run.
pub fn process_run(
    dataset: &Dataset,
    run_id: &str,
    cfg: &PipelineConfig,
    progress: &dyn Progress,
) -> Result<RunResult, RunError> {
    let mut m = measure::measure_run(dataset, run_id, &cfg.measure, &|n| {
        progress.advance(n as u64)
    })?;
    let mut warnings = dataset.setup_warnings.clone();
    warnings.append(&mut m.warnings);
    m.warnings = warnings;
    physics::fit_run(
        m,
        &dataset.setup,
        &cfg.modes,
        &cfg.measure.trace,
        &dataset.run_dir(run_id),
    )
}

/// Measure and fit every run in parallel.
pub fn process_all(
    dataset: &Dataset,
    cfg: &PipelineConfig,
    progress: &dyn Progress,
) -> Vec<RunOutcome> {
    dataset
        .run_ids
        .par_iter()
        .map(|id| match process_run(dataset, id, cfg, progress) {
            Ok(r) => RunOutcome::Ok {
                run: Box::new(r),
                scaled: None,
            },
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
