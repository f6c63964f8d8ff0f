//! `spaghetti study`: finished campaigns side by side. A lab repeats the
//! experiment with other wires and syrups to show that every one
//! collapses onto the same dimensionless curves, and that the critical
//! length depends on the wire's imperfection as the model says. A study
//! reads out folders only (`read.rs`), puts every campaign's master
//! curves on one t* grid, measures the collapse across campaigns before
//! and after scaling, simulates the model's critical length against
//! kappa0 (`model_curve.rs`) and the model at each campaign's fitted
//! kappa0, and writes the table, the curves, the figures and a report
//! (`write.rs`, `figures.rs`).

pub mod figures;
pub mod model_curve;
pub mod read;
pub mod write;

use std::path::{Path, PathBuf};

use crate::campaign::master::{self, Collapse, Curve};
use crate::config::SimulationConfig;
use crate::model::{self, Model, ModelSettings};
use crate::progress::Progress;
pub use read::{CurvePoint, Finished, ReadError};

/// Why no study could be made (exit status 1).
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// No folder was a finished out folder this version can read.
    #[error("no usable out folder:\n  {}", .0.join("\n  "))]
    NoneUsable(Vec<String>),
    /// The study's folder is one of its inputs, or inside one.
    #[error("{out}: the study's folder is inside the out folder {input}: give another --out")]
    OutInsideInput {
        /// The study's folder.
        out: PathBuf,
        /// The input it lies in.
        input: PathBuf,
    },
}

/// Points of the study's t* grid.
pub const GRID_POINTS: usize = 200;

/// The curves a study compares, by their `master_curves.csv` names:
/// dimensionless, then dimensional.
pub const STAR_CURVES: [&str; 2] = ["force_star_vs_time_star", "energy_star_vs_time_star"];
/// The same quantities against dimensional time.
pub const DIMENSIONAL_CURVES: [&str; 2] = ["force_n_vs_time_s", "energy_n_mm_vs_time_s"];

/// A study: the campaigns, the model and the collapse.
#[derive(Debug, Clone)]
pub struct Study {
    /// The campaigns read, in the order given.
    pub campaigns: Vec<Finished>,
    /// Folders skipped, each with why.
    pub skipped: Vec<String>,
    /// What the reader should know (the same dataset twice, settings that
    /// differ).
    pub warnings: Vec<String>,
    /// The simulator's settings of the model curves.
    pub settings: ModelSettings,
    /// `(kappa0, critical length)` (1/l, l) of the model, log-spaced.
    pub model_curve: Vec<(f64, Option<f64>)>,
    /// Per campaign, the model at its fitted kappa0 (to its last t*).
    pub models: Vec<Option<Model>>,
    /// Per campaign, the kappa0 (1/l) where the model's curve crosses its
    /// mean critical length plus and minus its uncertainty
    /// ([`Finished::critical_length_star_uncertainty`]): low end, high end.
    pub kappa0_intervals: Vec<[Option<f64>; 2]>,
    /// The common t* grid (l/U) of the dimensionless curves.
    pub grid: Vec<f64>,
    /// The collapse across campaigns: the RMS spread of their mean curves
    /// over their RMS mean, in a campaign's own terms.
    pub collapse: Collapse,
}

/// Read `folders` and make the study written to `out`.
pub fn study(
    folders: &[PathBuf],
    out: &Path,
    progress: &dyn Progress,
) -> Result<Study, StudyError> {
    check_out(folders, out)?;
    let mut campaigns = Vec::new();
    let mut skipped = Vec::new();
    for f in folders {
        match read::read(f) {
            Ok(c) => campaigns.push(c),
            Err(e) => skipped.push(e.to_string()),
        }
    }
    if campaigns.is_empty() {
        return Err(StudyError::NoneUsable(skipped));
    }
    unique_names(&mut campaigns);
    let mut warnings = same_datasets(&campaigns);
    let (settings, note) = common_settings(&campaigns);
    warnings.extend(note);
    progress.message(&format!(
        "study: {} campaigns read; simulating the model's critical length at {} kappa0",
        campaigns.len(),
        model_curve::POINTS
    ));
    let (model_curve, models) = rayon::join(
        || model_curve::curve(&model_curve::kappa0_grid(model_curve::POINTS), &settings),
        || fitted_models(&campaigns, &settings),
    );
    let grid = star_grid(&campaigns);
    let collapse = collapse(&campaigns);
    let kappa0_intervals = campaigns
        .iter()
        .map(|c| {
            let (Some(mean), Some(u)) = (
                c.critical_length_star().0,
                c.critical_length_star_uncertainty(),
            ) else {
                return [None, None];
            };
            // A longer critical length is a smaller kappa0.
            [mean + u, mean - u].map(|lc| model_curve::kappa0_at(&model_curve, lc))
        })
        .collect();
    Ok(Study {
        campaigns,
        skipped,
        warnings,
        settings,
        model_curve,
        models,
        kappa0_intervals,
        grid,
        collapse,
    })
}

/// Refuse an out folder that is one of the inputs or inside one (its
/// files would be read and written at once).
fn check_out(folders: &[PathBuf], out: &Path) -> Result<(), StudyError> {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let o = abs(out);
    let o = o.canonicalize().unwrap_or(o);
    for f in folders {
        let i = abs(f);
        let i = i.canonicalize().unwrap_or(i);
        if o.starts_with(&i) {
            return Err(StudyError::OutInsideInput {
                out: out.to_path_buf(),
                input: f.clone(),
            });
        }
    }
    Ok(())
}

