//! Scaling and master curves.
//!
//! Each run's time, force and energy are made dimensionless with its own
//! bending length `l = (B / (zeta U))^(1/3)`: times by `l / U`, forces by
//! `B / l^2`, energies by `B / l`. On those axes all runs should fall on
//! one curve; how well they do is the collapse number: the RMS over a
//! common grid of the spread (standard deviation) across runs, over the RMS
//! of their mean. It is computed on the dimensional curves too (time in s,
//! force in N), and scaling has worked when it drops.

use serde::Serialize;

use crate::campaign::scaling::ScaledRun;

/// Bending length (mm) for `b` (N mm^2), `zeta` (N s/mm^2) and `u` (mm/s).
pub fn bending_length_mm(b_n_mm2: f64, zeta_n_s_mm2: f64, u_mm_s: f64) -> f64 {
    (b_n_mm2 / (zeta_n_s_mm2 * u_mm_s)).cbrt()
}

/// A curve: `(x, y)` with x increasing.
pub type Curve = Vec<(f64, f64)>;

/// Linear interpolation of `c` at `x`; `None` outside its range.
pub fn interpolate(c: &[(f64, f64)], x: f64) -> Option<f64> {
    let i = c.partition_point(|p| p.0 < x);
    if i == 0 {
        return (c.first()?.0 == x).then(|| c[0].1);
    }
    if i >= c.len() {
        return None;
    }
    let ((x0, y0), (x1, y1)) = (c[i - 1], c[i]);
    Some(if x1 > x0 {
        y0 + (x - x0) / (x1 - x0) * (y1 - y0)
    } else {
        y0
    })
}

/// Mean and standard deviation across curves at each grid point covered by
/// at least two of them.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Master {
    /// The grid points covered by at least two curves (the curves' x unit).
    pub grid: Vec<f64>,
    /// Mean across curves at each (the curves' y unit).
    pub mean: Vec<f64>,
    /// Sample standard deviation across curves at each (y unit).
    pub std: Vec<f64>,
    /// How many curves cover each.
    pub count: Vec<usize>,
}

/// The master curve of `curves` on `grid`.
pub fn master(curves: &[Curve], grid: &[f64]) -> Master {
    let mut m = Master::default();
    for &x in grid {
        let values: Vec<f64> = curves.iter().filter_map(|c| interpolate(c, x)).collect();
        if values.len() < 2 {
            continue;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        m.grid.push(x);
        m.mean.push(mean);
        m.std.push(var.sqrt());
        m.count.push(values.len());
    }
    m
}

/// RMS spread over RMS mean (dimensionless); `None` without overlap.
pub fn collapse_number(m: &Master) -> Option<f64> {
    if m.grid.is_empty() {
        return None;
    }
    let spread: f64 = m.std.iter().map(|s| s * s).sum::<f64>();
    let level: f64 = m.mean.iter().map(|v| v * v).sum::<f64>();
    (level > 0.0).then(|| (spread / level).sqrt())
}

/// `n` evenly spaced points from `a` to `b`.
pub fn grid(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1).max(1) as f64)
        .collect()
}

/// The master curves' names in `master_curves.csv`, in the order of
/// [`MasterCurves::all`].
pub const CURVE_NAMES: [&str; 4] = [
    "force_n_vs_time_s",
    "force_star_vs_time_star",
    "energy_n_mm_vs_time_s",
    "energy_star_vs_time_star",
];

/// Points on each master curve's grid.
const GRID_POINTS: usize = 200;

/// Collapse numbers of a campaign (dimensionless): RMS spread across runs
/// over RMS mean, before and after scaling.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Collapse {
    /// Force against time in s.
    pub force_dimensional: Option<f64>,
    /// Force* against t*.
    pub force_dimensionless: Option<f64>,
    /// Energy against time in s.
    pub energy_dimensional: Option<f64>,
    /// Energy* against t*.
    pub energy_dimensionless: Option<f64>,
}

