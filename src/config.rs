//! `pipeline.toml`: the settings of `spaghetti run`, each checked before any
//! work. Unknown keys are refused (they are typos); a missing key takes its
//! default, the value in the committed `pipeline.toml`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::measure::MeasureSettings;
use crate::physics::fit::ModeChoice;
use crate::simulate::{self, Space};

/// `pipeline.toml`. Unknown keys are refused: they are typos.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// The campaign (relative paths are relative to the config file's folder).
    pub data: PathBuf,
    /// The output folder (never inside the campaign).
    pub out: PathBuf,
    /// `[measure]`: reading, sync and tracing.
    pub measure: MeasureSettings,
    /// `[modes]`: the mode fit.
    pub modes: ModesConfig,
    /// `[friction]`: the zeta fit.
    pub friction: FrictionConfig,
    /// `[simulation]`: the model.
    pub simulation: SimulationConfig,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            data: PathBuf::from("data-samples"),
            out: PathBuf::from("out"),
            measure: MeasureSettings::default(),
            modes: ModesConfig::default(),
            friction: FrictionConfig::default(),
            simulation: SimulationConfig::default(),
        }
    }
}

/// `[modes]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModesConfig {
    /// At most this many modes per view (1 to 10).
    pub max_modes: usize,
    /// `bic` (default): chosen per frame by the effective-sample BIC; `gcv`:
    /// by generalised cross-validation; `fixed`: always `max_modes`.
    pub choice: ModeChoice,
}

impl Default for ModesConfig {
    fn default() -> Self {
        Self {
            max_modes: 10,
            choice: ModeChoice::Bic,
        }
    }
}

/// `[friction]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionConfig {
    /// Run ids to fit zeta from; empty: every run at the slowest nominal speed.
    pub runs: Vec<String>,
    /// Use this zeta (Pa s) instead of fitting one.
    pub zeta_pa_s: Option<f64>,
    /// The fit window starts after the motor's ramp (s).
    pub min_time_s: f64,
    /// ... where the wire is at least this many bending lengths long ...
    pub min_length_l: f64,
    /// ... and at most this many: the pre-buckling regime, where
    /// `C0 = zeta U L` holds (the wire buckles near 7 bending lengths).
    pub max_length_l: f64,
    /// Frames per bootstrap block.
    pub block_frames: usize,
    /// Bootstrap resamples.
    pub bootstrap_samples: usize,
    /// Seed of the bootstrap.
    pub seed: u64,
}

impl Default for FrictionConfig {
    fn default() -> Self {
        Self {
            runs: Vec::new(),
            zeta_pa_s: None,
            min_time_s: 0.1,
            min_length_l: 1.0,
            max_length_l: 5.0,
            block_frames: 5,
            bootstrap_samples: 1000,
            seed: 1,
        }
    }
}

/// `[simulation]`: the model the campaign is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulationConfig {
    /// Initial curvature at t* = 1 (1/l): the paper's 0.001.
    pub kappa0: f64,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
    /// A fixed time step (l/U), instead of `tol`.
    pub dt: Option<f64>,
    /// Local error tolerance of adaptive steps (dimensionless, see
    /// `spaghetti bench sim`); the default when `dt` is not given.
    pub tol: Option<f64>,
    /// Nodes per bending length.
    pub resolution: f64,
    /// The rule on the mesh's intervals: "hermite-simpson" or "trapezoid".
    pub space: Space,
    /// Also fit kappa0 to the campaign's mean critical length.
    pub fit_kappa0: bool,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            kappa0: 0.001,
            drag_ratio: 2.0,
            dt: None,
            tol: None,
            resolution: simulate::DEFAULT_RESOLUTION,
            space: simulate::DEFAULT_SPACE,
            fit_kappa0: true,
        }
    }
}

impl SimulationConfig {
    /// Spacing of the model's records (l/U): the fixed step when given.
    pub fn row_dt(&self) -> f64 {
        self.dt.unwrap_or(simulate::DEFAULT_DT)
    }
    /// The tolerance of adaptive steps; `None` when `dt` fixes the step.
    pub fn tol(&self) -> Option<f64> {
        match self.dt {
            Some(_) => None,
            None => Some(self.tol.unwrap_or(simulate::DEFAULT_TOL)),
        }
    }
}

/// Why the pipeline cannot start (exit status 1).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// pipeline.toml cannot be read, or holds a wrong key or value.
    #[error("{path}: {message}")]
    Invalid {
        /// The configuration file.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
    /// The output folder is the dataset or inside it.
    #[error("the output folder {} is inside the dataset {}: the dataset is never written to", out.display(), data.display())]
    OutInsideDataset {
        /// The output folder, as given.
        out: PathBuf,
        /// The dataset, as given.
        data: PathBuf,
    },
}

impl PipelineConfig {
    /// Read `pipeline.toml`; relative paths become relative to its folder.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut cfg: Self = crate::toml_file::parse(&text).map_err(|e| ConfigError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new(""));
        for p in [&mut cfg.data, &mut cfg.out] {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Check the settings.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        for (key, value, lo, hi, unit) in self.ranges() {
            if !(value.is_finite() && lo <= value && value <= hi) {
                return Err(bad(format!("{key} = {value}: must be {lo} to {hi}{unit}")));
            }
        }
        self.check_the_rest().map_err(bad)
    }

