//! A run's frames in each of the three forms the format allows: numbered
//! files, one TIFF stack, one video (through ffmpeg, which these tests
//! need on PATH; `.ci/run` installs it). The same frames give the same
//! bytes whatever holds them.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{copy_dir, spaghetti_run, template, Outcome};

const SLOW: &str = "u090_r01";
const FAST: &str = "u360_r01";

fn frames_of(run: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(run.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// Replace `run`'s frames/ by one multi-page TIFF of the same pixels.
fn to_stack(run: &Path) {
    let frames = frames_of(run);
    let file = std::fs::File::create(run.join("frames.tif")).unwrap();
    let mut w = std::io::BufWriter::new(file);
    let mut enc = tiff::encoder::TiffEncoder::new(&mut w).unwrap();
    for f in &frames {
        let img = image::open(f).unwrap().to_luma8();
        enc.write_image::<tiff::encoder::colortype::Gray8>(img.width(), img.height(), img.as_raw())
            .unwrap();
    }
    std::io::Write::flush(&mut w).unwrap();
    std::fs::remove_dir_all(run.join("frames")).unwrap();
}

/// Replace `run`'s frames/ by a lossless FFV1 video at `rate` frames/s.
fn to_video(run: &Path, rate: f64) {
    to_video_with(run, rate, &["-c:v", "ffv1"]);
}

/// Replace `run`'s frames/ by a video at `rate` frames/s, encoded with
/// ffmpeg's `codec` arguments.
fn to_video_with(run: &Path, rate: f64, codec: &[&str]) {
    let status = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-nostdin",
            "-framerate",
            &rate.to_string(),
            "-i",
        ])
        .arg(run.join("frames").join("frame_%06d.png"))
        .args(codec)
        .arg(run.join("video.mkv"))
        .status()
        .expect("these tests need ffmpeg on PATH (apt-get install -y ffmpeg)");
    assert!(status.success());
    std::fs::remove_dir_all(run.join("frames")).unwrap();
}

fn fps() -> f64 {
    let text = std::fs::read_to_string(template().join("setup.toml")).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    v["camera"]["fps"].as_float().unwrap()
}

fn run(dir: &Path, data: &Path, name: &str, path: Option<&str>) -> Outcome {
    spaghetti_run(dir, data, name, &[], path)
}

#[test]
fn files_a_stack_and_a_lossless_video_give_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let files = dir.path().join("files");
    copy_dir(template(), &files);
    let stack = dir.path().join("stack");
    copy_dir(template(), &stack);
    let video = dir.path().join("video");
    copy_dir(template(), &video);
    for id in [SLOW, FAST] {
        to_stack(&stack.join("runs").join(id));
        to_video(&video.join("runs").join(id), fps());
    }
    let a = run(dir.path(), &files, "out-files", None);
    let b = run(dir.path(), &stack, "out-stack", None);
    let c = run(dir.path(), &video, "out-video", None);
    for r in [&a, &b, &c] {
        assert_eq!(r.code, 0, "{}", r.stderr);
    }
    for id in [SLOW, FAST] {
        let series = |r: &Outcome| {
            std::fs::read(r.out.join("runs").join(id).join("timeseries.csv")).unwrap()
        };
        assert!(
            series(&a) == series(&b),
            "{id}: the stack's time series differs"
        );
        assert!(
            series(&a) == series(&c),
            "{id}: the video's time series differs"
        );
        assert!(c
            .out
            .join("runs")
            .join(id)
            .join("frame_overlay.png")
            .is_file());
    }
    // provenance.json hashes the stack or the video whole, as b3sum would.
    for (r, data, name) in [(&b, &stack, "frames.tif"), (&c, &video, "video.mkv")] {
        let p: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(r.out.join("provenance.json")).unwrap())
                .unwrap();
        let rel = format!("runs/{FAST}/{name}");
        let entry = p["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|i| i["path"] == rel.as_str())
            .unwrap_or_else(|| panic!("{rel} not in provenance.json"));
        let bytes = std::fs::read(data.join(&rel)).unwrap();
        assert_eq!(entry["bytes"].as_u64().unwrap(), bytes.len() as u64);
        assert_eq!(
            entry["blake3"].as_str().unwrap(),
            blake3::hash(&bytes).to_hex().as_str()
        );
    }
}

