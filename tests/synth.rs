//! Synthetic campaigns read back through the recording format's own rules
//! (`docs/recording-format.md`), with a small reader written here from
//! the format, not from the generator's structs, and checked against the
//! truth beside them.

use std::path::{Path, PathBuf};

use spaghetti::synth::{self, truth::Truth, SynthConfig};

/// A two-run campaign on the paper's rig: the slowest and the fastest speed.
fn small_config() -> SynthConfig {
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
    cfg.campaign.repeats = 1;
    cfg
}

fn make(cfg: &SynthConfig, seed: u64) -> (tempfile::TempDir, PathBuf, Truth) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("campaign");
    let truth =
        synth::write_campaign(cfg, seed, "test", &out, &spaghetti::pipeline::Silent).unwrap();
    (dir, out, truth)
}

/// The campaign every test here reads (made once: rendering takes a second).
fn campaign() -> &'static (tempfile::TempDir, PathBuf, Truth) {
    static CAMPAIGN: std::sync::OnceLock<(tempfile::TempDir, PathBuf, Truth)> =
        std::sync::OnceLock::new();
    CAMPAIGN.get_or_init(|| make(&small_config(), 11))
}

/// One `[[camera.view]]`: name, roi, nozzle_px, mm_per_px, mirrored.
type ViewSpec = (String, [u32; 4], [f64; 2], f64, bool);

/// The format's setup.toml, read as plain TOML.
struct Setup {
    fps: f64,
    exposure_s: f64,
    views: Vec<ViewSpec>,
    led_roi: [u32; 4],
    rate_hz: f64,
    bits: u32,
    load_n_per_count: f64,
}

fn read_setup(dataset: &Path) -> Setup {
    let text = std::fs::read_to_string(dataset.join("setup.toml")).unwrap();
    let v: toml::Value = text.parse().unwrap();
    let f = |x: &toml::Value| {
        x.as_float()
            .or_else(|| x.as_integer().map(|i| i as f64))
            .unwrap()
    };
    let roi = |x: &toml::Value| {
        let a = x.as_array().unwrap();
        [0, 1, 2, 3].map(|i| a[i].as_integer().unwrap() as u32)
    };
    let cam = &v["camera"];
    let fps = f(&cam["fps"]);
    let views = cam["view"]
        .as_array()
        .unwrap()
        .iter()
        .map(|view| {
            let n = view["nozzle_px"].as_array().unwrap();
            (
                view["name"].as_str().unwrap().to_string(),
                roi(&view["roi"]),
                [f(&n[0]), f(&n[1])],
                f(&view["mm_per_px"]),
                view["mirrored"].as_bool().unwrap(),
            )
        })
        .collect();
    Setup {
        fps,
        exposure_s: cam.get("exposure_s").map(f).unwrap_or(1.0 / fps),
        views,
        led_roi: roi(&cam["led"]["roi"]),
        rate_hz: f(&v["daq"]["rate_hz"]),
        bits: v["daq"]["bits"].as_integer().unwrap() as u32,
        load_n_per_count: f(&v["daq"]["load_n_per_count"]),
    }
}

fn run_dirs(dataset: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dataset.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    dirs.sort();
    dirs
}

fn frames(run: &Path) -> Vec<image::GrayImage> {
    let mut names: Vec<String> = std::fs::read_dir(run.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    for (k, name) in names.iter().enumerate() {
        assert_eq!(
            name,
            &format!("frame_{k:06}.png"),
            "frames numbered from 000000 without gaps"
        );
    }
    names
        .iter()
        .map(|n| {
            image::open(run.join("frames").join(n))
                .unwrap()
                .into_luma8()
        })
        .collect()
}

fn daq(run: &Path) -> Vec<(f64, i64, i64)> {
    let mut reader = csv::Reader::from_path(run.join("daq.csv")).unwrap();
    assert_eq!(
        reader.headers().unwrap(),
        vec!["time_s", "load_count", "led_count"]
    );
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[0].parse().unwrap(),
                r[1].parse().unwrap(),
                r[2].parse().unwrap(),
            )
        })
        .collect()
}

fn roi_mean(img: &image::GrayImage, [c, r, w, h]: [u32; 4]) -> f64 {
    let mut sum = 0.0;
    for y in r..r + h {
        for x in c..c + w {
            sum += f64::from(img.get_pixel(x, y)[0]);
        }
    }
    sum / f64::from(w * h)
}

