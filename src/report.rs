//! The outputs of `spaghetti run`: the contract's `friction.json`,
//! `summary.csv` and `runs/<id>/timeseries.csv`, plus `master_curves.csv`,
//! figures (PNG and SVG), `report.html` and `provenance.json`. Every file
//! is written atomically.

use std::path::{Path, PathBuf};
use std::time::Instant;

use plotters::style::RGBColor;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::compare::{self, Model};
use crate::master::{self, Curve, Master};
use crate::output::{self, OutputError};
use crate::pipeline::{
    self, FrictionReport, PipelineConfig, RunOutcome, RunResult, Scaled, StageTimes,
};
use crate::plot::{self, Figure, Panel, Panels, Series};
use crate::recording::Dataset;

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

fn opt(x: Option<f64>) -> String {
    x.map_or_else(String::new, num)
}

/// The contract's header of `timeseries.csv`, then ours.
pub const TIMESERIES_HEADER: [&str; 15] = [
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
    "flag",
];

/// The header of `summary.csv`: the contract's columns first.
pub const SUMMARY_HEADER: [&str; 17] = [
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
];

/// Everything scaled: one entry per processed run.
pub struct Processed<'a> {
    pub run: &'a RunResult,
    pub scaled: Scaled,
}

impl Processed<'_> {
    /// `(t, F)` in s and N over the frames.
    fn force(&self) -> Curve {
        self.run
            .frames
            .iter()
            .filter_map(|f| Some((f.measurement.time_s, f.measurement.force_n?)))
            .collect()
    }
    fn energy(&self) -> Curve {
        self.run
            .frames
            .iter()
            .filter_map(|f| Some((f.measurement.time_s, f.energies?.energy_n_mm)))
            .collect()
    }
    fn star(&self, c: Curve, scale: f64) -> Curve {
        c.iter()
            .map(|(t, v)| (t / self.scaled.time_scale_s, v / scale))
            .collect()
    }
    fn force_star(&self) -> Curve {
        self.star(self.force(), self.scaled.force_scale_n)
    }
    fn energy_star(&self) -> Curve {
        self.star(self.energy(), self.scaled.energy_scale_n_mm)
    }
}

fn timeseries(path: &Path, p: &Processed) -> Result<(), OutputError> {
    let s = &p.scaled;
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
            num(m.time_s / s.time_scale_s),
            opt(m.length_mm.map(|l| l / s.bending_length_mm)),
            opt(m.force_n.map(|x| x / s.force_scale_n)),
            opt(e.map(|e| e.energy_n_mm / s.energy_scale_n_mm)),
            opt(e.map(|e| e.energy_paper_n_mm / s.energy_scale_n_mm)),
            mode(0),
            mode(1),
            opt(e.map(|e| e.base_curvature_per_mm)),
            f.flag_text(),
        ]
    });
    output::write_csv_fields(path, &TIMESERIES_HEADER, rows)
}

/// Collapse numbers of a campaign.
#[derive(Debug, Clone, Serialize)]
pub struct Collapse {
    pub force_dimensional: Option<f64>,
    pub force_dimensionless: Option<f64>,
    pub energy_dimensional: Option<f64>,
    pub energy_dimensionless: Option<f64>,
}

/// The model against the campaign.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub kappa0: f64,
    pub model_critical_length_star: Option<f64>,
    pub measured_critical_length_star_mean: Option<f64>,
    pub measured_critical_length_star_std: Option<f64>,
    /// RMS of the master force curve minus the model's (B/l^2), over t* >= 1.
    pub force_rms_difference_star: Option<f64>,
    pub fitted_kappa0: Option<f64>,
    pub fitted_force_rms_difference_star: Option<f64>,
}

