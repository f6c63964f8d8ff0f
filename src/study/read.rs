//! A finished out folder read back: the numbers a study puts side by side,
//! from the four files `spaghetti run` writes for other tools
//! (`friction.json`, `summary.csv`, `master_curves.csv`,
//! `provenance.json`) and nothing else: a study never opens a dataset.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::config::SimulationConfig;
use crate::outputs::LOCK_FILE;

/// Why an out folder cannot join a study (it is skipped, named).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Not an out folder at all, or one a run has not finished.
    #[error("{folder}: not a finished out folder: {why}")]
    NotFinished {
        /// The folder.
        folder: PathBuf,
        /// What is missing.
        why: String,
    },
    /// A file there that cannot be read as `spaghetti run` writes it.
    #[error("{path}: {why}")]
    Bad {
        /// The file (and the line, in `why`, where there is one).
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// Written by another version of spaghetti.
    #[error("{path}: written by spaghetti {theirs}, this is {ours}: run `spaghetti run` on its data again")]
    OtherVersion {
        /// Its provenance.json.
        path: PathBuf,
        /// The version that wrote it.
        theirs: String,
        /// This version.
        ours: &'static str,
    },
    /// No zeta, hence no bending length and no dimensionless curve.
    #[error("{path}: zeta_pa_s is null (the campaign's friction could not be fitted): nothing dimensionless to compare")]
    NoZeta {
        /// Its friction.json.
        path: PathBuf,
    },
}

/// One point of a campaign's master curve (`master_curves.csv`'s row).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Time (s or l/U, as the curve's name says).
    pub x: f64,
    /// Mean across the campaign's runs.
    pub mean: f64,
    /// Their standard deviation.
    pub std: f64,
    /// How many runs cover `x`.
    pub runs: usize,
}

/// A finished campaign, as its out folder says.
#[derive(Debug, Clone)]
pub struct Finished {
    /// The out folder.
    pub folder: PathBuf,
    /// Its name in the study (the folder's name, made unique).
    pub name: String,
    /// The campaign's data folder, as `provenance.json` names it.
    pub data: String,
    /// zeta (Pa s) and its 95 % interval (Pa s), when it was fitted.
    pub zeta_pa_s: f64,
    /// The 95 % interval of zeta (Pa s); `None` when zeta was given.
    pub zeta_interval_pa_s: Option<[f64; 2]>,
    /// B (N mm^2), from its runs' bending lengths: B = zeta U l^3.
    pub bending_rigidity_n_mm2: f64,
    /// Rows of summary.csv.
    pub runs: usize,
    /// Critical lengths (l) of the runs that buckled.
    pub critical_lengths_star: Vec<f64>,
    /// Their 95 % intervals (l), where summary.csv gives them.
    pub critical_length_intervals_star: Vec<[f64; 2]>,
    /// The model's kappa0 (1/l) at the mean critical length, as the
    /// campaign's run fitted it.
    pub fitted_kappa0: Option<f64>,
    /// The run's `[simulation]` settings.
    pub simulation: SimulationConfig,
    /// Its master curves by name (`force_star_vs_time_star`, ...).
    pub curves: BTreeMap<String, Vec<CurvePoint>>,
    /// Its input files' paths (relative to the data) and hashes, sorted:
    /// two folders with the same are the same dataset.
    pub inputs: Vec<(String, String)>,
}

impl Finished {
    /// Mean and sample standard deviation of the critical lengths (l).
    pub fn critical_length_star(&self) -> (Option<f64>, Option<f64>) {
        crate::stats::mean_std(&self.critical_lengths_star)
    }

    /// The standard error of the mean critical length (l) from the runs'
    /// scatter: what the pipeline's kappa0 interval is made from.
    pub fn critical_length_star_se(&self) -> Option<f64> {
        let (_, sd) = self.critical_length_star();
        Some(sd? / (self.critical_lengths_star.len() as f64).sqrt())
    }

    /// The uncertainty (l, one standard deviation) of the mean critical
    /// length: its standard error from the runs' scatter, and in
    /// quadrature the runs' own measurement uncertainty (the mean
    /// half-width of their 95 % intervals over 1.96), which does not
    /// average out over the runs: l's interval, from zeta's, is the same
    /// for every run, and a rig's bias is shared by its runs. `None`
    /// without a buckled run.
    pub fn critical_length_star_uncertainty(&self) -> Option<f64> {
        if self.critical_lengths_star.is_empty() {
            return None;
        }
        let se = self.critical_length_star_se().unwrap_or(0.0);
        let halves: Vec<f64> = self
            .critical_length_intervals_star
            .iter()
            .map(|[lo, hi]| 0.5 * (hi - lo))
            .collect();
        let own = crate::stats::mean_std(&halves).0.unwrap_or(0.0) / 1.96;
        let u = se.hypot(own);
        (u > 0.0).then_some(u)
    }
}

