//! `report.html`: the figures and the key numbers on one page.

use std::path::Path;

use super::OutputError;
use crate::campaign::friction::FrictionReport;
use crate::campaign::master::Collapse;
use crate::campaign::scaling::ScaledRun;
use crate::model::Comparison;
use crate::pipeline::RunOutcome;

/// What the page shows.
pub(super) struct Page<'a> {
    /// zeta, or why it could not be had.
    pub friction: Result<&'a FrictionReport, String>,
    /// The measured runs.
    pub runs: &'a [ScaledRun<'a>],
    /// Every run's outcome.
    pub outcomes: &'a [RunOutcome],
    /// Collapse numbers.
    pub collapse: &'a Collapse,
    /// The model against the campaign, once zeta is known.
    pub comparison: Option<&'a Comparison>,
    /// Campaign-level results that could not be made.
    pub problems: &'a [String],
    /// Whether figures/simulation was drawn.
    pub simulation_figure: bool,
}

/// `report.html`.
pub(super) fn write_html(path: &Path, page: &Page) -> Result<(), OutputError> {
    let mut h = String::new();
    let o = |x: Option<f64>| x.map_or("&ndash;".to_string(), |v| format!("{v:.3}"));
    h.push_str("<!doctype html><meta charset=\"utf-8\"><title>spaghetti report</title>\n<style>body{font-family:sans-serif;max-width:1250px;margin:auto}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}img{max-width:100%}.problem{background:#fdd;padding:6px;border:1px solid #c00}</style>\n<h1>Extruded-wire campaign</h1>\n");
    for p in page.problems {
        h.push_str(&format!(
            "<p class=\"problem\"><b>Not made:</b> {}</p>\n",
            escape(p)
        ));
    }
    h.push_str("<h2>Friction</h2>\n<p>");
    match &page.friction {
        Ok(friction) => match &friction.fit {
            Some(f) => h.push_str(&format!(
                "zeta = <b>{:.4} Pa s</b> (standard error {:.4} Pa s, 95 % block-bootstrap interval {:.4} to {:.4} Pa s), from {} frames of {} between {} and {} bending lengths.{}",
                f.zeta_pa_s,
                f.standard_error_pa_s,
                f.interval_95_pa_s[0],
                f.interval_95_pa_s[1],
                f.frames,
                friction.runs.join(", "),
                friction.min_length_l,
                friction.max_length_l,
                if friction.warnings.is_empty() {
                    String::new()
                } else {
                    format!(" <b>Warnings:</b> {}", escape(&friction.warnings.join("; ")))
                }
            )),
            None => h.push_str(&format!(
                "zeta = <b>{:.4} Pa s</b>, given in pipeline.toml.",
                friction.zeta_pa_s
            )),
        },
        Err(why) => h.push_str(&format!(
            "<b>zeta could not be fitted</b>: {}. Every run keeps its dimensional time series and figures; to get the dimensionless results, set <code>zeta_pa_s</code> under <code>[friction]</code> in pipeline.toml (or name the runs to fit it from in <code>friction.runs</code>).",
            escape(why)
        )),
    }
    h.push_str("</p>\n<h2>Runs</h2>\n<table><tr><th>run</th><th>status</th><th>U (mm/s)</th><th>l (mm)</th><th>L<sub>cr</sub>/l</th><th>peak C0 l&sup2;/B</th><th>peak drop</th><th>sync offset (s)</th><th>message</th></tr>\n");
    for oc in page.outcomes {
        match oc {
            RunOutcome::Failed { run_id, message } => h.push_str(&format!(
                "<tr><td>{run_id}</td><td>failed</td><td colspan=6></td><td style=\"text-align:left\">{}</td></tr>\n",
                escape(message)
            )),
            RunOutcome::Ok { run: r, .. } => {
                if let Some(p) = page
                    .runs
                    .iter()
                    .find(|p| p.run.measurement.run_id == r.measurement.run_id)
                {
                    let s = p.scaled;
                    let mut message = r.measurement.warnings.clone();
                    message.extend(s.undecided.clone());
                    message.extend(s.note.clone());
                    h.push_str(&format!(
                        "<tr><td>{}</td><td>ok</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.4}</td><td style=\"text-align:left\">{}</td></tr>\n",
                        r.measurement.run_id,
                        s.speed_mm_s,
                        o(s.scales.map(|s| s.bending_length_mm)),
                        o(s.critical_length_star()),
                        o(s.peak_force_star()),
                        o(s.peak.map(|p| p.drop)),
                        r.measurement.sync_offset_s,
                        escape(&message.join("; "))
                    ));
                }
            }
        }
    }
    let c = page.collapse;
    h.push_str("</table>\n<h2>Collapse</h2>\n<p>RMS spread across runs over RMS mean (smaller is better):</p>\n<table><tr><th></th><th>dimensional</th><th>dimensionless</th></tr>\n");
    h.push_str(&format!(
        "<tr><td>force</td><td>{}</td><td>{}</td></tr>\n",
        o(c.force_dimensional),
        o(c.force_dimensionless)
    ));
    h.push_str(&format!(
        "<tr><td>energy</td><td>{}</td><td>{}</td></tr></table>\n",
        o(c.energy_dimensional),
        o(c.energy_dimensionless)
    ));
    if let Some(comparison) = page.comparison {
        h.push_str(&format!(
            "<h2>Model</h2>\n<p>Measured critical length {} &plusmn; {} l (mean &plusmn; sample standard deviation over the runs that buckle); the model with kappa0 = {:.1e} /l buckles at {} l (RMS force difference {} B/l&sup2;); kappa0 fitted to the measured critical length: {} /l (RMS force difference {} B/l&sup2;).</p>\n",
            o(comparison.measured_critical_length_star_mean),
            o(comparison.measured_critical_length_star_std),
            comparison.kappa0,
            o(comparison.model_critical_length_star),
            o(comparison.force_rms_difference_star),
            comparison
                .fitted_kappa0
                .map_or("&ndash;".into(), |k| format!("{k:.2e}")),
            o(comparison.fitted_force_rms_difference_star),
        ));
        if let [Some(a), Some(b)] = comparison.fitted_kappa0_interval {
            h.push_str(&format!(
                "<p>kappa0 at the mean critical length &plusmn; its standard error: {a:.2e} to {b:.2e} /l.</p>\n"
            ));
        }
        if let Some(note) = &comparison.fitted_kappa0_note {
            h.push_str(&format!("<p><b>kappa0:</b> {}.</p>\n", escape(note)));
        }
    }
    let mut figures = vec!["master_dimensional", "master_dimensionless"];
    if page.simulation_figure {
        figures.push("simulation");
    }
    for f in figures {
        h.push_str(&format!(
            "<p><img src=\"figures/{f}.png\" alt=\"{f}\"></p>\n"
        ));
    }
    h.push_str("<h2>Per run</h2>\n");
    for p in page.runs {
        let id = &p.run.measurement.run_id;
        h.push_str(&format!("<h3>{id}</h3><p><img src=\"runs/{id}/force_energy.png\"><img src=\"runs/{id}/shapes.png\" style=\"max-width:600px\"></p>\n"));
    }
    super::write_atomic(path, |w| w.write_all(h.as_bytes()))
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
