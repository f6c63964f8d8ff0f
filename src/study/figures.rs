//! The study's figures (PNG and SVG): every campaign's dimensionless force
//! and energy with the model at its fitted kappa0, the critical length
//! against kappa0 over the model's curve, and zeta per campaign.

use std::path::Path;

use plotters::style::RGBColor;

use super::{mean_curve, Study, STAR_CURVES};
use crate::outputs::plot::{self, Panel, Panels, PlotError, Series, Style};

/// The figures' file stems under `figures/`, in the report's order.
pub const STEMS: [&str; 4] = [
    "study_force_star",
    "study_energy_star",
    "study_critical_length",
    "study_zeta",
];

const SIZE: (u32, u32) = (900, 560);

/// Campaign `i`'s colour of `n`.
fn colour(i: usize, n: usize) -> RGBColor {
    plot::ramp_colour(i, n.max(2))
}

/// Write every figure into `dir` (`<stem>.png` and `.svg`).
pub fn write(study: &Study, dir: &Path) -> Result<(), PlotError> {
    let figures = [
        curves_panel(study, 0, "force* = C(0) l^2 / B", |r| r.force),
        curves_panel(study, 1, "energy* = K l / B", |r| r.energy),
        critical_length_panel(study),
        zeta_panel(study),
    ];
    for (panel, stem) in figures.into_iter().zip(STEMS) {
        let figure = Panels {
            size: SIZE,
            panels: vec![panel],
        };
        plot::save(&figure, &dir.join(stem))?;
    }
    Ok(())
}

/// Each campaign's mean curve `STAR_CURVES[which]` (thick) and the model
/// at its fitted kappa0 (thin, the same colour).
fn curves_panel(
    study: &Study,
    which: usize,
    y_label: &str,
    value: fn(&crate::simulate::StepRecord) -> f64,
) -> Panel {
    let n = study.campaigns.len();
    let mut series = Vec::new();
    for (i, (c, m)) in study.campaigns.iter().zip(&study.models).enumerate() {
        series.push(Series {
            label: Some(c.name.clone()),
            colour: colour(i, n),
            width: 3,
            points: mean_curve(c, STAR_CURVES[which]),
            style: Style::Line,
        });
        if let Some(m) = m {
            series.push(Series {
                label: Some(format!("model at {:.2e} /l", m.kappa0)),
                colour: colour(i, n),
                width: 1,
                points: m.records.iter().map(|r| (r.time, value(r))).collect(),
                style: Style::Line,
            });
        }
    }
    let what = ["force", "energy"][which];
    Panel {
        title: format!(
            "dimensionless {what} of every campaign (thick), the model at its kappa0 (thin)"
        ),
        x_label: "t* = U t / l (extruded length over l)".into(),
        y_label: y_label.into(),
        series,
        ..Panel::default()
    }
}

/// L_cr/l against log10 kappa0: the model's curve, and each campaign at its
/// fitted kappa0 with the uncertainty of its mean critical length up and
/// down and the kappa0 that spans across.
fn critical_length_panel(study: &Study) -> Panel {
    let n = study.campaigns.len();
    let mut series = vec![Series {
        label: Some("model".into()),
        colour: RGBColor(0, 0, 0),
        width: 2,
        points: study
            .model_curve
            .iter()
            .filter_map(|&(k, lc)| Some((k.log10(), lc?)))
            .collect(),
        style: Style::Line,
    }];
    for (i, (c, interval)) in study
        .campaigns
        .iter()
        .zip(&study.kappa0_intervals)
        .enumerate()
    {
        let (Some(k), (Some(mean), _)) = (c.fitted_kappa0, c.critical_length_star()) else {
            continue;
        };
        let u = c.critical_length_star_uncertainty().unwrap_or(0.0);
        series.push(Series {
            label: Some(c.name.clone()),
            colour: colour(i, n),
            width: 5,
            points: vec![(k.log10(), mean)],
            style: Style::ErrorBars(vec![(mean - u, mean + u)]),
        });
        let [lo, hi] = *interval;
        let across: Vec<(f64, f64)> = [lo.unwrap_or(k), hi.unwrap_or(k)]
            .iter()
            .map(|k| (k.log10(), mean))
            .collect();
        series.push(Series {
            label: None,
            colour: colour(i, n),
            width: 2,
            points: across,
            style: Style::Line,
        });
    }
    Panel {
        title: "critical length against kappa0: campaigns (+/- one sigma) on the model".into(),
        x_label: "log10 kappa0 (kappa0 in 1/l)".into(),
        y_label: "L_cr / l".into(),
        series,
        x_margin: 0.02,
        ..Panel::default()
    }
}

/// zeta (Pa s) of each campaign, numbered as in the table, with its 95 %
/// interval.
fn zeta_panel(study: &Study) -> Panel {
    let n = study.campaigns.len();
    let series = study
        .campaigns
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let x = (i + 1) as f64;
            let style = match c.zeta_interval_pa_s {
                Some([lo, hi]) => Style::ErrorBars(vec![(lo, hi)]),
                None => Style::Dots,
            };
            Series {
                label: Some(format!("{} {}", i + 1, c.name)),
                colour: colour(i, n),
                width: 5,
                points: vec![(x, c.zeta_pa_s)],
                style,
            }
        })
        .collect();
    Panel {
        title: "zeta per campaign, with its 95 % interval".into(),
        x_label: "campaign (as numbered in the table)".into(),
        y_label: "zeta (Pa s)".into(),
        series,
        x_margin: 0.1,
        ..Panel::default()
    }
}