/// The files a finished out folder holds.
pub const FILES: [&str; 4] = [
    "friction.json",
    "summary.csv",
    "master_curves.csv",
    "provenance.json",
];

/// Read the out folder `folder`.
pub fn read(folder: &Path) -> Result<Finished, ReadError> {
    let not_finished = |why: String| ReadError::NotFinished {
        folder: folder.to_path_buf(),
        why,
    };
    if !folder.is_dir() {
        return Err(not_finished("no such folder".into()));
    }
    let missing: Vec<&str> = FILES
        .iter()
        .copied()
        .filter(|f| !folder.join(f).is_file())
        .collect();
    if !missing.is_empty() {
        return Err(not_finished(format!("{} missing", missing.join(", "))));
    }
    if being_written(folder) {
        return Err(not_finished(
            "a `spaghetti run` is writing it now (it holds its lock)".into(),
        ));
    }
    let provenance = provenance(&folder.join("provenance.json"))?;
    let friction = friction(&folder.join("friction.json"))?;
    let summary = summary(&folder.join("summary.csv"), friction.zeta_pa_s)?;
    let curves = curves(&folder.join("master_curves.csv"))?;
    let mut inputs: Vec<(String, String)> = provenance
        .inputs
        .into_iter()
        .map(|i| (i.path, i.blake3))
        .collect();
    inputs.sort();
    Ok(Finished {
        folder: folder.to_path_buf(),
        name: folder.file_name().map_or_else(
            || folder.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        ),
        data: provenance.config.data,
        zeta_pa_s: friction.zeta_pa_s,
        zeta_interval_pa_s: friction.interval,
        bending_rigidity_n_mm2: summary.bending_rigidity_n_mm2,
        runs: summary.runs,
        critical_lengths_star: summary.critical_lengths_star,
        critical_length_intervals_star: summary.critical_length_intervals_star,
        fitted_kappa0: provenance.comparison.as_ref().and_then(|c| c.fitted_kappa0),
        simulation: provenance.config.simulation,
        curves,
        inputs,
    })
}

/// Whether a process holds the folder's lock (a run writing it).
fn being_written(folder: &Path) -> bool {
    let Ok(file) = std::fs::File::open(folder.join(LOCK_FILE)) else {
        return false;
    };
    match file.try_lock_shared() {
        Ok(()) => {
            let _ = file.unlock();
            false
        }
        Err(std::fs::TryLockError::WouldBlock) => true,
        Err(std::fs::TryLockError::Error(_)) => false,
    }
}

fn bad(path: &Path, why: impl std::fmt::Display) -> ReadError {
    ReadError::Bad {
        path: path.to_path_buf(),
        why: why.to_string(),
    }
}

fn json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|e| bad(path, e))?;
    serde_json::from_str(&text).map_err(|e| {
        bad(
            path,
            format!(
                "line {}, column {}: {e} (not as spaghetti run writes it)",
                e.line(),
                e.column()
            ),
        )
    })
}

#[derive(Deserialize)]
struct ProvenanceFile {
    config: ConfigPart,
    #[serde(default)]
    inputs: Vec<InputPart>,
    comparison: Option<ComparisonPart>,
}

#[derive(Deserialize)]
struct ConfigPart {
    data: String,
    #[serde(default)]
    simulation: SimulationConfig,
}

#[derive(Deserialize)]
struct InputPart {
    path: String,
    blake3: String,
}

#[derive(Deserialize)]
struct ComparisonPart {
    fitted_kappa0: Option<f64>,
}

/// `provenance.json`, refused when another version wrote it (its version
/// read first: another version's layout may differ in any other field).
fn provenance(path: &Path) -> Result<ProvenanceFile, ReadError> {
    let ours = env!("CARGO_PKG_VERSION");
    let value: serde_json::Value = json(path)?;
    let theirs = value["crate_version"].as_str().unwrap_or("of no version");
    if theirs != ours {
        return Err(ReadError::OtherVersion {
            path: path.to_path_buf(),
            theirs: theirs.to_string(),
            ours,
        });
    }
    serde_json::from_value(value)
        .map_err(|e| bad(path, format!("{e} (not as spaghetti run writes it)")))
}

