//! The pipeline's settings against a synthetic campaign's truth: the
//! number of modes (fixed 1 to 10, and the adaptive choices), the sub-pixel
//! method, the smoothing along the wire, frame decimation; for each, the
//! centreline, energy, zeta and critical-length errors and the frames per
//! second of measuring and fitting.

use std::path::Path;
use std::time::Instant;

use anyhow::Context;

use rayon::prelude::*;

use super::pareto;
use super::table::{self, Column, Shown, Table};
use crate::campaign::{friction, scaling};
use crate::config::{FrictionConfig, ModesConfig, PipelineConfig, SimulationConfig};
use crate::measure::MeasureSettings;
use crate::model::ModelSettings;
use crate::physics::fit::ModeChoice;
use crate::physics::RunResult;
use crate::pipeline;
use crate::progress::Silent;
use crate::recording::Dataset;
use crate::synth::truth::Truth;
use crate::vision::{BackgroundMethod, Subpixel};

/// One setting of the pipeline.
#[derive(Debug, Clone)]
pub struct Setting {
    /// Name in the table.
    pub name: String,
    /// Measurement settings.
    pub measure: MeasureSettings,
    /// Mode-fit settings.
    pub modes: ModesConfig,
    /// Whether these are the defaults of pipeline.toml.
    pub default: bool,
}

/// The settings compared: each differs from the default in one thing.
pub fn grid() -> Vec<Setting> {
    let base = Setting {
        name: "default (bic, gaussian, 12 rows)".into(),
        measure: MeasureSettings::default(),
        modes: ModesConfig::default(),
        default: true,
    };
    let mut out = vec![base.clone()];
    let with = |name: String, f: &dyn Fn(&mut Setting)| {
        let mut s = base.clone();
        s.name = name;
        s.default = false;
        f(&mut s);
        s
    };
    out.push(with("modes gcv".into(), &|s| {
        s.modes.choice = ModeChoice::Gcv
    }));
    for n in [1, 2, 3, 4, 6, 8, 10] {
        out.push(with(format!("modes fixed {n}"), &|s| {
            s.modes.choice = ModeChoice::Fixed;
            s.modes.max_modes = n;
        }));
    }
    out.push(with("subpixel pixel".into(), &|s| {
        s.measure.trace.subpixel = Subpixel::Pixel
    }));
    out.push(with("subpixel parabola".into(), &|s| {
        s.measure.trace.subpixel = Subpixel::Parabola
    }));
    for rows in [0, 6, 18] {
        out.push(with(format!("along-wire fit {rows} rows"), &|s| {
            s.measure.trace.fit_half_rows = rows
        }));
    }
    out.push(with("no smoothing".into(), &|s| {
        s.measure.trace.smoothing_px = 0.0;
        s.measure.trace.smoothing_across_px = 0.0;
    }));
    out.push(with("smoothing 2 px".into(), &|s| {
        s.measure.trace.smoothing_px = 2.0;
        s.measure.trace.smoothing_across_px = 2.0;
    }));
    out.push(with("background median".into(), &|s| {
        s.measure.background = BackgroundMethod::Median
    }));
    for (every, name) in [(2, "every 2nd frame"), (3, "every 3rd frame")] {
        out.push(with(name.into(), &|s| s.measure.trace_every = every));
    }
    out
}

/// One setting's errors and speed.
#[derive(Debug, Clone)]
pub struct Row {
    /// The setting's name.
    pub name: String,
    /// Whether it is the default.
    pub default: bool,
    /// Measuring and fitting every run (s).
    pub wall_s: f64,
    /// Frames decoded per second.
    pub fps: f64,
    /// Centreline RMS error over every traced row (px).
    pub centreline_rms_px: f64,
    /// Energy RMS relative error on frames whose true energy exceeds 0.05 N mm.
    pub energy_rel_rms: f64,
    /// |zeta - truth| / truth.
    pub zeta_rel_err: f64,
    /// Mean |critical length - truth| over the runs that buckle (l).
    pub critical_abs_err: f64,
    /// Mean number of modes per fitted view.
    pub modes_mean: f64,
}

