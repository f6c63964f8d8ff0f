//! Writing outputs. [`write`] writes a finished [`Campaign`]: the contract's
//! `friction.json`, `summary.csv` and `runs/<id>/timeseries.csv`, then
//! `master_curves.csv`, the figures ([`figures`], PNG and SVG),
//! `report.html` ([`html`]) and `provenance.json` ([`tables`]). It computes
//! nothing. Every file is written to a temporary file in its own folder and
//! renamed into place, so a reader (or a killed run) never sees a
//! half-written file.

mod figures;
mod html;
pub mod plot;
pub mod tables;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::campaign::friction::FrictionReport;
use crate::pipeline::{since, Campaign, RunOutcome};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Creating, writing or renaming `path` failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// Write `path` atomically: `fill` writes the content into a temporary file
/// beside it, which then replaces `path` in one rename.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let mut tmp = tempfile::Builder::new()
        .prefix(".spaghetti-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(io)?;
    {
        let mut w = std::io::BufWriter::new(tmp.as_file_mut());
        fill(&mut w).map_err(io)?;
        w.flush().map_err(io)?;
    }
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// Write a CSV file atomically: a header, then `rows` of numbers written at
/// full precision (the shortest form that reads back to the same `f64`).
pub fn write_csv<R, I>(path: &Path, header: &[&str], rows: I) -> Result<(), OutputError>
where
    I: IntoIterator<Item = R>,
    R: AsRef<[f64]>,
{
    write_csv_fields(
        path,
        header,
        rows.into_iter().map(|row| {
            row.as_ref()
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
        }),
    )
}

/// Write a CSV file atomically from rows of already formatted fields.
pub fn write_csv_fields<R, I>(path: &Path, header: &[&str], rows: I) -> Result<(), OutputError>
where
    I: IntoIterator<Item = R>,
    R: IntoIterator,
    R::Item: AsRef<[u8]>,
{
    write_atomic(path, |w| {
        let mut writer = csv::Writer::from_writer(w);
        writer.write_record(header)?;
        for row in rows {
            writer.write_record(row)?;
        }
        writer.flush()?;
        Ok(())
    })
}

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

/// Write every output of `campaign` into its out folder: as much as it
/// holds (only `summary.csv` when no run was measured or zeta could not be
/// fitted). Returns the files' stage time (s).
pub fn write(campaign: &Campaign) -> Result<f64, OutputError> {
    let t = Instant::now();
    let out = &campaign.config.out;
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OutputError::Io { path, source }
    };
    // A run that failed this time has no time series, whatever an earlier
    // run into the same folder left there.
    for o in &campaign.outcomes {
        if let RunOutcome::Failed { run_id, .. } = o {
            let stale = out.join("runs").join(run_id).join("timeseries.csv");
            if stale.exists() {
                std::fs::remove_file(&stale).map_err(io(&stale))?;
            }
        }
    }
    let summary = out.join("summary.csv");
    let Some(curves) = &campaign.curves else {
        // No run was measured: the summary says why each failed.
        tables::write_summary(&summary, &campaign.outcomes, "")?;
        return Ok(since(t));
    };
    let runs = campaign.scaled_runs();
    let setup = &campaign.dataset.setup;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let friction: Result<&FrictionReport, String> = match &campaign.friction {
        Some(Ok(f)) => Ok(f),
        Some(Err(e)) => Err(e.to_string()),
        None => Err("no run was measured".into()),
    };
    match &friction {
        Ok(f) => tables::write_json(&out.join("friction.json"), f)?,
        Err(why) => tables::write_json(
            &out.join("friction.json"),
            &tables::NoFriction {
                zeta_pa_s: None,
                error: why,
                how_to_go_on: "give zeta as friction.zeta_pa_s in pipeline.toml (Pa s), or name the runs to fit it from in friction.runs",
            },
        )?,
    }
    let note = campaign.problems.join("; ");
    for p in &runs {
        let dir = out.join("runs").join(p.id());
        tables::timeseries(&dir.join("timeseries.csv"), p)?;
        figures::run_figures(&dir, p, setup)?;
    }
    tables::write_summary(&summary, &campaign.outcomes, &note)?;
    tables::write_master_csv(&out.join("master_curves.csv"), curves)?;
    let figures_dir = out.join("figures");
    let model = campaign.model.as_ref();
    figures::master_figures(
        &figures_dir,
        &runs,
        &curves.all,
        model.and_then(|m| m.model.as_ref()),
        model.and_then(|m| m.fitted.as_ref()),
    )?;
    let simulation = model.and_then(|m| m.model.as_ref());
    if let Some(m) = simulation {
        figures::simulation_figure(&figures_dir.join("simulation"), m)?;
    }
    let outputs_s = since(t);
    html::write_html(
        &out.join("report.html"),
        &html::Page {
            friction,
            runs: &runs,
            outcomes: &campaign.outcomes,
            collapse: &curves.collapse,
            comparison: model.map(|m| &m.comparison),
            problems: &campaign.problems,
            simulation_figure: simulation.is_some(),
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
        problems: &campaign.problems,
        total_s: since(campaign.started),
    };
    tables::write_json(&out.join("provenance.json"), &provenance)?;
    Ok(outputs_s)
}
