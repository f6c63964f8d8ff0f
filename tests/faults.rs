//! Faults of the run as a whole: odd run folders, odd files in the
//! dataset, two runs into one out folder, a killed run, stale outputs of
//! an earlier campaign, and the outputs' permissions. Each case runs the
//! `spaghetti` binary on a copy of a small synthetic campaign.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

mod common;
use common::{copy_dir, template};

/// A fresh copy of the campaign in a temporary folder: (folder, data).
fn copy() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    (dir, data)
}

fn command(data: &Path, out: &Path) -> Command {
    // An empty pipeline.toml: the defaults, whatever the working folder holds.
    let config = out.with_extension("toml");
    std::fs::write(&config, "").unwrap();
    command_with(&config, data, out)
}

fn command_with(config: &Path, data: &Path, out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spaghetti"));
    c.arg("run")
        .arg("--config")
        .arg(config)
        .arg("--data")
        .arg(data)
        .arg("--out")
        .arg(out);
    c
}

fn run(data: &Path, out: &Path) -> Output {
    command(data, out).output().unwrap()
}

/// `(status, message)` of every row of summary.csv.
fn rows(out: &Path) -> Vec<(String, String, String)> {
    let mut r = csv::Reader::from_path(out.join("summary.csv")).unwrap();
    r.records()
        .map(|x| x.unwrap())
        .map(|x| (x[0].to_string(), x[1].to_string(), x[2].to_string()))
        .collect()
}

fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files_under(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// The child's exit code; killed (and the test failed) after 120 s.
fn wait_bounded(mut child: std::process::Child) -> Option<i32> {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s.code();
        }
        if t.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("a run did not end within 120 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn odd_run_folders_are_followed_or_fail_saying_why() {
    let (dir, data) = copy();
    let runs = data.join("runs");
    // A run folder kept elsewhere and linked in, one with a space in its
    // name, one without run.toml, and a plain file (not a run).
    let elsewhere = dir.path().join("kept-elsewhere");
    std::fs::rename(runs.join("u090_r01"), &elsewhere).unwrap();
    std::os::unix::fs::symlink(&elsewhere, runs.join("u090_r01")).unwrap();
    copy_dir(&runs.join("u360_r01"), &runs.join("u360 r02"));
    copy_dir(&runs.join("u360_r01"), &runs.join("u360_r03"));
    std::fs::remove_file(runs.join("u360_r03").join("run.toml")).unwrap();
    std::fs::write(runs.join("README.txt"), "notes").unwrap();
    let out = dir.path().join("out");
    let o = run(&data, &out);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rows = rows(&out);
    let row = |id: &str| {
        rows.iter()
            .find(|r| r.0 == id)
            .unwrap_or_else(|| panic!("no row for {id}: {rows:?}"))
    };
    assert_eq!(row("u090_r01").1, "ok", "the symlinked run is processed");
    assert_eq!(row("u360_r01").1, "ok");
    assert_eq!(row("u360 r02").1, "failed");
    assert!(
        row("u360 r02").2.contains("not a run id"),
        "{:?}",
        row("u360 r02")
    );
    assert_eq!(row("u360_r03").1, "failed");
    assert!(
        row("u360_r03").2.contains("run.toml"),
        "{:?}",
        row("u360_r03")
    );
    assert_eq!(rows.len(), 4, "{rows:?}");
    // Provenance hashes the linked run's files, and no file of a run that
    // could not be opened beyond what was read.
    let prov = std::fs::read_to_string(out.join("provenance.json")).unwrap();
    assert!(prov.contains("runs/u090_r01/frames/frame_000000.png"));
    assert!(!prov.contains("README.txt"));
}

#[test]
fn provenance_hashes_what_is_read_and_special_files_cost_nothing() {
    let (dir, data) = copy();
    // A FIFO in a frames folder, another in place of a frame, a dangling
    // symlink, a 4 GB (sparse) unrelated file: none is read, so none can
    // hang or slow the run (the FIFO frame is a corrupt frame).
    let frames = data.join("runs").join("u090_r01").join("frames");
    let fifo_frame = frames.join("frame_000030.png");
    std::fs::remove_file(&fifo_frame).unwrap();
    for fifo in [frames.join("pipe"), fifo_frame] {
        assert!(Command::new("mkfifo").arg(fifo).status().unwrap().success());
    }
    std::os::unix::fs::symlink(dir.path().join("nowhere"), data.join("dangling")).unwrap();
    let big = std::fs::File::create(data.join("big.bin")).unwrap();
    big.set_len(4 << 30).unwrap();
    let out = dir.path().join("out");
    let t = Instant::now();
    let code = wait_bounded(command(&data, &out).spawn().unwrap());
    assert_eq!(code, Some(0));
    eprintln!("with the odd files: {:.2} s", t.elapsed().as_secs_f64());
    let slow = rows(&out).into_iter().find(|r| r.0 == "u090_r01").unwrap();
    assert!(slow.2.contains("corrupt_frame: [30]"), "{slow:?}");
    let prov: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("provenance.json")).unwrap())
            .unwrap();
    let paths: Vec<&str> = prov["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["path"].as_str().unwrap())
        .collect();
    // Exactly the files read: setup.toml, and per run run.toml, daq.csv and
    // every frame.
    let mut expected: Vec<String> = files_under(template())
        .iter()
        .map(|p| p.strip_prefix(template()).unwrap().display().to_string())
        .filter(|p| p == "setup.toml" || p.starts_with("runs/"))
        .collect();
    expected.sort();
    assert_eq!(paths, expected);
    let fifo = prov["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["path"] == "runs/u090_r01/frames/frame_000030.png")
        .unwrap();
    assert!(fifo["note"]
        .as_str()
        .unwrap()
        .contains("not a regular file"));
    let first = &prov["inputs"][0];
    assert_eq!(first["path"], "runs/u090_r01/daq.csv");
    let bytes = std::fs::read(data.join("runs/u090_r01/daq.csv")).unwrap();
    assert_eq!(first["bytes"], bytes.len() as u64);
    assert_eq!(first["blake3"], blake3::hash(&bytes).to_hex().as_str());
    // A frame's hash is taken from the bytes it was decoded from: the same.
    for run in ["u090_r01", "u360_r01"] {
        let name = format!("runs/{run}/frames/frame_000005.png");
        let frame = prov["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["path"] == name.as_str())
            .unwrap();
        let bytes = std::fs::read(data.join(&name)).unwrap();
        assert_eq!(frame["bytes"], bytes.len() as u64);
        assert_eq!(frame["blake3"], blake3::hash(&bytes).to_hex().as_str());
    }
}

#[test]
fn a_second_run_into_a_folder_in_use_is_refused() {
    let (dir, data) = copy();
    let out = dir.path().join("out");
    // This process holds the folder, as a running `spaghetti run` would.
    let held = spaghetti::outputs::OutFolder::lock(&out).unwrap();
    let t = Instant::now();
    let o = run(&data, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("in use by another `spaghetti run`"),
        "{stderr}"
    );
    assert!(
        t.elapsed() < Duration::from_secs(20),
        "refused before any work"
    );
    assert!(!out.join("summary.csv").exists());
    drop(held);
    assert_eq!(run(&data, &out).status.code(), Some(0));
}

#[test]
fn two_runs_at_once_never_mix_their_outputs() {
    // Two campaigns (the second without the fast run, so its outputs
    // differ) started together into one folder: one is refused, or the
    // second runs after the first; either way friction.json, summary.csv
    // and master_curves.csv are those of the campaign provenance.json names.
    let (dir, a) = copy();
    let b = dir.path().join("b");
    copy_dir(&a, &b);
    std::fs::remove_dir_all(b.join("runs").join("u360_r01")).unwrap();
    let out = dir.path().join("out");
    let quiet = |data: &Path| {
        command(data, &out)
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let first = quiet(&a);
    let second = quiet(&b);
    let codes = [wait_bounded(first), wait_bounded(second)];
    assert!(codes.contains(&Some(0)), "{codes:?}");
    let prov: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("provenance.json")).unwrap())
            .unwrap();
    let data = Path::new(prov["config"]["data"].as_str().unwrap());
    let expected = run(data, &dir.path().join("again"));
    assert_eq!(expected.status.code(), Some(0));
    for f in ["friction.json", "summary.csv", "master_curves.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(dir.path().join("again").join(f)).unwrap(),
            "{f} is not that of the campaign provenance.json names"
        );
    }
}

