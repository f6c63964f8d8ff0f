//! The tables of `spaghetti run`: the contract's `summary.csv` and
//! `runs/<id>/timeseries.csv`, and `master_curves.csv`, `friction.json`,
//! `provenance.json`. Numbers are written with 9 significant digits.

use std::path::Path;

use serde::Serialize;

use super::{num, opt, Dest, OutputError};
use crate::campaign::master::{Collapse, MasterCurves, CURVE_NAMES};
use crate::campaign::scaling::{Scaled, ScaledRun, Scales};
use crate::config::PipelineConfig;
use crate::model::Comparison;
use crate::recording::InputFile;
use crate::results::{RunOutcome, StageTimes};

/// The contract's header of `timeseries.csv`, then ours.
pub const TIMESERIES_HEADER: [&str; 16] = [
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
    "energy_se_n_mm",
    "flag",
];

/// The header of `summary.csv`: the contract's columns first.
pub const SUMMARY_HEADER: [&str; 24] = [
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
    "peak_drop",
    "bending_length_lo_mm",
    "bending_length_hi_mm",
    "critical_length_star_lo",
    "critical_length_star_hi",
    "peak_force_star_lo",
    "peak_force_star_hi",
];

/// `runs/<id>/timeseries.csv`: one row per frame from time zero to the
/// stop; the dimensionless columns are empty while zeta is unknown.
pub(super) fn timeseries(dest: Dest, path: &Path, p: &ScaledRun) -> Result<(), OutputError> {
    let s = p.scaled.scales;
    let star =
        |x: Option<f64>, scale: fn(&Scales) -> f64| opt(x.zip(s).map(|(x, s)| x / scale(&s)));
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
            star(Some(m.time_s), |s| s.time_scale_s),
            star(m.length_mm, |s| s.bending_length_mm),
            star(m.force_n, |s| s.force_scale_n),
            star(e.map(|e| e.energy_n_mm), |s| s.energy_scale_n_mm),
            star(e.map(|e| e.energy_paper_n_mm), |s| s.energy_scale_n_mm),
            mode(0),
            mode(1),
            opt(e.map(|e| e.base_curvature_per_mm)),
            opt(e.map(|e| e.energy_se_n_mm).filter(|x| x.is_finite())),
            f.flag_text(),
        ]
    });
    super::write_csv_fields_to(dest, path, &TIMESERIES_HEADER, rows)
}

/// A JSON file, pretty-printed.
pub(super) fn write_json<T: Serialize>(
    dest: Dest,
    path: &Path,
    value: &T,
) -> Result<(), OutputError> {
    dest.write(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        writeln!(w)
    })
}

/// `summary.csv`: one row per run. A measured run keeps its dimensional
/// columns whatever else failed; its dimensionless ones are empty while
/// zeta is unknown, and `campaign_note` (why) joins its message.
pub(super) fn write_summary(
    dest: Dest,
    path: &Path,
    outcomes: &[RunOutcome],
    campaign_note: &str,
) -> Result<(), OutputError> {
    let rows = outcomes.iter().map(|o| match o {
        RunOutcome::Failed { run_id, message } => {
            let mut row = vec![run_id.clone(), "failed".into(), message.clone()];
            row.resize(SUMMARY_HEADER.len(), String::new());
            row
        }
        RunOutcome::Ok { run, scaled } => {
            let m = &run.measurement;
            let mut warnings = o.warnings();
            let s = scaled.as_ref();
            if s.is_none_or(|s| s.scales.is_none()) && !campaign_note.is_empty() {
                warnings.push(campaign_note.to_string());
            }
            let peak = s.and_then(|s| s.peak);
            vec![
                m.run_id.clone(),
                "ok".into(),
                warnings.join("; "),
                opt(s.map(|s| s.speed_mm_s)),
                opt(s.and_then(|s| Some(s.scales?.bending_length_mm))),
                num(m.sync_offset_s),
                opt(s.and_then(Scaled::critical_length_star)),
                opt(s.and_then(Scaled::peak_force_star)),
                num(m.nominal_speed_mm_s),
                m.repeat.to_string(),
                s.map_or("", |s| s.speed_source.name()).into(),
                num(m.stop_time_s),
                opt(peak.map(|p| p.time_s)),
                opt(peak.map(|p| p.force_n)),
                opt(s.and_then(Scaled::critical_length_mm)),
                run.frames.len().to_string(),
                run.frames
                    .iter()
                    .filter(|f| f.energies.is_some())
                    .count()
                    .to_string(),
                opt(peak.map(|p| p.drop)),
                opt(s.and_then(|s| Some(s.scales?.bending_length_interval_mm[0]))),
                opt(s.and_then(|s| Some(s.scales?.bending_length_interval_mm[1]))),
                opt(s.and_then(|s| Some(s.critical_length_star_interval()?[0]))),
                opt(s.and_then(|s| Some(s.critical_length_star_interval()?[1]))),
                opt(s.and_then(|s| Some(s.peak_force_star_interval()?[0]))),
                opt(s.and_then(|s| Some(s.peak_force_star_interval()?[1]))),
            ]
        }
    });
    super::write_csv_fields_to(dest, path, &SUMMARY_HEADER, rows)
}

