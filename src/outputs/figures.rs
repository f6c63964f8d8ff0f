//! The figures of `spaghetti run`, as PNG and SVG: per run its force and
//! energy and its shapes; for the campaign the master curves on both axes
//! and the model's curvature in space-time.

use std::path::Path;

use plotters::style::RGBColor;

use super::plot::{self, Figure, Marker, Panel, Panels, Series, Style};
use super::{Dest, OutputError};
use crate::campaign::master::{self, Curve, Master};
use crate::campaign::scaling::ScaledRun;
use crate::model::Model;
use crate::recording::format::Setup;

/// A figure written as PNG and SVG to `dest`, with an output error on failure.
fn save_to<F: Figure>(dest: Dest, fig: &F, stem: &Path) -> Result<(), OutputError> {
    plot::save_to(dest, fig, stem).map_err(|e| super::plot_error(stem, e))
}

fn series(label: Option<String>, colour: RGBColor, width: u32, points: Curve) -> Series {
    Series {
        label,
        colour,
        width,
        points,
        style: Style::Line,
    }
}

const BLUE: RGBColor = RGBColor(31, 119, 180);
const GREY: RGBColor = RGBColor(170, 170, 170);
const RED: RGBColor = RGBColor(214, 39, 40);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const BLACK: RGBColor = RGBColor(0, 0, 0);

/// A run's markers on its time axis (s): its force peak, the motor's stop
/// and the ends of its friction window, when it has them.
fn run_markers(p: &ScaledRun, window_s: Option<[f64; 2]>) -> Vec<Marker> {
    let mut m = Vec::new();
    if let Some([a, b]) = window_s {
        for (x, label) in [(a, "friction window"), (b, "")] {
            m.push(Marker {
                x,
                label: label.into(),
                colour: GREEN,
            });
        }
    }
    if let Some(peak) = p.scaled.peak {
        m.push(Marker {
            x: peak.time_s,
            label: if peak.buckles {
                "peak (buckles)"
            } else {
                "peak"
            }
            .into(),
            colour: RED,
        });
    }
    m.push(Marker {
        x: p.run.measurement.stop_time_s,
        label: "stop".into(),
        colour: BLACK,
    });
    m
}

/// Each frame's energy with its 95 % interval (1.96 times
/// `energy_se_n_mm` either side), in grey behind the energy's line.
fn energy_bars(p: &ScaledRun) -> Series {
    let (points, bars): (Vec<_>, Vec<_>) = p
        .run
        .frames
        .iter()
        .filter_map(|f| {
            let e = f.energies?;
            let half = 1.96 * e.energy_se_n_mm;
            half.is_finite().then_some((
                (f.measurement.time_s, e.energy_n_mm),
                (e.energy_n_mm - half, e.energy_n_mm + half),
            ))
        })
        .unzip();
    Series {
        label: Some("95 % interval from the rows' noise".into()),
        colour: GREY,
        width: 1,
        points,
        style: Style::ErrorBars(bars),
    }
}

