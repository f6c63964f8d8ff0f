//! What several test files share: a small synthetic campaign made once per
//! test binary, a folder copy, and the binary run on a damaged copy.

#![allow(dead_code)] // Each test binary uses a part of it.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use spaghetti::synth::{self, SynthConfig};

/// A two-run campaign (90 and 360 mm/s, 120 mm), made once.
pub fn template() -> &'static Path {
    static T: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &T.get_or_init(|| {
        let mut cfg = SynthConfig::default();
        cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
        cfg.campaign.repeats = 1;
        cfg.rig.extrusion_length_mm = 120.0;
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("campaign");
        synth::write_campaign(&cfg, 9, "test", &root, &spaghetti::pipeline::Silent).unwrap();
        (dir, root)
    })
    .1
}

pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// What `spaghetti run` did on a campaign: its exit status, what it
/// printed, and where its outputs are (the temporary folder kept with it).
pub struct Outcome {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
    pub out: PathBuf,
    pub _dir: tempfile::TempDir,
}

impl Outcome {
    /// `(status, message)` of run `id` in summary.csv.
    pub fn row(&self, id: &str) -> (String, String) {
        let mut r = csv::Reader::from_path(self.out.join("summary.csv")).unwrap();
        r.records()
            .map(|x| x.unwrap())
            .find(|x| &x[0] == id)
            .map(|x| (x[1].to_string(), x[2].to_string()))
            .unwrap_or_else(|| panic!("no row for {id}"))
    }

    pub fn has_timeseries(&self, id: &str) -> bool {
        self.out
            .join("runs")
            .join(id)
            .join("timeseries.csv")
            .is_file()
    }
}

/// Copy the template campaign, damage it, run `spaghetti run` on it with a
/// pipeline.toml of `extra` lines.
pub fn run_damaged(damage: impl FnOnce(&Path), extra: &[&str]) -> Outcome {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    copy_dir(template(), &data);
    damage(&data);
    let out = dir.path().join("out");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_spaghetti"))
        .args(["run", "--config", &pipeline_toml(dir.path(), extra)])
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    Outcome {
        code: output.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        out,
        _dir: dir,
    }
}

/// A pipeline.toml with the defaults plus `extra` lines, in `dir`.
pub fn pipeline_toml(dir: &Path, extra: &[&str]) -> String {
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, extra.join("\n")).unwrap();
    path.display().to_string()
}

/// A CSV file's header and rows, as text.
pub fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

/// Rewrite the text file at `path` through `f`.
pub fn edit(path: &Path, f: impl FnOnce(String) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    std::fs::write(path, f(text)).unwrap();
}