#[test]
fn a_rerun_removes_its_own_stale_files_and_nothing_else() {
    let (dir, data) = copy();
    let out = dir.path().join("out");
    assert_eq!(run(&data, &out).status.code(), Some(0));
    // The lab's own notes in the out folder, a killed run's temporary file.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    std::fs::write(out.join("runs").join(".spaghetti-killed.tmp"), "half").unwrap();
    // Another campaign: the fast run renamed.
    let runs = data.join("runs");
    std::fs::rename(runs.join("u360_r01"), runs.join("u360_r07")).unwrap();
    assert_eq!(run(&data, &out).status.code(), Some(0));
    assert!(
        !out.join("runs").join("u360_r01").exists(),
        "the first campaign's run folder stays"
    );
    assert!(out
        .join("runs")
        .join("u360_r07")
        .join("timeseries.csv")
        .is_file());
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    let leftovers: Vec<PathBuf> = files_under(&out)
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_run_file_that_cannot_be_written_leaves_the_campaign_s_files_and_exit_2() {
    let (dir, data) = copy();
    let out = dir.path().join("out");
    // A plain file where the fast run's output folder goes.
    std::fs::create_dir_all(out.join("runs")).unwrap();
    std::fs::write(out.join("runs").join("u360_r01"), "in the way").unwrap();
    let o = run(&data, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let blocked = out.join("runs").join("u360_r01");
    assert!(
        stdout.contains(&format!("not made: cannot write {}", blocked.display())),
        "{stdout}"
    );
    // What was measured is not lost: the campaign's files and the other
    // run's, and the report says what was not written.
    for f in [
        "summary.csv",
        "friction.json",
        "master_curves.csv",
        "report.html",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert!(out
        .join("runs")
        .join("u090_r01")
        .join("timeseries.csv")
        .is_file());
    let report = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(report.contains("cannot write"), "the report names it");
    assert_eq!(rows(&out).len(), 2);
}

#[test]
fn an_out_folder_that_cannot_be_made_is_named_with_its_cause_once() {
    let (dir, data) = copy();
    let file = dir.path().join("plain");
    std::fs::write(&file, "a file, not a folder").unwrap();
    let out = file.join("out");
    // The empty pipeline.toml beside the plain file, not beside the out folder.
    let config = dir.path().join("pipeline.toml");
    std::fs::write(&config, "").unwrap();
    let o = command_with(&config, &data, &out).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("cannot write {}", out.display())),
        "{stderr}"
    );
    // The cause (ENOTDIR) once, not once per level of the error chain.
    assert_eq!(stderr.matches("(os error").count(), 1, "{stderr}");
}

#[test]
fn outputs_are_created_with_the_umask() {
    let (dir, data) = copy();
    let out = dir.path().join("out");
    let mut c = Command::new("sh");
    let inner = command(&data, &out);
    c.arg("-c")
        .arg("umask 022; exec \"$0\" \"$@\"")
        .arg(inner.get_program())
        .args(inner.get_args());
    assert_eq!(c.output().unwrap().status.code(), Some(0));
    use std::os::unix::fs::PermissionsExt;
    for f in files_under(&out) {
        let mode = std::fs::metadata(&f).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644, "{}: {mode:o}", f.display());
    }
}

