//! `spaghetti validate` on synthetic campaigns, whose own parameters are
//! the truth the twin must recover: the camera's bits, light, noise, blur
//! and shadow, the LED, the DAQ's noise and hum, the campaign's layout.

use std::path::Path;
use std::process::Command;

use spaghetti::config::PipelineConfig;
use spaghetti::progress::Silent;
use spaghetti::synth::{self, truth::Truth, SynthConfig};

mod common;
use common::{copy_dir, template};

/// A campaign of two runs from a 12-bit sensor written as 16-bit frames,
/// with 60 Hz hum on the load cell.
fn twelve_bit_campaign(root: &Path) -> (SynthConfig, Truth) {
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
    cfg.campaign.repeats = 1;
    cfg.rig.extrusion_length_mm = 120.0;
    cfg.render.bit_depth = 16;
    cfg.render.significant_bits = Some(12);
    cfg.daq.hum_counts = 1.5;
    cfg.daq.hum_hz = 60.0;
    let truth = synth::write_campaign(&cfg, 4, "test", root, &Silent).unwrap();
    (cfg, truth)
}

fn within(x: f64, truth: f64, rel: f64) -> bool {
    (x / truth - 1.0).abs() <= rel
}

#[test]
fn the_twin_recovers_the_campaign_s_own_rig() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let (cfg, truth) = twelve_bit_campaign(&data);
    let pc = PipelineConfig {
        data: data.clone(),
        ..PipelineConfig::default()
    };
    let v = spaghetti::validate::validate(&pc, &dir.path().join("v"), 1, 1, &Silent).unwrap();
    let (l, t) = (&v.look, &v.twin);
    assert_eq!((l.bit_depth, l.sensor_bits), (16, 12));
    assert!(within(l.brightness, cfg.render.brightness, 0.03), "{l:?}");
    let [lo, hi] = cfg.render.illumination_slope_range;
    assert!(
        l.slopes[0] >= lo - 0.03 && l.slopes[1] <= hi + 0.03,
        "{l:?}"
    );
    // The sensor's noise, run by run.
    let noise: Vec<f64> = truth.runs.iter().map(|r| r.noise_sigma).collect();
    let (nlo, nhi) = (
        noise.iter().copied().fold(f64::INFINITY, f64::min),
        noise.iter().copied().fold(0.0, f64::max),
    );
    assert!(
        within(l.noise_sigma[0], nlo, 0.1) && within(l.noise_sigma[1], nhi, 0.1),
        "{l:?} {noise:?}"
    );
    // Blur and shadow in each view of the slow run.
    let slow = truth
        .runs
        .iter()
        .find(|r| r.nominal_speed_mm_s == 90.0)
        .unwrap();
    let blur = l.blur_sigma_px.as_ref().expect("blur measured");
    let shadow = l.shadow_px.as_ref().expect("shadow measured");
    for (v, view) in cfg.camera.view.iter().enumerate() {
        assert!(
            (blur[v] - slow.blur_sigma_px[v]).abs() < 0.15,
            "{blur:?} {:?}",
            slow.blur_sigma_px
        );
        let d_px = cfg.rig.diameter_mm / view.mm_per_px;
        assert!(within(shadow[v], d_px, 0.1), "{shadow:?} against {d_px}");
    }
    assert!(
        within(t.rig.diameter_mm, cfg.rig.diameter_mm, 0.1),
        "{}",
        t.rig.diameter_mm
    );
    assert!(
        within(l.led_peak.unwrap(), cfg.render.led_peak, 0.15),
        "{l:?}"
    );
    // The DAQ: its noise without the rounding, its hum.
    assert!(
        within(t.daq.load_noise_counts, cfg.daq.load_noise_counts, 0.1),
        "{:?}",
        t.daq
    );
    assert!(
        within(t.daq.hum_counts, cfg.daq.hum_counts, 0.2) && t.daq.hum_hz == 60.0,
        "{:?}",
        t.daq
    );
    // The layout as setup.toml and the run.tomls give it.
    assert_eq!(t.campaign.speeds_mm_s, cfg.campaign.speeds_mm_s);
    assert_eq!(t.campaign.repeats, 1);
    assert_eq!(
        (t.camera.fps, t.camera.exposure_s),
        (cfg.camera.fps, cfg.camera.exposure_s)
    );
    assert_eq!(t.camera.view, cfg.camera.view);
    assert_eq!(t.camera.led_roi, cfg.camera.led_roi);
    assert!(
        within(t.rig.zeta_pa_s, cfg.rig.zeta_pa_s, 0.01),
        "{}",
        t.rig.zeta_pa_s
    );
    // The twin scored: every result's expected error.
    let (_, score) = &v.scores[0];
    let score = score.as_ref().unwrap();
    assert_eq!(score.runs_ok, 2);
    let names: Vec<&str> = v.expected.iter().map(|e| e.quantity).collect();
    // (120 mm at 360 mm/s does not buckle: no critical length to score.)
    for q in ["zeta", "extruded length", "force_n", "sync"] {
        let e = v
            .expected
            .iter()
            .find(|e| e.quantity == q)
            .unwrap_or_else(|| panic!("{names:?}"));
        assert!(e.median.is_finite() && e.median <= e.worst, "{e:?}");
    }
}

#[test]
fn validate_prints_its_table_keeps_the_twins_and_never_writes_to_the_data() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    let before = listing(&data);
    let out = dir.path().join("v");
    let config = dir.path().join("pipeline.toml");
    std::fs::write(&config, "").unwrap();
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_spaghetti"))
            .arg("validate")
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .args(["--twins", "1", "--config"])
            .arg(&config)
            .output()
            .unwrap()
    };
    for _ in 0..2 {
        // Twice: the second replaces the first's twin.
        let o = run();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            stdout.contains("expected errors on this rig, over 1 twin(s)"),
            "{stdout}"
        );
        for q in [
            "zeta",
            "extruded length",
            "force_n",
            "energy after buckling",
            "critical length",
            "sync",
        ] {
            assert!(stdout.lines().any(|l| l.starts_with(q)), "{q}: {stdout}");
        }
    }
    let mut r = csv::Reader::from_path(out.join("validate.csv")).unwrap();
    assert_eq!(
        r.headers().unwrap().iter().collect::<Vec<_>>(),
        [
            "quantity",
            "median_error",
            "worst_error",
            "unit",
            "reference",
            "reference_is",
            "intervals_holding_truth",
            "intervals"
        ]
    );
    assert_eq!(r.records().count(), 9);
    assert!(out.join("twin-1").join("truth.json").is_file());
    assert!(out.join("twin-1").join("synth.toml").is_file());
    assert_eq!(
        listing(&data),
        before,
        "the data folder is never written to"
    );
    // An out folder inside the data is refused before any work.
    let o = Command::new(env!("CARGO_BIN_EXE_spaghetti"))
        .arg("validate")
        .arg(&data)
        .arg("--out")
        .arg(data.join("v"))
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(listing(&data), before);
}

/// Every file under `dir` with its size and modification time.
fn listing(dir: &Path) -> Vec<(String, u64, std::time::SystemTime)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        let m = e.metadata().unwrap();
        if m.is_dir() {
            out.extend(listing(&e.path()));
        } else {
            out.push((
                e.path().display().to_string(),
                m.len(),
                m.modified().unwrap(),
            ));
        }
    }
    out.sort();
    out
}