#[test]
fn layout_follows_the_format() {
    let (_, root, truth) = campaign();
    assert!(root.join("truth.json").is_file());
    assert!(root.join("setup.toml").is_file());
    let runs = run_dirs(root);
    assert_eq!(runs.len(), truth.runs.len());
    for run in &runs {
        let id = run.file_name().unwrap().to_str().unwrap();
        assert!(id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-'));
        // Only the format's files inside a run: the truth is never there.
        let mut entries: Vec<String> = std::fs::read_dir(run)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        entries.sort();
        assert_eq!(entries, ["daq.csv", "frames", "run.toml"]);
        let settings: toml::Value = std::fs::read_to_string(run.join("run.toml"))
            .unwrap()
            .parse()
            .unwrap();
        let nominal = settings["nominal_speed_mm_s"].as_float().unwrap();
        let t = truth.runs.iter().find(|r| r.run_id == id).unwrap();
        assert_eq!(nominal, t.nominal_speed_mm_s);
        // The true speed is near the nominal one, not equal to it.
        assert!((t.speed_mm_s / nominal - 1.0).abs() < 0.05);
    }
    // Nothing half-written is left beside the campaign.
    let siblings: Vec<_> = std::fs::read_dir(root.parent().unwrap()).unwrap().collect();
    assert_eq!(siblings.len(), 1);
}

#[test]
fn frames_timing_and_led() {
    let (_, root, truth) = campaign();
    let setup = read_setup(root);
    for (run, t) in run_dirs(root).iter().zip(&truth.runs) {
        let frames = frames(run);
        let (w, h) = frames[0].dimensions();
        assert!(frames.iter().all(|f| f.dimensions() == (w, h)));
        assert_eq!(frames.len(), t.frames.len());
        // Frame k is centred on video time k / fps; run time is video time
        // minus the LED's switch-on.
        for (k, f) in t.frames.iter().enumerate() {
            assert!((f.time_s - (k as f64 / setup.fps - t.led_video_time_s)).abs() < 1e-12);
        }
        // The video starts before the LED and goes on after the stop.
        assert!(t.led_video_time_s > 0.1);
        assert!(t.frames.last().unwrap().time_s > t.stop_time_s);

        // The LED: dark, then lit from the frame whose exposure holds the
        // switch-on (partly, in proportion to the lit part of the exposure).
        let means: Vec<f64> = frames.iter().map(|f| roi_mean(f, setup.led_roi)).collect();
        let dark = means[0];
        let lit = *means.last().unwrap();
        assert!(lit > dark + 30.0, "the LED shows: {dark} -> {lit}");
        let first_lit = means
            .iter()
            .position(|&m| m > dark + 0.03 * (lit - dark))
            .unwrap();
        let on = t.led_video_time_s;
        let half = setup.exposure_s / 2.0;
        let expected = (0..frames.len())
            .find(|&k| k as f64 / setup.fps + half > on)
            .unwrap();
        assert_eq!(first_lit, expected, "run {}", t.run_id);
        let fraction = (means[first_lit] - dark) / (lit - dark);
        let true_fraction =
            ((first_lit as f64 / setup.fps + half - on) / setup.exposure_s).min(1.0);
        assert!(
            (fraction - true_fraction).abs() < 0.05,
            "lit fraction {fraction} vs {true_fraction}"
        );
    }
}

#[test]
fn daq_counts_give_back_the_true_force() {
    let (_, root, truth) = campaign();
    let setup = read_setup(root);
    let max = (1i64 << setup.bits) - 1;
    for (run, t) in run_dirs(root).iter().zip(&truth.runs) {
        let log = daq(run);
        for (i, w) in log.windows(2).enumerate() {
            assert!(
                (w[1].0 - w[0].0 - 1.0 / setup.rate_hz).abs() < 1e-6,
                "line {}",
                i + 3
            );
        }
        assert!(log
            .iter()
            .all(|&(_, l, e)| (0..=max).contains(&l) && (0..=max).contains(&e)));
        // The LED edge: the first sample above half way, at most a sample
        // (and a little of the drive's rise time) after the switch-on.
        let (lo, hi) = (log[0].2, log.last().unwrap().2);
        let edge = log.iter().position(|s| s.2 > (lo + hi) / 2).unwrap();
        assert!(
            log[edge].0 > t.led_daq_time_s && log[edge].0 - t.led_daq_time_s < 1.5 / setup.rate_hz,
            "run {}: LED edge at {} s, truth {} s",
            t.run_id,
            log[edge].0,
            t.led_daq_time_s
        );
        let tare = log[..edge].iter().map(|s| s.1 as f64).sum::<f64>() / edge as f64;
        assert!(
            (tare - t.tare_count).abs() < 0.2,
            "tare {tare} vs {}",
            t.tare_count
        );
        // At every frame of the extrusion, the counts around the frame's DAQ
        // time, tared and scaled, give the true force to within one count.
        let mut checked = 0;
        for f in t
            .frames
            .iter()
            .filter(|f| f.time_s > 0.01 && f.time_s < t.stop_time_s - 0.01)
        {
            let daq_time = f.time_s + t.sync_offset_s + t.led_video_time_s;
            let centre = (daq_time * setup.rate_hz).round() as usize;
            let window = &log[centre - 3..=centre + 3];
            let counts = window.iter().map(|s| s.1 as f64).sum::<f64>() / window.len() as f64;
            let force = (counts - tare) * setup.load_n_per_count;
            assert!(
                (force - f.force_n).abs() < setup.load_n_per_count,
                "run {} frame {}: {force} N vs {} N",
                t.run_id,
                f.frame,
                f.force_n
            );
            checked += 1;
        }
        assert!(checked > 10);
        // After the stop the force drops back to the tare.
        let end = log.last().unwrap().1 as f64;
        assert!((end - tare).abs() < 4.0);
    }
}

#[test]
fn darkest_pixels_lie_on_the_true_centreline() {
    let (_, root, truth) = campaign();
    let setup = read_setup(root);
    for (run, t) in run_dirs(root).iter().zip(&truth.runs) {
        let frames = frames(run);
        // The background: the mean of the frames before the LED (no wire yet).
        let before: Vec<&image::GrayImage> = t
            .frames
            .iter()
            .filter(|f| f.time_s < -setup.exposure_s)
            .map(|f| &frames[f.frame])
            .collect();
        assert!(before.len() >= 4);
        let (w, h) = frames[0].dimensions();
        let mut background = vec![0.0; (w * h) as usize];
        for img in &before {
            for (b, p) in background.iter_mut().zip(img.pixels()) {
                *b += f64::from(p[0]) / before.len() as f64;
            }
        }
        // Uneven illumination: 10 % or more across a view.
        for (name, [c0, r0, vw, vh], ..) in &setup.views {
            let mut values: Vec<f64> = (r0 + vh / 4..r0 + vh)
                .flat_map(|r| (*c0..c0 + vw).map(move |c| (c, r)))
                .map(|(c, r)| background[(r * w + c) as usize])
                .collect();
            values.sort_by(f64::total_cmp);
            let (p5, p95) = (values[values.len() / 20], values[values.len() * 19 / 20]);
            assert!((p95 - p5) / p95 > 0.1, "{name}: illumination {p5}..{p95}");
        }
        let (mut rows, mut within, mut contrast_sum, mut smeared) = (0usize, 0usize, 0.0, 0usize);
        let extruding: Vec<_> = t
            .frames
            .iter()
            .filter(|f| f.time_s > 0.0 && f.length_mm > 30.0)
            .collect();
        for (j, f) in extruding.iter().enumerate() {
            let img = &frames[f.frame];
            for (v, ((_, [c0, _, vw, _], ..), view)) in setup.views.iter().zip(&f.views).enumerate()
            {
                for (i, col) in view.cols.iter().enumerate() {
                    let Some(col) = *col else { continue };
                    let row = view.first_row + i as i64;
                    // Stay clear of the nozzle and the blurred tip.
                    if i < 4 || row as f64 > view.tip_px.unwrap()[1] - 4.0 {
                        continue;
                    }
                    // Where the wire sweeps sideways over more than a pixel
                    // during the exposure, its darkest pixel is anywhere
                    // along the smear: those rows are counted apart.
                    let at = |g: Option<&&spaghetti::synth::truth::FrameTruth>| {
                        g.and_then(|g| g.views[v].cols.get(i).copied().flatten())
                    };
                    let (prev, next) = (
                        at(j.checked_sub(1).and_then(|p| extruding.get(p))),
                        at(extruding.get(j + 1)),
                    );
                    let speed_px_per_frame = match (prev, next) {
                        (Some(p), Some(n)) => (n - p).abs() / 2.0,
                        (Some(p), None) => (col - p).abs(),
                        (None, Some(n)) => (n - col).abs(),
                        // Rows the wire reaches in this frame only: unknown.
                        (None, None) => continue,
                    };
                    if speed_px_per_frame * setup.exposure_s * setup.fps > 1.0 {
                        smeared += 1;
                        continue;
                    }
                    let lo = (col.round() as i64 - 8).max(i64::from(*c0));
                    let hi = (col.round() as i64 + 8).min(i64::from(c0 + vw) - 1);
                    let diff = |c: i64| {
                        let i = (row as u32 * w + c as u32) as usize;
                        f64::from(img.as_raw()[i]) - background[i]
                    };
                    let darkest = (lo..=hi)
                        .min_by(|&a, &b| diff(a).total_cmp(&diff(b)))
                        .unwrap();
                    rows += 1;
                    if (darkest as f64 - col).abs() <= 1.0 {
                        within += 1;
                    }
                    let nearest = col.round() as i64;
                    contrast_sum +=
                        -diff(nearest) / background[(row as u32 * w + nearest as u32) as usize];
                }
            }
        }
        // Most of the wire is sharp, even in the fastest run.
        assert!(
            smeared < rows / 5,
            "run {}: {smeared} smeared rows, {rows} sharp",
            t.run_id
        );
        let share = within as f64 / rows as f64;
        let contrast = contrast_sum / rows as f64;
        assert!(rows > 1000, "{rows}");
        assert!(
            share > 0.99,
            "run {}: {share} of {rows} rows within a pixel",
            t.run_id
        );
        // The wire's contrast is only 10 to 20 % of the background.
        assert!(
            (0.07..0.2).contains(&contrast),
            "run {}: contrast {contrast}",
            t.run_id
        );
        eprintln!(
            "run {}: darkest pixel within 1 px on {share:.4} of {rows} sharp rows ({smeared} smeared), contrast {contrast:.3}",
            t.run_id
        );
    }
}

#[test]
fn truth_follows_the_physics() {
    let (_, _, truth) = campaign();
    for t in &truth.runs {
        // l = (B / (zeta U))^(1/3) with zeta in N s/mm^2.
        let l = (22.0 / (6.12e-6 * t.speed_mm_s)).cbrt();
        assert!((t.bending_length_mm - l).abs() < 1e-9);
        for f in t
            .frames
            .iter()
            .filter(|f| f.time_s > 0.2 && f.length_mm < 3.0 * l)
        {
            // Straight wire: C0 = zeta U L.
            let c0 = 6.12e-6 * t.speed_mm_s * f.length_mm;
            assert!((f.force_n - c0).abs() < 0.005 * c0, "{} vs {c0}", f.force_n);
        }
    }
    // The slow run stays straight, the fast one buckles (7.8 +/- 1 lengths).
    let slow = &truth.runs[0];
    let fast = &truth.runs[1];
    assert!(slow.critical_length_star.is_none());
    let critical = fast.critical_length_star.unwrap();
    assert!((6.5..9.0).contains(&critical), "{critical}");
}

#[test]
fn same_seed_same_campaign_whatever_the_threads() {
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![360.0];
    cfg.campaign.repeats = 1;
    cfg.rig.extrusion_length_mm = 120.0;
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (_d1, a, _) = one.install(|| make(&cfg, 5));
    let (_d2, b, _) = make(&cfg, 5);
    let (_d3, c, _) = make(&cfg, 6);
    let bytes = |root: &Path, rel: &str| std::fs::read(root.join(rel)).unwrap();
    for rel in [
        "truth.json",
        "setup.toml",
        "runs/u360_r01/daq.csv",
        "runs/u360_r01/frames/frame_000012.png",
    ] {
        assert_eq!(bytes(&a, rel), bytes(&b, rel), "{rel}");
    }
    assert_ne!(
        bytes(&a, "runs/u360_r01/daq.csv"),
        bytes(&c, "runs/u360_r01/daq.csv")
    );
}

#[test]
fn refuses_to_write_over_a_campaign() {
    let (_, root, _) = campaign();
    let err = synth::write_campaign(
        &small_config(),
        1,
        "test",
        root,
        &spaghetti::pipeline::Silent,
    )
    .unwrap_err();
    assert!(err.to_string().contains("not an empty folder"), "{err}");
}

#[test]
fn config_errors_name_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synth.toml");
    std::fs::write(&path, "[rig]\nzeta_pa_s = 6.12\nbogus = 1\n").unwrap();
    let err = SynthConfig::load(&path).unwrap_err().to_string();
    assert!(err.contains("synth.toml") && err.contains("bogus"), "{err}");
    std::fs::write(&path, "[camera]\nfps = -30.0\n").unwrap();
    let err = SynthConfig::load(&path).unwrap_err().to_string();
    assert!(err.contains("camera.fps"), "{err}");
}

#[test]
fn a_natural_curvature_is_zero_or_a_range() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synth.toml");
    for (range, ok) in [
        ("[0.0, 0.0]", true),
        ("[0.3, 0.5]", true),
        ("[0.0, 0.5]", false),
        ("[0.5, 0.3]", false),
    ] {
        std::fs::write(
            &path,
            format!("[campaign]\nnatural_curvature_range = {range}\n"),
        )
        .unwrap();
        let loaded = SynthConfig::load(&path);
        assert_eq!(loaded.is_ok(), ok, "{range}: {:?}", loaded.err());
        if let Err(e) = loaded {
            assert!(
                e.to_string().contains("campaign.natural_curvature_range"),
                "{e}"
            );
        }
    }
}
