//! The figures of `spaghetti run`, as PNG and SVG: per run its force and
//! energy and its shapes; for the campaign the master curves on both axes
//! and the model's curvature in space-time.

use std::path::Path;

use plotters::style::RGBColor;

use super::plot::{self, Figure, Panel, Panels, Series};
use super::OutputError;
use crate::campaign::master::{self, Curve, Master};
use crate::campaign::scaling::ScaledRun;
use crate::model::Model;
use crate::recording::format::Setup;

/// A figure written as PNG and SVG, with an output error on failure.
fn save<F: Figure>(fig: &F, stem: &Path) -> Result<(), OutputError> {
    plot::save(fig, stem).map_err(|e| match e {
        plot::PlotError::Output(o) => o,
        other => OutputError::Io {
            path: stem.to_path_buf(),
            source: std::io::Error::other(other.to_string()),
        },
    })
}

fn series(label: Option<String>, colour: RGBColor, width: u32, points: Curve) -> Series {
    Series {
        label,
        colour,
        width,
        points,
    }
}

/// `runs/<id>/force_energy` and `runs/<id>/shapes`.
pub(super) fn run_figures(dir: &Path, p: &ScaledRun, setup: &Setup) -> Result<(), OutputError> {
    let blue = RGBColor(31, 119, 180);
    let id = &p.run.measurement.run_id;
    save(
        &Panels {
            size: (1100, 420),
            panels: vec![
                Panel {
                    title: format!("{id}: extrusion force"),
                    x_label: "time (s)".into(),
                    y_label: "force (N)".into(),
                    series: vec![
                        series(
                            None,
                            RGBColor(180, 180, 180),
                            1,
                            p.run.measurement.force_series.clone(),
                        ),
                        series(None, blue, 2, p.force()),
                    ],
                },
                Panel {
                    title: format!("{id}: bending energy"),
                    x_label: "time (s)".into(),
                    y_label: "energy (N mm)".into(),
                    series: vec![series(None, blue, 2, p.energy())],
                },
            ],
        },
        &dir.join("force_energy"),
    )?;
    // Shape snapshots: the traced centreline in both views (lateral against
    // x pointing down, as in the frames), every few frames.
    let frames: Vec<_> = p
        .run
        .frames
        .iter()
        .filter(|f| f.measurement.length_mm.is_some())
        .collect();
    let step = (frames.len() / 8).max(1);
    let picked: Vec<_> = frames.iter().step_by(step).collect();
    let panels = setup
        .camera
        .view
        .iter()
        .enumerate()
        .map(|(v, view)| Panel {
            title: format!("{id}: {} view", view.name),
            x_label: if view.name == "front" {
                "y (mm)".into()
            } else {
                "z (mm)".into()
            },
            y_label: "-x (mm)".into(),
            series: picked
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let pts = f.measurement.centreline_mm[v]
                        .iter()
                        .map(|p| (p[1], -p[0]))
                        .collect();
                    series(
                        Some(format!("{:.2} s", f.measurement.time_s)),
                        plot::ramp_colour(i, picked.len()),
                        2,
                        pts,
                    )
                })
                .collect(),
        })
        .collect();
    save(
        &Panels {
            size: (900, 700),
            panels,
        },
        &dir.join("shapes"),
    )
}

/// A colour per nominal speed, slowest dark blue, fastest yellow.
fn speed_colour(runs: &[ScaledRun]) -> impl Fn(f64) -> RGBColor {
    let s = master::speeds(runs);
    move |u: f64| plot::ramp_colour(s.iter().position(|&x| x == u).unwrap_or(0), s.len())
}

