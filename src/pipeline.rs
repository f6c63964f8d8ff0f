//! `spaghetti run`: a whole campaign from recordings to physics. The stage
//! sequence is written once, in [`run_into`], in the order the data meets
//! the stages:
//!
//! 1. **check**: the output folder is not in the dataset, the dataset opens,
//!    the ROIs lie inside the frames ([`crate::config`], [`crate::recording`]);
//!    only then does the [`Sink`] take hold of where the results go;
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
//!    the critical lengths ([`crate::model`]), while the sink keeps the
//!    runs' own results (they need no model);
//! 7. **provenance**: every input file's size and BLAKE3 hash, beside the
//!    model;
//! 8. the sink keeps the rest.
//!
//! A stage that cannot be made (zeta, the model) is a `problem` of the
//! campaign, and every result before it is kept. A run that fails is an
//! outcome, and the others go on.

use std::time::Instant;

use rayon::prelude::*;

use crate::campaign::friction::{self, FrictionReport};
use crate::campaign::master;
use crate::campaign::scaling::{self, Scales};
use crate::config::{self, ConfigError, PipelineConfig};
use crate::measure::{self, RunError, RunMeasurement};
use crate::model::{self, ModelComparison, ModelSettings};
use crate::physics::{self, NaturalDecision, RunResult};
pub use crate::progress::{Progress, Silent};
use crate::recording::{self, Dataset, InputFile, RecordingError};
use crate::results::{since, SinkError};
pub use crate::results::{Campaign, Counts, Discard, RunOutcome, Sink, StageTimes};

/// Why `spaghetti run` produced nothing, or not everything.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The configuration or the dataset's setup is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The dataset cannot be read.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The sink could not take hold of where the results go, or keep the
    /// campaign's own results (its error).
    #[error(transparent)]
    Sink(SinkError),
}

/// Every stage of `spaghetti run` on `cfg`, the results kept nowhere but
/// in the campaign returned.
pub fn run(cfg: &PipelineConfig, progress: &dyn Progress) -> Result<Campaign, PipelineError> {
    run_into(cfg, progress, &mut Discard)
}

/// Every stage of `spaghetti run` on `cfg`, the results handed to `sink` as
/// they are made. Only a wrong configuration, an unreadable dataset or a
/// sink that cannot keep the campaign's results is an error.
pub fn run_into<S: Sink>(
    cfg: &PipelineConfig,
    progress: &dyn Progress,
    sink: &mut S,
) -> Result<Campaign, PipelineError> {
    let started = Instant::now();
    // 1. Check, then take hold of the destination.
    config::check_out_folder(&cfg.data, &cfg.out)?;
    let dataset = Dataset::open(&cfg.data)?;
    recording::check_rois_on_first_frame(&dataset)?;
    sink.open(cfg).map_err(PipelineError::Sink)?;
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
    if campaign.runs_ok() > 0 {
        // 3 to 5.
        find_peaks(&mut campaign);
        let zeta = fit_friction(&mut campaign, progress);
        scale(&mut campaign, zeta, progress);
    }
    // 6 and 7, the runs' own results kept meanwhile, and the campaign's
    // figures as soon as the model is made, beside the runs' results
    // still to keep: the kappa0 fit is one sequence of simulations, which
    // left a core idle.
    let ((stage, figures), runs) = rayon::join(
        || {
            let stage = model_stage(&campaign, progress);
            let figures = sink.figures(&campaign, stage.model.as_ref());
            (stage, figures)
        },
        || sink.runs(&campaign),
    );
    add_model(&mut campaign, stage);
    // 8.
    progress.start("writing outputs", 0);
    let finished = sink
        .finish(&campaign, runs, figures)
        .map_err(PipelineError::Sink)?;
    campaign.times.outputs_s = finished.seconds;
    // Something was made (the exit status says so): the measured campaign
    // is not lost for one run's file.
    campaign.problems.extend(finished.problem);
    Ok(campaign)
}

/// Stage 3: each run's force peak and buckling (no zeta needed).
fn find_peaks(campaign: &mut Campaign) {
    let extrusion = campaign.dataset.setup.wire.extrusion_length_mm;
    for o in &mut campaign.outcomes {
        if let RunOutcome::Ok { run, scaled } = o {
            *scaled = Some(scaling::peak(run, extrusion));
        }
    }
}

