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
/// printed, and where its outputs are (with the temporary folder that holds
/// them, when the run made its own).
pub struct Outcome {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
    pub out: PathBuf,
    pub _dir: Option<tempfile::TempDir>,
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

/// `spaghetti run` on `data` into `dir/<name>`, with a pipeline.toml of
/// `extra` lines in `dir`, and `PATH` set to `path` when given.
pub fn spaghetti_run(
    dir: &Path,
    data: &Path,
    name: &str,
    extra: &[&str],
    path: Option<&str>,
) -> Outcome {
    let out = dir.join(name);
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_spaghetti"));
    c.args(["run", "--config", &pipeline_toml(dir, extra)])
        .arg("--data")
        .arg(data)
        .arg("--out")
        .arg(&out);
    if let Some(p) = path {
        c.env("PATH", p);
    }
    let output = c.output().unwrap();
    Outcome {
        code: output.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        out,
        _dir: None,
    }
}

/// Run `spaghetti run` on the campaign `dir/data`, after `damage`, with a
/// pipeline.toml of `extra` lines; the outcome keeps `dir`.
pub fn run_in(dir: tempfile::TempDir, damage: impl FnOnce(&Path), extra: &[&str]) -> Outcome {
    let data = dir.path().join("data");
    damage(&data);
    let mut outcome = spaghetti_run(dir.path(), &data, "out", extra, None);
    outcome._dir = Some(dir);
    outcome
}

/// Copy the template campaign, damage it, run `spaghetti run` on it with a
/// pipeline.toml of `extra` lines.
pub fn run_damaged(damage: impl FnOnce(&Path), extra: &[&str]) -> Outcome {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(template(), &dir.path().join("data"));
    run_in(dir, damage, extra)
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

/// `cfg`'s campaign made with `seed` in a temporary folder (kept while the
/// first value lives), its truth, and the pipeline's run of it.
pub fn synth_and_run(
    cfg: &SynthConfig,
    seed: u64,
) -> (
    tempfile::TempDir,
    synth::truth::Truth,
    spaghetti::pipeline::Campaign,
) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("campaign");
    let truth =
        synth::write_campaign(cfg, seed, "test", &data, &spaghetti::pipeline::Silent).unwrap();
    let pc = spaghetti::config::PipelineConfig {
        data,
        out: dir.path().join("out"),
        ..spaghetti::config::PipelineConfig::default()
    };
    let campaign = spaghetti::pipeline::run(&pc, &spaghetti::pipeline::Silent).unwrap();
    (dir, truth, campaign)
}
