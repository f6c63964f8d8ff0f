//! Writing outputs: [`Output`], the [`Sink`] `spaghetti run` hands its
//! results to, writes the contract's `friction.json`, `summary.csv` and
//! `runs/<id>/timeseries.csv`, then `master_curves.csv`, the figures
//! (`figures`, PNG and SVG), `report.html` (`html`) and `provenance.json`
//! ([`tables`]). It computes nothing. Every file is written atomically
//! ([`atomic`]) into an out folder one run holds at a time ([`folder`]).

mod atomic;
mod figures;
mod folder;
pub(crate) mod html;
mod overlay;
pub mod plot;
pub mod tables;
pub mod terminal;

pub use atomic::{
    deferred, write_atomic, write_csv, write_csv_fields, write_csv_fields_to, Deferred, Dest,
    OutputError,
};
pub use folder::{OutFolder, LOCK_FILE, MANIFEST_FILE};

use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::campaign::friction::FrictionReport;
use crate::config::PipelineConfig;
use crate::model::ModelComparison;
use crate::results::{since, Campaign, Finished, Sink, SinkError};

/// A number for a CSV or a table: 9 significant digits, no trailing zeros.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return String::new();
    }
    if x == 0.0 {
        return "0".into();
    }
    let digits = (8 - x.abs().log10().floor() as i64).clamp(0, 15) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// An optional number for a CSV: empty when `None`.
pub fn opt(x: Option<f64>) -> String {
    x.map_or_else(String::new, num)
}

/// A figure's error as an output error.
pub(crate) fn plot_error(path: &Path, e: plot::PlotError) -> OutputError {
    match e {
        plot::PlotError::Output(o) => o,
        other => OutputError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(other.to_string()),
        },
    }
}

/// The [`Sink`] of `spaghetti run`: every output file, the runs' own
/// (time series, figures, overlays: they need zeta but not the model)
/// written while the model is made, the campaign's figures while the runs'
/// files still are, then the campaign's own files and the manifest.
#[derive(Debug, Default)]
pub struct Output {
    /// The out folder once opened, with its files before this run wrote
    /// any (for the manifest).
    held: Option<(OutFolder, std::collections::BTreeMap<PathBuf, u64>)>,
}

/// What [`Output`] drew of the campaign's figures: the time it took (s).
#[derive(Debug)]
pub struct CampaignFigures {
    seconds: f64,
}

/// What [`Output`] wrote of the runs' files: each run's overlay frame (its
/// number and time, s), in run order, and the time it took (s).
#[derive(Debug)]
pub struct RunFilesWritten {
    overlays: Vec<Option<(usize, f64)>>,
    seconds: f64,
}

/// The problem the campaign's files name when a run's file could not be
/// written.
fn run_file_problem(e: &OutputError) -> String {
    format!("{e} (the campaign's own files were written)")
}

impl Output {
    /// An output not yet holding its folder: [`Sink::open`] takes it.
    pub fn new() -> Self {
        Self::default()
    }

    /// An output into `folder`, already held.
    pub fn holding(folder: OutFolder) -> Self {
        let before = folder::identities(folder.path());
        Self {
            held: Some((folder, before)),
        }
    }

    /// Each measured run's files, in parallel.
    fn run_files(&self, campaign: &Campaign) -> Result<RunFilesWritten, OutputError> {
        let t = Instant::now();
        let out = &campaign.config.out;
        let friction = match &campaign.friction {
            Some(Ok(f)) => Some(f),
            _ => None,
        };
        let window_of = |id: &str| {
            let f = friction?;
            let i = f.runs.iter().position(|r| r == id)?;
            f.windows_s.get(i).copied()
        };
        let overlays = if campaign.curves.is_none() {
            Vec::new()
        } else {
            let setup = &campaign.dataset.setup;
            let (drawn, written) = deferred(|d| {
                let dest = Dest::Later(d);
                campaign
                    .scaled_runs()
                    .par_iter()
                    .map(|p| {
                        let dir = out.join("runs").join(p.id());
                        tables::timeseries(dest, &dir.join("timeseries.csv"), p)?;
                        figures::run_figures(dest, &dir, p, setup, window_of(p.id()))?;
                        let path = dir.join("frame_overlay.png");
                        overlay::write_overlay(dest, &path, &campaign.dataset, p)
                            .map_err(|e| plot_error(&dir, e))
                    })
                    .collect::<Result<Vec<_>, OutputError>>()
            });
            written?;
            drawn?
        };
        Ok(RunFilesWritten {
            overlays,
            seconds: since(t),
        })
    }