/// A campaign's master curves.
#[derive(Debug, Clone)]
pub struct MasterCurves {
    /// Force (N) and force* against time (s) and t*, energy (N mm) and
    /// energy* likewise, in the order of [`CURVE_NAMES`].
    pub all: [Master; 4],
    /// Force* and energy* against t* over the repeats at each nominal speed,
    /// named as in `master_curves.csv`.
    pub per_speed: Vec<(String, Master)>,
    /// Their collapse numbers.
    pub collapse: Collapse,
    /// The latest run time of any run's stop, in t* (l/U).
    pub t_star_max: f64,
}

/// The distinct nominal speeds of `runs` (mm/s), increasing.
pub fn speeds(runs: &[ScaledRun]) -> Vec<f64> {
    let mut speeds: Vec<f64> = runs
        .iter()
        .map(|p| p.run.measurement.nominal_speed_mm_s)
        .collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    speeds
}

/// The master curves of scaled runs, on grids from time zero to the latest stop.
pub fn curves(runs: &[ScaledRun]) -> MasterCurves {
    let t_max_s = runs
        .iter()
        .map(|p| p.run.measurement.stop_time_s)
        .fold(0.0, f64::max);
    let t_star_max = runs
        .iter()
        .filter_map(|p| Some(p.run.measurement.stop_time_s / p.scaled.scales?.time_scale_s))
        .fold(0.0, f64::max);
    let grid_s = grid(0.0, t_max_s, GRID_POINTS);
    let grid_star = grid(0.0, t_star_max, GRID_POINTS);
    let of = |f: &dyn Fn(&ScaledRun) -> Curve, g: &[f64]| {
        master(&runs.iter().map(f).collect::<Vec<_>>(), g)
    };
    let all = [
        of(&|p| p.force(), &grid_s),
        of(&|p| p.force_star(), &grid_star),
        of(&|p| p.energy(), &grid_s),
        of(&|p| p.energy_star(), &grid_star),
    ];
    let collapse = Collapse {
        force_dimensional: collapse_number(&all[0]),
        force_dimensionless: collapse_number(&all[1]),
        energy_dimensional: collapse_number(&all[2]),
        energy_dimensionless: collapse_number(&all[3]),
    };
    let per_speed = speeds(runs)
        .iter()
        .flat_map(|&u| {
            let at: Vec<&ScaledRun> = runs
                .iter()
                .filter(|p| p.run.measurement.nominal_speed_mm_s == u)
                .collect();
            let f: Vec<Curve> = at.iter().map(|p| p.force_star()).collect();
            let e: Vec<Curve> = at.iter().map(|p| p.energy_star()).collect();
            [
                (
                    format!("force_star_vs_time_star_at_{u}_mm_s"),
                    master(&f, &grid_star),
                ),
                (
                    format!("energy_star_vs_time_star_at_{u}_mm_s"),
                    master(&e, &grid_star),
                ),
            ]
        })
        .collect();
    MasterCurves {
        all,
        per_speed,
        collapse,
        t_star_max,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bending_lengths_by_hand() {
        // B = 22 N mm^2, zeta = 6.12 Pa s = 6.12e-6 N s/mm^2:
        // 90 mm/s: (22 / 5.508e-4)^(1/3) = 39942^(1/3) = 34.18 mm;
        // 315 mm/s: (22 / 1.9278e-3)^(1/3) = 11412^(1/3) = 22.51 mm.
        assert!((bending_length_mm(22.0, 6.12e-6, 90.0) - 34.18).abs() < 0.01);
        assert!((bending_length_mm(22.0, 6.12e-6, 315.0) - 22.51).abs() < 0.01);
    }

    #[test]
    fn identical_curves_collapse_perfectly() {
        let a: Curve = (0..50)
            .map(|i| (i as f64 * 0.1, (i as f64 * 0.1).sin()))
            .collect();
        let b: Curve = (0..50)
            .map(|i| (i as f64 * 0.1, (i as f64 * 0.1).sin() * 1.1))
            .collect();
        let g = grid(0.0, 4.9, 30);
        assert!(collapse_number(&master(&[a.clone(), a.clone()], &g)).unwrap() < 1e-12);
        let c = collapse_number(&master(&[a, b], &g)).unwrap();
        // Two curves 10 % apart: std = 0.1 / sqrt(2) of ... about 0.067 of the mean.
        assert!((c - 0.1 / 2f64.sqrt() / 1.05).abs() < 0.01, "{c}");
    }
}
