//! Reading recordings against the synthetic truth: LED sync, the load-cell
//! force, the centreline in both views, the tip, the extruded length and
//! the speed, and overhangs flagged.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

// Only its copy_dir here.
mod common;

use spaghetti::measure::{self, Flag, MeasureSettings, Probes, RunMeasurement};
use spaghetti::recording::Dataset;
use spaghetti::synth::{self, truth::Truth, SynthConfig};

struct Campaign {
    _dir: tempfile::TempDir,
    truth: Truth,
    runs: Vec<RunMeasurement>,
}

fn truth_of<'a>(truth: &'a Truth, id: &str) -> &'a synth::truth::RunTruth {
    truth
        .runs
        .iter()
        .find(|r| r.run_id == id)
        .expect("every run has its truth")
}

fn make(cfg: &SynthConfig, seed: u64) -> Campaign {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("campaign");
    let truth =
        synth::write_campaign(cfg, seed, "test", &root, &spaghetti::pipeline::Silent).unwrap();
    let runs = measure_all(&root);
    Campaign {
        _dir: dir,
        truth,
        runs,
    }
}

fn measure_all(root: &Path) -> Vec<RunMeasurement> {
    let dataset = Dataset::open(root).unwrap();
    dataset
        .run_ids
        .iter()
        .map(|id| measure::measure_run(&dataset, id, &MeasureSettings::default(), &|_| {}).unwrap())
        .collect()
}

/// The paper's rig at its slowest and fastest speeds.
fn paper() -> &'static Campaign {
    static C: OnceLock<Campaign> = OnceLock::new();
    C.get_or_init(|| {
        let mut cfg = SynthConfig::default();
        cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
        cfg.campaign.repeats = 1;
        make(&cfg, 21)
    })
}

#[test]
fn sync_offset_within_a_seventh_of_a_frame() {
    // Many short runs: the switch falls inside exposures and in the gaps.
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![360.0];
    cfg.campaign.repeats = 12;
    cfg.rig.extrusion_length_mm = 40.0;
    let c = make(&cfg, 3);
    let period = 1.0 / cfg.camera.fps;
    let mut in_gap = 0;
    let mut worst: f64 = 0.0;
    for m in &c.runs {
        let t = truth_of(&c.truth, &m.run_id);
        let error = (m.sync_offset_s - t.sync_offset_s).abs() / period;
        worst = worst.max(error);
        in_gap += usize::from(m.video_edge.in_gap);
        assert!(
            error < 0.15,
            "run {}: sync offset off by {error:.3} frame periods",
            t.run_id
        );
        // The DAQ edge to within a sample.
        assert!((m.daq_edge.time_s - t.led_daq_time_s).abs() < 1e-3);
    }
    eprintln!(
        "sync: worst error {worst:.3} frame periods, {in_gap} of {} switches in a gap",
        c.runs.len()
    );
    assert!(
        in_gap >= 1 && in_gap < c.runs.len(),
        "both cases are exercised"
    );
}

#[test]
fn force_within_two_counts_after_the_ramp() {
    let c = paper();
    let n_per_count = 0.002;
    for (m, t) in c.runs.iter().zip(&c.truth.runs) {
        assert!((m.tare_count - t.tare_count).abs() < 0.3);
        let mut worst: f64 = 0.0;
        for f in m.frames.iter().filter(|f| f.time_s > 5.0 * t.motor_tau_s) {
            let truth = &t.frames[f.index];
            let error = (f.force_n.unwrap() - truth.force_exposure_n).abs() / n_per_count;
            worst = worst.max(error);
        }
        eprintln!("run {}: force error at most {worst:.2} counts", t.run_id);
        assert!(worst < 2.0, "run {}: {worst} counts", t.run_id);
        // The stop from the force's drop, to a DAQ sample or two.
        assert!(
            (m.stop_time_s - t.stop_time_s).abs() < 3e-3,
            "stop {} vs {}",
            m.stop_time_s,
            t.stop_time_s
        );
        // Every frame from time zero to the stop, and none after.
        let expected = t
            .frames
            .iter()
            .filter(|f| f.time_s >= 0.0 && f.time_s <= t.stop_time_s)
            .count();
        assert_eq!(m.frames.len(), expected);
    }
}