fn rms_difference(m: &Master, model: &Model) -> Option<f64> {
    let curve: Curve = model.records.iter().map(|r| (r.time, r.force)).collect();
    let diffs: Vec<f64> = m
        .grid
        .iter()
        .zip(&m.mean)
        .filter(|(t, _)| **t >= 1.0)
        .filter_map(|(t, v)| Some(v - master::interpolate(&curve, *t)?))
        .collect();
    (!diffs.is_empty())
        .then(|| (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt())
}

/// What the run command did, for the exit status.
#[derive(Debug, Clone, Copy)]
pub struct Counts {
    pub ok: usize,
    pub failed: usize,
}

/// Run the whole pipeline on `cfg`; `progress` gets frames done.
pub fn run(
    cfg: &PipelineConfig,
    progress: &indicatif::ProgressBar,
) -> Result<Counts, pipeline::ConfigError> {
    let start = Instant::now();
    pipeline::check_out_folder(&cfg.data, &cfg.out)?;
    let dataset = Dataset::open(&cfg.data)?;
    let setup = &dataset.setup;
    // The ROIs must lie inside the frames: checked on the first readable
    // frame, before any work (a run whose frames differ fails on its own).
    if let Some((frame, _)) = dataset
        .run_ids
        .iter()
        .find_map(|id| crate::recording::read_frame(&dataset.run_dir(id), 0).ok())
    {
        crate::recording::check_rois(
            &crate::format::layout::setup(&dataset.root),
            setup,
            frame.width,
            frame.height,
        )?;
    }
    let b = setup.wire.bending_rigidity_n_mm2;
    let mut times = StageTimes::default();

    // Frames to do, for the progress bar.
    let total: u64 = dataset
        .run_ids
        .iter()
        .map(|id| {
            std::fs::read_dir(crate::format::layout::frames(&dataset.run_dir(id)))
                .map_or(0, |d| d.count() as u64)
        })
        .sum();
    progress.set_length(total);
    progress.set_message("measuring");
    let outcomes = pipeline::process_all(&dataset, cfg, &|n| progress.inc(n as u64));
    times.measure_and_fit_s = pipeline::since(start);
    let ok: Vec<&RunResult> = outcomes
        .iter()
        .filter_map(|o| match o {
            RunOutcome::Ok(r) => Some(r.as_ref()),
            RunOutcome::Failed { .. } => None,
        })
        .collect();
    let out = &cfg.out;
    // A run that failed this time has no time series, whatever an earlier
    // run into the same folder left there.
    for o in &outcomes {
        if let RunOutcome::Failed { run_id, .. } = o {
            let stale = out.join("runs").join(run_id).join("timeseries.csv");
            if stale.exists() {
                std::fs::remove_file(&stale).map_err(|source| {
                    out_err(OutputError::Io {
                        path: stale.clone(),
                        source,
                    })
                })?;
            }
        }
    }
    let write_failures_only =
        |outcomes: &[RunOutcome], extra: &str| -> Result<(), pipeline::ConfigError> {
            write_summary(&out.join("summary.csv"), outcomes, &[], extra).map_err(out_err)
        };
    if ok.is_empty() {
        write_failures_only(&outcomes, "")?;
        return Ok(Counts {
            ok: 0,
            failed: outcomes.len(),
        });
    }

    // Friction.
    let t = Instant::now();
    let friction = match cfg.friction.zeta_pa_s {
        Some(z) => FrictionReport {
            zeta_pa_s: z,
            source: "given",
            fit: None,
            runs: vec![],
            windows_s: vec![],
            min_time_s: cfg.friction.min_time_s,
            min_length_mm: cfg.friction.min_length_mm,
            max_energy_n_mm: cfg.friction.max_energy_n_mm,
            warnings: vec![],
        },
        None => match pipeline::friction_from(&ok, &cfg.friction) {
            Ok(f) => f,
            Err(message) => {
                write_failures_only(&outcomes, &message)?;
                return Err(pipeline::ConfigError::Refused(message));
            }
        },
    };
    times.friction_s = pipeline::since(t);
    let zeta = friction.zeta_pa_s / crate::friction::PA_S_PER_N_S_MM2;

    // Scaling.
    let t = Instant::now();
    let processed: Vec<Processed> = ok
        .iter()
        .map(|r| Processed {
            run: r,
            scaled: pipeline::scale(r, zeta, b),
        })
        .collect();
    let t_max_s = processed
        .iter()
        .map(|p| p.run.measurement.stop_time_s)
        .fold(0.0, f64::max);
    let t_star_max = processed
        .iter()
        .map(|p| p.run.measurement.stop_time_s / p.scaled.time_scale_s)
        .fold(0.0, f64::max);
    let grid_s = master::grid(0.0, t_max_s, 200);
    let grid_star = master::grid(0.0, t_star_max, 200);
    let force_dim: Vec<Curve> = processed.iter().map(|p| p.force()).collect();
    let energy_dim: Vec<Curve> = processed.iter().map(|p| p.energy()).collect();
    let force_star: Vec<Curve> = processed.iter().map(|p| p.force_star()).collect();
    let energy_star: Vec<Curve> = processed.iter().map(|p| p.energy_star()).collect();
    let masters = [
        master::master(&force_dim, &grid_s),
        master::master(&force_star, &grid_star),
        master::master(&energy_dim, &grid_s),
        master::master(&energy_star, &grid_star),
    ];
    let collapse = Collapse {
        force_dimensional: master::collapse_number(&masters[0]),
        force_dimensionless: master::collapse_number(&masters[1]),
        energy_dimensional: master::collapse_number(&masters[2]),
        energy_dimensionless: master::collapse_number(&masters[3]),
    };
    times.scaling_s = pipeline::since(t);

    // The model.
    let t = Instant::now();
    let sim = &cfg.simulation;
    let criticals: Vec<f64> = processed
        .iter()
        .filter_map(|p| p.scaled.critical_length_star())
        .collect();
    let (lc_mean, lc_std) = mean_std(&criticals);
    let settings = compare::ModelSettings {
        dt: sim.dt,
        resolution: sim.resolution,
        space: sim.space,
        drag_ratio: sim.drag_ratio,
    };
    let model = compare::model(sim.kappa0, t_star_max.max(2.0), &settings).ok();
    let fitted_kappa0 = if sim.fit_kappa0 {
        lc_mean.and_then(|lc| compare::fit_kappa0(lc, t_star_max.max(lc + 1.0), &settings))
    } else {
        None
    };
    let fitted = fitted_kappa0.and_then(|k| compare::model(k, t_star_max.max(2.0), &settings).ok());
    let comparison = Comparison {
        kappa0: sim.kappa0,
        model_critical_length_star: model.as_ref().and_then(|m| m.critical_length_star),
        measured_critical_length_star_mean: lc_mean,
        measured_critical_length_star_std: lc_std,
        force_rms_difference_star: model.as_ref().and_then(|m| rms_difference(&masters[1], m)),
        fitted_kappa0,
        fitted_force_rms_difference_star: fitted
            .as_ref()
            .and_then(|m| rms_difference(&masters[1], m)),
    };
    times.simulation_s = pipeline::since(t);

    // Outputs.
    let t = Instant::now();
    let err = out_err;
    std::fs::create_dir_all(out).map_err(|e| {
        err(OutputError::Io {
            path: out.clone(),
            source: e,
        })
    })?;
    write_json(&out.join("friction.json"), &friction).map_err(err)?;
    for p in &processed {
        let dir = out.join("runs").join(&p.run.measurement.run_id);
        timeseries(&dir.join("timeseries.csv"), p).map_err(err)?;
        run_figures(&dir, p, setup).map_err(err)?;
    }
    write_summary(&out.join("summary.csv"), &outcomes, &processed, "").map_err(err)?;
    // The repeats at each speed, on the dimensionless axes.
    let (speeds, _) = speed_colours(&processed);
    let per_speed: Vec<(String, Master)> = speeds
        .iter()
        .flat_map(|&u| {
            let at: Vec<&Processed> = processed
                .iter()
                .filter(|p| p.run.measurement.nominal_speed_mm_s == u)
                .collect();
            let f: Vec<Curve> = at.iter().map(|p| p.force_star()).collect();
            let e: Vec<Curve> = at.iter().map(|p| p.energy_star()).collect();
            [
                (
                    format!("force_star_vs_time_star_at_{u}_mm_s"),
                    master::master(&f, &grid_star),
                ),
                (
                    format!("energy_star_vs_time_star_at_{u}_mm_s"),
                    master::master(&e, &grid_star),
                ),
            ]
        })
        .collect();
    write_master_csv(&out.join("master_curves.csv"), &masters, &per_speed).map_err(err)?;
    let figures = out.join("figures");
    master_figures(
        &figures,
        &processed,
        &masters,
        model.as_ref(),
        fitted.as_ref(),
    )
    .map_err(err)?;
    if let Some(m) = &model {
        simulation_figure(&figures.join("simulation"), m).map_err(err)?;
    }
    times.outputs_s = pipeline::since(t);
    write_html(
        &out.join("report.html"),
        &friction,
        &processed,
        &outcomes,
        &collapse,
        &comparison,
    )
    .map_err(err)?;
    let provenance = Provenance {
        crate_version: env!("CARGO_PKG_VERSION"),
        config: cfg.clone(),
        inputs: input_files(&dataset.root).map_err(err)?,
        stage_times_s: times,
        collapse,
        comparison,
        total_s: pipeline::since(start),
    };
    write_json(&out.join("provenance.json"), &provenance).map_err(err)?;
    Ok(Counts {
        ok: ok.len(),
        failed: outcomes.len() - ok.len(),
    })
}

fn out_err(e: OutputError) -> pipeline::ConfigError {
    pipeline::ConfigError::Refused(e.to_string())
}

fn mean_std(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.len() > 1)
        .then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), std)
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    output::write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        writeln!(w)
    })
}

