//! The pipeline on random rigs ([`crate::synth::rig`]), each scored against
//! its truth: zeta and its interval, the sync, the critical lengths and
//! their intervals, the energy after buckling, spurious energy on frames
//! before it, and runs lost. `spaghetti bench robustness --campaigns N`
//! prints each error's distribution; `tests/robustness.rs` holds a few rigs
//! to the targets.

use std::path::Path;

use super::table::{self, Column, Shown, Table};
use crate::config::PipelineConfig;
use crate::pipeline::{self, RunOutcome};
use crate::progress::Silent;
use crate::results::Campaign;
use crate::synth::truth::Truth;
use crate::synth::{self, rig, SynthConfig};

/// One random rig's errors against its truth.
#[derive(Debug, Clone)]
pub struct RigScore {
    /// The rig's seed.
    pub seed: u64,
    /// Frames per second and exposure as a fraction of the period.
    pub fps: f64,
    /// Exposure over the frame period.
    pub exposure_fraction: f64,
    /// Runs, and runs measured.
    pub runs: usize,
    /// Runs the pipeline measured.
    pub runs_ok: usize,
    /// Campaign-level results not made.
    pub problems: Vec<String>,
    /// zeta's relative error; NaN when not fitted.
    pub zeta_rel_err: f64,
    /// Whether zeta's 95 % interval holds the truth.
    pub zeta_covered: bool,
    /// zeta's interval half-width, relative.
    pub zeta_half_width: f64,
    /// Worst sync error over the runs, in frame periods.
    pub sync_err_frames: f64,
    /// The sync's physical limit for this exposure (frame periods): 0.05
    /// inside an exposure, half the dark gap in it.
    pub sync_limit_frames: f64,
    /// Worst critical-length error (l) over runs that buckle in truth and
    /// were found to; NaN when none.
    pub critical_err: f64,
    /// Runs whose buckling was missed or invented.
    pub critical_wrong: usize,
    /// Of those, the runs that said so (a borderline note or an undecided peak).
    pub critical_wrong_flagged: usize,
    /// Critical-length intervals holding the truth, and intervals.
    pub critical_covered: [usize; 2],
    /// RMS relative error of the energy after the force peak at the
    /// fastest speed (frames with a true energy above 0.5 B/l), all of
    /// them: those flagged `basis_limited` too (their energy has the
    /// residual's curvature added).
    pub energy_after_rms: f64,
    /// Of those frames after the peak, how many were flagged
    /// `basis_limited`, and how many there were.
    pub energy_after_limited: [usize; 2],
    /// Worst |E - E_true| (B/l) over frames between 1 and 6 l before the peak.
    pub spurious_max_star: f64,
    /// Frames before the stop with a true energy over 0.005 B/l, not
    /// `basis_limited`, whose energy is within 1.96 of its
    /// `energy_se_n_mm` of the truth, and such frames.
    pub energy_covered: [usize; 2],
    /// The camera: the file's bits per sample, the sensor's significant
    /// bits, and the background at a view's centre (8-bit scale).
    pub camera_bits: [u32; 2],
    /// The background's brightness (grey levels of 255).
    pub brightness: f64,
    /// The DAQ's bits.
    pub daq_bits: u32,
    /// DAQ samples per frame period.
    pub samples_per_frame: f64,
    /// Mains hum on the load channel, in noise sigmas (0: none).
    pub hum_sigmas: f64,
    /// The worst run's force error: the RMS over its frames of `force_n`
    /// against the true force at the frame's time, over the run's RMS
    /// true force.
    pub force_err_rel: f64,
    /// The noise floor beside it: the load cell's noise (N) over the
    /// square root of the samples in a frame period, over the same RMS
    /// force (the worst run's).
    pub force_floor_rel: f64,
    /// The worst run's length error: the RMS over its frames longer than
    /// 20 % of the extrusion of the length's relative error.
    pub length_err_rel: f64,
}

/// Make rig `seed` in `dir`, run the pipeline on it, score it.
pub fn score_rig(seed: u64, dir: &Path) -> Result<RigScore, String> {
    score_config(seed, &rig::random_rig(seed), dir)
}

