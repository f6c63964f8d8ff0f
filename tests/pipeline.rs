//! From centrelines to physics, against independent truth: a rendered
//! frame of a known shape and its energy, a straight wire's energy, and
//! the whole `run` on data-samples against the truth it was made with.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use rand::SeedableRng;
use spaghetti::config::PipelineConfig;
use spaghetti::physics::{energy, fit, geometry};
use spaghetti::pipeline::{self, Counts};
use spaghetti::recording::format::View;
use spaghetti::recording::{Frame, Samples};
use spaghetti::synth::render::{LedLook, Scene, TankEdge, ViewLook};
use spaghetti::synth::truth::Truth;
use spaghetti::vision::{self, BackgroundMethod, TraceSettings, ViewSpec};

mod common;
use common::csv_rows;

fn data_samples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples")
}

fn truth() -> Truth {
    serde_json::from_str(&std::fs::read_to_string(data_samples().join("truth.json")).unwrap())
        .unwrap()
}

/// `spaghetti run` on data-samples with the default pipeline.toml, once.
fn outputs() -> &'static (tempfile::TempDir, Counts) {
    static OUT: OnceLock<(tempfile::TempDir, Counts)> = OnceLock::new();
    OUT.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg =
            PipelineConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline.toml"))
                .unwrap();
        cfg.out = dir.path().join("out");
        let campaign = pipeline::run_into(
            &cfg,
            &pipeline::Silent,
            &mut spaghetti::outputs::Output::new(),
        )
        .unwrap();
        (dir, campaign.counts())
    })
}

fn out_dir() -> PathBuf {
    outputs().0.path().join("out")
}

#[test]
fn friction_within_two_percent_and_inside_its_interval() {
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir().join("friction.json")).unwrap())
            .unwrap();
    let zeta = f["zeta_pa_s"].as_f64().unwrap();
    let truth = truth().zeta_pa_s;
    let interval = &f["fit"]["interval_95_pa_s"];
    let (lo, hi) = (interval[0].as_f64().unwrap(), interval[1].as_f64().unwrap());
    eprintln!("zeta {zeta:.4} Pa s (truth {truth}), 95 % interval {lo:.4}..{hi:.4}");
    assert!((zeta / truth - 1.0).abs() < 0.02, "{zeta} vs {truth}");
    assert!(lo <= truth && truth <= hi, "{truth} outside {lo}..{hi}");
    // Fitted from the slowest runs only.
    let runs: Vec<&str> = f["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(runs, ["u090_r01", "u090_r02"]);
}

#[test]
fn every_run_processed_and_critical_lengths_within_half_a_length() {
    let (_, counts) = outputs();
    assert_eq!((counts.ok, counts.failed), (14, 0));
    let (header, rows) = csv_rows(&out_dir().join("summary.csv"));
    let contract = [
        "run_id",
        "status",
        "message",
        "speed_mm_s",
        "bending_length_mm",
        "sync_offset_s",
        "critical_length_star",
        "peak_force_star",
    ];
    assert_eq!(&header[..8], contract);
    let truth = truth();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let mut buckled = 0;
    for row in &rows {
        let t = truth.runs.iter().find(|r| r.run_id == row[0]).unwrap();
        assert_eq!(row[col("status")], "ok");
        let measured: Option<f64> = row[col("critical_length_star")].parse().ok();
        match (t.critical_length_star, measured) {
            (Some(a), Some(b)) => {
                buckled += 1;
                assert!(
                    (a - b).abs() < 0.5,
                    "run {}: critical length {b} vs truth {a}",
                    t.run_id
                );
            }
            (None, None) => {}
            (a, b) => panic!("run {}: buckling {a:?} vs measured {b:?}", t.run_id),
        }
        let sync: f64 = row[col("sync_offset_s")].parse().unwrap();
        assert!((sync - t.sync_offset_s).abs() < 0.15 / 30.0);
        let u: f64 = row[col("speed_mm_s")].parse().unwrap();
        assert!((u / t.speed_mm_s - 1.0).abs() < 0.01);
        // l = (B / (zeta U))^(1/3) with the fitted zeta: within 1 % of truth.
        let l: f64 = row[col("bending_length_mm")].parse().unwrap();
        assert!((l / t.bending_length_mm - 1.0).abs() < 0.01);
    }
    assert_eq!(
        buckled,
        truth
            .runs
            .iter()
            .filter(|r| r.critical_length_star.is_some())
            .count()
    );
}

