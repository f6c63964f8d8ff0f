//! A study's files: `study.csv` (a row per campaign), `master_curves.csv`
//! (every campaign's dimensionless curves on one t* grid),
//! `critical_length_model.csv`, the figures and `report.html`, each
//! written atomically into a folder held by its lock; and the terminal's
//! closing lines.

use std::path::Path;

use super::{figures, on_grid, Study, STAR_CURVES};
use crate::campaign::master::Collapse;
use crate::outputs::html::{escape, utc_now};
use crate::outputs::{
    num, opt, plot_error, write_atomic, write_csv_fields, OutFolder, OutputError,
};

/// `study.csv`'s header.
pub const STUDY_HEADER: [&str; 13] = [
    "campaign",
    "data",
    "zeta_pa_s",
    "zeta_lo_pa_s",
    "zeta_hi_pa_s",
    "bending_rigidity_n_mm2",
    "runs",
    "buckled",
    "critical_length_star_mean",
    "critical_length_star_sd",
    "fitted_kappa0",
    "fitted_kappa0_lo",
    "fitted_kappa0_hi",
];

/// Write every file of `study` into `out`; the first that fails stops the
/// rest (what was written stays whole).
pub fn write(study: &Study, out: &Path) -> Result<(), OutputError> {
    let folder = OutFolder::lock(out)?;
    let out = folder.path();
    write_csv_fields(
        &out.join("study.csv"),
        &STUDY_HEADER,
        study
            .campaigns
            .iter()
            .zip(&study.kappa0_intervals)
            .map(|(c, &[klo, khi])| {
                let (mean, sd) = c.critical_length_star();
                let [zlo, zhi] = c
                    .zeta_interval_pa_s
                    .map_or([None, None], |[a, b]| [Some(a), Some(b)]);
                vec![
                    c.name.clone(),
                    c.data.clone(),
                    num(c.zeta_pa_s),
                    opt(zlo),
                    opt(zhi),
                    num(c.bending_rigidity_n_mm2),
                    c.runs.to_string(),
                    c.critical_lengths_star.len().to_string(),
                    opt(mean),
                    opt(sd),
                    opt(c.fitted_kappa0),
                    opt(klo),
                    opt(khi),
                ]
            }),
    )?;
    let mut rows = Vec::new();
    for c in &study.campaigns {
        for name in STAR_CURVES {
            for (x, mean, std, runs) in on_grid(c, name, &study.grid) {
                rows.push(vec![
                    c.name.clone(),
                    name.to_string(),
                    num(x),
                    num(mean),
                    num(std),
                    runs.to_string(),
                ]);
            }
        }
    }
    write_csv_fields(
        &out.join("master_curves.csv"),
        &["campaign", "curve", "x", "mean", "std", "runs"],
        rows,
    )?;
    write_csv_fields(
        &out.join("critical_length_model.csv"),
        &["kappa0", "critical_length_star"],
        study
            .model_curve
            .iter()
            .map(|&(k, lc)| vec![num(k), opt(lc)]),
    )?;
    let fig_dir = out.join("figures");
    figures::write(study, &fig_dir).map_err(|e| plot_error(&fig_dir, e))?;
    let html = report(study);
    write_atomic(&out.join("report.html"), |w| w.write_all(html.as_bytes()))
}

/// `x` at 3 significant digits (or a dash).
fn sig(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.3}"))
}

/// `x` in scientific notation at 3 digits (or a dash).
fn sci(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.2e}"))
}

/// The collapse in words: dimensional -> dimensionless, for force and energy.
fn collapse_line(c: &Collapse) -> String {
    format!(
        "collapse across campaigns (RMS spread over RMS mean of their mean curves, against time in s -> against t*): \
         force {} -> {}, energy {} -> {}",
        sig(c.force_dimensional),
        sig(c.force_dimensionless),
        sig(c.energy_dimensional),
        sig(c.energy_dimensionless)
    )
}

/// A campaign's place against the model, in words.
fn against_model(study: &Study, i: usize) -> String {
    let c = &study.campaigns[i];
    let (mean, sd) = c.critical_length_star();
    let Some(mean) = mean else {
        return "no run buckled: not on the model's curve".into();
    };
    let mut s = format!(
        "L_cr {mean:.3} +/- {} l (sd {}, {} runs)",
        sig(c.critical_length_star_uncertainty()),
        sig(sd),
        c.critical_lengths_star.len()
    );
    match c.fitted_kappa0 {
        Some(k) => {
            let [lo, hi] = study.kappa0_intervals[i];
            s.push_str(&format!(
                ", kappa0 {} /l [{}, {}]",
                sci(Some(k)),
                sci(lo),
                sci(hi)
            ));
        }
        None => s.push_str(", no kappa0 of the model buckles there"),
    }
    if let Some(rms) = study.models[i]
        .as_ref()
        .and_then(|m| super::force_against_model(c, m))
    {
        s.push_str(&format!(", force* {rms:.2} B/l^2 RMS from the model"));
    }
    s
}