    /// Each numeric key with its value and the range it must lie in:
    /// `(key, value, low, high, unit)`, low <= value <= high, finite.
    fn ranges(&self) -> [(&'static str, f64, f64, f64, &'static str); 16] {
        let m = &self.measure;
        let t = &m.trace;
        let f = &self.friction;
        let sim = &self.simulation;
        [
            (
                "modes.max_modes",
                self.modes.max_modes as f64,
                1.0,
                crate::physics::modes::MAX_MODES as f64,
                "",
            ),
            (
                "measure.chunk_frames",
                m.chunk_frames as f64,
                1.0,
                4096.0,
                " frames",
            ),
            (
                "measure.pairing_step_mm",
                m.pairing_step_mm,
                1e-3,
                100.0,
                " mm",
            ),
            (
                "measure.speed_fit_min_fraction",
                m.speed_fit_min_fraction,
                0.0,
                0.9,
                "",
            ),
            ("measure.trace_every", m.trace_every as f64, 1.0, 1000.0, ""),
            (
                "measure.trace.smoothing_px",
                f64::from(t.smoothing_px),
                0.0,
                20.0,
                " px",
            ),
            (
                "measure.trace.smoothing_across_px",
                f64::from(t.smoothing_across_px),
                0.0,
                20.0,
                " px",
            ),
            (
                "measure.trace.threshold_sigma",
                f64::from(t.threshold_sigma),
                0.5,
                100.0,
                " sigmas",
            ),
            (
                "measure.trace.max_run_px",
                t.max_run_px as f64,
                1.0,
                10_000.0,
                " px",
            ),
            ("friction.min_time_s", f.min_time_s, 0.0, 1e4, " s"),
            (
                "friction.max_length_l",
                f.max_length_l,
                0.5,
                20.0,
                " bending lengths",
            ),
            (
                "friction.min_length_l",
                f.min_length_l,
                0.0,
                f.max_length_l,
                " bending lengths (up to max_length_l)",
            ),
            (
                "friction.block_frames",
                f.block_frames as f64,
                1.0,
                1e4,
                " frames",
            ),
            ("simulation.dt", sim.row_dt(), 1e-4, 1.0, " l/U"),
            (
                "simulation.tol",
                sim.tol.unwrap_or(simulate::DEFAULT_TOL),
                1e-9,
                0.1,
                "",
            ),
            (
                "simulation.resolution",
                sim.resolution,
                1.0,
                200.0,
                " nodes per l",
            ),
        ]
    }

    /// The keys that are not a number in a range: why one is wrong.
    fn check_the_rest(&self) -> Result<(), String> {
        let (f, sim) = (&self.friction, &self.simulation);
        if self.measure.trace.fit_half_rows > 1000 {
            return Err(format!(
                "measure.trace.fit_half_rows = {}: must be 0 to 1000 rows",
                self.measure.trace.fit_half_rows
            ));
        }
        if !(10..=100_000).contains(&f.bootstrap_samples) {
            return Err(format!(
                "friction.bootstrap_samples = {}: must be 10 to 100000",
                f.bootstrap_samples
            ));
        }
        if let Some(z) = f.zeta_pa_s {
            if !(z.is_finite() && z > 0.0) {
                return Err(format!("friction.zeta_pa_s = {z}: must be positive (Pa s)"));
            }
        }
        if let (Some(dt), Some(tol)) = (sim.dt, sim.tol) {
            return Err(format!(
                "simulation.dt = {dt} and simulation.tol = {tol}: must be one or the other, \
                 dt for a fixed step, tol for adaptive ones"
            ));
        }
        if !(sim.kappa0.is_finite() && sim.kappa0 != 0.0 && sim.kappa0.abs() <= 1.0) {
            return Err(format!(
                "simulation.kappa0 = {}: must be non-zero, -1 to 1 (1/l)",
                sim.kappa0
            ));
        }
        if !(sim.drag_ratio.is_finite() && (0.1..=100.0).contains(&sim.drag_ratio)) {
            return Err(format!(
                "simulation.drag_ratio = {}: must be 0.1 to 100",
                sim.drag_ratio
            ));
        }
        Ok(())
    }
}

/// Refuse an output folder that is the dataset or inside it.
pub fn check_out_folder(data: &Path, out: &Path) -> Result<(), ConfigError> {
    let canon = |p: &Path| -> PathBuf {
        // The out folder may not exist yet: resolve its deepest existing ancestor.
        let mut existing = p.to_path_buf();
        let mut rest = Vec::new();
        while !existing.exists() {
            match (existing.parent(), existing.file_name()) {
                (Some(parent), Some(name)) => {
                    rest.push(name.to_os_string());
                    existing = parent.to_path_buf();
                }
                _ => break,
            }
        }
        let mut c = std::fs::canonicalize(&existing).unwrap_or(existing);
        for name in rest.iter().rev() {
            c.push(name);
        }
        c
    };
    let (d, o) = (canon(data), canon(out));
    if o.starts_with(&d) {
        return Err(ConfigError::OutInsideDataset {
            out: out.to_path_buf(),
            data: data.to_path_buf(),
        });
    }
    Ok(())
}
