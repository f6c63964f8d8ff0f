//! `spaghetti validate`: a rig's own error bars, before trusting it. A
//! synthetic twin of the user's campaign ([`twin`]: the same camera, ROIs,
//! scales, fps, exposure, DAQ, speeds and repeats, with the noise, light,
//! blur and shadow measured on its own frames ([`look`]), and zeta, B and
//! kappa0 from a first run of the pipeline), written a few times with
//! different seeds, each run through the same pipeline and scored against
//! its truth ([`crate::bench::robustness::score_campaign`]). What it gives
//! is the error to expect of each result on this rig, not a correction.

pub mod look;
pub mod twin;

use std::path::{Path, PathBuf};

use crate::bench::robustness::{score_campaign, RigScore};
use crate::bench::table::{self, Column, Shown, Table};
use crate::config::{self, PipelineConfig};
use crate::physics::RunResult;
use crate::progress::Progress;
use crate::results::RunOutcome;
use crate::synth::{self, SynthConfig};

/// One result's expected error over the twins.
#[derive(Debug, Clone, PartialEq)]
pub struct Expected {
    /// What is measured.
    pub quantity: &'static str,
    /// The error's unit, and over what it is taken.
    pub unit: &'static str,
    /// The median over the twins.
    pub median: f64,
    /// The worst twin's.
    pub worst: f64,
    /// What the error is to be read against (the force's noise floor, the
    /// sync's physical limit), in the same unit; NaN when nothing.
    pub reference: f64,
    /// What `reference` is.
    pub reference_is: &'static str,
    /// How many of the result's 95 % intervals held the truth, and how
    /// many intervals there were (zeta, critical lengths).
    pub covered: Option<[usize; 2]>,
}

impl Table for Expected {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "quantity",
            head: "quantity",
            width: -30,
            shown: Shown::Plain,
            value: |r| r.quantity.into(),
        },
        Column {
            csv: "median_error",
            head: "median",
            width: 9,
            shown: Shown::Fixed(4),
            value: |r| r.median.into(),
        },
        Column {
            csv: "worst_error",
            head: "worst",
            width: 9,
            shown: Shown::Fixed(4),
            value: |r| r.worst.into(),
        },
        Column {
            csv: "unit",
            head: " unit",
            width: -34,
            shown: Shown::Plain,
            value: |r| format!(" {}", r.unit).into(),
        },
        Column {
            csv: "reference",
            head: "against",
            width: 8,
            shown: Shown::Fixed(4),
            value: |r| Some(r.reference).filter(|x| x.is_finite()).into(),
        },
        Column {
            csv: "reference_is",
            head: " which is",
            width: -22,
            shown: Shown::Plain,
            value: |r| format!(" {}", r.reference_is).into(),
        },
        Column {
            csv: "intervals_holding_truth",
            head: "held",
            width: 6,
            shown: Shown::Plain,
            value: |r| r.covered.map(|c| c[0]).into(),
        },
        Column {
            csv: "intervals",
            head: "of",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.covered.map(|c| c[1]).into(),
        },
    ];
}

/// What `validate` made: the twin's parameters and what they came from,
/// each twin's score, and the expected errors over them.
#[derive(Debug)]
pub struct Validation {
    /// The twin's parameters (each twin is them with its own seed).
    pub twin: SynthConfig,
    /// What was measured, taken from the configuration, or not measured.
    pub notes: Vec<String>,
    /// The camera as measured.
    pub look: look::Look,
    /// Each twin's folder and its score, or why it could not be scored.
    pub scores: Vec<(PathBuf, Result<RigScore, String>)>,
    /// The expected errors, over the twins scored.
    pub expected: Vec<Expected>,
}

/// Why `validate` could not be done.
#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    /// The campaign could not be run.
    #[error(transparent)]
    Pipeline(#[from] crate::pipeline::PipelineError),
    /// The out folder is not one validate may write in.
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    /// The twin could not be made.
    #[error("{0}")]
    Twin(String),
}