/// Campaigns named by their folders; two folders of the same name (`out`
/// under two parents) by their last two components, then by a count.
fn unique_names(campaigns: &mut [Finished]) {
    let shared: Vec<bool> = campaigns
        .iter()
        .map(|a| campaigns.iter().filter(|b| b.name == a.name).count() > 1)
        .collect();
    for (i, shared) in shared.into_iter().enumerate() {
        if shared {
            let f = &campaigns[i].folder;
            if let (Some(p), Some(n)) = (f.parent().and_then(Path::file_name), f.file_name()) {
                campaigns[i].name = format!("{}/{}", p.to_string_lossy(), n.to_string_lossy());
            }
        }
    }
    for i in 0..campaigns.len() {
        let name = campaigns[i].name.clone();
        if campaigns[..i].iter().any(|c| c.name == name) {
            campaigns[i].name = format!("{name} ({})", i + 1);
        }
    }
}

/// A warning for each pair of campaigns made from the same input files.
fn same_datasets(campaigns: &[Finished]) -> Vec<String> {
    let mut warnings = Vec::new();
    for (i, a) in campaigns.iter().enumerate() {
        for b in &campaigns[..i] {
            if !a.inputs.is_empty() && a.inputs == b.inputs {
                warnings.push(format!(
                    "{} and {} are the same dataset (the same input files, byte for byte): it counts twice in the study",
                    b.name, a.name
                ));
            }
        }
    }
    warnings
}

/// The simulator's settings of the model curves: the campaigns' own when
/// they agree (kappa0 aside, which each fits), else the defaults, said.
fn common_settings(campaigns: &[Finished]) -> (ModelSettings, Option<String>) {
    let key = |s: &SimulationConfig| SimulationConfig {
        kappa0: 0.0,
        fit_kappa0: true,
        ..*s
    };
    let first = key(&campaigns[0].simulation);
    if campaigns.iter().all(|c| key(&c.simulation) == first) {
        return (ModelSettings::from_config(&first), None);
    }
    (
        ModelSettings::from_config(&SimulationConfig::default()),
        Some(
            "the campaigns were compared with the simulator at different [simulation] settings: \
             the study's model uses the defaults"
                .into(),
        ),
    )
}

/// The model at each campaign's fitted kappa0, to its last t* (at least
/// past the critical length), in parallel.
fn fitted_models(campaigns: &[Finished], settings: &ModelSettings) -> Vec<Option<Model>> {
    use rayon::prelude::*;
    campaigns
        .par_iter()
        .map(|c| {
            let k = c.fitted_kappa0?;
            let t_end = c
                .curves
                .get(STAR_CURVES[0])
                .and_then(|p| p.last())
                .map_or(2.0, |p| p.x)
                .max(2.0);
            model::model(k, t_end, settings).ok()
        })
        .collect()
}

/// A campaign's mean curve `name`, `(x, mean)`.
pub fn mean_curve(c: &Finished, name: &str) -> Curve {
    c.curves
        .get(name)
        .map(|p| p.iter().map(|p| (p.x, p.mean)).collect())
        .unwrap_or_default()
}

/// The t* grid every campaign's curves are put on: [`GRID_POINTS`] from
/// the earliest t* of any campaign to the latest.
fn star_grid(campaigns: &[Finished]) -> Vec<f64> {
    span_grid(campaigns, &STAR_CURVES)
}

fn span_grid(campaigns: &[Finished], names: &[&str]) -> Vec<f64> {
    let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in campaigns {
        for n in names {
            if let Some(p) = c.curves.get(*n) {
                a = a.min(p.first().map_or(a, |p| p.x));
                b = b.max(p.last().map_or(b, |p| p.x));
            }
        }
    }
    if a < b {
        master::grid(a, b, GRID_POINTS)
    } else {
        Vec::new()
    }
}

/// RMS spread over RMS mean of the campaigns' mean curves `name`, where two
/// or more cover the grid.
fn spread(campaigns: &[Finished], name: &str) -> Option<f64> {
    let curves: Vec<Curve> = campaigns.iter().map(|c| mean_curve(c, name)).collect();
    let grid = span_grid(campaigns, &[name]);
    master::collapse_number(&master::master(&curves, &grid))
}

/// The collapse across campaigns, before and after scaling.
fn collapse(campaigns: &[Finished]) -> Collapse {
    Collapse {
        force_dimensional: spread(campaigns, DIMENSIONAL_CURVES[0]),
        force_dimensionless: spread(campaigns, STAR_CURVES[0]),
        energy_dimensional: spread(campaigns, DIMENSIONAL_CURVES[1]),
        energy_dimensionless: spread(campaigns, STAR_CURVES[1]),
    }
}

/// A campaign's curve `name` on `grid`: `(x, mean, std, runs)` where the
/// campaign covers x (linear between its points; runs of the point at or
/// before x).
pub fn on_grid(c: &Finished, name: &str, grid: &[f64]) -> Vec<(f64, f64, f64, usize)> {
    let Some(points) = c.curves.get(name) else {
        return Vec::new();
    };
    let mean: Curve = points.iter().map(|p| (p.x, p.mean)).collect();
    let std: Curve = points.iter().map(|p| (p.x, p.std)).collect();
    grid.iter()
        .filter_map(|&x| {
            let m = master::interpolate(&mean, x)?;
            let s = master::interpolate(&std, x)?;
            let i = points.partition_point(|p| p.x <= x).saturating_sub(1);
            Some((x, m, s, points[i].runs))
        })
        .collect()
}

/// RMS over t* >= 1 of a campaign's mean force* minus the model's (B/l^2).
pub fn force_against_model(c: &Finished, m: &Model) -> Option<f64> {
    let points = c.curves.get(STAR_CURVES[0])?;
    let mut against = master::Master::default();
    for p in points {
        against.grid.push(p.x);
        against.mean.push(p.mean);
    }
    model::rms_difference(&against, m)
}
