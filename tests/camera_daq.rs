//! What real cameras and DAQs write, one kind at a time against the same
//! recording written the usual way (data-samples' rig, a slow and a fast
//! run, the same seed: the same wire, light and noise draws): a 12-bit
//! sensor in 16-bit frames, a dim 8-bit exposure, the mirror view on the
//! left and listed first with the LED between the views, a 24-bit DAQ, and
//! mains hum on the load channel.

mod common;
use common::synth_and_run;
use spaghetti::pipeline::{Campaign, RunOutcome};
use spaghetti::synth::truth::Truth;
use spaghetti::synth::SynthConfig;

/// Data-samples' rig at 90 and 360 mm/s, one run each.
fn base() -> SynthConfig {
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
    cfg.campaign.repeats = 1;
    cfg
}

/// `cfg`'s campaign (seed 7) measured, with its truth.
fn measured(cfg: &SynthConfig) -> (tempfile::TempDir, Truth, Campaign) {
    synth_and_run(cfg, 7)
}

/// What a campaign's measurement comes to against its truth: zeta's
/// relative error, the worst run's RMS relative length error (frames over
/// 20 % of the extrusion), the fast run's critical length error (l), and
/// the worst run's RMS force error over its RMS force.
#[derive(Debug)]
struct Score {
    zeta: f64,
    length: f64,
    critical: f64,
    force: f64,
}

fn score(truth: &Truth, campaign: &Campaign, extrusion_mm: f64) -> Score {
    assert_eq!(campaign.counts().failed, 0, "{:?}", campaign.outcomes);
    let zeta = match &campaign.friction {
        Some(Ok(f)) => f.zeta_pa_s / truth.zeta_pa_s - 1.0,
        other => panic!("no zeta: {other:?}"),
    };
    let (mut length, mut force, mut critical) = (0.0f64, 0.0f64, 0.0f64);
    for o in &campaign.outcomes {
        let RunOutcome::Ok { run, scaled } = o else {
            unreachable!()
        };
        let t = truth
            .runs
            .iter()
            .find(|t| t.run_id == run.measurement.run_id)
            .unwrap();
        let (mut lsq, mut ln, mut fsq, mut tsq) = (0.0, 0, 0.0, 0.0);
        for f in &run.frames {
            let ft = &t.frames[f.measurement.index];
            if let Some(l) = f
                .measurement
                .length_mm
                .filter(|_| ft.length_mm > 0.2 * extrusion_mm)
            {
                lsq += (l / ft.length_mm - 1.0).powi(2);
                ln += 1;
            }
            if let Some(x) = f.measurement.force_n {
                fsq += (x - ft.force_n).powi(2);
                tsq += ft.force_n.powi(2);
            }
        }
        length = length.max((lsq / f64::from(ln)).sqrt());
        force = force.max((fsq / tsq).sqrt());
        if let (Some(a), Some(b)) = (
            t.critical_length_star,
            scaled.as_ref().and_then(|s| s.critical_length_star()),
        ) {
            critical = critical.max((a - b).abs());
        }
    }
    Score {
        zeta,
        length,
        critical,
        force,
    }
}

/// A score within the targets of issue 30.
fn assert_within_targets(s: &Score, what: &str) {
    assert!(s.zeta.abs() < 0.005, "{what}: zeta {:.3} %", 100.0 * s.zeta);
    assert!(
        s.length < 0.005,
        "{what}: length {:.3} % RMS",
        100.0 * s.length
    );
    assert!(
        s.critical < 0.1,
        "{what}: critical length {:.3} l off",
        s.critical
    );
    assert!(s.force < 0.01, "{what}: force {:.3} % RMS", 100.0 * s.force);
}

#[test]
fn a_12_bit_sensor_in_16_bit_frames_and_a_dim_8_bit_one_are_measured_as_the_usual_camera() {
    let cfg = base();
    let extrusion = cfg.rig.extrusion_length_mm;
    let (_a, truth, usual) = measured(&cfg);
    let usual = score(&truth, &usual, extrusion);
    eprintln!("8-bit, background 215: {usual:?}");
    assert_within_targets(&usual, "8-bit");
    // A 12-bit sensor written as 16-bit PNG: grey levels 0 to 4095, its
    // background about 3200 (the pipeline's grey levels under 16).
    let mut twelve = cfg.clone();
    twelve.render.bit_depth = 16;
    twelve.render.significant_bits = Some(12);
    twelve.render.brightness = 200.0;
    let (_b, truth, c) = measured(&twelve);
    let s = score(&truth, &c, extrusion);
    eprintln!("12 bits in 16: {s:?}");
    assert_within_targets(&s, "12 bits in 16");
    // A dim 8-bit camera: its background 40 of 255, the wire's shadow a
    // handful of grey levels, the noise lower as the light is.
    let mut dim = cfg.clone();
    dim.render.brightness = 40.0;
    dim.render.noise_sigma_range = [0.8, 1.0];
    dim.render.led_peak = 150.0;
    dim.render.outside = 4.0;
    let (_c, truth, c) = measured(&dim);
    let s = score(&truth, &c, extrusion);
    eprintln!("8-bit, background 40: {s:?}");
    assert_within_targets(&s, "dim 8-bit");
}

