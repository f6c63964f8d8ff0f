//! What `spaghetti run` makes of a campaign: the types the driver
//! ([`crate::pipeline`]) fills stage by stage and a [`Sink`] (the writer of
//! [`crate::outputs`]) reads. Neither of the two knows the other: both know
//! these.

use std::time::Instant;

use serde::Serialize;

use crate::campaign::friction::{FrictionError, FrictionReport};
use crate::campaign::master::MasterCurves;
use crate::campaign::scaling::{Scaled, ScaledRun, SpeedSource};
use crate::config::PipelineConfig;
use crate::model::ModelComparison;
use crate::physics::RunResult;
use crate::recording::{Dataset, InputFile};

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

    /// What is odd but usable about a measured run, in words, as
    /// summary.csv's `message` gives them (empty for a failed run, whose
    /// message is why it failed).
    pub fn warnings(&self) -> Vec<String> {
        let RunOutcome::Ok { run, scaled } = self else {
            return Vec::new();
        };
        let mut warnings = run.measurement.warnings.clone();
        let s = scaled.as_ref();
        if s.is_some_and(|s| s.speed_source == SpeedSource::Nominal) {
            warnings.push("the speed could not be measured: the nominal speed is used".into());
        }
        warnings.extend(s.and_then(|s| s.undecided.clone()));
        warnings.extend(s.and_then(|s| s.note.clone()));
        warnings
    }
}

/// Everything `spaghetti run` found.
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

/// Why a [`Sink`] could not take the results (its own error, boxed: the
/// driver only passes it on).
pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// What a [`Sink`] did once the campaign was finished.
#[derive(Debug, Clone, Default)]
pub struct Finished {
    /// Its wall time (s): every step's, not the model's beside them.
    pub seconds: f64,
    /// A result it could not keep while keeping the others (a run's file
    /// that could not be written): one of the campaign's problems.
    pub problem: Option<String>,
}

/// Where the driver hands a campaign's results as they are made, so that
/// what needs no model (the runs' own files) is written while the model is
/// made. The driver calls, in order: [`open`](Sink::open) once every check
/// passed, before any work; [`runs`](Sink::runs) and, beside it,
/// [`figures`](Sink::figures) once the model is made; then
/// [`finish`](Sink::finish) with the finished campaign.
pub trait Sink: Sync {
    /// What [`Sink::runs`] gives [`Sink::finish`].
    type Runs: Send;
    /// What [`Sink::figures`] gives [`Sink::finish`].
    type Figures: Send;
    /// Take hold of where the results go (the out folder), the
    /// configuration and the dataset checked.
    fn open(&mut self, config: &PipelineConfig) -> Result<(), SinkError>;
    /// The runs' own results, the campaign scaled but not yet modelled.
    fn runs(&self, campaign: &Campaign) -> Self::Runs;
    /// The campaign's results that need the model (`model`, not yet in
    /// `campaign`).
    fn figures(&self, campaign: &Campaign, model: Option<&ModelComparison>) -> Self::Figures;
    /// The rest, from the finished campaign. An error: the campaign's own
    /// results could not be kept.
    fn finish(
        &mut self,
        campaign: &Campaign,
        runs: Self::Runs,
        figures: Self::Figures,
    ) -> Result<Finished, SinkError>;
}

/// A [`Sink`] that keeps nothing: the campaign alone (tests, benchmarks).
pub struct Discard;

impl Sink for Discard {
    type Runs = ();
    type Figures = ();
    fn open(&mut self, _: &PipelineConfig) -> Result<(), SinkError> {
        Ok(())
    }
    fn runs(&self, _: &Campaign) {}
    fn figures(&self, _: &Campaign, _: Option<&ModelComparison>) {}
    fn finish(&mut self, _: &Campaign, _: (), _: ()) -> Result<Finished, SinkError> {
        Ok(Finished::default())
    }
}

/// Time since `start` (s).
pub fn since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64()
}