/// `runs/<id>/force_energy` and `runs/<id>/shapes`; `window_s` is the
/// run's friction window (s), if zeta was fitted on it.
pub(super) fn run_figures(
    dest: Dest,
    dir: &Path,
    p: &ScaledRun,
    setup: &Setup,
    window_s: Option<[f64; 2]>,
) -> Result<(), OutputError> {
    let id = &p.run.measurement.run_id;
    save_to(
        dest,
        &Panels {
            size: (1200, 460),
            panels: vec![
                Panel {
                    title: format!("{id}: extrusion force"),
                    x_label: "time (s)".into(),
                    y_label: "force (N)".into(),
                    series: vec![
                        series(
                            Some("load cell, every sample".into()),
                            GREY,
                            1,
                            p.run.measurement.force_series.clone(),
                        ),
                        series(
                            Some("force_n at each frame's time".into()),
                            BLUE,
                            2,
                            p.force(),
                        ),
                    ],
                    markers: run_markers(p, window_s),
                    ..Default::default()
                },
                Panel {
                    title: format!("{id}: bending energy"),
                    x_label: "time (s)".into(),
                    y_label: "energy (N mm)".into(),
                    series: vec![
                        energy_bars(p),
                        series(Some("energy_n_mm".into()), BLUE, 2, p.energy()),
                    ],
                    markers: run_markers(p, window_s),
                    ..Default::default()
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
            y_label: "-x (mm), same scale as across".into(),
            equal_aspect: true,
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
            ..Default::default()
        })
        .collect();
    save_to(
        dest,
        &Panels {
            size: (1000, 760),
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
    dest: Dest,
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
    save_to(
        dest,
        &Panels {
            size: (1200, 480),
            panels: vec![
                Panel {
                    title: "extrusion force".into(),
                    x_label: "time (s)".into(),
                    y_label: "force (N)".into(),
                    series: f_dim,
                    ..Default::default()
                },
                Panel {
                    title: "bending energy".into(),
                    x_label: "time (s)".into(),
                    y_label: "energy (N mm)".into(),
                    series: e_dim,
                    ..Default::default()
                },
            ],
        },
        &dir.join("master_dimensional"),
    )?;
    save_to(
        dest,
        &Panels {
            size: (1200, 480),
            panels: vec![
                Panel {
                    title: "dimensionless force".into(),
                    x_label: "t U / l".into(),
                    y_label: "C0 l^2 / B".into(),
                    series: f_star,
                    ..Default::default()
                },
                Panel {
                    title: "dimensionless energy".into(),
                    x_label: "t U / l".into(),
                    y_label: "K l / B".into(),
                    series: e_star,
                    ..Default::default()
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
        let (w0, _) = areas[0].dim_in_pixel();
        let (map_area, bar_area) = areas[0].split_horizontally(w0.saturating_sub(90));
        let colour_of = |v: f64| {
            let v = v.clamp(-1.0, 1.0);
            if v >= 0.0 {
                RGBColor(255, (255.0 * (1.0 - v)) as u8, (255.0 * (1.0 - v)) as u8)
            } else {
                RGBColor((255.0 * (1.0 + v)) as u8, (255.0 * (1.0 + v)) as u8, 255)
            }
        };
        // The colour bar: curvature kappa l from -k_max to +k_max.
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(42)
            .margin_bottom(52)
            .margin_right(8)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..1.0, -k_max..k_max)
            .map_err(|e| e.to_string())?;
        bar.configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .y_desc("kappa l")
            .y_labels(5)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| e.to_string())?;
        let steps = 100;
        bar.draw_series((0..steps).map(|i| {
            let a = -k_max + 2.0 * k_max * i as f64 / steps as f64;
            let b = a + 2.0 * k_max / steps as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                colour_of(0.5 * (a + b) / k_max).filled(),
            )
        }))
        .map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&map_area)
            .caption(
                "model curvature kappa l over the wire and time",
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
                Rectangle::new(
                    [(t0, q[0].0), (t1, q[1].0)],
                    colour_of(q[0].1 / k_max).filled(),
                )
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
                style: Style::Line,
            }],
            ..Default::default()
        };
        plot::draw_panel(&areas[1], &base)
    }
}

/// `figures/simulation`.
pub(super) fn simulation_figure(dest: Dest, stem: &Path, model: &Model) -> Result<(), OutputError> {
    save_to(dest, &SimulationFigure { model }, stem)
}

/// `figures/friction_fit`: the force against U L over each fitted run's
/// window, each run less its own offset (the fit's), the line zeta U L with
/// the lines of its 95 % interval, and the residuals.
pub(super) fn friction_figure(
    dest: Dest,
    stem: &Path,
    runs: &[ScaledRun],
    f: &crate::campaign::friction::FrictionReport,
) -> Result<(), OutputError> {
    let zeta = f.zeta_n_s_mm2();
    let mut fit_points = Vec::new();
    let mut residuals = Vec::new();
    let n = f.runs.len();
    for (i, id) in f.runs.iter().enumerate() {
        let (Some(r), Some(&[t0, t1])) = (runs.iter().find(|r| r.id() == id), f.windows_s.get(i))
        else {
            continue;
        };
        let Some(u) = r.run.measurement.measured_speed_mm_s else {
            continue;
        };
        let pts: Vec<(f64, f64)> = r
            .run
            .frames
            .iter()
            .filter(|x| (t0..=t1).contains(&x.measurement.time_s))
            .filter_map(|x| Some((u * x.measurement.length_mm?, x.measurement.force_n?)))
            .collect();
        if pts.is_empty() {
            continue;
        }
        let offset = pts.iter().map(|p| p.1 - zeta * p.0).sum::<f64>() / pts.len() as f64;
        let colour = plot::ramp_colour(i, n.max(2));
        fit_points.push(Series {
            label: Some(format!("{id} (offset {offset:+.4} N)")),
            colour,
            width: 3,
            points: pts.iter().map(|p| (p.0, p.1 - offset)).collect(),
            style: Style::Dots,
        });
        residuals.push(Series {
            label: None,
            colour,
            width: 3,
            points: pts
                .iter()
                .map(|p| (p.0, p.1 - offset - zeta * p.0))
                .collect(),
            style: Style::Dots,
        });
    }
    let x_max = fit_points
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(0.0, f64::max);
    let line = |z_pa_s: f64| vec![(0.0, 0.0), (x_max, z_pa_s * 1e-6 * x_max)];
    fit_points.push(series(
        Some(format!("zeta U L, zeta = {:.4} Pa s", f.zeta_pa_s)),
        BLACK,
        2,
        line(f.zeta_pa_s),
    ));
    if let Some(fit) = &f.fit {
        let [lo, hi] = fit.interval_95_pa_s;
        fit_points.push(series(
            Some(format!("95 % interval {lo:.4} to {hi:.4} Pa s")),
            GREY,
            1,
            line(lo),
        ));
        fit_points.push(series(None, GREY, 1, line(hi)));
    }
    residuals.push(series(None, BLACK, 1, vec![(0.0, 0.0), (x_max, 0.0)]));
    save_to(
        dest,
        &Panels {
            size: (1200, 460),
            panels: vec![
                Panel {
                    title: "friction: C0 = zeta U L before buckling".into(),
                    x_label: "U L (mm^2/s)".into(),
                    y_label: "force less the run's offset (N)".into(),
                    series: fit_points,
                    ..Default::default()
                },
                Panel {
                    title: "residuals".into(),
                    x_label: "U L (mm^2/s)".into(),
                    y_label: "force - offset - zeta U L (N)".into(),
                    series: residuals,
                    ..Default::default()
                },
            ],
        },
        stem,
    )
}

/// `figures/critical_length`: each buckling run's critical length in
/// bending lengths against its nominal speed, with its 95 % interval, and
/// the model's.
pub(super) fn critical_length_figure(
    dest: Dest,
    stem: &Path,
    runs: &[ScaledRun],
    model_star: Option<f64>,
) -> Result<(), OutputError> {
    let (mut points, mut bars) = (Vec::new(), Vec::new());
    for r in runs {
        let Some(x) = r.scaled.critical_length_star() else {
            continue;
        };
        points.push((r.run.measurement.nominal_speed_mm_s, x));
        bars.push(
            r.scaled
                .critical_length_star_interval()
                .map_or((x, x), |[a, b]| (a, b)),
        );
    }
    let speeds: Vec<f64> = points.iter().map(|p| p.0).collect();
    let (u0, u1) = (
        speeds.iter().copied().fold(f64::INFINITY, f64::min),
        speeds.iter().copied().fold(0.0, f64::max),
    );
    let pad = 0.08 * (u1 - u0).max(10.0);
    let mut series_list = vec![Series {
        label: Some("measured, 95 % interval".into()),
        colour: BLUE,
        width: 4,
        points,
        style: Style::ErrorBars(bars),
    }];
    if let Some(m) = model_star {
        series_list.push(series(
            Some(format!("model: {m:.2} l")),
            RED,
            2,
            vec![(u0 - pad, m), (u1 + pad, m)],
        ));
    }
    save_to(
        dest,
        &Panels {
            size: (800, 460),
            panels: vec![Panel {
                title: "critical length".into(),
                x_label: "nominal speed (mm/s)".into(),
                y_label: "L_cr / l".into(),
                series: series_list,
                ..Default::default()
            }],
        },
        stem,
    )
}