    /// The campaign's figures (master curves, friction fit, critical
    /// lengths, simulation), in parallel, with `model` the model stage's
    /// comparison (not yet in `campaign` when drawn beside [`Sink::runs`]).
    /// Nothing to draw without master curves.
    fn campaign_figures(
        &self,
        campaign: &Campaign,
        model: Option<&ModelComparison>,
    ) -> Result<CampaignFigures, OutputError> {
        let t = Instant::now();
        let Some(curves) = &campaign.curves else {
            return Ok(CampaignFigures { seconds: 0.0 });
        };
        let runs = campaign.scaled_runs();
        let friction = match &campaign.friction {
            Some(Ok(f)) => Some(f),
            _ => None,
        };
        // Every file is its own, so the bytes do not depend on the order.
        let figures_dir = campaign.config.out.join("figures");
        let simulation = model.and_then(|m| m.model.as_ref());
        type Job<'j> = Box<dyn Fn(Dest) -> Result<(), OutputError> + Sync + 'j>;
        let jobs: Vec<Job> = vec![
            Box::new(|dest| {
                figures::master_figures(
                    dest,
                    &figures_dir,
                    &runs,
                    &curves.all,
                    simulation,
                    model.and_then(|m| m.fitted.as_ref()),
                )
            }),
            Box::new(|dest| match friction {
                Some(f) if f.fit.is_some() => {
                    figures::friction_figure(dest, &figures_dir.join("friction_fit"), &runs, f)
                }
                _ => Ok(()),
            }),
            Box::new(|dest| {
                figures::critical_length_figure(
                    dest,
                    &figures_dir.join("critical_length"),
                    &runs,
                    model.and_then(|m| m.comparison.model_critical_length_star),
                )
            }),
            Box::new(|dest| match simulation {
                Some(m) => figures::simulation_figure(dest, &figures_dir.join("simulation"), m),
                None => Ok(()),
            }),
        ];
        let (drawn, written) = deferred(|d| {
            let dest = Dest::Later(d);
            jobs.par_iter().try_for_each(|job| job(dest))
        });
        written?;
        drawn?;
        Ok(CampaignFigures { seconds: since(t) })
    }

    /// The campaign's files (with `runs` and `figures`, what
    /// [`Sink::runs`] and [`Sink::figures`] gave), then the manifest.
    /// Returns the outputs' time (s: every step's, not the model's beside
    /// them) and why a run's file could not be written, if one could not:
    /// the campaign's files are still written, naming it among their
    /// problems. An error: a campaign's file could not be written.
    fn finish_files(
        &mut self,
        campaign: &Campaign,
        runs: Result<RunFilesWritten, OutputError>,
        figures: Result<CampaignFigures, OutputError>,
    ) -> Result<(f64, Option<OutputError>), OutputError> {
        let (written, failed) = match runs {
            Ok(w) => (w, None),
            Err(e) => {
                let none = RunFilesWritten {
                    overlays: vec![None; campaign.scaled_runs().len()],
                    seconds: 0.0,
                };
                (none, Some(e))
            }
        };
        let problem = failed.as_ref().map(run_file_problem);
        let seconds = write_campaign_files(campaign, written, figures, problem)?;
        if let Some((folder, before)) = &self.held {
            folder::replace_manifest(folder.path(), before)?;
        }
        Ok((seconds, failed))
    }
}

impl Sink for Output {
    type Runs = Result<RunFilesWritten, OutputError>;
    type Figures = Result<CampaignFigures, OutputError>;

    /// Create the out folder and take its lock: a second run into it is
    /// refused at once, not after its measuring.
    fn open(&mut self, config: &PipelineConfig) -> Result<(), SinkError> {
        *self = Self::holding(OutFolder::lock(&config.out)?);
        Ok(())
    }