/// `figures/master_dimensional` and `figures/master_dimensionless` (with the models).
pub(super) fn master_figures(
    dir: &Path,
    runs: &[ScaledRun],
    masters: &[Master; 4],
    model: Option<&Model>,
    fitted: Option<&Model>,
) -> Result<(), OutputError> {
    let colour = speed_colour(runs);
    let mut seen = Vec::new();
    let label = |p: &ScaledRun, seen: &mut Vec<f64>| {
        let u = p.run.measurement.nominal_speed_mm_s;
        (!seen.contains(&u)).then(|| {
            seen.push(u);
            format!("{u:.0} mm/s")
        })
    };
    let mut f_dim = Vec::new();
    let mut e_dim = Vec::new();
    let mut f_star = Vec::new();
    let mut e_star = Vec::new();
    for p in runs {
        let c = colour(p.run.measurement.nominal_speed_mm_s);
        let l = label(p, &mut seen);
        f_dim.push(series(l.clone(), c, 2, p.force()));
        e_dim.push(series(l.clone(), c, 2, p.energy()));
        f_star.push(series(l.clone(), c, 2, p.force_star()));
        e_star.push(series(l, c, 2, p.energy_star()));
    }
    let black = RGBColor(0, 0, 0);
    let mean = |m: &Master| {
        m.grid
            .iter()
            .copied()
            .zip(m.mean.iter().copied())
            .collect::<Curve>()
    };
    f_star.push(series(
        Some("mean of runs".into()),
        black,
        3,
        mean(&masters[1]),
    ));
    e_star.push(series(
        Some("mean of runs".into()),
        black,
        3,
        mean(&masters[3]),
    ));
    for (m, name, c) in [
        (model, "model", RGBColor(214, 39, 40)),
        (fitted, "model, fitted kappa0", RGBColor(255, 127, 14)),
    ] {
        if let Some(m) = m {
            let label = format!("{name} ({:.1e})", m.kappa0);
            f_star.push(series(
                Some(label.clone()),
                c,
                2,
                m.records.iter().map(|r| (r.time, r.force)).collect(),
            ));
            e_star.push(series(
                Some(label),
                c,
                2,
                m.records.iter().map(|r| (r.time, r.energy)).collect(),
            ));
        }
    }
    save(
        &Panels {
            size: (1200, 480),
            panels: vec![
                Panel {
                    title: "extrusion force".into(),
                    x_label: "time (s)".into(),
                    y_label: "force (N)".into(),
                    series: f_dim,
                },
                Panel {
                    title: "bending energy".into(),
                    x_label: "time (s)".into(),
                    y_label: "energy (N mm)".into(),
                    series: e_dim,
                },
            ],
        },
        &dir.join("master_dimensional"),
    )?;
    save(
        &Panels {
            size: (1200, 480),
            panels: vec![
                Panel {
                    title: "dimensionless force".into(),
                    x_label: "t U / l".into(),
                    y_label: "C0 l^2 / B".into(),
                    series: f_star,
                },
                Panel {
                    title: "dimensionless energy".into(),
                    x_label: "t U / l".into(),
                    y_label: "K l / B".into(),
                    series: e_star,
                },
            ],
        },
        &dir.join("master_dimensionless"),
    )
}

/// The model's curvature in the (t*, s*) plane, and its base curvature.
struct SimulationFigure<'a> {
    model: &'a Model,
}

impl Figure for SimulationFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 480)
    }
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        use plotters::prelude::*;
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let areas = root.split_evenly((1, 2));
        let snaps = &self.model.curvature;
        let t_max = snaps.last().map_or(1.0, |s| s.0);
        let k_max = snaps
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1.abs()))
            .fold(1e-12, f64::max);
        let mut chart = ChartBuilder::on(&areas[0])
            .caption(
                "model curvature kappa l (red +, blue -)",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(1.0..t_max, 0.0..t_max)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("t U / l")
            .y_desc("s / l")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| e.to_string())?;
        for w in snaps.windows(2) {
            let (t0, t1) = (w[0].0, w[1].0);
            let pts = &w[1].1;
            let cells = pts.windows(2).map(|q| {
                let v = (q[0].1 / k_max).clamp(-1.0, 1.0);
                let c = if v >= 0.0 {
                    RGBColor(255, (255.0 * (1.0 - v)) as u8, (255.0 * (1.0 - v)) as u8)
                } else {
                    RGBColor((255.0 * (1.0 + v)) as u8, (255.0 * (1.0 + v)) as u8, 255)
                };
                Rectangle::new([(t0, q[0].0), (t1, q[1].0)], c.filled())
            });
            chart.draw_series(cells).map_err(|e| e.to_string())?;
        }
        let base = Panel {
            title: format!("model base curvature (kappa0 = {:.1e})", self.model.kappa0),
            x_label: "t U / l".into(),
            y_label: "kappa(0) l".into(),
            series: vec![Series {
                label: None,
                colour: RGBColor(31, 119, 180),
                width: 2,
                points: self
                    .model
                    .records
                    .iter()
                    .map(|r| (r.time, r.base_curvature))
                    .collect(),
            }],
        };
        plot::draw_panel(&areas[1], &base)
    }
}

/// `figures/simulation`.
pub(super) fn simulation_figure(stem: &Path, model: &Model) -> Result<(), OutputError> {
    save(&SimulationFigure { model }, stem)
}