/// Make the campaign `cfg` of seed `seed` in `dir`, run the pipeline on
/// it, score it.
pub fn score_config(seed: u64, cfg: &synth::SynthConfig, dir: &Path) -> Result<RigScore, String> {
    let data = dir.join(format!("rig{seed}"));
    let truth = synth::write_campaign(cfg, seed, "bench robustness", &data, &Silent)
        .map_err(|e| e.to_string())?;
    let pc = PipelineConfig {
        data: data.clone(),
        out: dir.join(format!("out{seed}")),
        ..PipelineConfig::default()
    };
    let campaign = pipeline::run(&pc, &Silent).map_err(|e| e.to_string())?;
    score_campaign(seed, cfg, &truth, &campaign)
}

/// The errors of `campaign`, the pipeline's results on the synthetic
/// campaign `cfg` made with `seed`, against its `truth`.
pub fn score_campaign(
    seed: u64,
    cfg: &SynthConfig,
    truth: &Truth,
    campaign: &Campaign,
) -> Result<RigScore, String> {
    let period = 1.0 / cfg.camera.fps;
    let exposure_fraction = cfg.camera.exposure_s * cfg.camera.fps;
    let b = cfg.rig.bending_rigidity_n_mm2;
    let (zeta_rel_err, zeta_covered, zeta_half_width) = zeta_errors(campaign, truth);
    let fastest = cfg.campaign.speeds_mm_s.iter().copied().fold(0.0, f64::max);
    let mut score = RigScore {
        seed,
        fps: cfg.camera.fps,
        exposure_fraction,
        runs: campaign.outcomes.len(),
        runs_ok: campaign.runs_ok(),
        problems: campaign.problems.clone(),
        zeta_rel_err,
        zeta_covered,
        zeta_half_width,
        sync_err_frames: 0.0,
        sync_limit_frames: 0.05f64.max((1.0 - exposure_fraction) / 2.0),
        critical_err: f64::NAN,
        critical_wrong: 0,
        critical_wrong_flagged: 0,
        critical_covered: [0, 0],
        energy_after_rms: f64::NAN,
        energy_after_limited: [0, 0],
        spurious_max_star: 0.0,
        energy_covered: [0, 0],
        camera_bits: [cfg.render.bit_depth, cfg.render.sensor_bits()],
        brightness: cfg.render.brightness,
        daq_bits: cfg.daq.bits,
        samples_per_frame: cfg.daq.rate_hz / cfg.camera.fps,
        hum_sigmas: cfg.daq.hum_counts / cfg.daq.load_noise_counts,
        force_err_rel: 0.0,
        force_floor_rel: 0.0,
        // NaN until a run is scored (`max` keeps the other operand of a NaN).
        length_err_rel: f64::NAN,
    };
    let (mut esq, mut en) = (0.0, 0usize);
    for o in &campaign.outcomes {
        let RunOutcome::Ok {
            run,
            scaled: Some(s),
        } = o
        else {
            continue;
        };
        let m = &run.measurement;
        let t = truth
            .runs
            .iter()
            .find(|t| t.run_id == m.run_id)
            .ok_or("a run without truth")?;
        score.sync_err_frames = score
            .sync_err_frames
            .max((m.sync_offset_s - t.sync_offset_s).abs() / period);
        // Whether it buckled needs no zeta; where, in l, does.
        if t.critical_length_star.is_some() != s.buckles() {
            score.critical_wrong += 1;
            score.critical_wrong_flagged +=
                usize::from(s.note.is_some() || s.undecided.is_some() || !m.implausible.is_empty());
        }
        if let (Some(a), Some(x)) = (t.critical_length_star, s.critical_length_star()) {
            let e = (a - x).abs();
            score.critical_err = if score.critical_err.is_nan() {
                e
            } else {
                score.critical_err.max(e)
            };
            if let Some([lo, hi]) = s.critical_length_star_interval() {
                score.critical_covered[1] += 1;
                score.critical_covered[0] += usize::from(lo <= a && a <= hi);
            }
        }
        let [force, floor, length] = run_errors(run, t, cfg);
        score.force_err_rel = score.force_err_rel.max(force);
        score.force_floor_rel = score.force_floor_rel.max(floor);
        score.length_err_rel = score.length_err_rel.max(length);
        let l = t.bending_length_mm;
        let peak_s = s.peak.map_or(f64::INFINITY, |p| p.time_s);
        for f in &run.frames {
            let (Some(e), Some(ft)) = (f.energies, t.frames.get(f.measurement.index)) else {
                continue;
            };
            let scale = b / l;
            if f.measurement.time_s < peak_s && (l..=6.0 * l).contains(&ft.length_mm) {
                score.spurious_max_star = score
                    .spurious_max_star
                    .max((e.energy_n_mm - ft.energy_n_mm).abs() / scale);
            }
            if ft.time_s <= t.stop_time_s
                && ft.energy_n_mm > 0.005 * scale
                && !f.basis_limited
                && e.energy_se_n_mm.is_finite()
            {
                score.energy_covered[1] += 1;
                score.energy_covered[0] +=
                    usize::from((e.energy_n_mm - ft.energy_n_mm).abs() <= 1.96 * e.energy_se_n_mm);
            }
            if m.nominal_speed_mm_s == fastest
                && f.measurement.time_s > peak_s
                && ft.energy_n_mm > 0.5 * scale
            {
                score.energy_after_limited[1] += 1;
                score.energy_after_limited[0] += usize::from(f.basis_limited);
                esq += (e.energy_n_mm / ft.energy_n_mm - 1.0).powi(2);
                en += 1;
            }
        }
    }
    if en > 0 {
        score.energy_after_rms = (esq / en as f64).sqrt();
    }
    Ok(score)
}

