//! `report.html`: the figures and the key numbers on one page.

use std::path::Path;

use super::{Dest, OutputError};
use crate::campaign::friction::FrictionReport;
use crate::campaign::master::Collapse;
use crate::campaign::scaling::ScaledRun;
use crate::model::Comparison;
use crate::results::RunOutcome;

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
    /// Whether figures/friction_fit was drawn.
    pub friction_figure: bool,
    /// Per measured run (as `runs`), the frame drawn in its
    /// `frame_overlay.png`: number and time (s).
    pub overlays: &'a [Option<(usize, f64)>],
    /// The rig constants (setup.toml) as read.
    pub setup: &'a crate::recording::format::Setup,
    /// The pipeline's settings.
    pub config: &'a crate::config::PipelineConfig,
}

/// `YYYY-MM-DD HH:MM UTC` of the system clock.
pub(crate) fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02} UTC",
        rem / 3600,
        rem / 60 % 60
    )
}

/// `value` (a serialisable struct) as rows `section.key | value`, in order,
/// less the top-level keys in `skip`.
fn key_rows(value: &impl serde::Serialize, skip: &[&str]) -> String {
    fn walk(prefix: &str, v: &toml::Value, out: &mut String) {
        match v {
            toml::Value::Table(t) => {
                for (k, x) in t {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, x, out);
                }
            }
            toml::Value::Array(a) if a.iter().all(|x| x.is_table()) => {
                for (i, x) in a.iter().enumerate() {
                    walk(&format!("{prefix}[{i}]"), x, out);
                }
            }
            other => out.push_str(&format!(
                "<tr><td style=\"text-align:left\">{}</td><td style=\"text-align:left\">{}</td></tr>\n",
                escape(prefix),
                escape(&other.to_string())
            )),
        }
    }
    let mut out = String::new();
    if let Ok(toml::Value::Table(mut t)) = toml::Value::try_from(value) {
        t.retain(|k, _| !skip.contains(&k));
        walk("", &toml::Value::Table(t), &mut out);
    }
    out
}