/// Errors (px) of every traced row against the true centreline, with
/// whether the wire is steeper than 45 degrees there: the distance from the
/// traced point to the true curve, i.e. the column error times the cosine
/// of the wire's angle to the rows' normal (the column error itself where
/// the wire hangs straight down).
fn centreline_errors(m: &RunMeasurement, t: &synth::truth::RunTruth) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    for f in &m.frames {
        let truth = &t.frames[f.index];
        for (trace, view) in f.traces.iter().zip(&truth.views) {
            for &[col, row] in &trace.points {
                let i = (row.round() as i64 - view.first_row) as usize;
                let Some(Some(c)) = view.cols.get(i) else {
                    continue;
                };
                let at = |j: usize| view.cols.get(j).copied().flatten();
                let slope = match (i.checked_sub(1).and_then(at), at(i + 1)) {
                    (Some(a), Some(b)) => (b - a) / 2.0,
                    _ => 0.0,
                };
                out.push(((col - c) / (1.0 + slope * slope).sqrt(), slope.abs() > 1.0));
            }
        }
    }
    out
}

fn rms(v: impl Iterator<Item = f64>) -> (f64, usize) {
    let (mut s, mut n) = (0.0, 0);
    for x in v {
        s += x * x;
        n += 1;
    }
    ((s / n.max(1) as f64).sqrt(), n)
}

#[test]
fn centreline_within_a_twentieth_of_a_pixel() {
    let c = paper();
    for (m, t) in c.runs.iter().zip(&c.truth.runs) {
        let errors = centreline_errors(m, t);
        let (all, n) = rms(errors.iter().map(|e| e.0));
        let (steep, n_steep) = rms(errors.iter().filter(|e| e.1).map(|e| e.0));
        let worst = errors.iter().map(|e| e.0.abs()).fold(0.0, f64::max);
        eprintln!(
            "run {}: centreline RMS {all:.4} px over {n} rows, steep {steep:.4} px over {n_steep}, worst {worst:.3} px",
            t.run_id
        );
        assert!(n > 1000);
        assert!(all < 0.05, "run {}: RMS {all}", t.run_id);
        if n_steep > 20 {
            assert!(steep < 0.15, "run {}: steep RMS {steep}", t.run_id);
        }
        // Nothing else is ever taken for the wire: no row is off by more
        // than a pixel and a half.
        assert!(worst < 1.5, "run {}: worst row {worst} px", t.run_id);
    }
}

#[test]
fn tip_length_and_speed() {
    let c = paper();
    for (m, t) in c.runs.iter().zip(&c.truth.runs) {
        let (mut worst_tip, mut worst_length): (f64, f64) = (0.0, 0.0);
        for f in &m.frames {
            let truth = &t.frames[f.index];
            if truth.length_mm < 5.0 {
                continue;
            }
            for (trace, view) in f.traces.iter().zip(&truth.views) {
                let tip = trace.tip_px.expect("a tip once the wire is out");
                worst_tip = worst_tip.max((tip[1] - view.tip_px.unwrap()[1]).abs());
            }
            if truth.length_mm > 50.0 {
                let l = f.length_mm.expect("a length");
                worst_length = worst_length.max((l / truth.length_mm - 1.0).abs());
            }
        }
        let speed = m.measured_speed_mm_s.unwrap();
        let speed_error = speed / t.speed_mm_s - 1.0;
        eprintln!(
            "run {}: tip row within {worst_tip:.2} px, length within {:.3} %, speed {speed:.2} mm/s ({:+.3} %, nominal {})",
            t.run_id,
            100.0 * worst_length,
            100.0 * speed_error,
            t.nominal_speed_mm_s
        );
        assert!(worst_tip < 1.0, "run {}: tip {worst_tip} px", t.run_id);
        assert!(
            worst_length < 0.01,
            "run {}: length {worst_length}",
            t.run_id
        );
        assert!(
            speed_error.abs() < 0.01,
            "run {}: speed {speed} vs {}",
            t.run_id,
            t.speed_mm_s
        );
    }
}