/// Stage 4: zeta (N s/mm^2) from the slow runs, or as given; `None`, with
/// the campaign's problem said, when it cannot be had.
fn fit_friction(campaign: &mut Campaign, progress: &dyn Progress) -> Option<f64> {
    progress.start("friction fit", 0);
    let t = Instant::now();
    let cfg = &campaign.config.friction;
    let b = campaign.dataset.setup.wire.bending_rigidity_n_mm2;
    let friction = match cfg.zeta_pa_s {
        Some(z) => Ok(FrictionReport::given(z, cfg)),
        None => {
            let sim = ModelSettings::from_config(&campaign.config.simulation);
            friction::from_slow_runs(&campaign.scaled_runs(), b, cfg, &sim)
        }
    };
    campaign.times.friction_s = since(t);
    let zeta = match &friction {
        Ok(f) => {
            if f.doubtful {
                campaign.problems.push(format!(
                    "zeta is doubtful ({}): every dimensionless result is doubtful",
                    f.doubt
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
    zeta
}

/// Stage 5: per run its bending length and interval (once zeta (N s/mm^2)
/// is known), and the master curves.
fn scale(campaign: &mut Campaign, zeta: Option<f64>, progress: &dyn Progress) {
    progress.start("master curves", 0);
    let t = Instant::now();
    let b = campaign.dataset.setup.wire.bending_rigidity_n_mm2;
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
}

/// What the model stage adds to a campaign.
#[derive(Debug)]
struct ModelStage {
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

/// Take in what the model stage made.
fn add_model(campaign: &mut Campaign, stage: ModelStage) {
    if let Some(model) = stage.model {
        if model.model.is_none() {
            campaign
                .problems
                .push("the model could not be simulated at [simulation]'s settings".into());
        }
        campaign.model = Some(model);
    }
    campaign.inputs = stage.inputs;
    campaign.times.simulation_s = stage.seconds;
}

/// Measure one run: its frames traced, its log read and synced, the
/// dataset's warnings before its own.
fn measure_run(
    dataset: &Dataset,
    run_id: &str,
    cfg: &PipelineConfig,
    progress: &dyn Progress,
) -> Result<RunMeasurement, RunError> {
    let mut m = measure::measure_run(dataset, run_id, &cfg.measure, &|n| {
        progress.advance(n as u64)
    })?;
    let mut warnings = dataset.setup_warnings.clone();
    warnings.append(&mut m.warnings);
    m.warnings = warnings;
    Ok(m)
}

/// Fit one measured run, the wire leaving the nozzle at `tilt_rad` (per
/// view), its natural arc kept as `decision` says.
fn fit_run(
    m: RunMeasurement,
    dataset: &Dataset,
    cfg: &PipelineConfig,
    (tilt_rad, decision): (&[f64], NaturalDecision),
) -> Result<RunResult, RunError> {
    let run_dir = dataset.run_dir(&m.run_id);
    physics::fit_run(
        m,
        &dataset.setup,
        &cfg.modes,
        &cfg.measure.trace,
        &run_dir,
        tilt_rad,
        decision,
    )
}

/// Measure and fit one run on its own: the nozzle's tilt from it alone.
pub fn process_run(
    dataset: &Dataset,
    run_id: &str,
    cfg: &PipelineConfig,
    progress: &dyn Progress,
) -> Result<RunResult, RunError> {
    let m = measure_run(dataset, run_id, cfg, progress)?;
    let tilt_rad = physics::nozzle_tilt(&[&m], &dataset.setup);
    fit_run(m, dataset, cfg, (&tilt_rad, NaturalDecision::Run))
}

/// Measure every run in parallel, then the nozzle's tilt on all the runs
/// measured (one nozzle, one camera), then fit every run with it; a run
/// whose frames could not say whether its wire keeps its natural arc is
/// fitted again as the campaign's runs together say (one wire).
pub fn process_all(
    dataset: &Dataset,
    cfg: &PipelineConfig,
    progress: &dyn Progress,
) -> Vec<RunOutcome> {
    let measured: Vec<Result<RunMeasurement, RunError>> = dataset
        .run_ids
        .par_iter()
        .map(|id| measure_run(dataset, id, cfg, progress))
        .collect();
    let ok: Vec<&RunMeasurement> = measured.iter().filter_map(|m| m.as_ref().ok()).collect();
    let tilt_rad = physics::nozzle_tilt(&ok, &dataset.setup);
    let outcomes: Vec<RunOutcome> = measured
        .into_par_iter()
        .zip(&dataset.run_ids)
        .map(|(m, id)| {
            match m.and_then(|m| fit_run(m, dataset, cfg, (&tilt_rad, NaturalDecision::Run))) {
                Ok(r) => RunOutcome::Ok {
                    run: Box::new(r),
                    scaled: None,
                },
                Err(e) => RunOutcome::Failed {
                    run_id: id.clone(),
                    message: e.to_string(),
                },
            }
        })
        .collect();
    settle_natural_arcs(outcomes, dataset, cfg, &tilt_rad)
}

/// The runs whose own frames left undecided whether the wire keeps its
/// natural arc, fitted again as the campaign's runs decide together.
fn settle_natural_arcs(
    mut outcomes: Vec<RunOutcome>,
    dataset: &Dataset,
    cfg: &PipelineConfig,
    tilt_rad: &[f64],
) -> Vec<RunOutcome> {
    let margin = |o: &RunOutcome| match o {
        RunOutcome::Ok { run, .. } => run.natural_margin_bic,
        RunOutcome::Failed { .. } => None,
    };
    let decision = NaturalDecision::of_campaign(outcomes.iter().filter_map(margin));
    if decision == NaturalDecision::Run {
        return outcomes;
    }
    outcomes.par_iter_mut().for_each(|o| {
        if !margin(o).is_some_and(NaturalDecision::undecided) {
            return;
        }
        let RunOutcome::Ok { run, .. } = o else {
            return;
        };
        let placeholder = RunResult {
            measurement: run.measurement.clone(),
            frames: Vec::new(),
            nozzle_tilt_rad: Vec::new(),
            natural_margin_bic: None,
        };
        let m = std::mem::replace(run.as_mut(), placeholder).into_measurement();
        let id = m.run_id.clone();
        *o = match fit_run(m, dataset, cfg, (tilt_rad, decision)) {
            Ok(r) => RunOutcome::Ok {
                run: Box::new(r),
                scaled: None,
            },
            Err(e) => RunOutcome::Failed {
                run_id: id,
                message: e.to_string(),
            },
        };
    });
    outcomes
}