/// Validate the campaign `cfg.data` with `twins` twins of seeds `seed..`,
/// kept in `out/twin-<seed>`.
pub fn validate(
    cfg: &PipelineConfig,
    out: &Path,
    twins: u64,
    seed: u64,
    progress: &dyn Progress,
) -> Result<Validation, ValidateError> {
    config::check_out_folder(&cfg.data, out)?;
    let campaign = crate::pipeline::run(cfg, progress)?;
    let runs: Vec<&RunResult> = campaign
        .outcomes
        .iter()
        .filter_map(|o| match o {
            RunOutcome::Ok { run, .. } => Some(&**run),
            RunOutcome::Failed { .. } => None,
        })
        .collect();
    let (look, mut notes) = look::measure(&campaign.dataset, &runs).map_err(ValidateError::Twin)?;
    let (twin, twin_notes) =
        twin::twin_config(&campaign, cfg, &look).map_err(ValidateError::Twin)?;
    notes.extend(twin_notes);
    std::fs::create_dir_all(out)
        .map_err(|e| ValidateError::Twin(format!("cannot write {}: {e}", out.display())))?;
    let mut scores = Vec::new();
    for s in seed..seed + twins {
        let dir = out.join(format!("twin-{s}"));
        let score = one_twin(&twin, s, &dir, cfg, progress);
        scores.push((dir, score));
    }
    let scored: Vec<&RigScore> = scores.iter().filter_map(|(_, s)| s.as_ref().ok()).collect();
    if scored.is_empty() {
        let why: Vec<String> = scores
            .iter()
            .filter_map(|(d, s)| Some(format!("{}: {}", d.display(), s.as_ref().err()?)))
            .collect();
        return Err(ValidateError::Twin(format!(
            "no twin could be scored: {}",
            why.join("; ")
        )));
    }
    let expected = expected(&scored);
    table::write_csv(&out.join("validate.csv"), &expected)
        .map_err(|e| ValidateError::Twin(e.to_string()))?;
    Ok(Validation {
        twin,
        notes,
        look,
        scores,
        expected,
    })
}

/// Write twin `seed` into `dir` (one a previous validate wrote is replaced;
/// anything else there is refused), run the pipeline on it, score it.
fn one_twin(
    twin: &SynthConfig,
    seed: u64,
    dir: &Path,
    cfg: &PipelineConfig,
    progress: &dyn Progress,
) -> Result<RigScore, String> {
    if dir.exists() {
        if !dir.join("truth.json").is_file() {
            return Err(format!(
                "{} exists and is not a twin (no truth.json): move it, or give another --out",
                dir.display()
            ));
        }
        std::fs::remove_dir_all(dir)
            .map_err(|e| format!("cannot replace {}: {e}", dir.display()))?;
    }
    let truth = synth::write_campaign(twin, seed, "spaghetti validate", dir, progress)
        .map_err(|e| e.to_string())?;
    let twin_cfg = PipelineConfig {
        data: dir.to_path_buf(),
        ..cfg.clone()
    };
    let campaign = crate::pipeline::run(&twin_cfg, progress).map_err(|e| e.to_string())?;
    score_campaign(seed, twin, &truth, &campaign)
}