#[test]
fn a_slanted_tip_is_found_on_the_wire() {
    // A naturally curved wire (0.3 to 0.5 /l) at 90 mm/s: its tip turns
    // to 50 degrees from the axis before it leaves the views. Past a
    // slanted end a row's darkest pixel is off the line, on the blur of its
    // side, and the rows of the tip's fall lean toward the wire upstream:
    // the tip was placed beside the wire (docs/benchmarks.md, session 21)
    // and the length fell behind as the tip turned, and the speed (and
    // zeta) with it.
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0];
    cfg.campaign.repeats = 2;
    cfg.campaign.kappa0_range = [1e-3, 1e-2];
    cfg.campaign.natural_curvature_range = [0.3, 0.5];
    let c = make(&cfg, 6);
    let (mut along, mut across) = (Vec::new(), Vec::new());
    for m in &c.runs {
        let t = truth_of(&c.truth, &m.run_id);
        let mut lengths = Vec::new();
        for f in &m.frames {
            let truth = &t.frames[f.index];
            let Some(length) = f.length_mm else { continue };
            if truth.length_mm > 10.0 {
                lengths.push((truth.length_mm, length));
            }
            for (trace, view) in f.traces.iter().zip(&truth.views) {
                let (Some(tip), Some(true_tip)) = (trace.tip_px, view.tip_px) else {
                    continue;
                };
                // The wire's direction at the tip from the truth's columns
                // six rows apart, two rows above the tip.
                let cols: Vec<f64> = view.cols.iter().flatten().copied().collect();
                let n = cols.len();
                if n < 10 || view.overhang {
                    continue;
                }
                let slope = (cols[n - 2] - cols[n - 8]) / 6.0;
                if slope.atan().to_degrees().abs() < 20.0 {
                    continue;
                }
                let norm = slope.hypot(1.0);
                let (dc, dr) = (tip[0] - true_tip[0], tip[1] - true_tip[1]);
                along.push((dc * slope + dr) / norm);
                across.push((dr * slope - dc) / norm);
            }
        }
        // The measured length grows as the true one does: the least-squares
        // slope of one on the other.
        let growth = spaghetti::stats::line_fit(&lengths).unwrap().slope - 1.0;
        let speed = m.measured_speed_mm_s.unwrap() / t.speed_mm_s - 1.0;
        eprintln!(
            "run {}: length grows {:+.2} % off the truth's over {} frames, speed {:+.2} %",
            m.run_id,
            100.0 * growth,
            lengths.len(),
            100.0 * speed
        );
        assert!(
            growth.abs() < 0.005 && speed.abs() < 0.005,
            "{growth} {speed}"
        );
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!(
        "{} slanted tips: along the wire {:+.2} px, across {:+.2} px on average",
        along.len(),
        mean(&along),
        mean(&across)
    );
    assert!(along.len() >= 40);
    assert!(mean(&along).abs() < 0.2 && mean(&across).abs() < 0.3);
}

#[test]
fn overhanging_wire_is_flagged() {
    // Fast and long: past about 14 bending lengths the tip curls up and a
    // row crosses the wire twice.
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![360.0];
    cfg.campaign.repeats = 1;
    cfg.campaign.kappa0_range = [0.02, 0.02];
    cfg.rig.extrusion_length_mm = 345.0;
    cfg.camera.width = 400;
    cfg.camera.view[0].roi = [0, 0, 200, 322].into();
    cfg.camera.view[0].nozzle_px = [99.6, 7.3];
    cfg.camera.view[1].roi = [200, 0, 200, 322].into();
    cfg.camera.view[1].nozzle_px = [299.3, 9.8];
    cfg.camera.led_roi = [382, 2, 12, 12].into();
    // A short exposure: the tracer's accuracy, not the motion's smear.
    cfg.camera.exposure_s = 0.004;
    let c = make(&cfg, 4);
    let (m, t) = (&c.runs[0], &c.truth.runs[0]);
    let mut overhanging = 0;
    for f in &m.frames {
        let truth = &t.frames[f.index];
        let true_overhang = truth.views.iter().any(|v| v.overhang);
        let flagged = f.flags.contains(&Flag::Overhang);
        if f.flags.contains(&Flag::TooOblique) {
            assert!(f.length_mm.is_none());
        }
        if true_overhang {
            overhanging += 1;
            assert!(flagged, "frame {}: overhang not flagged", f.index);
            assert!(
                f.length_mm.is_none(),
                "frame {}: an overhang has no row-wise length",
                f.index
            );
        }
    }
    eprintln!("{overhanging} overhanging frames, all flagged");
    assert!(overhanging >= 3);
    // Before the overhang the wire lies steeper than 45 degrees on many
    // rows: there the row-wise trace is less precise, but still within
    // 0.15 px.
    let errors = centreline_errors(m, t);
    let (steep, n_steep) = rms(errors.iter().filter(|e| e.1).map(|e| e.0));
    let (all, n) = rms(errors.iter().map(|e| e.0));
    eprintln!("long fast run: centreline RMS {all:.4} px over {n} rows, steep {steep:.4} px over {n_steep}");
    assert!(n_steep > 100, "{n_steep} steep rows");
    assert!(steep < 0.15, "steep rows: RMS {steep} px");
}