fn write_summary(
    path: &Path,
    outcomes: &[RunOutcome],
    processed: &[Processed],
    extra: &str,
) -> Result<(), OutputError> {
    let rows = outcomes.iter().map(|o| match o {
        RunOutcome::Failed { run_id, message } => {
            let mut row = vec![run_id.clone(), "failed".into(), message.clone()];
            row.resize(SUMMARY_HEADER.len(), String::new());
            row
        }
        RunOutcome::Ok(r) => {
            let m = &r.measurement;
            let Some(p) = processed
                .iter()
                .find(|p| p.run.measurement.run_id == m.run_id)
            else {
                let mut row = vec![
                    m.run_id.clone(),
                    "failed".into(),
                    format!("not scaled: {extra}"),
                ];
                row.resize(SUMMARY_HEADER.len(), String::new());
                return row;
            };
            let s = &p.scaled;
            let mut warnings = m.warnings.clone();
            if s.speed_source == "nominal" {
                warnings.push("the speed could not be measured: the nominal speed is used".into());
            }
            vec![
                m.run_id.clone(),
                "ok".into(),
                warnings.join("; "),
                num(s.speed_mm_s),
                num(s.bending_length_mm),
                num(m.sync_offset_s),
                opt(s.critical_length_star()),
                num(s.peak_force_n / s.force_scale_n),
                num(m.nominal_speed_mm_s),
                m.repeat.to_string(),
                s.speed_source.into(),
                num(m.stop_time_s),
                num(s.peak_time_s),
                num(s.peak_force_n),
                opt(s.buckles.then_some(s.peak_length_mm).flatten()),
                p.run.frames.len().to_string(),
                p.run
                    .frames
                    .iter()
                    .filter(|f| f.energies.is_some())
                    .count()
                    .to_string(),
            ]
        }
    });
    output::write_csv_fields(path, &SUMMARY_HEADER, rows)
}