#[test]
fn scaling_collapses_force_and_energy() {
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir().join("provenance.json")).unwrap())
            .unwrap();
    let c = &p["collapse"];
    let get = |k: &str| c[k].as_f64().unwrap();
    eprintln!("collapse: {c}");
    assert!(get("force_dimensionless") < 0.5 * get("force_dimensional"));
    assert!(get("energy_dimensionless") < 0.5 * get("energy_dimensional"));
    // The provenance names every input file with its hash.
    let inputs = p["inputs"].as_array().unwrap();
    assert!(inputs
        .iter()
        .any(|f| f["path"] == "setup.toml" && f["blake3"].as_str().unwrap().len() == 64));
}

#[test]
fn timeseries_columns_and_one_row_by_hand() {
    let dir = out_dir().join("runs").join("u360_r01");
    let (header, rows) = csv_rows(&dir.join("timeseries.csv"));
    for name in [
        "time_s",
        "length_mm",
        "force_n",
        "energy_n_mm",
        "time_star",
        "force_star",
        "energy_star",
        "flag",
    ] {
        assert!(header.iter().any(|h| h == name), "{name}");
    }
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (_, summary) = csv_rows(&out_dir().join("summary.csv"));
    let s = summary.iter().find(|r| r[0] == "u360_r01").unwrap();
    let (u, l): (f64, f64) = (s[3].parse().unwrap(), s[4].parse().unwrap());
    // A row in the middle: t* = t U / l, F* = F l^2 / B, E* = E l / B (B = 22 N mm^2).
    let row = &rows[rows.len() / 2];
    let get = |name: &str| -> f64 { row[col(name)].parse().unwrap() };
    assert!((get("time_star") - get("time_s") * u / l).abs() < 1e-6);
    assert!(
        (get("force_star") - get("force_n") * l * l / 22.0).abs()
            < 1e-6 * get("force_star").abs().max(1.0)
    );
    assert!((get("energy_star") - get("energy_n_mm") * l / 22.0).abs() < 1e-6);
    // One row per frame from time zero to the stop.
    let t = truth();
    let run = t.runs.iter().find(|r| r.run_id == "u360_r01").unwrap();
    let expected = run
        .frames
        .iter()
        .filter(|f| f.time_s >= 0.0 && f.time_s <= run.stop_time_s)
        .count();
    assert_eq!(rows.len(), expected);
    // Figures exist as PNG and SVG, and the report links them.
    for f in ["force_energy", "shapes"] {
        assert!(dir.join(format!("{f}.png")).is_file() && dir.join(format!("{f}.svg")).is_file());
    }
    let html = std::fs::read_to_string(out_dir().join("report.html")).unwrap();
    assert!(html.contains("figures/master_dimensionless.png") && html.contains("zeta"));
}

#[test]
fn the_overlay_shows_its_frame_and_the_trace_on_it() {
    // The frame the report names for u360_r01, and the overlay drawn from it.
    let html = std::fs::read_to_string(out_dir().join("report.html")).unwrap();
    let link = "runs/u360_r01/frame_overlay.png\" style=\"vertical-align:top;margin-left:12px\" alt=\"frame ";
    let at = html
        .find(link)
        .expect("the report shows u360_r01's overlay")
        + link.len();
    let k: usize = html[at..].split('"').next().unwrap().parse().unwrap();
    let overlay = image::open(out_dir().join("runs/u360_r01/frame_overlay.png"))
        .unwrap()
        .to_rgb8();
    let frame = image::open(
        data_samples()
            .join("runs/u360_r01/frames")
            .join(format!("frame_{k:06}.png")),
    )
    .unwrap()
    .to_luma8();
    // Two views of 96 x 322 px side by side at twice their size, 8 px
    // apart, and the key's 40 px strip below.
    assert_eq!(overlay.dimensions(), (2 * 96 * 2 + 8, 2 * 322 + 40));
    let (mut grey, mut red, mut green) = (0, 0, 0);
    for (x, y, p) in overlay.enumerate_pixels() {
        let [r, g, b] = p.0;
        match (r, g, b) {
            (220, 0, 0) => red += 1,
            (0, 170, 0) => green += 1,
            _ if x < 2 * 96 && y < 2 * 322 => {
                // The front view (ROI at the frame's origin): each frame pixel
                // as 2 x 2 grey pixels, within one grey level of it.
                assert!(r == g && g == b, "({x}, {y}) {:?}", p.0);
                let level = i32::from(frame.get_pixel(x / 2, y / 2).0[0]);
                assert!(
                    (i32::from(r) - level).abs() <= 1,
                    "({x}, {y}): {r} for {level}"
                );
                grey += 1;
            }
            _ => assert!(r == g && g == b, "({x}, {y}) {:?}", p.0),
        }
    }
    // A wire a few hundred rows long in each view: a red point a traced row,
    // green dashes along the fit, either side of it.
    assert!(
        grey > 100_000 && red > 200 && green > 200,
        "{grey} {red} {green}"
    );
    // The two told apart: on each row of the views, the red dots lie
    // between the green rails, and no rail pixel is covered by a dot.
    let mut between = 0;
    for y in 0..2 * 322 {
        let row: Vec<[u8; 3]> = (0..2 * 96).map(|x| overlay.get_pixel(x, y).0).collect();
        let reds: Vec<usize> = (0..row.len()).filter(|&x| row[x] == [220, 0, 0]).collect();
        let greens: Vec<usize> = (0..row.len()).filter(|&x| row[x] == [0, 170, 0]).collect();
        if let (Some(r), Some(&g0), Some(&g1)) = (reds.first(), greens.first(), greens.last()) {
            if g1 > g0 + 4 {
                assert!(
                    g0 < *r && *reds.last().unwrap() < g1,
                    "row {y}: {reds:?} {greens:?}"
                );
                between += 1;
            }
        }
    }
    assert!(between > 100, "{between} rows with both rails and dots");
}

