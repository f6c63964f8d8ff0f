//! The pipeline's settings against a synthetic campaign's truth: the
//! number of modes (fixed 1 to 10, and the adaptive choices), the sub-pixel
//! method, the smoothing along the wire, frame decimation; for each, the
//! centreline, energy, zeta and critical-length errors and the frames per
//! second of measuring and fitting.

use std::time::Instant;

use rayon::prelude::*;

use crate::campaign::{friction, scaling};
use crate::config::{FrictionConfig, ModesConfig, PipelineConfig};
use crate::measure::MeasureSettings;
use crate::physics::fit::ModeChoice;
use crate::physics::RunResult;
use crate::pipeline::{self, Silent};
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

/// Header of `bench_pipeline.csv`.
pub const HEADER: [&str; 9] = [
    "setting",
    "wall_s",
    "frames_per_s",
    "centreline_rms_px",
    "energy_rel_rms",
    "zeta_rel_err",
    "critical_length_abs_err_star",
    "modes_mean",
    "default",
];

impl Row {
    /// The row as CSV fields, in the order of [`HEADER`].
    pub fn fields(&self) -> Vec<String> {
        vec![
            self.name.clone(),
            format!("{:.4}", self.wall_s),
            format!("{:.1}", self.fps),
            format!("{:.4}", self.centreline_rms_px),
            format!("{:.4}", self.energy_rel_rms),
            format!("{:.5}", self.zeta_rel_err),
            format!("{:.4}", self.critical_abs_err),
            format!("{:.2}", self.modes_mean),
            self.default.to_string(),
        ]
    }
    /// The header of the printed table.
    pub fn table_header() -> String {
        format!(
            "{:<34} {:>8} {:>8} {:>11} {:>9} {:>9} {:>9} {:>6}",
            "setting", "wall s", "frames/s", "line px", "energy", "zeta", "L_cr/l", "modes"
        )
    }
    /// The row as a line of the printed table.
    pub fn table_line(&self) -> String {
        format!(
            "{:<34} {:>8.3} {:>8.0} {:>11.4} {:>9.4} {:>9.5} {:>9.4} {:>6.2}",
            self.name,
            self.wall_s,
            self.fps,
            self.centreline_rms_px,
            self.energy_rel_rms,
            self.zeta_rel_err,
            self.critical_abs_err,
            self.modes_mean
        )
    }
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