#[test]
fn the_mirror_on_the_left_listed_first_with_the_led_between_the_views_is_measured_alike() {
    let mut cfg = base();
    let extrusion = cfg.rig.extrusion_length_mm;
    // Mirror at columns 0..96, a 20 px gap holding the LED, the front at
    // 116..212; setup.toml lists the mirror first.
    let [front, mirror] = [cfg.camera.view[0].clone(), cfg.camera.view[1].clone()];
    let mut m = mirror.clone();
    m.roi = [0, 0, 96, 322].into();
    m.nozzle_px[0] -= 96.0;
    let mut f = front.clone();
    f.roi = [116, 0, 96, 322].into();
    f.nozzle_px[0] += 116.0;
    cfg.camera.view = vec![m, f];
    cfg.camera.width = 212;
    cfg.camera.led_roi = [100, 150, 12, 12].into();
    let (_a, truth, c) = measured(&cfg);
    let s = score(&truth, &c, extrusion);
    eprintln!("mirror left, LED between: {s:?}");
    assert_within_targets(&s, "mirror left");
    // The views are known by name: the front is the front.
    assert_eq!(c.dataset.setup.camera.view[0].name, "front");
}

#[test]
fn a_24_bit_daq_with_mains_hum_gives_the_forces_of_one_without() {
    let mut cfg = base();
    let extrusion = cfg.rig.extrusion_length_mm;
    // 24 bits at 2 kHz, the same force per count's span as the usual DAQ
    // over its range, and its noise: 0.7 of a 10-bit count.
    cfg.daq.bits = 24;
    cfg.daq.rate_hz = 2000.0;
    let per = f64::from(1u32 << 14);
    cfg.daq.load_n_per_count /= per;
    cfg.daq.tare_count_range = cfg.daq.tare_count_range.map(|c| c * per);
    cfg.daq.load_noise_counts *= per;
    cfg.daq.led_counts = cfg.daq.led_counts.map(|c| c * per);
    let (_a, truth, quiet) = measured(&cfg);
    let quiet_score = score(&truth, &quiet, extrusion);
    eprintln!("24-bit: {quiet_score:?}");
    assert_within_targets(&quiet_score, "24-bit");
    for hz in [50.0, 60.0] {
        let mut hum = cfg.clone();
        hum.daq.hum_counts = 2.0 * cfg.daq.load_noise_counts;
        hum.daq.hum_hz = hz;
        let (_b, truth, c) = measured(&hum);
        let s = score(&truth, &c, extrusion);
        eprintln!("24-bit, hum of 2 noise sigmas at {hz} Hz: {s:?}");
        assert_within_targets(&s, "hummed");
        // Found, and the same forces as without it, frame by frame, to a
        // quarter of the force's own error (their windows differ a little).
        for (a, b) in quiet.outcomes.iter().zip(&c.outcomes) {
            let (RunOutcome::Ok { run: a, .. }, RunOutcome::Ok { run: b, .. }) = (a, b) else {
                unreachable!()
            };
            let found = b.measurement.hum.expect("the hum is found");
            assert!((found.frequency_hz - hz).abs() < 0.05, "{found:?}");
            assert!(a.measurement.hum.is_none(), "{:?}", a.measurement.hum);
            let (mut dsq, mut fsq) = (0.0, 0.0);
            for (x, y) in a.frames.iter().zip(&b.frames) {
                if let (Some(x), Some(y)) = (x.measurement.force_n, y.measurement.force_n) {
                    dsq += (x - y).powi(2);
                    fsq += x * x;
                }
            }
            let d = (dsq / fsq).sqrt();
            assert!(
                d < 0.25 * quiet_score.force.max(0.001),
                "{hz} Hz: {:.4} % apart",
                100.0 * d
            );
        }
    }
}