/// zeta's relative error, whether its 95 % interval holds the truth, and
/// the interval's half-width over zeta (NaN, false, NaN without zeta).
fn zeta_errors(campaign: &Campaign, truth: &Truth) -> (f64, bool, f64) {
    match &campaign.friction {
        Some(Ok(f)) => {
            let [lo, hi] = f
                .fit
                .as_ref()
                .map_or([f.zeta_pa_s; 2], |x| x.interval_95_pa_s);
            (
                f.zeta_pa_s / truth.zeta_pa_s - 1.0,
                lo <= truth.zeta_pa_s && truth.zeta_pa_s <= hi,
                (hi - lo) / 2.0 / f.zeta_pa_s,
            )
        }
        _ => (f64::NAN, false, f64::NAN),
    }
}

/// A run's force error, its noise floor and its length error, as
/// [`RigScore`] defines them.
fn run_errors(
    run: &crate::physics::RunResult,
    truth: &crate::synth::truth::RunTruth,
    cfg: &crate::synth::SynthConfig,
) -> [f64; 3] {
    let (mut fsq, mut tsq, mut n) = (0.0, 0.0, 0usize);
    let (mut lsq, mut ln) = (0.0, 0usize);
    let min_length = 0.2 * cfg.rig.extrusion_length_mm;
    for f in &run.frames {
        let m = &f.measurement;
        let Some(ft) = truth.frames.get(m.index) else {
            continue;
        };
        if let Some(force) = m.force_n {
            fsq += (force - ft.force_n).powi(2);
            tsq += ft.force_n.powi(2);
            n += 1;
        }
        if let Some(l) = m.length_mm.filter(|_| ft.length_mm > min_length) {
            lsq += (l / ft.length_mm - 1.0).powi(2);
            ln += 1;
        }
    }
    let rms_force = (tsq / n.max(1) as f64).sqrt();
    let noise_n = cfg.daq.load_noise_counts * cfg.daq.load_n_per_count;
    let floor = noise_n / (cfg.daq.rate_hz / cfg.camera.fps).sqrt() / rms_force;
    // No frame's length measured: NaN, not a perfect 0.
    let length = if ln == 0 {
        f64::NAN
    } else {
        (lsq / ln as f64).sqrt()
    };
    [(fsq / tsq).sqrt(), floor, length]
}

