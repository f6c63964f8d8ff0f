//! `report.html`: the figures and the key numbers on one page.

use std::path::Path;

use super::OutputError;
use crate::campaign::friction::FrictionReport;
use crate::campaign::master::Collapse;
use crate::campaign::scaling::ScaledRun;
use crate::model::Comparison;
use crate::pipeline::RunOutcome;

/// `report.html`.
pub(super) fn write_html(
    path: &Path,
    friction: &FrictionReport,
    runs: &[ScaledRun],
    outcomes: &[RunOutcome],
    collapse: &Collapse,
    comparison: &Comparison,
) -> Result<(), OutputError> {
    let mut h = String::new();
    let o = |x: Option<f64>| x.map_or("&ndash;".to_string(), |v| format!("{v:.3}"));
    h.push_str("<!doctype html><meta charset=\"utf-8\"><title>spaghetti report</title>\n<style>body{font-family:sans-serif;max-width:1250px;margin:auto}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}img{max-width:100%}</style>\n<h1>Extruded-wire campaign</h1>\n");
    h.push_str("<h2>Friction</h2>\n<p>");
    match &friction.fit {
        Some(f) => h.push_str(&format!(
            "zeta = <b>{:.3} Pa s</b> (standard error {:.3}, 95 % bootstrap interval {:.3} to {:.3}), from {} frames of {}.",
            f.zeta_pa_s,
            f.standard_error_pa_s,
            f.interval_95_pa_s[0],
            f.interval_95_pa_s[1],
            f.frames,
            friction.runs.join(", ")
        )),
        None => h.push_str(&format!("zeta = <b>{:.3} Pa s</b>, given in pipeline.toml.", friction.zeta_pa_s)),
    }
    h.push_str("</p>\n<h2>Runs</h2>\n<table><tr><th>run</th><th>status</th><th>U (mm/s)</th><th>l (mm)</th><th>L<sub>cr</sub>/l</th><th>peak C0 l&sup2;/B</th><th>sync offset (s)</th><th>message</th></tr>\n");
    for oc in outcomes {
        match oc {
            RunOutcome::Failed { run_id, message } => {
                h.push_str(&format!("<tr><td>{run_id}</td><td>failed</td><td colspan=5></td><td style=\"text-align:left\">{}</td></tr>\n", escape(message)))
            }
            RunOutcome::Ok { run: r, .. } => {
                if let Some(p) = runs.iter().find(|p| p.run.measurement.run_id == r.measurement.run_id) {
                    let s = p.scaled;
                    h.push_str(&format!(
                        "<tr><td>{}</td><td>ok</td><td>{:.1}</td><td>{:.2}</td><td>{}</td><td>{:.2}</td><td>{:.4}</td><td style=\"text-align:left\">{}</td></tr>\n",
                        r.measurement.run_id,
                        s.speed_mm_s,
                        s.bending_length_mm,
                        o(s.critical_length_star()),
                        s.peak_force_n / s.force_scale_n,
                        r.measurement.sync_offset_s,
                        escape(&r.measurement.warnings.join("; "))
                    ));
                }
            }
        }
    }
    h.push_str("</table>\n<h2>Collapse</h2>\n<p>RMS spread across runs over RMS mean (smaller is better):</p>\n<table><tr><th></th><th>dimensional</th><th>dimensionless</th></tr>\n");
    h.push_str(&format!(
        "<tr><td>force</td><td>{}</td><td>{}</td></tr>\n",
        o(collapse.force_dimensional),
        o(collapse.force_dimensionless)
    ));
    h.push_str(&format!(
        "<tr><td>energy</td><td>{}</td><td>{}</td></tr></table>\n",
        o(collapse.energy_dimensional),
        o(collapse.energy_dimensionless)
    ));
    h.push_str(&format!(
        "<h2>Model</h2>\n<p>Measured critical length {} &plusmn; {} l; the model with kappa0 = {:.1e} buckles at {} l (RMS force difference {} B/l&sup2;); kappa0 fitted to the measured critical length: {} (RMS force difference {}).</p>\n",
        o(comparison.measured_critical_length_star_mean),
        o(comparison.measured_critical_length_star_std),
        comparison.kappa0,
        o(comparison.model_critical_length_star),
        o(comparison.force_rms_difference_star),
        comparison.fitted_kappa0.map_or("&ndash;".into(), |k| format!("{k:.2e}")),
        o(comparison.fitted_force_rms_difference_star),
    ));
    for f in ["master_dimensional", "master_dimensionless", "simulation"] {
        h.push_str(&format!(
            "<p><img src=\"figures/{f}.png\" alt=\"{f}\"></p>\n"
        ));
    }
    h.push_str("<h2>Per run</h2>\n");
    for p in runs {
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