#[test]
fn energies_follow_the_truth_on_bent_frames() {
    let t = truth();
    let mut errors = Vec::new();
    for run in &t.runs {
        let (header, rows) = csv_rows(
            &out_dir()
                .join("runs")
                .join(&run.run_id)
                .join("timeseries.csv"),
        );
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        for row in &rows {
            let Ok(e) = row[col("energy_n_mm")].parse::<f64>() else {
                continue;
            };
            let frame: usize = row[col("frame")].parse().unwrap();
            let truth = run.frames[frame].energy_n_mm;
            if truth > 0.05 {
                errors.push((e - truth) / truth);
            }
        }
    }
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    eprintln!(
        "bent frames: energy RMS relative error {rms:.4} over {}",
        errors.len()
    );
    assert!(errors.len() > 15);
    assert!(rms < 0.05, "{rms}");
}

#[test]
fn a_bent_frame_beyond_the_mode_basis_says_so() {
    // Ten cantilever modes in x cannot follow a wire near the stop at the
    // fastest speeds (slopes above 1): fitted even on its exact centreline
    // such a frame's energy is 5-15 % high. Those frames must be flagged
    // `basis_limited`, and the flag must stay rare (it is measured against
    // the run's own median residual, not a fixed number of px); their
    // energy, with the residual's curvature, must still be right.
    let t = truth();
    let (mut flagged, mut frames, mut missed) = (0, 0, Vec::new());
    let mut flagged_errors = Vec::new();
    for run in &t.runs {
        let (header, rows) = csv_rows(
            &out_dir()
                .join("runs")
                .join(&run.run_id)
                .join("timeseries.csv"),
        );
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        for row in &rows {
            frames += 1;
            let limited = row[col("flag")].contains("basis_limited");
            flagged += usize::from(limited);
            let Ok(e) = row[col("energy_n_mm")].parse::<f64>() else {
                continue;
            };
            let truth = run.frames[row[col("frame")].parse::<usize>().unwrap()].energy_n_mm;
            if truth > 0.05 && (e / truth - 1.0).abs() > 0.05 && !limited {
                missed.push((run.run_id.clone(), row[col("frame")].clone()));
            }
            if truth > 0.05 && limited {
                flagged_errors.push(e / truth - 1.0);
            }
        }
    }
    eprintln!("{flagged} of {frames} frames basis_limited");
    assert!(missed.is_empty(), "off by over 5 % unflagged: {missed:?}");
    assert!(flagged * 50 < frames, "{flagged} of {frames}");
    // Without the residual's curvature these were +1.7, +5.9 and +7.5 %.
    assert!(!flagged_errors.is_empty());
    let rms =
        (flagged_errors.iter().map(|e| e * e).sum::<f64>() / flagged_errors.len() as f64).sqrt();
    assert!(
        rms < 0.04,
        "flagged frames' energy {:.1} % RMS",
        100.0 * rms
    );
}

/// A view of the sample rig, with its look fixed.
fn look(view: View, axis: usize) -> ViewLook {
    let [c0, _, w, _]: [u32; 4] = view.roi.into();
    ViewLook {
        lateral_axis: axis,
        sigma_px: 0.95,
        wire_width_px: 0.22 / view.mm_per_px,
        brightness: 215.0,
        illumination: [0.12, -0.1, 0.15],
        nozzle_width_px: 1.6 / view.mm_per_px,
        tank_edge: TankEdge {
            col_px: f64::from(c0 + w) - 6.0,
            slope: 0.0,
            side: 1.0,
        },
        dust: vec![],
        view,
    }
}