/// The terminal's closing lines (stdout).
pub fn summary_lines(study: &Study, out: &Path) -> Vec<String> {
    let mut lines = vec![format!(
        "study of {} campaigns{}",
        study.campaigns.len(),
        if study.skipped.is_empty() {
            String::new()
        } else {
            format!(" ({} folders skipped)", study.skipped.len())
        }
    )];
    for (i, c) in study.campaigns.iter().enumerate() {
        let z = match c.zeta_interval_pa_s {
            Some([lo, hi]) => format!("zeta {:.4} Pa s [{lo:.4}, {hi:.4}]", c.zeta_pa_s),
            None => format!("zeta {:.4} Pa s (given)", c.zeta_pa_s),
        };
        lines.push(format!(
            "  {} {}: {z}, B {:.4} N mm^2, {} runs: {}",
            i + 1,
            c.name,
            c.bending_rigidity_n_mm2,
            c.runs,
            against_model(study, i)
        ));
    }
    lines.push(collapse_line(&study.collapse));
    for s in &study.skipped {
        lines.push(format!("skipped: {s}"));
    }
    for w in &study.warnings {
        lines.push(format!("warning: {w}"));
    }
    lines.push(format!("report: {}", out.join("report.html").display()));
    lines
}

/// `report.html`: the table, the collapse and the figures.
fn report(study: &Study) -> String {
    let mut h = String::from(
        "<!doctype html><meta charset=\"utf-8\"><title>spaghetti study</title>\n<style>body{font-family:sans-serif;max-width:1250px;margin:auto}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}img{max-width:100%}.problem{background:#fdd;padding:6px;border:1px solid #c00}.stamp{color:#555}</style>\n<h1>Study across campaigns</h1>\n",
    );
    h.push_str(&format!(
        "<p class=\"stamp\">spaghetti {} &middot; written {}</p>\n",
        env!("CARGO_PKG_VERSION"),
        utc_now()
    ));
    for s in &study.skipped {
        h.push_str(&format!(
            "<p class=\"problem\"><b>Skipped:</b> {}</p>\n",
            escape(s)
        ));
    }
    for w in &study.warnings {
        h.push_str(&format!(
            "<p class=\"problem\"><b>Warning:</b> {}</p>\n",
            escape(w)
        ));
    }
    h.push_str("<h2>Campaigns</h2>\n<table><tr><th>#</th><th>campaign</th><th>data</th><th>zeta (Pa s) [95 %]</th><th>B (N mm<sup>2</sup>)</th><th>runs</th><th>buckled</th><th>L<sub>cr</sub>/l mean (sd)</th><th>fitted kappa0 (1/l) [at L<sub>cr</sub> &plusmn; its uncertainty]</th></tr>\n");
    for (i, (c, &[klo, khi])) in study
        .campaigns
        .iter()
        .zip(&study.kappa0_intervals)
        .enumerate()
    {
        let (mean, sd) = c.critical_length_star();
        let z = c
            .zeta_interval_pa_s
            .map_or(String::new(), |[a, b]| format!(" [{a:.4}, {b:.4}]"));
        h.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td><code>{}</code></td><td>{:.4}{z}</td><td>{:.4}</td><td>{}</td><td>{}</td><td>{} ({})</td><td>{} [{}, {}]</td></tr>\n",
            i + 1,
            escape(&c.name),
            escape(&c.data),
            c.zeta_pa_s,
            c.bending_rigidity_n_mm2,
            c.runs,
            c.critical_lengths_star.len(),
            sig(mean),
            sig(sd),
            sci(c.fitted_kappa0),
            sci(klo),
            sci(khi),
        ));
    }
    h.push_str("</table>\n");
    h.push_str(&format!(
        "<p>{}.</p>\n<ul>\n",
        escape(&collapse_line(&study.collapse))
    ));
    for (i, c) in study.campaigns.iter().enumerate() {
        h.push_str(&format!(
            "<li>{}: {}</li>\n",
            escape(&c.name),
            escape(&against_model(study, i))
        ));
    }
    let m = &study.settings;
    h.push_str(&format!(
        "</ul>\n<p>The model: zeta_perp / zeta_par = {}, {} nodes per bending length ({:?}), {}; kappa0 at 1e-6 to 1 /l, {} points (critical_length_model.csv).</p>\n",
        m.drag_ratio,
        m.resolution,
        m.space,
        m.tol.map_or(format!("fixed steps of {} l/U", m.dt), |t| format!("adaptive steps to a local error of {t:e}")),
        study.model_curve.len()
    ));
    h.push_str("<h2>Figures</h2>\n");
    let captions = [
        "Every campaign's mean force* against t* (thick) and the model at the campaign's fitted kappa0 (thin, the same colour).",
        "Every campaign's mean energy* against t* (thick) and the model at its fitted kappa0 (thin).",
        "L<sub>cr</sub>/l against kappa0: the model's curve (black, critical_length_model.csv) and each campaign at its fitted kappa0, with the uncertainty of its mean critical length up and down (one sigma: the runs' scatter over their number and the runs' own measurement uncertainty, which they share, in quadrature) and the kappa0 it spans across.",
        "zeta per campaign (numbered as in the table) with its 95 % interval.",
    ];
    for (stem, caption) in figures::STEMS.iter().zip(captions) {
        h.push_str(&format!(
            "<figure><img src=\"figures/{stem}.png\" alt=\"{stem}\"><figcaption>{caption}</figcaption></figure>\n"
        ));
    }
    h
}