struct FrictionPart {
    zeta_pa_s: f64,
    interval: Option<[f64; 2]>,
}

/// `friction.json`'s zeta and its interval; a null zeta is refused.
fn friction(path: &Path) -> Result<FrictionPart, ReadError> {
    #[derive(Deserialize)]
    struct Fit {
        interval_95_pa_s: Option<[f64; 2]>,
    }
    #[derive(Deserialize)]
    struct File {
        zeta_pa_s: Option<f64>,
        fit: Option<Fit>,
    }
    let f: File = json(path)?;
    let zeta = f.zeta_pa_s.ok_or_else(|| ReadError::NoZeta {
        path: path.to_path_buf(),
    })?;
    if !(zeta.is_finite() && zeta > 0.0) {
        return Err(bad(path, format!("zeta_pa_s = {zeta}: not a friction")));
    }
    Ok(FrictionPart {
        zeta_pa_s: zeta,
        interval: f.fit.and_then(|f| f.interval_95_pa_s),
    })
}

struct SummaryPart {
    runs: usize,
    critical_lengths_star: Vec<f64>,
    critical_length_intervals_star: Vec<[f64; 2]>,
    bending_rigidity_n_mm2: f64,
}

/// `summary.csv`: its runs, the critical lengths of those that buckled,
/// and B from the measured runs' speeds and bending lengths.
fn summary(path: &Path, zeta_pa_s: f64) -> Result<SummaryPart, ReadError> {
    #[derive(Deserialize)]
    struct Row {
        status: String,
        speed_mm_s: Option<f64>,
        bending_length_mm: Option<f64>,
        critical_length_star: Option<f64>,
        critical_length_star_lo: Option<f64>,
        critical_length_star_hi: Option<f64>,
    }
    let mut reader = csv::Reader::from_path(path).map_err(|e| bad(path, e))?;
    let (mut runs, mut criticals, mut intervals, mut rigidities) =
        (0, Vec::new(), Vec::new(), Vec::new());
    for (i, row) in reader.deserialize::<Row>().enumerate() {
        let row = row.map_err(|e| bad(path, format!("line {}: {e}", i + 2)))?;
        runs += 1;
        if row.status != "ok" {
            continue;
        }
        if let Some(lc) = row.critical_length_star {
            criticals.push(lc);
            if let (Some(lo), Some(hi)) = (row.critical_length_star_lo, row.critical_length_star_hi)
            {
                intervals.push([lo, hi]);
            }
        }
        // zeta in Pa s is N s / m^2, 1e-6 N s / mm^2: B = zeta U l^3.
        if let (Some(u), Some(l)) = (row.speed_mm_s, row.bending_length_mm) {
            rigidities.push(zeta_pa_s * 1e-6 * u * l.powi(3));
        }
    }
    if runs == 0 {
        return Err(bad(path, "no run listed"));
    }
    let (b, _) = crate::stats::mean_std(&rigidities);
    let b = b.ok_or_else(|| bad(path, "no measured run with a bending length"))?;
    Ok(SummaryPart {
        runs,
        critical_lengths_star: criticals,
        critical_length_intervals_star: intervals,
        bending_rigidity_n_mm2: b,
    })
}

/// `master_curves.csv` by curve name, each in its file's order.
fn curves(path: &Path) -> Result<BTreeMap<String, Vec<CurvePoint>>, ReadError> {
    #[derive(Deserialize)]
    struct Row {
        curve: String,
        x: f64,
        mean: f64,
        std: f64,
        runs: usize,
    }
    let mut reader = csv::Reader::from_path(path).map_err(|e| bad(path, e))?;
    let mut curves: BTreeMap<String, Vec<CurvePoint>> = BTreeMap::new();
    for (i, row) in reader.deserialize::<Row>().enumerate() {
        let row = row.map_err(|e| bad(path, format!("line {}: {e}", i + 2)))?;
        let point = CurvePoint {
            x: row.x,
            mean: row.mean,
            std: row.std,
            runs: row.runs,
        };
        curves.entry(row.curve).or_default().push(point);
    }
    for name in ["force_star_vs_time_star", "energy_star_vs_time_star"] {
        if curves.get(name).is_none_or(|c| c.len() < 2) {
            return Err(bad(path, format!("no `{name}` curve")));
        }
    }
    Ok(curves)
}