fn views() -> Vec<View> {
    let mut v = spaghetti::synth::SynthConfig::default().camera.view;
    // Wider views for a strongly bent wire.
    v[0].roi = [0, 0, 160, 322].into();
    v[0].nozzle_px = [79.6, 7.3];
    v[1].roi = [160, 0, 160, 322].into();
    v[1].nozzle_px = [239.3, 9.8];
    v
}

/// The two views of `views` on a 320 x 322 px frame, the LED at its right.
fn scene(views: &[View]) -> Scene {
    Scene::new(
        (320, 322),
        vec![look(views[0].clone(), 1), look(views[1].clone(), 2)],
        LedLook {
            roi: [300, 2, 12, 12].into(),
            peak: 180.0,
        },
        2.5,
        20.0,
    )
}

/// Render a static 3-D shape (mm) and measure its energy as the pipeline does.
fn measured_energy(shape: &[[f64; 3]], seed: u64) -> f64 {
    let views = views();
    let scene = scene(&views);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let to_frame = |pixels: Vec<u8>| Frame::eight(320, 322, pixels);
    let specs: Vec<ViewSpec> = views
        .iter()
        .map(|v| ViewSpec::new(v, [300, 2, 12, 12].into()))
        .collect();
    let mut bg = vision::BackgroundSum::new(&specs);
    for _ in 0..8 {
        bg.add(&to_frame(scene.render(&[], 0.0, 1.0, &mut rng)), &specs);
    }
    let bg = bg.background();
    let frame = to_frame(scene.render(&[shape.to_vec()], 0.0, 1.0, &mut rng));
    let fits: Vec<fit::ModeFit> = specs
        .iter()
        .zip(&bg)
        .map(|(spec, b)| {
            let t = vision::trace_view(&frame, b, spec, &TraceSettings::default());
            assert!(!t.overhang && !t.too_oblique && !t.leaves_roi, "{t:?}");
            let tip_x = spec.view.x_mm(t.tip_px.unwrap()[1]);
            fit::fit_modes(
                &geometry::to_mm(&spec.view, &t.raw_points),
                tip_x,
                10,
                fit::ModeChoice::Bic,
            )
            .unwrap()
        })
        .collect();
    energy::energies(&fits[0], &fits[1], 22.0).energy_n_mm
}

/// `w(x) = a (1 - cos(k x))` in a plane at `angle` to the front view, to
/// `x_end` (mm), sampled finely, and its energy `B/2 int kappa^2 ds` by a
/// fine midpoint rule.
fn bent_shape(a: f64, k: f64, angle: f64, x_end: f64) -> (Vec<[f64; 3]>, f64) {
    let n = 20_000;
    let (sin, cos) = angle.sin_cos();
    let dx = x_end / n as f64;
    let shape = (0..=n)
        .map(|i| {
            let x = i as f64 * dx;
            let w = a * (1.0 - (k * x).cos());
            [x, w * cos, w * sin]
        })
        .collect();
    let energy: f64 = (0..n)
        .map(|i| {
            let x = (i as f64 + 0.5) * dx;
            let (d1, d2) = (a * k * (k * x).sin(), a * k * k * (k * x).cos());
            let kappa = d2.abs() / (1.0 + d1 * d1).powf(1.5);
            0.5 * 22.0 * kappa * kappa * (1.0 + d1 * d1).sqrt() * dx
        })
        .sum();
    (shape, energy)
}

#[test]
fn a_rendered_frame_of_a_known_shape_gives_its_energy() {
    // The tip at an inflection (k x_T = 5 pi / 2), as a free end has.
    let x_end = 190.0;
    let k = 2.5 * std::f64::consts::PI / x_end;
    for (a, angle, seed) in [(8.0, 0.7, 1), (5.0, 1.1, 2)] {
        let (shape, truth) = bent_shape(a, k, angle, x_end);
        let measured = measured_energy(&shape, seed);
        eprintln!("a = {a} mm: energy {measured:.4} N mm, truth {truth:.4} N mm");
        assert!(
            (measured / truth - 1.0).abs() < 0.02,
            "{measured} vs {truth}"
        );
    }
}