/// Run `id` of the campaign at `root`, measured at the default settings,
/// its frames taken as `probes` say.
fn measured(root: &Path, id: &str, probes: &Probes) -> RunMeasurement {
    let dataset = Dataset::open(root).unwrap();
    let settings = MeasureSettings::default();
    measure::measure_run_with(&dataset, id, &settings, probes, &|_| {}).unwrap()
}

/// Every frame decoded whole.
fn whole_frames() -> Probes {
    Probes {
        whole_frames: true,
        ..Probes::default()
    }
}

/// The stop placed 30 frames early while streaming: the frames it left
/// out up to the stop must be traced afterwards.
fn stop_placed_early() -> Probes {
    Probes {
        stop_margin_frames: -30,
        ..Probes::default()
    }
}

/// A copy of data-samples' run `id` alone, its setup.toml edited by `edit`:
/// (the temporary folder, the campaign in it).
fn sample_run(id: &str, edit: impl FnOnce(String) -> String) -> (tempfile::TempDir, PathBuf) {
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples");
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    std::fs::create_dir_all(root.join("runs")).unwrap();
    let setup = std::fs::read_to_string(samples.join("setup.toml")).unwrap();
    std::fs::write(root.join("setup.toml"), edit(setup)).unwrap();
    common::copy_dir(&samples.join("runs").join(id), &root.join("runs").join(id));
    (dir, root)
}

/// `a` and `b` are the same measurement, field by field and frame by
/// frame, but for how many frames were decoded only for their LED or only
/// down to their ROIs: a difference names its field (and frame) and
/// `what` the comparison is.
fn assert_same_but_partial_decodes(a: &RunMeasurement, b: &RunMeasurement, what: &str) {
    macro_rules! same {
        ($x:expr, $y:expr, $($field:ident),+) => {
            $(assert_eq!(
                format!("{:?}", $x.$field),
                format!("{:?}", $y.$field),
                "{what}: field `{}` differs", stringify!($field)
            );)+
        };
    }
    same!(
        a,
        b,
        run_id,
        nominal_speed_mm_s,
        repeat,
        warnings,
        daq_edge,
        video_edge,
        sync_offset_s,
        tare_count,
        stop_time_s,
        stop_source,
        measured_speed_mm_s,
        speed_se_mm_s,
        frames_decoded,
        file_hashes,
        force_series,
        daq_end_s,
        implausible
    );
    assert_eq!(
        a.frames.len(),
        b.frames.len(),
        "{what}: the number of frames differs"
    );
    for (f, g) in a.frames.iter().zip(&b.frames) {
        let what = format!("{what}, frame {}", f.index);
        let what = what.as_str();
        macro_rules! same_frame {
            ($($field:ident),+) => {
                $(assert_eq!(
                    format!("{:?}", f.$field),
                    format!("{:?}", g.$field),
                    "{what}: field `{}` differs", stringify!($field)
                );)+
            };
        }
        same_frame!(
            index,
            time_s,
            force_n,
            traces,
            centreline_mm,
            length_mm,
            flags
        );
    }
}

#[test]
fn frames_past_the_stop_decoded_for_their_led_alone_change_nothing() {
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples");
    for id in ["u090_r01", "u360_r01"] {
        let all = measured(&samples, id, &whole_frames());
        let usual = measured(&samples, id, &Probes::default());
        let early = measured(&samples, id, &stop_placed_early());
        assert_eq!(all.frames_led_only, 0);
        // Every frame past the last one at or before the stop.
        let last = all.frames.last().unwrap().index;
        assert_eq!(usual.frames_led_only, all.frames_decoded - 1 - last, "{id}");
        assert!(early.frames_led_only > usual.frames_led_only + 5);
        assert_same_but_partial_decodes(&usual, &all, &format!("{id}, usual against whole frames"));
        assert_same_but_partial_decodes(
            &early,
            &all,
            &format!("{id}, stop placed early against whole frames"),
        );
    }
}