impl Table for Row {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "setting",
            head: "setting",
            width: -34,
            shown: Shown::Plain,
            value: |r| r.name.as_str().into(),
        },
        Column {
            csv: "wall_s",
            head: "wall s",
            width: 8,
            shown: Shown::Fixed(3),
            value: |r| r.wall_s.into(),
        },
        Column {
            csv: "frames_per_s",
            head: "frames/s",
            width: 8,
            shown: Shown::Fixed(0),
            value: |r| r.fps.into(),
        },
        Column {
            csv: "centreline_rms_px",
            head: "line px",
            width: 11,
            shown: Shown::Fixed(4),
            value: |r| r.centreline_rms_px.into(),
        },
        Column {
            csv: "energy_rel_rms",
            head: "energy",
            width: 9,
            shown: Shown::Fixed(4),
            value: |r| r.energy_rel_rms.into(),
        },
        Column {
            csv: "zeta_rel_err",
            head: "zeta",
            width: 9,
            shown: Shown::Fixed(5),
            value: |r| r.zeta_rel_err.into(),
        },
        Column {
            csv: "critical_length_abs_err_star",
            head: "L_cr/l",
            width: 9,
            shown: Shown::Fixed(4),
            value: |r| r.critical_abs_err.into(),
        },
        Column {
            csv: "modes_mean",
            head: "modes",
            width: 6,
            shown: Shown::Fixed(2),
            value: |r| r.modes_mean.into(),
        },
        Column {
            csv: "default",
            head: "default",
            width: 7,
            shown: Shown::Plain,
            value: |r| r.default.into(),
        },
    ];
}

/// `spaghetti bench pipeline`: every setting of [`grid`] on the campaign
/// at `data` against its `truth.json`; the table, `out/bench_pipeline.csv`
/// and the Pareto fronts' figures.
pub fn command(data: &Path, out: &Path) -> anyhow::Result<()> {
    let dataset = Dataset::open(data)?;
    let truth_path = data.join("truth.json");
    let truth: Truth = serde_json::from_str(
        &std::fs::read_to_string(&truth_path)
            .with_context(|| format!("{}", truth_path.display()))?,
    )
    .with_context(|| format!("{}", truth_path.display()))?;
    println!("{}", table::header::<Row>());
    let mut rows = Vec::new();
    for setting in grid() {
        let row = bench_setting(&dataset, &truth, &setting).map_err(anyhow::Error::msg)?;
        println!("{}", table::line(&row));
        rows.push(row);
    }
    let path = out.join("bench_pipeline.csv");
    table::write_csv(&path, &rows)?;
    fronts(&rows, out)?;
    eprintln!("wrote {} and its plots", path.display());
    Ok(())
}

/// The Pareto fronts of the energy and the centreline errors against time
/// (printed and drawn into `out`), and the settings no other beats in time
/// and every error at once.
fn fronts(rows: &[Row], out: &Path) -> anyhow::Result<()> {
    type Metric = fn(&Row) -> f64;
    let metrics: [(&str, &str, &str, Metric); 2] = [
        (
            "bench_pipeline_energy",
            "pipeline: energy error against time",
            "energy RMS relative error",
            |r| r.energy_rel_rms,
        ),
        (
            "bench_pipeline_centreline",
            "pipeline: centreline error against time",
            "centreline RMS error (px)",
            |r| r.centreline_rms_px,
        ),
    ];
    for (stem, title, label, metric) in metrics {
        let points: Vec<pareto::Point> = rows
            .iter()
            .map(|r| pareto::Point {
                name: r.name.clone(),
                cost: r.wall_s,
                error: metric(r).max(1e-6),
                default: r.default,
            })
            .collect();
        let on_front = pareto::front_names(&points);
        println!(
            "Pareto front of {label} against wall time: {}",
            on_front.join(", ")
        );
        pareto::save(
            &out.join(stem),
            &pareto::ParetoFigure {
                title: title.into(),
                cost_label: "wall time, all runs (s)".into(),
                error_label: label.into(),
                points: &points,
            },
        )?;
    }
    let objectives: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            vec![
                r.wall_s,
                r.centreline_rms_px,
                r.energy_rel_rms,
                r.zeta_rel_err,
                r.critical_abs_err,
            ]
        })
        .collect();
    let kept: Vec<&str> = rows
        .iter()
        .zip(pareto::non_dominated(&objectives))
        .filter(|(_, kept)| *kept)
        .map(|(r, _)| r.name.as_str())
        .collect();
    println!(
        "Not beaten in time and all four errors at once: {}",
        kept.join(", ")
    );
    Ok(())
}