#[test]
fn a_sixteen_bit_recording_traces_as_its_eight_bit_twin() {
    // The same frames at 16 bits (each sample times 257, the same grey
    // levels) give the same background and the same traces, bit for bit:
    // the tracer reads either depth through the same grey level; the
    // backgrounds are summed as integers at 8 bits and as grey levels at 16.
    let views = views();
    let scene = scene(&views);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let eight = |pixels: &[u8]| Frame::eight(320, 322, pixels.to_vec());
    let sixteen = |pixels: &[u8]| Frame {
        width: 320,
        height: 322,
        samples: Samples::Sixteen(pixels.iter().map(|&p| 257 * u16::from(p)).collect()),
    };
    let specs: Vec<ViewSpec> = views
        .iter()
        .map(|v| ViewSpec::new(v, [300, 2, 12, 12].into()))
        .collect();
    let (shape, _) = bent_shape(8.0, 2.5 * std::f64::consts::PI / 190.0, 0.7, 190.0);
    for method in [BackgroundMethod::Mean, BackgroundMethod::Median] {
        let (mut bg8, mut bg16) = (
            vision::BackgroundSum::with_method(&specs, method),
            vision::BackgroundSum::with_method(&specs, method),
        );
        for _ in 0..5 {
            let pixels = scene.render(&[], 0.0, 1.0, &mut rng);
            bg8.add(&eight(&pixels), &specs);
            bg16.add(&sixteen(&pixels), &specs);
        }
        let (bg8, bg16) = (bg8.background(), bg16.background());
        assert_eq!(bg8, bg16);
        let pixels = scene.render(std::slice::from_ref(&shape), 0.0, 1.0, &mut rng);
        for (spec, bg) in specs.iter().zip(&bg8) {
            let settings = TraceSettings::default();
            let t8 = vision::trace_view(&eight(&pixels), bg, spec, &settings);
            let t16 = vision::trace_view(&sixteen(&pixels), bg, spec, &settings);
            assert!(t8.points.len() > 200 && t8.tip_px.is_some(), "{t8:?}");
            assert_eq!(t8, t16);
        }
    }
}

#[test]
fn a_straight_wire_has_almost_no_energy() {
    // Straight down 200 mm: only noise. Compared with the energy at the
    // force peak of the buckling runs of data-samples (their true energy
    // at the frame nearest the peak).
    let shape: Vec<[f64; 3]> = (0..=4000).map(|i| [i as f64 * 0.05, 0.0, 0.0]).collect();
    let noise = (1..=3)
        .map(|seed| measured_energy(&shape, seed))
        .fold(0.0, f64::max);
    let t = truth();
    let at_peak = t
        .runs
        .iter()
        .filter_map(|r| {
            let lc = r.critical_length_star?;
            let f = r.frames.iter().min_by(|a, b| {
                (a.length_mm - lc * r.bending_length_mm)
                    .abs()
                    .total_cmp(&(b.length_mm - lc * r.bending_length_mm).abs())
            })?;
            Some(f.energy_n_mm)
        })
        .fold(f64::INFINITY, f64::min);
    eprintln!("straight wire: {noise:e} N mm; smallest energy at a force peak {at_peak:e} N mm");
    assert!(noise < 0.01 * at_peak, "{noise} vs {at_peak}");
}

#[test]
fn frames_before_buckling_get_no_spurious_energy() {
    // Every frame between 1 and 6 bending lengths, against the energy the
    // wire truly had (B/l units). Before the robust mode count (the rows'
    // correlation from the tracer's smoothing, no one-frame jump in the
    // mode count) 9 of these frames were off by more than 0.005 B/l, the
    // worst by 0.049; before the highest mode had to be significant (3
    // standard errors), one, by 0.0071 (u315_r01 frame 12, 1.1 l, 3 modes).
    // Issue 16's target: none above 0.005 B/l.
    let t = truth();
    let b = t.bending_rigidity_n_mm2;
    let (mut n, mut over, mut worst) = (0, 0, 0.0f64);
    for run in &t.runs {
        let l = run.bending_length_mm;
        let (header, rows) = csv_rows(
            &out_dir()
                .join("runs")
                .join(&run.run_id)
                .join("timeseries.csv"),
        );
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        for row in rows {
            let Ok(e) = row[col("energy_n_mm")].parse::<f64>() else {
                continue;
            };
            let k: usize = row[col("frame")].parse().unwrap();
            let ft = &run.frames[k];
            assert_eq!(ft.frame, k);
            if !(l..=6.0 * l).contains(&ft.length_mm) {
                continue;
            }
            let err = (e - ft.energy_n_mm).abs() / (b / l);
            n += 1;
            over += usize::from(err > 0.005);
            worst = worst.max(err);
        }
    }
    eprintln!("{over} of {n} frames off by more than 0.005 B/l; worst {worst:.4} B/l");
    assert!(n > 300, "{n}");
    assert!(over == 0 && worst < 0.005, "{over} of {n}, worst {worst}");
}