/// `master_curves.csv`: `curve,x,mean,std,runs`, the mean and spread
/// across all runs (dimensional: x in s, force in N, energy in N mm;
/// dimensionless: `_star`), then across the repeats at each speed.
fn write_master_csv(
    path: &Path,
    masters: &[Master; 4],
    per_speed: &[(String, Master)],
) -> Result<(), OutputError> {
    let names = [
        "force_n_vs_time_s",
        "force_star_vs_time_star",
        "energy_n_mm_vs_time_s",
        "energy_star_vs_time_star",
    ];
    let all = masters
        .iter()
        .zip(names.map(String::from))
        .chain(per_speed.iter().map(|(n, m)| (m, n.clone())));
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
    output::write_csv_fields(path, &["curve", "x", "mean", "std", "runs"], rows)
}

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

fn run_figures(dir: &Path, p: &Processed, setup: &crate::format::Setup) -> Result<(), OutputError> {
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

fn speed_colours(processed: &[Processed]) -> (Vec<f64>, impl Fn(f64) -> RGBColor) {
    let mut speeds: Vec<f64> = processed
        .iter()
        .map(|p| p.run.measurement.nominal_speed_mm_s)
        .collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    let s = speeds.clone();
    (speeds, move |u: f64| {
        plot::ramp_colour(s.iter().position(|&x| x == u).unwrap_or(0), s.len())
    })
}

fn master_figures(
    dir: &Path,
    processed: &[Processed],
    masters: &[Master; 4],
    model: Option<&Model>,
    fitted: Option<&Model>,
) -> Result<(), OutputError> {
    let (_, colour) = speed_colours(processed);
    let mut seen = Vec::new();
    let label = |p: &Processed, seen: &mut Vec<f64>| {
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
    for p in processed {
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

fn simulation_figure(stem: &Path, model: &Model) -> Result<(), OutputError> {
    save(&SimulationFigure { model }, stem)
}

/// An input file's identity.
#[derive(Debug, Clone, Serialize)]
pub struct InputFile {
    pub path: String,
    pub bytes: u64,
    pub sha256: String,
}

#[derive(Serialize)]
struct Provenance {
    crate_version: &'static str,
    config: PipelineConfig,
    inputs: Vec<InputFile>,
    stage_times_s: StageTimes,
    collapse: Collapse,
    comparison: Comparison,
    total_s: f64,
}

/// Every file of the dataset, sorted, with its size and SHA-256.
fn input_files(root: &Path) -> Result<Vec<InputFile>, OutputError> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
        for e in std::fs::read_dir(dir)? {
            let p = e?.path();
            if p.is_dir() {
                walk(&p, out)?;
            } else {
                out.push(p);
            }
        }
        Ok(())
    }
    let io = |source| OutputError::Io {
        path: root.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    walk(root, &mut files).map_err(io)?;
    files.sort();
    files
        .iter()
        .map(|p| {
            let bytes = std::fs::read(p).map_err(io)?;
            let hash = Sha256::digest(&bytes);
            Ok(InputFile {
                path: p.strip_prefix(root).unwrap_or(p).display().to_string(),
                bytes: bytes.len() as u64,
                sha256: hash.iter().map(|b| format!("{b:02x}")).collect(),
            })
        })
        .collect()
}

fn write_html(
    path: &Path,
    friction: &FrictionReport,
    processed: &[Processed],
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
            RunOutcome::Ok(r) => {
                if let Some(p) = processed.iter().find(|p| p.run.measurement.run_id == r.measurement.run_id) {
                    let s = &p.scaled;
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
    for p in processed {
        let id = &p.run.measurement.run_id;
        h.push_str(&format!("<h3>{id}</h3><p><img src=\"runs/{id}/force_energy.png\"><img src=\"runs/{id}/shapes.png\" style=\"max-width:600px\"></p>\n"));
    }
    output::write_atomic(path, |w| w.write_all(h.as_bytes()))
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
