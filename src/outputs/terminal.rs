//! The closing lines `spaghetti run` prints: what a physicist looks for
//! first (zeta and its interval, how many runs buckled and where, how well
//! the runs collapse, what failed and why, where the report is).

use std::path::Path;

use crate::results::{Campaign, RunOutcome};

/// The closing summary of `campaign`, one line per item; `elapsed_s` is the
/// whole run's wall time (s).
pub fn summary_lines(campaign: &Campaign, elapsed_s: f64) -> Vec<String> {
    let counts = campaign.counts();
    let mut lines = vec![format!(
        "{} of {} runs processed in {elapsed_s:.1} s",
        counts.ok,
        counts.ok + counts.failed
    )];
    lines.push(match &campaign.friction {
        Some(Ok(f)) => {
            match &f.fit {
                Some(fit) => format!(
                "zeta = {:.4} Pa s, 95 % interval {:.4} to {:.4} Pa s, from {} frames of runs {}{}",
                f.zeta_pa_s,
                fit.interval_95_pa_s[0],
                fit.interval_95_pa_s[1],
                fit.frames,
                f.runs.join(", "),
                if f.doubtful { format!("; DOUBTFUL: {}", f.doubt) } else { String::new() }
            ),
                None => format!("zeta = {:.4} Pa s, as given in pipeline.toml", f.zeta_pa_s),
            }
        }
        Some(Err(e)) => format!("zeta: not fitted: {e}"),
        None => "zeta: not fitted: no run was measured".into(),
    });
    let runs = campaign.scaled_runs();
    let critical: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.scaled.critical_length_star())
        .collect();
    let buckled = runs.iter().filter(|r| r.scaled.buckles()).count();
    if !runs.is_empty() {
        let spread = match crate::stats::mean_std(&critical) {
            (Some(mean), Some(sd)) if critical.len() > 1 => format!(
                "; critical length {mean:.2} +/- {sd:.2} l (mean +/- sd over {} runs)",
                critical.len()
            ),
            (Some(mean), _) => format!("; critical length {mean:.2} l (one run)"),
            _ => String::new(),
        };
        lines.push(format!(
            "buckled: {buckled} of {} measured runs{spread}",
            runs.len()
        ));
    }
    if let Some(c) = campaign.curves.as_ref().map(|c| &c.collapse) {
        let pair = |before: Option<f64>, after: Option<f64>| match (before, after) {
            (Some(b), Some(a)) => format!("{b:.3} -> {a:.3}"),
            _ => "n/a".into(),
        };
        lines.push(format!(
            "collapse (spread across runs / mean, before -> after scaling): force {}, energy {}",
            pair(c.force_dimensional, c.force_dimensionless),
            pair(c.energy_dimensional, c.energy_dimensionless)
        ));
    }
    lines.extend(warning_lines(&campaign.outcomes));
    for o in &campaign.outcomes {
        if let RunOutcome::Failed { run_id, message } = o {
            lines.push(format!("FAILED {run_id}: {message}"));
        }
    }
    for p in &campaign.problems {
        lines.push(format!("not made: {p}"));
    }
    let report = campaign.config.out.join("report.html");
    if report.is_file() {
        lines.push(format!("report: {}", absolute(&report).display()));
    } else {
        lines.push(format!(
            "outputs: {}",
            absolute(&campaign.config.out).display()
        ));
    }
    lines
}

/// At most this many of a run's warnings on its line; the rest counted
/// (all of them are in summary.csv).
const WARNINGS_SHOWN: usize = 3;

/// The measured runs' warnings: those every measured run shares (the
/// rig's, from setup.toml) once, then a line per run with its own, the
/// count beyond [`WARNINGS_SHOWN`]. A warning does not change the exit
/// status: the run was measured, and summary.csv says what to doubt.
fn warning_lines(outcomes: &[RunOutcome]) -> Vec<String> {
    let measured: Vec<(&str, Vec<String>)> = outcomes
        .iter()
        .filter(|o| matches!(o, RunOutcome::Ok { .. }))
        .map(|o| (o.run_id(), o.warnings()))
        .collect();
    let shared: Vec<String> = match measured.split_first() {
        Some((first, rest)) if !rest.is_empty() => first
            .1
            .iter()
            .filter(|w| rest.iter().all(|r| r.1.contains(w)))
            .cloned()
            .collect(),
        _ => Vec::new(),
    };
    let mut lines: Vec<String> = shared
        .iter()
        .map(|w| format!("warning, every run: {w}"))
        .collect();
    for (id, warnings) in &measured {
        let own: Vec<&String> = warnings.iter().filter(|w| !shared.contains(w)).collect();
        if own.is_empty() {
            continue;
        }
        let shown: Vec<&str> = own
            .iter()
            .take(WARNINGS_SHOWN)
            .map(|w| w.as_str())
            .collect();
        let more = match own.len().saturating_sub(WARNINGS_SHOWN) {
            0 => String::new(),
            n => format!("; and {n} more (summary.csv)"),
        };
        let noun = if own.len() == 1 {
            "warning"
        } else {
            "warnings"
        };
        lines.push(format!(
            "{} {noun} {id}: {}{more}",
            own.len(),
            shown.join("; ")
        ));
    }
    lines
}

/// `path` made absolute against the working folder (as written if that fails).
fn absolute(path: &Path) -> std::path::PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}