/// A well-formed PNG of `png`'s header and half its compressed image data
/// (one IDAT chunk, its CRC right): its first rows decode, not all of them.
fn half_its_image_data(png: &[u8]) -> Vec<u8> {
    let (mut at, mut idat) = (8, Vec::new());
    while at + 12 <= png.len() {
        let len = u32::from_be_bytes(png[at..at + 4].try_into().unwrap()) as usize;
        if &png[at + 4..at + 8] == b"IDAT" {
            idat.extend_from_slice(&png[at + 8..at + 8 + len]);
        }
        at += 12 + len;
    }
    let half = &idat[..idat.len() / 2];
    let mut out = png[..33].to_vec();
    out.extend_from_slice(&(half.len() as u32).to_be_bytes());
    let mut chunk = b"IDAT".to_vec();
    chunk.extend_from_slice(half);
    out.extend_from_slice(&chunk);
    out.extend_from_slice(&crc32fast::hash(&chunk).to_be_bytes());
    out.extend_from_slice(&png[png.len() - 12..]);
    out
}

#[test]
fn a_frame_damaged_below_its_led_is_corrupt_also_when_traced_late() {
    let id = "u090_r01";
    let (_dir, root) = sample_run(id, |setup| setup);
    // Of its 89 frames (the LED lights at frame 8, the motor stops at 84),
    // frame 60 cut in half, and frame 66 a well-formed PNG of half its
    // compressed rows: the LED's rows of the second still decode.
    let frame = |k: usize| root.join(format!("runs/{id}/frames/frame_{k:06}.png"));
    let bytes = std::fs::read(frame(60)).unwrap();
    std::fs::write(frame(60), &bytes[..bytes.len() / 2]).unwrap();
    let bytes = std::fs::read(frame(66)).unwrap();
    std::fs::write(frame(66), half_its_image_data(&bytes)).unwrap();
    // With the stop placed early, every frame from 55 on decoded for its
    // LED while streaming, those up to the stop then traced.
    let mut lengths = Vec::new();
    for settings in [whole_frames(), stop_placed_early()] {
        let m = measured(&root, id, &settings);
        for k in [60, 66] {
            let f = m.frames.iter().find(|f| f.index == k).unwrap();
            assert!(f.flags.contains(&Flag::Corrupt), "frame {k}: {:?}", f.flags);
        }
        assert!(
            m.warnings
                .iter()
                .any(|w| w.contains("2 frame(s) cannot be decoded") && w.contains("[60, 66]")),
            "{:?}",
            m.warnings
        );
        lengths.push(m.frames.iter().filter(|f| f.length_mm.is_some()).count());
    }
    // The others traced alike: frame 66's LED, read in the second case,
    // moves the switch-on a little, not what is traced.
    assert!(lengths[0] >= 60 && lengths[0] == lengths[1], "{lengths:?}");
}

#[test]
fn frames_taller_than_their_views_decoded_down_to_them_change_nothing() {
    // data-samples' fast run, its views ending at row 250 of 322.
    let id = "u360_r01";
    let (_dir, root) = fast_run_with_short_views();
    let setup = std::fs::read_to_string(root.join("setup.toml")).unwrap();
    assert_eq!(setup.matches(", 250]").count(), 2);
    let all = measured(&root, id, &whole_frames());
    let usual = measured(&root, id, &Probes::default());
    assert_eq!((all.frames_cropped, all.frames_led_only), (0, 0));
    // All but the first chunk's (frame 0 tells the frames' height).
    let chunk = MeasureSettings::default().chunk_frames;
    assert!(usual.frames_led_only > 0);
    assert_eq!(
        usual.frames_cropped + usual.frames_led_only,
        usual.frames_decoded - chunk
    );
    assert_same_but_partial_decodes(&usual, &all, "usual against whole frames");
    // The views' rows are what is traced: the wire is followed to row 250.
    assert!(all.frames.iter().any(|f| f.traces[0].points.len() > 200));
}

/// data-samples' fast run alone, its views ending at row 250 of its 322.
fn fast_run_with_short_views() -> (tempfile::TempDir, PathBuf) {
    sample_run("u360_r01", |setup| {
        setup
            .replace("roi = [0, 0, 96, 322]", "roi = [0, 0, 96, 250]")
            .replace("roi = [96, 0, 96, 322]", "roi = [96, 0, 96, 250]")
    })
}