impl Table for RigScore {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "seed",
            head: "seed",
            width: 5,
            shown: Shown::Plain,
            value: |r| r.seed.into(),
        },
        Column {
            csv: "fps",
            head: "fps",
            width: 6,
            shown: Shown::Fixed(1),
            value: |r| r.fps.into(),
        },
        Column {
            csv: "exposure_fraction",
            head: "exp",
            width: 5,
            shown: Shown::Fixed(2),
            value: |r| r.exposure_fraction.into(),
        },
        Column {
            csv: "runs",
            head: "runs",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.runs.into(),
        },
        Column {
            csv: "runs_ok",
            head: "ok",
            width: 3,
            shown: Shown::Plain,
            value: |r| r.runs_ok.into(),
        },
        Column {
            csv: "zeta_rel_err",
            head: "zeta err",
            width: 9,
            shown: Shown::SignedPercent(3),
            value: |r| r.zeta_rel_err.into(),
        },
        Column {
            csv: "zeta_covered",
            head: "covered",
            width: 7,
            shown: Shown::Plain,
            value: |r| r.zeta_covered.into(),
        },
        Column {
            csv: "zeta_half_width",
            head: "zeta hw",
            width: 8,
            shown: Shown::Percent(3),
            value: |r| r.zeta_half_width.into(),
        },
        Column {
            csv: "sync_err_frames",
            head: "sync",
            width: 7,
            shown: Shown::Fixed(3),
            value: |r| r.sync_err_frames.into(),
        },
        Column {
            csv: "sync_limit_frames",
            head: "limit",
            width: 7,
            shown: Shown::Fixed(3),
            value: |r| r.sync_limit_frames.into(),
        },
        Column {
            csv: "critical_err_star",
            head: "Lcr err",
            width: 7,
            shown: Shown::Fixed(3),
            value: |r| r.critical_err.into(),
        },
        Column {
            csv: "critical_wrong",
            head: "wrong",
            width: 5,
            shown: Shown::Plain,
            value: |r| r.critical_wrong.into(),
        },
        Column {
            csv: "energy_after_rel_rms",
            head: "E after",
            width: 8,
            shown: Shown::Percent(1),
            value: |r| r.energy_after_rms.into(),
        },
        Column {
            csv: "energy_after_limited",
            head: "lim",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.energy_after_limited[0].into(),
        },
        Column {
            csv: "energy_after_frames",
            head: "of",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.energy_after_limited[1].into(),
        },
        Column {
            csv: "spurious_max_star",
            head: "spurious",
            width: 9,
            shown: Shown::Fixed(4),
            value: |r| r.spurious_max_star.into(),
        },
        Column {
            csv: "energy_covered",
            head: "E cov",
            width: 5,
            shown: Shown::Fixed(2),
            value: |r| (r.energy_covered[0] as f64 / r.energy_covered[1].max(1) as f64).into(),
        },
        Column {
            csv: "energy_interval_frames",
            head: "of",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.energy_covered[1].into(),
        },
        Column {
            csv: "file_bits",
            head: "file",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.camera_bits[0].into(),
        },
        Column {
            csv: "sensor_bits",
            head: "bits",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.camera_bits[1].into(),
        },
        Column {
            csv: "brightness_grey",
            head: "bright",
            width: 6,
            shown: Shown::Fixed(0),
            value: |r| r.brightness.into(),
        },
        Column {
            csv: "daq_bits",
            head: "daq",
            width: 3,
            shown: Shown::Plain,
            value: |r| r.daq_bits.into(),
        },
        Column {
            csv: "samples_per_frame",
            head: "s/fr",
            width: 5,
            shown: Shown::Fixed(0),
            value: |r| r.samples_per_frame.into(),
        },
        Column {
            csv: "hum_sigmas",
            head: "hum",
            width: 4,
            shown: Shown::Fixed(1),
            value: |r| r.hum_sigmas.into(),
        },
        Column {
            csv: "force_err_rel_rms",
            head: "F err",
            width: 7,
            shown: Shown::Percent(2),
            value: |r| r.force_err_rel.into(),
        },
        Column {
            csv: "force_floor_rel",
            head: "F floor",
            width: 7,
            shown: Shown::Percent(2),
            value: |r| r.force_floor_rel.into(),
        },
        Column {
            csv: "length_err_rel_rms",
            head: "L err",
            width: 6,
            shown: Shown::Percent(2),
            value: |r| r.length_err_rel.into(),
        },
    ];
}