#[test]
fn a_run_with_two_forms_or_none_fails_naming_what_it_found() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    let fast = data.join("runs").join(FAST);
    std::fs::write(fast.join("video.avi"), b"whatever").unwrap();
    let slow = data.join("runs").join(SLOW);
    std::fs::remove_dir_all(slow.join("frames")).unwrap();
    let r = run(dir.path(), &data, "out", None);
    assert_eq!(r.code, 1, "{}", r.stdout);
    let (status, m) = r.row(FAST);
    assert_eq!(status, "failed");
    assert!(
        m.contains("2 forms") && m.contains("frames, video.avi"),
        "{m}"
    );
    let (_, m) = r.row(SLOW);
    assert!(
        m.contains("no frames") && m.contains("frames.tif") && m.contains("video.<ext>"),
        "{m}"
    );
}

#[test]
fn without_ffmpeg_the_video_runs_fail_saying_how_to_install_it_and_the_others_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    to_video(&data.join("runs").join(FAST), fps());
    let empty = dir.path().join("bin");
    std::fs::create_dir(&empty).unwrap();
    let r = run(dir.path(), &data, "out", Some(empty.to_str().unwrap()));
    assert_eq!(r.code, 2, "{}", r.stderr);
    let (status, m) = r.row(FAST);
    assert_eq!(status, "failed");
    assert!(
        m.contains("video.mkv")
            && m.contains("not on PATH")
            && m.contains("apt-get install -y ffmpeg"),
        "{m}"
    );
    assert_eq!(r.row(SLOW).0, "ok");
}

#[test]
fn a_container_rate_other_than_fps_is_named_with_both() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    to_video(&data.join("runs").join(FAST), 25.0);
    let r = run(dir.path(), &data, "out", None);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let (status, m) = r.row(FAST);
    assert_eq!(status, "ok");
    assert!(
        m.contains("frame rate is 25.0000 /s") && m.contains(&format!("fps {}", fps())),
        "{m}"
    );
}

#[test]
fn a_truncated_stack_keeps_its_whole_pages_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    let slow = data.join("runs").join(SLOW);
    let n = frames_of(&slow).len();
    to_stack(&slow);
    let path = slow.join("frames.tif");
    let bytes = std::fs::read(&path).unwrap();
    // The tiff encoder writes each page's pixels, then its directory: cut
    // within the last page, its directory is lost.
    std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
    let r = run(dir.path(), &data, "out", None);
    let (status, m) = r.row(SLOW);
    assert_eq!(status, "ok", "{m}");
    assert!(
        m.contains("frames.tif")
            && m.contains("truncated or damaged stack")
            && m.contains(&format!("{} pages", n - 1)),
        "{m}"
    );
}

#[test]
fn a_damaged_video_that_ffmpeg_conceals_is_said_in_the_run_s_message() {
    // FFV1 at level 3 checks each slice's CRC: ffmpeg says so on its error
    // stream and gives the picture all the same.
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    let slow = data.join("runs").join(SLOW);
    to_video_with(
        &slow,
        fps(),
        &["-c:v", "ffv1", "-level", "3", "-slicecrc", "1"],
    );
    let path = slow.join("video.mkv");
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() * 2 / 3;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0x5a;
    }
    std::fs::write(&path, &bytes).unwrap();
    let r = run(dir.path(), &data, "out", None);
    let (_, m) = r.row(SLOW);
    assert!(
        // Without ffmpeg's `[ffv1 @ 0x...]`, an address that changes from
        // run to run.
        m.contains("video.mkv: ffmpeg reported") && m.contains("CRC") && !m.contains(" @ 0x"),
        "{m}\n{}",
        r.stdout
    );
    // The same video undamaged: not a word.
    let clean = dir.path().join("clean");
    copy_dir(template(), &clean);
    to_video_with(
        &clean.join("runs").join(SLOW),
        fps(),
        &["-c:v", "ffv1", "-level", "3", "-slicecrc", "1"],
    );
    let r = run(dir.path(), &clean, "out-clean", None);
    let (status, m) = r.row(SLOW);
    assert_eq!(status, "ok", "{m}");
    assert!(!m.contains("ffmpeg reported"), "{m}");
}