#[test]
fn a_png_cut_below_the_rows_its_views_need_is_flagged_corrupt() {
    // Frame 20 (in the second chunk, so decoded down to row 250 alone, and
    // before the stop) cut to 95 % of its bytes: what is cut is below the
    // rows the views need, but the file is damaged, and decode_frame_top
    // reads its chunks to their end: the frame is corrupt, as when decoded
    // whole.
    let id = "u360_r01";
    let (_dir, root) = fast_run_with_short_views();
    let path = root.join(format!("runs/{id}/frames/frame_000020.png"));
    let bytes = std::fs::read(&path).unwrap();
    let cut = &bytes[..bytes.len() * 95 / 100];
    std::fs::write(&path, cut).unwrap();
    assert!(spaghetti::recording::decode_frame_top(cut, &path, 20, 250).is_err());
    for probes in [Probes::default(), whole_frames()] {
        let m = measured(&root, id, &probes);
        let f = m.frames.iter().find(|f| f.index == 20).unwrap();
        assert!(
            f.flags.contains(&Flag::Corrupt),
            "{probes:?}: {:?}",
            f.flags
        );
        assert!(f.length_mm.is_none(), "{probes:?}");
        assert!(
            m.warnings
                .iter()
                .any(|w| w.contains("flagged corrupt_frame: [20]")),
            "{probes:?}: {:?}",
            m.warnings
        );
        // Its neighbours are measured.
        for k in [19, 21] {
            let g = m.frames.iter().find(|f| f.index == k).unwrap();
            assert!(
                g.length_mm.is_some(),
                "{probes:?}, frame {k}: {:?}",
                g.flags
            );
        }
    }
}

#[test]
fn the_untraced_floor_of_bench_vision_does_all_but_the_tracing() {
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples");
    for id in ["u090_r01", "u360_r01"] {
        let usual = measured(&samples, id, &Probes::default());
        let floor = measured(&samples, id, &spaghetti::bench::vision::untraced());
        // No frame traced, nor measured.
        assert!(
            floor.frames.is_empty(),
            "{id}: {} frames",
            floor.frames.len()
        );
        assert!(usual.frames.len() > 10);
        // Every file read and hashed, the frames past the stop decoded for
        // their LED as usual, and the LED and the stop found the same.
        assert_eq!(floor.file_hashes, usual.file_hashes, "{id}");
        assert_eq!(floor.frames_decoded, usual.frames_decoded);
        assert_eq!(floor.frames_led_only, usual.frames_led_only);
        assert!(floor.frames_led_only > 0, "{id}");
        assert_eq!(floor.sync_offset_s, usual.sync_offset_s);
        assert_eq!(floor.stop_time_s, usual.stop_time_s);
    }
}

#[test]
fn random_rigs_with_frames_taller_than_their_views_decode_down_to_them_alone() {
    // Random rigs' views span their frames: here a strip of rows below
    // them, and for every other rig the LED in it, so that the rows a
    // frame is decoded down to are the views' or the LED's.
    for seed in 1..=4u64 {
        let mut cfg = synth::rig::random_rig(seed);
        let fastest = cfg.campaign.speeds_mm_s[2];
        cfg.campaign.speeds_mm_s = vec![fastest];
        cfg.campaign.repeats = 1;
        let views_h = cfg.camera.height;
        let strip = 20 + (seed as u32 * 23) % 60;
        cfg.camera.height += strip;
        let led_in_strip = seed % 2 == 0;
        if led_in_strip {
            let led = &mut cfg.camera.led_roi;
            led.row = views_h + strip - led.height - 2;
        }
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("campaign");
        synth::write_campaign(&cfg, seed, "test", &root, &spaghetti::pipeline::Silent).unwrap();
        let id = Dataset::open(&root).unwrap().run_ids[0].clone();
        let all = measured(&root, &id, &whole_frames());
        let usual = measured(&root, &id, &Probes::default());
        let chunk = MeasureSettings::default().chunk_frames;
        let parted = usual.frames_cropped + usual.frames_led_only;
        assert_eq!(parted, usual.frames_decoded - chunk, "rig {seed}");
        assert!(usual.frames_cropped > 0, "rig {seed}");
        assert_same_but_partial_decodes(&usual, &all, &format!("rig {seed}"));
        // What is measured is the wire, down the views.
        assert!(
            all.frames.iter().filter(|f| f.length_mm.is_some()).count() > 10,
            "rig {seed} (LED in the strip: {led_in_strip})"
        );
    }
}