/// `spaghetti bench robustness`: rigs 1 to `campaigns` scored, a line
/// each, then each error's distribution over them; `out/bench_robustness.csv`.
/// With `curved`, their naturally curved twins ([`rig::random_curved_rig`])
/// and `out/bench_robustness_curved.csv`.
pub fn command(campaigns: u64, out: &Path, curved: bool) -> anyhow::Result<()> {
    let work = tempfile::tempdir()?;
    println!("{}", table::header::<RigScore>());
    let mut rows = Vec::new();
    for seed in 1..=campaigns {
        let cfg = if curved {
            rig::random_curved_rig(seed)
        } else {
            rig::random_rig(seed)
        };
        match score_config(seed, &cfg, work.path()) {
            Ok(r) => {
                println!("{}", table::line(&r));
                rows.push(r);
            }
            Err(e) => println!("{seed:>5} failed: {e}"),
        }
        // Each rig's frames are deleted once scored (disk).
        let _ = std::fs::remove_dir_all(work.path().join(format!("rig{seed}")));
    }
    distributions(&rows);
    let path = out.join(if curved {
        "bench_robustness_curved.csv"
    } else {
        "bench_robustness.csv"
    });
    table::write_csv(&path, &rows)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Each error's median, 90th percentile and worst over the rigs, and the
/// intervals' coverage.
fn distributions(rows: &[RigScore]) {
    let dist = |name: &str, v: Vec<f64>| {
        let mut v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return println!("{name:>28}: none");
        }
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        println!(
            "{name:>28}: median {:.4}, 90 % {:.4}, max {:.4} (n = {})",
            q(0.5),
            q(0.9),
            v[v.len() - 1],
            v.len()
        );
    };
    dist(
        "|zeta error| (%)",
        rows.iter().map(|r| 100.0 * r.zeta_rel_err.abs()).collect(),
    );
    dist(
        "zeta half-width (%)",
        rows.iter().map(|r| 100.0 * r.zeta_half_width).collect(),
    );
    dist(
        "sync error - limit (frames)",
        rows.iter()
            .map(|r| r.sync_err_frames - r.sync_limit_frames)
            .collect(),
    );
    dist(
        "critical length error (l)",
        rows.iter().map(|r| r.critical_err).collect(),
    );
    dist(
        "energy after buckling (%)",
        rows.iter().map(|r| 100.0 * r.energy_after_rms).collect(),
    );
    dist(
        "spurious energy (B/l)",
        rows.iter().map(|r| r.spurious_max_star).collect(),
    );
    dist(
        "force error (% RMS)",
        rows.iter().map(|r| 100.0 * r.force_err_rel).collect(),
    );
    dist(
        "length error (% RMS)",
        rows.iter().map(|r| 100.0 * r.length_err_rel).collect(),
    );
    let covered = rows.iter().filter(|r| r.zeta_covered).count();
    let [ci, cn] = rows.iter().fold([0, 0], |a, r| {
        [a[0] + r.critical_covered[0], a[1] + r.critical_covered[1]]
    });
    let [ei, en] = rows.iter().fold([0, 0], |a, r| {
        [a[0] + r.energy_covered[0], a[1] + r.energy_covered[1]]
    });
    let lost: usize = rows.iter().map(|r| r.runs - r.runs_ok).sum();
    let wrong: usize = rows.iter().map(|r| r.critical_wrong).sum();
    println!(
        "zeta's 95 % interval holds the truth on {covered} of {} rigs; critical-length intervals {ci} of {cn}; runs lost {lost}; buckling missed or invented {wrong}",
        rows.len()
    );
    println!(
        "energies within 1.96 standard errors of the truth: {ei} of {en} frames ({:.1} %; bent over 0.005 B/l, before the stop, not basis_limited)",
        100.0 * ei as f64 / en.max(1) as f64
    );
}