    fn runs(&self, campaign: &Campaign) -> Self::Runs {
        self.run_files(campaign)
    }

    fn figures(&self, campaign: &Campaign, model: Option<&ModelComparison>) -> Self::Figures {
        self.campaign_figures(campaign, model)
    }

    fn finish(
        &mut self,
        campaign: &Campaign,
        runs: Self::Runs,
        figures: Self::Figures,
    ) -> Result<Finished, SinkError> {
        let (seconds, failed) = self.finish_files(campaign, runs, figures)?;
        Ok(Finished {
            seconds,
            problem: failed.as_ref().map(run_file_problem),
        })
    }
}

/// The campaign's own files of [`write`], the runs' (`written`) done, with
/// `problem` among the campaign's. Returns the time of both (s).
fn write_campaign_files(
    campaign: &Campaign,
    written: RunFilesWritten,
    figures: Result<CampaignFigures, OutputError>,
    problem: Option<String>,
) -> Result<f64, OutputError> {
    let problems: Vec<String> = campaign.problems.iter().cloned().chain(problem).collect();
    let t = Instant::now();
    let overlays = written.overlays;
    let out = &campaign.config.out;
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OutputError::Io { path, source }
    };
    let summary = out.join("summary.csv");
    let Some(curves) = &campaign.curves else {
        // No run was measured: the summary says why each failed.
        tables::write_summary(Dest::Now, &summary, &campaign.outcomes, "")?;
        return Ok(written.seconds + since(t));
    };
    let runs = campaign.scaled_runs();
    let setup = &campaign.dataset.setup;
    std::fs::create_dir_all(out).map_err(io(out))?;
    // The campaign's files through I/O threads, their fsyncs together (one
    // after the other, they were a few ms each at the end of the run).
    let (made, files) = deferred(|d| -> Result<f64, OutputError> {
        let dest = Dest::Later(d);
        let friction: Result<&FrictionReport, String> = match &campaign.friction {
            Some(Ok(f)) => Ok(f),
            Some(Err(e)) => Err(e.to_string()),
            None => Err("no run was measured".into()),
        };
        match &friction {
            Ok(f) => tables::write_json(dest, &out.join("friction.json"), f)?,
            Err(why) => tables::write_json(
                dest,
                &out.join("friction.json"),
                &tables::NoFriction {
                    zeta_pa_s: None,
                    error: why,
                    how_to_go_on: "give zeta as friction.zeta_pa_s in pipeline.toml (Pa s), or name the runs to fit it from in friction.runs",
                },
            )?,
        }
        let note = problems.join("; ");
        let figures_s = figures?.seconds;
        let model = campaign.model.as_ref();
        let simulation = model.and_then(|m| m.model.as_ref());
        tables::write_summary(dest, &summary, &campaign.outcomes, &note)?;
        tables::write_master_csv(dest, &out.join("master_curves.csv"), curves)?;
        let outputs_s = written.seconds + figures_s + since(t);
        let friction_figure = friction.as_ref().is_ok_and(|f| f.fit.is_some());
        html::write_html(
            dest,
            &out.join("report.html"),
            &html::Page {
                friction,
                runs: &runs,
                outcomes: &campaign.outcomes,
                collapse: &curves.collapse,
                comparison: model.map(|m| &m.comparison),
                problems: &problems,
                simulation_figure: simulation.is_some(),
                friction_figure,
                overlays: &overlays,
                setup,
                config: &campaign.config,
            },
        )?;
        let mut stage_times_s = campaign.times.clone();
        stage_times_s.outputs_s = outputs_s;
        let provenance = tables::Provenance {
            crate_version: env!("CARGO_PKG_VERSION"),
            config: &campaign.config,
            inputs: &campaign.inputs,
            stage_times_s,
            collapse: &curves.collapse,
            comparison: model.map(|m| &m.comparison),
            problems: &problems,
            total_s: since(campaign.started),
        };
        tables::write_json(dest, &out.join("provenance.json"), &provenance)?;
        Ok(outputs_s)
    });
    let outputs_s = made?;
    files?;
    Ok(outputs_s)
}