/// `master_curves.csv`: `curve,x,mean,std,runs`, the mean and spread
/// across all runs (dimensional: x in s, force in N, energy in N mm;
/// dimensionless: `_star`), then across the repeats at each speed.
pub(super) fn write_master_csv(
    dest: Dest,
    path: &Path,
    curves: &MasterCurves,
) -> Result<(), OutputError> {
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
    super::write_csv_fields_to(dest, path, &["curve", "x", "mean", "std", "runs"], rows)
}

/// `provenance.json`: what produced these outputs.
#[derive(Serialize)]
pub(super) struct Provenance<'a> {
    /// This crate's version.
    pub crate_version: &'static str,
    /// The settings, every key.
    pub config: &'a PipelineConfig,
    /// Every input file with its size and BLAKE3 hash.
    pub inputs: &'a [InputFile],
    /// Wall time per stage (s).
    pub stage_times_s: StageTimes,
    /// Collapse numbers.
    pub collapse: &'a Collapse,
    /// The model against the campaign, once zeta is known.
    pub comparison: Option<&'a Comparison>,
    /// Campaign-level results that could not be made, and why.
    pub problems: &'a [String],
    /// Wall time of the whole run (s).
    pub total_s: f64,
}

/// `friction.json` when zeta could not be had.
#[derive(Serialize)]
pub(super) struct NoFriction<'a> {
    /// Always `null`: no zeta.
    pub zeta_pa_s: Option<f64>,
    /// Why.
    pub error: &'a str,
    /// What to do about it.
    pub how_to_go_on: &'a str,
}

/// The header of `spaghetti simulate`'s CSV.
pub const SIMULATION_HEADER: [&str; 6] = [
    "time_star",
    "force_star",
    "energy_star",
    "base_curvature_star",
    "tip_x_star",
    "tip_y_star",
];

/// `spaghetti simulate`'s CSV: a row per record, [`SIMULATION_HEADER`].
pub fn write_simulation(
    path: &Path,
    records: &[crate::simulate::StepRecord],
) -> Result<(), OutputError> {
    super::write_csv(
        path,
        &SIMULATION_HEADER,
        records.iter().map(|r| {
            [
                r.time,
                r.force,
                r.energy,
                r.base_curvature,
                r.tip_x,
                r.tip_y,
            ]
        }),
    )
}

/// `spaghetti simulate --shapes`: the centreline at every step, rows of
/// `time_star,s_star,x_star,y_star,kappa_star`.
pub fn write_shapes(path: &Path, rows: &[[f64; 5]]) -> Result<(), OutputError> {
    super::write_csv(
        path,
        &["time_star", "s_star", "x_star", "y_star", "kappa_star"],
        rows,
    )
}