#[test]
fn the_terminal_ends_with_the_results_and_names_what_failed() {
    let (dir, data) = copy();
    std::fs::write(data.join("runs").join("u360_r01").join("daq.csv"), "").unwrap();
    let out = dir.path().join("out");
    let o = run(&data, &out);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = stderr.lines().collect();
    // Not a terminal: one plain line per stage, no bar, on stderr.
    for stage in [
        "measuring: ",
        "friction fit",
        "master curves",
        "writing outputs",
    ] {
        assert!(
            lines.iter().any(|l| l.starts_with(stage)),
            "{stage}: {stderr}"
        );
    }
    // The closing summary on stdout, all of it.
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 6, "{stdout}");
    let tail = &lines[lines.len() - 6..];
    assert!(tail[0].starts_with("1 of 2 runs processed"), "{tail:?}");
    assert!(
        tail[1].starts_with("zeta = ") && tail[1].contains("95 % interval"),
        "{tail:?}"
    );
    assert!(
        tail[2].starts_with("buckled: 0 of 1 measured runs"),
        "{tail:?}"
    );
    assert!(tail[3].starts_with("collapse "), "{tail:?}");
    assert!(
        tail[4].starts_with("FAILED u360_r01: ") && tail[4].contains("daq.csv"),
        "{tail:?}"
    );
    let report = std::path::absolute(out.join("report.html")).unwrap();
    assert_eq!(tail[5], format!("report: {}", report.display()));
    // The zeta printed is friction.json's.
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("friction.json")).unwrap()).unwrap();
    let zeta = f["zeta_pa_s"].as_f64().unwrap();
    assert!(
        tail[1].starts_with(&format!("zeta = {zeta:.4} Pa s")),
        "{tail:?}"
    );
}

#[test]
fn sixteen_bit_tiff_frames_give_the_png_results() {
    // Every frame converted to a 16-bit TIFF with its grey levels times 257
    // (as a scientific camera's export of the same light would hold them):
    // the pipeline reads v / 257, the same pixels, so the same results.
    let (dir, data) = copy();
    let reference = dir.path().join("png");
    assert_eq!(run(&data, &reference).status.code(), Some(0));
    for run_dir in std::fs::read_dir(data.join("runs")).unwrap() {
        let frames = run_dir.unwrap().path().join("frames");
        for f in std::fs::read_dir(&frames).unwrap() {
            let p = f.unwrap().path();
            let grey = image::open(&p).unwrap().into_luma8();
            let wide = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(
                grey.width(),
                grey.height(),
                |x, y| image::Luma([u16::from(grey.get_pixel(x, y)[0]) * 257]),
            );
            wide.save(p.with_extension("tif")).unwrap();
            std::fs::remove_file(&p).unwrap();
        }
    }
    let out = dir.path().join("tiff");
    let o = run(&data, &out);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let zeta = |out: &Path| {
        let f: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("friction.json")).unwrap())
                .unwrap();
        f["zeta_pa_s"].as_f64().unwrap()
    };
    let (a, b) = (zeta(&reference), zeta(&out));
    assert!((b / a - 1.0).abs() < 1e-3, "PNG {a} Pa s, TIFF {b} Pa s");
    // The same pixels: every time series the same, byte for byte.
    for id in ["u090_r01", "u360_r01"] {
        let series =
            |o: &Path| std::fs::read(o.join("runs").join(id).join("timeseries.csv")).unwrap();
        assert_eq!(series(&reference), series(&out), "{id}");
    }
}
