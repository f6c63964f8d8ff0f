//! The tables of `spaghetti run`: the contract's `summary.csv` and
//! `runs/<id>/timeseries.csv`, and `master_curves.csv`, `friction.json`,
//! `provenance.json`. Numbers are written with 9 significant digits.

use std::path::Path;

use serde::Serialize;

use super::{num, opt, OutputError};
use crate::campaign::master::{Collapse, MasterCurves, CURVE_NAMES};
use crate::campaign::scaling::{ScaledRun, SpeedSource};
use crate::config::PipelineConfig;
use crate::model::Comparison;
use crate::pipeline::{RunOutcome, StageTimes};
use crate::recording::InputFile;

/// The contract's header of `timeseries.csv`, then ours.
pub const TIMESERIES_HEADER: [&str; 15] = [
    "frame",
    "time_s",
    "length_mm",
    "force_n",
    "energy_n_mm",
    "energy_paper_n_mm",
    "time_star",
    "length_star",
    "force_star",
    "energy_star",
    "energy_paper_star",
    "modes_front",
    "modes_mirror",
    "base_curvature_per_mm",
    "flag",
];

/// The header of `summary.csv`: the contract's columns first.
pub const SUMMARY_HEADER: [&str; 17] = [
    "run_id",
    "status",
    "message",
    "speed_mm_s",
    "bending_length_mm",
    "sync_offset_s",
    "critical_length_star",
    "peak_force_star",
    "nominal_speed_mm_s",
    "repeat",
    "speed_source",
    "stop_time_s",
    "peak_time_s",
    "peak_force_n",
    "critical_length_mm",
    "frames",
    "frames_with_energy",
];

/// `runs/<id>/timeseries.csv`: one row per frame from time zero to the stop.
pub(super) fn timeseries(path: &Path, p: &ScaledRun) -> Result<(), OutputError> {
    let s = p.scaled;
    let rows = p.run.frames.iter().map(|f| {
        let m = &f.measurement;
        let e = f.energies;
        let mode = |i: usize| {
            f.modes_used
                .get(i)
                .copied()
                .flatten()
                .map_or_else(String::new, |n| n.to_string())
        };
        vec![
            m.index.to_string(),
            num(m.time_s),
            opt(m.length_mm),
            opt(m.force_n),
            opt(e.map(|e| e.energy_n_mm)),
            opt(e.map(|e| e.energy_paper_n_mm)),
            num(m.time_s / s.time_scale_s),
            opt(m.length_mm.map(|l| l / s.bending_length_mm)),
            opt(m.force_n.map(|x| x / s.force_scale_n)),
            opt(e.map(|e| e.energy_n_mm / s.energy_scale_n_mm)),
            opt(e.map(|e| e.energy_paper_n_mm / s.energy_scale_n_mm)),
            mode(0),
            mode(1),
            opt(e.map(|e| e.base_curvature_per_mm)),
            f.flag_text(),
        ]
    });
    super::write_csv_fields(path, &TIMESERIES_HEADER, rows)
}

/// A JSON file, pretty-printed.
pub(super) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    super::write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        writeln!(w)
    })
}

/// `summary.csv`: one row per run; a measured run that could not be scaled
/// (zeta unknown: `why`) is written as failed.
pub(super) fn write_summary(
    path: &Path,
    outcomes: &[RunOutcome],
    why: &str,
) -> Result<(), OutputError> {
    let rows = outcomes.iter().map(|o| match o {
        RunOutcome::Failed { run_id, message } => {
            let mut row = vec![run_id.clone(), "failed".into(), message.clone()];
            row.resize(SUMMARY_HEADER.len(), String::new());
            row
        }
        RunOutcome::Ok { run, scaled: None } => {
            let mut row = vec![
                run.measurement.run_id.clone(),
                "failed".into(),
                format!("not scaled: {why}"),
            ];
            row.resize(SUMMARY_HEADER.len(), String::new());
            row
        }
        RunOutcome::Ok {
            run,
            scaled: Some(s),
        } => {
            let m = &run.measurement;
            let mut warnings = m.warnings.clone();
            if s.speed_source == SpeedSource::Nominal {
                warnings.push("the speed could not be measured: the nominal speed is used".into());
            }
            vec![
                m.run_id.clone(),
                "ok".into(),
                warnings.join("; "),
                num(s.speed_mm_s),
                num(s.bending_length_mm),
                num(m.sync_offset_s),
                opt(s.critical_length_star()),
                num(s.peak_force_n / s.force_scale_n),
                num(m.nominal_speed_mm_s),
                m.repeat.to_string(),
                s.speed_source.name().into(),
                num(m.stop_time_s),
                num(s.peak_time_s),
                num(s.peak_force_n),
                opt(s.buckles.then_some(s.peak_length_mm).flatten()),
                run.frames.len().to_string(),
                run.frames
                    .iter()
                    .filter(|f| f.energies.is_some())
                    .count()
                    .to_string(),
            ]
        }
    });
    super::write_csv_fields(path, &SUMMARY_HEADER, rows)
}

/// `master_curves.csv`: `curve,x,mean,std,runs`, the mean and spread
/// across all runs (dimensional: x in s, force in N, energy in N mm;
/// dimensionless: `_star`), then across the repeats at each speed.
pub(super) fn write_master_csv(path: &Path, curves: &MasterCurves) -> Result<(), OutputError> {
    let all = curves
        .all
        .iter()
        .zip(CURVE_NAMES.map(String::from))
        .chain(curves.per_speed.iter().map(|(n, m)| (m, n.clone())));
    let rows = all.flat_map(|(m, name)| {
        (0..m.grid.len()).map(move |i| {
            vec![
                name.clone(),
                num(m.grid[i]),
                num(m.mean[i]),
                num(m.std[i]),
                m.count[i].to_string(),
            ]
        })
    });
    super::write_csv_fields(path, &["curve", "x", "mean", "std", "runs"], rows)
}

/// `provenance.json`: what produced these outputs.
#[derive(Serialize)]
pub(super) struct Provenance<'a> {
    /// This crate's version.
    pub crate_version: &'static str,
    /// The settings, every key.
    pub config: &'a PipelineConfig,
    /// Every input file with its size and SHA-256.
    pub inputs: &'a [InputFile],
    /// Wall time per stage (s).
    pub stage_times_s: StageTimes,
    /// Collapse numbers.
    pub collapse: &'a Collapse,
    /// The model against the campaign.
    pub comparison: &'a Comparison,
    /// Wall time of the whole run (s).
    pub total_s: f64,
}