/// How many of the run's frames carry each flag, as `name: n` (none: `none`).
fn flag_counts(p: &ScaledRun) -> String {
    let mut counts: Vec<(&'static str, usize)> = Vec::new();
    for f in &p.run.frames {
        for flag in f.flags() {
            match counts.iter_mut().find(|c| c.0 == flag.name()) {
                Some(c) => c.1 += 1,
                None => counts.push((flag.name(), 1)),
            }
        }
    }
    if counts.is_empty() {
        return "none".into();
    }
    counts
        .iter()
        .map(|(n, k)| format!("{n}: {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `report.html`.
pub(super) fn write_html(dest: Dest, path: &Path, page: &Page) -> Result<(), OutputError> {
    let mut h = String::new();
    h.push_str("<!doctype html><meta charset=\"utf-8\"><title>spaghetti report</title>\n<style>body{font-family:sans-serif;max-width:1250px;margin:auto}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}img{max-width:100%}.problem{background:#fdd;padding:6px;border:1px solid #c00}.stamp{color:#555}</style>\n<h1>Extruded-wire campaign</h1>\n");
    // One line that differs between two runs of the same data (the date,
    // the out folder): tests and scripts/same-outputs.sh compare without it.
    h.push_str(&format!(
        "<p class=\"stamp\">spaghetti {} &middot; written {} &middot; data <code>{}</code> &middot; outputs <code>{}</code></p>\n",
        env!("CARGO_PKG_VERSION"),
        utc_now(),
        escape(&absolute(&page.config.data)),
        escape(&absolute(&page.config.out)),
    ));
    for p in page.problems {
        h.push_str(&format!(
            "<p class=\"problem\"><b>Not made:</b> {}</p>\n",
            escape(p)
        ));
    }
    friction_section(&mut h, page);
    runs_section(&mut h, page);
    collapse_and_model(&mut h, page);
    figures_and_settings(&mut h, page);
    dest.write_bytes(path, h.into_bytes())
}

/// A number with 3 decimals, or a dash.
fn o(x: Option<f64>) -> String {
    x.map_or("&ndash;".to_string(), |v| format!("{v:.3}"))
}

/// zeta, or why it could not be fitted, and the fit's figure.
fn friction_section(h: &mut String, page: &Page) {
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
    h.push_str("</p>\n");
    if page.friction_figure {
        h.push_str("<p><img src=\"figures/friction_fit.png\" alt=\"friction fit\"><br>Left: each fitted frame's force (N) against U L (mm&sup2;/s), less its run's offset (a constant per run, fitted with zeta: a length or force bias constant over a run); the black line is zeta U L, the grey ones the ends of zeta's 95 % interval. Right: the residuals (N).</p>\n");
    }
}

/// A row per run: its status, speed, scales, peak and warnings.
fn runs_section(h: &mut String, page: &Page) {
    h.push_str("<h2>Runs</h2>\n<table><tr><th>run</th><th>status</th><th>U (mm/s)</th><th>l (mm)</th><th>L<sub>cr</sub>/l</th><th>peak C0 l&sup2;/B</th><th>peak drop (fraction of the peak)</th><th>sync offset (s)</th><th>flagged frames</th><th>message</th></tr>\n");
    for oc in page.outcomes {
        match oc {
            RunOutcome::Failed { run_id, message } => h.push_str(&format!(
                "<tr><td>{run_id}</td><td>failed</td><td colspan=7></td><td style=\"text-align:left\">{}</td></tr>\n",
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
                        "<tr><td>{}</td><td>ok</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.4}</td><td style=\"text-align:left\">{}</td><td style=\"text-align:left\">{}</td></tr>\n",
                        r.measurement.run_id,
                        s.speed_mm_s,
                        o(s.scales.map(|s| s.bending_length_mm)),
                        o(s.critical_length_star()),
                        o(s.peak_force_star()),
                        o(s.peak.map(|p| p.drop)),
                        r.measurement.sync_offset_s,
                        flag_counts(p),
                        escape(&message.join("; "))
                    ));
                }
            }
        }
    }
}

/// The collapse of the master curves and the model against the campaign.
fn collapse_and_model(h: &mut String, page: &Page) {
    let c = page.collapse;
    h.push_str("</table>\n<p>U is the speed measured from the video; l = (B / (zeta U))^(1/3); the peak drop is the smoothed force's fall after its peak (a run buckles at 0.02 or more).</p>\n<h2>Collapse</h2>\n<p>RMS spread across runs over RMS mean (dimensionless; smaller is better):</p>\n<table><tr><th></th><th>dimensional</th><th>dimensionless</th></tr>\n");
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
        if let (Some(a), Some(b)) = (
            comparison.force_rms_difference_star,
            comparison.fitted_force_rms_difference_star,
        ) {
            if b > a {
                h.push_str(&format!("<p>The fitted kappa0 matches the critical length, not the whole force history: its RMS force difference ({b:.3} B/l&sup2;) is larger than the default's ({a:.3}). The two measure different things; a kappa0 that fits one need not fit the other.</p>\n"));
            }
        }
    }
}

/// The campaign's figures, the rig and settings, and each run's figures.
fn figures_and_settings(h: &mut String, page: &Page) {
    h.push_str("<p><img src=\"figures/critical_length.png\" alt=\"critical length\"><br>Each buckling run's critical length in bending lengths against its nominal speed, with its 95 % interval (zeta's, the speed's and the peak's timing), and the model's.</p>\n");
    let mut figures = vec!["master_dimensional", "master_dimensionless"];
    if page.simulation_figure {
        figures.push("simulation");
    }
    for f in figures {
        h.push_str(&format!(
            "<p><img src=\"figures/{f}.png\" alt=\"{f}\"></p>\n"
        ));
    }
    h.push_str("<h2>Rig and settings</h2>\n<table><tr><th>setup.toml</th><th>value</th></tr>\n");
    h.push_str(&key_rows(page.setup, &[]));
    h.push_str("</table>\n<table><tr><th>pipeline settings</th><th>value</th></tr>\n");
    // The paths are on the stamp line.
    h.push_str(&key_rows(page.config, &["data", "out"]));
    h.push_str("</table>\n<h2>Per run</h2>\n<p>Force: grey, every load-cell sample; blue, force_n at each frame's time (mains hum removed, a local quadratic over the samples around it, its window as wide as the noise and the force's curvature allow). Markers: the friction window (green), the force peak (red), the motor's stop (black). Shapes: the traced centreline every few frames, at true aspect (a mm across is a mm down). Frame: the raw frame nearest the peak at twice its size, the traced centreline in red dots (one per row), the mode fit midway between the two green dashed rails either side of it (so that the two can be told apart where they agree), and a key below.</p>\n");
    for (p, shown) in page.runs.iter().zip(page.overlays) {
        let id = &p.run.measurement.run_id;
        h.push_str(&format!("<h3>{id}</h3><p><img src=\"runs/{id}/force_energy.png\"></p><p><img src=\"runs/{id}/shapes.png\" style=\"max-width:820px\">"));
        if let Some((k, t)) = shown {
            h.push_str(&format!(
                "<img src=\"runs/{id}/frame_overlay.png\" style=\"vertical-align:top;margin-left:12px\" alt=\"frame {k}\"><br>frame {k} at {t:.3} s"
            ));
        }
        h.push_str("</p>\n");
    }
}

/// `path` made absolute against the working folder, as text.
fn absolute(path: &Path) -> String {
    std::path::absolute(path)
        .unwrap_or_else(|_| path.to_path_buf())
        .display()
        .to_string()
}

pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