/// Median and worst of `values` (NaNs left out); NaN when none.
fn median_worst(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    (
        crate::stats::median(&v),
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}

/// The expected errors over the twins' scores.
pub fn expected(scores: &[&RigScore]) -> Vec<Expected> {
    let row = |quantity, unit, f: &dyn Fn(&RigScore) -> f64| {
        let (median, worst) = median_worst(scores.iter().map(|s| f(s)));
        Expected {
            quantity,
            unit,
            median,
            worst,
            reference: f64::NAN,
            reference_is: "",
            covered: None,
        }
    };
    let sum = |f: &dyn Fn(&RigScore) -> [usize; 2]| {
        scores.iter().fold([0, 0], |a, s| {
            let c = f(s);
            [a[0] + c[0], a[1] + c[1]]
        })
    };
    let mut zeta = row("zeta", "% of zeta", &|s| 100.0 * s.zeta_rel_err.abs());
    zeta.covered = Some(sum(&|s| {
        [
            usize::from(s.zeta_covered),
            usize::from(s.zeta_rel_err.is_finite()),
        ]
    }));
    let mut force = row("force_n", "% RMS over frames, worst run", &|s| {
        100.0 * s.force_err_rel
    });
    force.reference = median_worst(scores.iter().map(|s| 100.0 * s.force_floor_rel)).0;
    force.reference_is = "noise floor";
    let mut critical = row("critical length", "l, worst run", &|s| s.critical_err);
    critical.covered = Some(sum(&|s| s.critical_covered));
    let mut sync = row("sync", "frame periods, worst run", &|s| s.sync_err_frames);
    sync.reference = median_worst(scores.iter().map(|s| s.sync_limit_frames)).0;
    sync.reference_is = "limit of the exposure";
    vec![
        zeta,
        row("extruded length", "% RMS over frames, worst run", &|s| {
            100.0 * s.length_err_rel
        }),
        force,
        row(
            "energy after buckling",
            "% RMS, frames of the fastest runs",
            &|s| 100.0 * s.energy_after_rms,
        ),
        row("energy before buckling", "B/l, worst frame 1-6 l", &|s| {
            s.spurious_max_star
        }),
        critical,
        sync,
        row("runs not measured", "runs of the campaign", &|s| {
            (s.runs - s.runs_ok) as f64
        }),
        row(
            "buckling missed or invented",
            "runs of the campaign",
            &|s| s.critical_wrong as f64,
        ),
    ]
}

/// The closing lines `validate` prints: the twin's rig, then the table.
pub fn summary_lines(v: &Validation, out: &Path) -> Vec<String> {
    let t = &v.twin;
    let l = &v.look;
    let pair = |x: [f64; 2]| format!("{:.4} to {:.4}", x[0], x[1]);
    // Per view, as setup.toml lists them.
    let list = |v: &[f64]| {
        v.iter()
            .zip(&t.camera.view)
            .map(|(x, view)| format!("{x:.3} ({})", view.name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut lines = vec![
        format!(
            "the twin: zeta {:.4} Pa s, B {:.4} N mm^2, kappa0 {} /l; speeds {} mm/s x {} repeats; {:.3} fps, exposure {:.3} ms",
            t.rig.zeta_pa_s,
            t.rig.bending_rigidity_n_mm2,
            format!(
                "{:.2e} to {:.2e}",
                t.campaign.kappa0_range[0], t.campaign.kappa0_range[1]
            ),
            t.campaign
                .speeds_mm_s
                .iter()
                .map(|u| format!("{u:.1}"))
                .collect::<Vec<_>>()
                .join(", "),
            t.campaign.repeats,
            t.camera.fps,
            1e3 * t.camera.exposure_s
        ),
        format!(
            "its camera, measured: {}-bit files, {} significant bits; light {:.1} (of 255) at a view's centre, slopes {}; noise {} grey levels; blur {} px; the wire's shadow {} px ({:.3} mm as a line); LED +{}",
            l.bit_depth,
            l.sensor_bits,
            l.brightness,
            pair(l.slopes),
            pair(l.noise_sigma),
            l.blur_sigma_px.as_ref().map_or("not measured".into(), |b| list(b)),
            l.shadow_px.as_ref().map_or("not measured".into(), |s| list(s)),
            t.rig.diameter_mm,
            l.led_peak.map_or("not measured".into(), |p| format!("{p:.0}")),
        ),
        format!(
            "its DAQ, measured: noise {:.3} counts, hum {:.2} counts at {} Hz, tare {} counts",
            t.daq.load_noise_counts,
            t.daq.hum_counts,
            t.daq.hum_hz,
            pair(t.daq.tare_count_range)
        ),
    ];
    lines.extend(v.notes.iter().map(|n| format!("note: {n}")));
    let scored = v.scores.iter().filter(|s| s.1.is_ok()).count();
    lines.push(format!(
        "expected errors on this rig, over {scored} twin(s) (median and worst):"
    ));
    lines.push(table::header::<Expected>());
    lines.extend(v.expected.iter().map(table::line));
    for (dir, s) in &v.scores {
        if let Err(e) = s {
            lines.push(format!("twin {} not scored: {e}", dir.display()));
        }
    }
    lines.push(format!(
        "the twins kept in {} (each with its truth.json and synth.toml; `spaghetti run --data {}` runs one); the table in {}",
        out.display(),
        v.scores.first().map_or(out.to_path_buf(), |s| s.0.clone()).display(),
        out.join("validate.csv").display()
    ));
    lines
}
