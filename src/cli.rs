//! The command line's definitions, parsed and checked by clap and never
//! acting: `src/main.rs` matches on them and calls the library. The help
//! text comes from these doc comments.

#![allow(missing_docs)] // clap's derives document the fields as options.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::simulate::{self, Scheme, SimParams, Space};

#[derive(Parser)]
#[command(
    name = "spaghetti",
    version,
    about = "The inverse spaghetti problem: simulator and pipeline"
)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum SpaceArg {
    /// The trapezoidal rule (second order).
    Trapezoid,
    /// Hermite-Simpson (fourth order).
    HermiteSimpson,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum SchemeArg {
    /// Backward Euler (first order).
    Euler,
    /// BDF2 (second order).
    Bdf2,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Process a campaign: friction, scaling, master curves, model, report.
    #[command(after_help = "\
Exit status:
  0  everything was made: every run measured, zeta, the master curves, the model, the report
  2  something was made: a run failed, or a campaign-level result could not be made
     (summary.csv and the closing lines say which and why)
  1  nothing was made: a wrong configuration or dataset (refused before any output), or no run measured
A run's warnings (corrupt frames flagged, a doubtful buckling, the nominal speed used, ...) do not
change the status: they are listed in the closing lines and in summary.csv's `message`.

The closing summary goes to stdout; progress, notes and errors to stderr.")]
    Run {
        /// Pipeline settings (TOML); when it is the default and missing,
        /// every setting at its built-in default (said on stderr).
        #[arg(long, default_value = "pipeline.toml")]
        config: PathBuf,
        /// The campaign (overrides the config's `data`).
        #[arg(long)]
        data: Option<PathBuf>,
        /// The output folder (overrides the config's `out`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The paper's trichocyst estimate: the bending rigidity from a critical
    /// length, or the critical length from a rigidity. Give exactly one of
    /// --critical-length-um and --rigidity-n-um2, and --zeta-u-n-per-um; the
    /// answer carries the range of L_cr / l = 7 +/- 1.
    #[command(group(clap::ArgGroup::new("given").required(true).multiple(false)
        .args(["critical_length_um", "rigidity_n_um2"])))]
    Predict {
        /// Critical length (um): the rigidity is worked out from it.
        #[arg(long, value_parser = positive)]
        critical_length_um: Option<f64>,
        /// Bending rigidity (N um^2): the critical length is worked out from it.
        #[arg(long, value_parser = positive)]
        rigidity_n_um2: Option<f64>,
        /// zeta U, the friction per length times the speed (N/um).
        #[arg(long, value_parser = positive)]
        zeta_u_n_per_um: f64,
        /// L_cr / l, the critical length in bending lengths: the paper's
        /// measured 7.
        #[arg(long, default_value_t = 7.0, value_parser = positive)]
        critical_ratio: f64,
        /// The spread of L_cr / l the answer's range spans, either side:
        /// the paper's +/- 1.
        #[arg(long, default_value_t = 1.0, value_parser = non_negative)]
        critical_ratio_spread: f64,
    },
    /// Write a synthetic campaign, in the recording format, with its truth.
    Synth {
        /// The new campaign's folder (must not exist, or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Seed of every random draw.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Rig and campaign parameters (TOML); the defaults are the paper's rig.
        #[arg(long, conflicts_with = "random_rig")]
        config: Option<PathBuf>,
        /// A random rig (camera, exposure, bit depth, DAQ, wire, syrup, speeds),
        /// drawn by the seed from the ranges docs/pipeline.md lists.
        #[arg(long)]
        random_rig: bool,
        /// With --random-rig: the same rig with a naturally curved wire
        /// (0.1 to 0.5 /l).
        #[arg(long, requires = "random_rig")]
        curved: bool,
    },
    /// Measure speed against error and print the tables.
    Bench {
        /// What to measure.
        #[arg(value_enum, default_value = "sim")]
        target: crate::bench::Target,
        /// Folder for the CSV tables and plots.
        #[arg(long, default_value = "bench")]
        out: PathBuf,
        /// A synthetic campaign with its truth.json (vision, pipeline and run).
        #[arg(long, default_value = "data-samples")]
        data: PathBuf,
        /// Random rigs to try (robustness), seeds 1..=N.
        #[arg(long, default_value_t = 20)]
        campaigns: u64,
    },
    /// Your rig's own error bars: a synthetic twin of a campaign (its camera,
    /// ROIs, scales, fps, exposure, DAQ, speeds and repeats; the noise, light,
    /// blur and shadow of its own frames; zeta and kappa0 from a first run of
    /// the pipeline), run through the pipeline and scored against its truth.
    #[command(after_help = "\
Prints the error to expect on this rig of zeta, lengths, force, energy, critical length and sync
(median and worst over the twins), writes it to OUT/validate.csv and keeps the twins in
OUT/twin-<seed>. About 10 s a twin for a campaign of the sample's size.