/// Measure one setting on `dataset` against `truth`.
pub fn bench_setting(dataset: &Dataset, truth: &Truth, setting: &Setting) -> Result<Row, String> {
    let cfg = PipelineConfig {
        measure: setting.measure,
        modes: setting.modes,
        ..Default::default()
    };
    // The best of three timings: the machine is shared, and a setting's
    // cost is what it needs, not what its neighbours take.
    let mut wall_s = f64::INFINITY;
    let mut runs: Vec<RunResult> = Vec::new();
    for _ in 0..3 {
        let start = Instant::now();
        runs = dataset
            .run_ids
            .par_iter()
            .map(|id| {
                pipeline::process_run(dataset, id, &cfg, &Silent)
                    .map_err(|e| format!("run {id}: {e}"))
            })
            .collect::<Result<_, _>>()?;
        wall_s = wall_s.min(start.elapsed().as_secs_f64());
    }
    let frames: usize = runs.iter().map(|r| r.measurement.frames_decoded).sum();

    let (mut sq, mut n) = (0.0, 0usize);
    let (mut esq, mut en) = (0.0, 0usize);
    let (mut modes, mut fits) = (0usize, 0usize);
    for r in &runs {
        let t = truth
            .runs
            .iter()
            .find(|t| t.run_id == r.measurement.run_id)
            .ok_or_else(|| format!("no truth for {}", r.measurement.run_id))?;
        for f in &r.frames {
            let ft = &t.frames[f.measurement.index];
            for (trace, view) in f.measurement.traces.iter().zip(&ft.views) {
                for &[col, row] in &trace.points {
                    let i = (row.round() as i64 - view.first_row) as usize;
                    if let Some(Some(c)) = view.cols.get(i) {
                        sq += (col - c).powi(2);
                        n += 1;
                    }
                }
            }
            if let Some(e) = f.energies {
                if ft.energy_n_mm > 0.05 {
                    esq += ((e.energy_n_mm - ft.energy_n_mm) / ft.energy_n_mm).powi(2);
                    en += 1;
                }
            }
            for m in f.modes_used.iter().flatten() {
                modes += m;
                fits += 1;
            }
        }
    }
    let peaks: Vec<scaling::Scaled> = runs
        .iter()
        .map(|r| scaling::peak(r, dataset.setup.wire.extrusion_length_mm))
        .collect();
    let refs: Vec<scaling::ScaledRun> = runs
        .iter()
        .zip(&peaks)
        .map(|(run, scaled)| scaling::ScaledRun { run, scaled })
        .collect();
    // A setting too noisy to find straight frames cannot fit zeta: its
    // error is NaN, and the critical lengths are scaled with the truth's.
    let (zeta_rel_err, zeta_pa_s) = match friction::from_slow_runs(
        &refs,
        truth.bending_rigidity_n_mm2,
        &FrictionConfig::default(),
        &ModelSettings::from_config(&SimulationConfig::default()),
    ) {
        Ok(f) => ((f.zeta_pa_s / truth.zeta_pa_s - 1.0).abs(), f.zeta_pa_s),
        Err(_) => (f64::NAN, truth.zeta_pa_s),
    };
    let zeta = zeta_pa_s / crate::campaign::friction::PA_S_PER_N_S_MM2;
    let (mut ce, mut cn) = (0.0, 0usize);
    for (r, peak) in runs.iter().zip(&peaks) {
        let t = truth
            .runs
            .iter()
            .find(|t| t.run_id == r.measurement.run_id)
            .expect("checked above");
        // The peaks found above, scaled with this zeta.
        let mut s = peak.clone();
        s.scales = Some(scaling::Scales::new(
            truth.bending_rigidity_n_mm2,
            zeta,
            s.speed_mm_s,
        ));
        match (t.critical_length_star, s.critical_length_star()) {
            (Some(a), Some(b)) => {
                ce += (a - b).abs();
                cn += 1;
            }
            // A missed or spurious buckling costs a whole bending length.
            (Some(_), None) | (None, Some(_)) => {
                ce += 1.0;
                cn += 1;
            }
            (None, None) => {}
        }
    }
    Ok(Row {
        name: setting.name.clone(),
        default: setting.default,
        wall_s,
        fps: frames as f64 / wall_s,
        centreline_rms_px: (sq / n.max(1) as f64).sqrt(),
        energy_rel_rms: (esq / en.max(1) as f64).sqrt(),
        zeta_rel_err,
        critical_abs_err: ce / cn.max(1) as f64,
        modes_mean: modes as f64 / fits.max(1) as f64,
    })
}