Exit status: 0 every twin scored; 2 some twin could not be; 1 nothing (the campaign could not be
run, or a wrong configuration).")]
    Validate {
        /// The campaign (the folder holding setup.toml and runs/).
        data: PathBuf,
        /// Where the table and the twins go (never inside the campaign).
        #[arg(long, default_value = "validate")]
        out: PathBuf,
        /// Pipeline settings (TOML), used on the campaign and its twins
        /// alike; when it is the default and missing, the built-in defaults.
        #[arg(long, default_value = "pipeline.toml")]
        config: PathBuf,
        /// How many twins (each its own random draws).
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=100))]
        twins: u64,
        /// The first twin's seed (the others follow).
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Campaigns side by side: their finished out folders read (never their
    /// data), their dimensionless curves on one grid, the critical length
    /// against kappa0 over the model's curve, a table and a report.
    #[command(after_help = "\
Exit status:
  0  every folder was read and the study written
  2  the study was written without some folders (not finished out folders, zeta null,
     written by another version): each named on the closing lines
  1  no study: no folder usable or --out inside one of them (nothing written),
     or a file that could not be written (named; those before it are whole)

Writes OUT/study.csv, OUT/master_curves.csv, OUT/critical_length_model.csv,
OUT/figures/study_*.png and .svg, OUT/report.html. About a second.")]
    Study {
        /// Out folders of `spaghetti run` (each holding friction.json,
        /// summary.csv, master_curves.csv and provenance.json).
        #[arg(required = true)]
        outs: Vec<PathBuf>,
        /// Where the study goes (never inside one of the out folders).
        #[arg(long)]
        out: PathBuf,
    },
    /// Simulate the lengthening elastica in dimensionless units, from t* = 1.
    Simulate(SimulateArgs),
}

/// `spaghetti simulate`'s options.
#[derive(Args)]
pub struct SimulateArgs {
    /// Initial uniform curvature at t* = 1 (1/l).
    #[arg(long, default_value_t = 0.001, allow_hyphen_values = true)]
    pub kappa0: f64,
    /// The wire's uniform natural curvature (1/l); 0: a straight wire.
    /// The initial arc is this plus kappa0.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub natural_curvature: f64,
    /// Last time (l/U).
    #[arg(long, default_value_t = 70.0)]
    pub t_end: f64,
    /// A fixed time step (l/U); rows at every step.
    #[arg(long, conflicts_with = "tol")]
    pub dt: Option<f64>,
    /// Adaptive steps to this local error tolerance [default: 2e-5
    /// unless --dt is given].
    #[arg(long)]
    pub tol: Option<f64>,
    /// Spacing of the output rows with adaptive steps (l/U).
    #[arg(long, default_value_t = simulate::DEFAULT_DT, conflicts_with = "dt")]
    pub every: f64,
    /// Implicit scheme.
    #[arg(long, value_enum, default_value = "bdf2")]
    pub scheme: SchemeArg,
    /// Mesh nodes per bending length.
    #[arg(long, default_value_t = simulate::DEFAULT_RESOLUTION)]
    pub resolution: f64,
    /// The rule on the mesh's intervals [default: hermite-simpson].
    #[arg(long, value_enum)]
    pub space: Option<SpaceArg>,
    /// zeta_perp / zeta_par.
    #[arg(long, default_value_t = 2.0)]
    pub drag_ratio: f64,

    /// Output CSV: time_star,force_star,energy_star,base_curvature_star,tip_x_star,tip_y_star.
    #[arg(long, default_value = "sim.csv")]
    pub out: PathBuf,
    /// Also write the centreline at every output step:
    /// time_star,s_star,x_star,y_star,kappa_star.
    #[arg(long)]
    pub shapes: Option<PathBuf>,
}

/// A positive, finite number, or why not.
fn positive(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .parse()
        .map_err(|_| format!("`{text}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err("must be a positive number".into())
    }
}

/// Zero or a positive, finite number, or why not.
fn non_negative(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .parse()
        .map_err(|_| format!("`{text}` is not a number"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err("must be zero or more".into())
    }
}

impl SimulateArgs {
    /// The simulator's parameters these options ask for.
    pub fn params(&self) -> SimParams {
        let space = match self.space {
            None => simulate::DEFAULT_SPACE,
            Some(SpaceArg::Trapezoid) => Space::Trapezoid,
            Some(SpaceArg::HermiteSimpson) => Space::HermiteSimpson,
        };
        let scheme = match self.scheme {
            SchemeArg::Euler => Scheme::Euler,
            SchemeArg::Bdf2 => Scheme::Bdf2,
        };
        SimParams {
            kappa0: self.kappa0,
            natural_curvature: self.natural_curvature,
            t_end: self.t_end,
            dt: self.dt.unwrap_or(self.every),
            tol: match self.dt {
                Some(_) => None,
                None => Some(self.tol.unwrap_or(simulate::DEFAULT_TOL)),
            },
            scheme,
            resolution: self.resolution,
            space,
            drag_ratio: self.drag_ratio,
        }
    }
}
