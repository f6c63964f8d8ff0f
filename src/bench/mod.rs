//! Benchmarks that print tables of speed against error: the simulator
//! (here), the vision stage against decoding alone ([`vision`]), and the
//! pipeline's settings against a campaign's truth ([`pipeline`]), each with
//! its Pareto front ([`pareto`]).

pub mod pareto;
pub mod pipeline;
pub mod robustness;
pub mod run;
pub mod vision;

use std::collections::HashMap;
use std::time::Instant;

use crate::physics::buckling::force_peak;
use crate::simulate::{simulate, Scheme, SimError, SimParams, Space, StepRecord};

/// One simulator setting measured against the converged reference, from
/// t* = 1 to 70 with kappa0 = 0.001.
#[derive(Debug, Clone, PartialEq)]
pub struct SimBenchRow {
    /// Time-stepping scheme.
    pub scheme: Scheme,
    /// Time step (l/U), fixed; the rows' spacing with a tolerance.
    pub dt: f64,
    /// Local error tolerance of adaptive steps; `None`: fixed steps.
    pub tol: Option<f64>,
    /// Rule on the mesh's intervals.
    pub space: Space,
    /// Nodes per bending length.
    pub resolution: f64,
    /// Wall time to reach t* = 30 (s).
    pub wall_30_s: f64,
    /// Wall time to reach t* = 70 (s).
    pub wall_70_s: f64,
    /// Force peak (B/l^2), read between samples.
    pub peak_force: f64,
    /// Relative error of the peak force.
    pub peak_force_rel_err: f64,
    /// Error of the peak's time (l/U).
    pub peak_time_err: f64,
    /// Relative error of the mean force over 13 < t* <= 30.
    pub plateau_30_rel_err: f64,
    /// Relative error of the mean force over 30 < t* <= 70.
    pub plateau_70_rel_err: f64,
    /// RMS error of the energy curve over the common output times, relative
    /// to the reference's RMS energy.
    pub energy_rel_rms_err: f64,
}

/// A simulated history with its wall times to t* = 30 and to the end (s).
fn timed(params: &SimParams) -> Result<(Vec<StepRecord>, f64, f64), SimError> {
    let start = Instant::now();
    let mut wall_30 = f64::NAN;
    let records = simulate(params, |r, _| {
        if wall_30.is_nan() && r.time >= 30.0 - 1e-9 {
            wall_30 = start.elapsed().as_secs_f64();
        }
    })?;
    Ok((records, wall_30, start.elapsed().as_secs_f64()))
}

fn mean_force(records: &[StepRecord], lo: f64, hi: f64) -> f64 {
    let (sum, n) = records
        .iter()
        .filter(|r| r.time > lo + 1e-9 && r.time <= hi + 1e-9)
        .fold((0.0, 0usize), |(s, n), r| (s + r.force, n + 1));
    sum / n as f64
}

/// Output times as integer keys, to pair histories with different steps.
fn time_key(t: f64) -> i64 {
    (t * 1e6).round() as i64
}

/// The settings `spaghetti bench sim` measures.
pub fn sim_grid() -> Vec<SimParams> {
    let mut grid = Vec::new();
    let bdf2_dts = &[0.2, 0.1, 0.05, 0.04, 0.025][..];
    for (scheme, space, dts, resolutions) in [
        (
            Scheme::Euler,
            Space::Trapezoid,
            &[0.1, 0.05, 0.025, 0.0125][..],
            &[10.0, 20.0, 40.0][..],
        ),
        (
            Scheme::Bdf2,
            Space::Trapezoid,
            bdf2_dts,
            &[10.0, 20.0, 40.0][..],
        ),
        (
            Scheme::Bdf2,
            Space::HermiteSimpson,
            bdf2_dts,
            &[3.0, 4.0, 6.0][..],
        ),
    ] {
        for &dt in dts {
            for &resolution in resolutions {
                grid.push(SimParams {
                    kappa0: 0.001,
                    t_end: 70.0,
                    dt,
                    tol: None,
                    scheme,
                    resolution,
                    space,
                    ..SimParams::default()
                });
            }
        }
    }
    for tol in SIM_TOLERANCES {
        grid.push(SimParams {
            kappa0: 0.001,
            t_end: 70.0,
            tol: Some(tol),
            ..SimParams::default()
        });
    }
    grid
}

/// The tolerances `spaghetti bench sim` tries.
pub const SIM_TOLERANCES: [f64; 6] = [1e-3, 3e-4, 1e-4, 3e-5, 2e-5, 1e-5];

/// The converged reference: BDF2 at dt = 0.00625 with Hermite-Simpson at
/// 10 nodes per bending length (its own error is some 2e-5 of the peak,
/// from the observed second-order convergence in dt and fourth-order in
/// space).
pub fn sim_reference() -> SimParams {
    SimParams {
        kappa0: 0.001,
        t_end: 70.0,
        dt: 0.00625,
        tol: None,
        scheme: Scheme::Bdf2,
        resolution: 10.0,
        space: Space::HermiteSimpson,
        ..SimParams::default()
    }
}

/// Run every setting of `grid` against `reference`, calling `progress`
/// after each.
pub fn bench_sim(
    reference: &SimParams,
    grid: &[SimParams],
    mut progress: impl FnMut(&SimBenchRow),
) -> Result<Vec<SimBenchRow>, SimError> {
    let (ref_records, _, _) = timed(reference)?;
    let (ref_peak_t, ref_peak_f) = force_peak(&ref_records).unwrap_or((f64::NAN, f64::NAN));
    let ref_p30 = mean_force(&ref_records, 13.0, 30.0);
    let ref_p70 = mean_force(&ref_records, 30.0, 70.0);
    let ref_energy: HashMap<i64, f64> = ref_records
        .iter()
        .map(|r| (time_key(r.time), r.energy))
        .collect();
    let mut rows = Vec::with_capacity(grid.len());
    for params in grid {
        let (records, wall_30_s, wall_70_s) = timed(params)?;
        let (peak_t, peak_f) = force_peak(&records).unwrap_or((f64::NAN, f64::NAN));
        let (mut err2, mut ref2) = (0.0, 0.0);
        for r in &records {
            if let Some(e) = ref_energy.get(&time_key(r.time)) {
                err2 += (r.energy - e).powi(2);
                ref2 += e * e;
            }
        }
        let row = SimBenchRow {
            scheme: params.scheme,
            dt: params.dt,
            tol: params.tol,
            space: params.space,
            resolution: params.resolution,
            wall_30_s,
            wall_70_s,
            peak_force: peak_f,
            peak_force_rel_err: peak_f / ref_peak_f - 1.0,
            peak_time_err: peak_t - ref_peak_t,
            plateau_30_rel_err: mean_force(&records, 13.0, 30.0) / ref_p30 - 1.0,
            plateau_70_rel_err: mean_force(&records, 30.0, 70.0) / ref_p70 - 1.0,
            energy_rel_rms_err: (err2 / ref2).sqrt(),
        };
        progress(&row);
        rows.push(row);
    }
    Ok(rows)
}

/// Column names of [`SimBenchRow`] as written to CSV.
pub const SIM_BENCH_HEADER: [&str; 13] = [
    "scheme",
    "dt_star",
    "tol",
    "space",
    "nodes_per_l",
    "wall_30_s",
    "wall_70_s",
    "peak_force_star",
    "peak_force_rel_err",
    "peak_time_err_star",
    "plateau_13_30_rel_err",
    "plateau_30_70_rel_err",
    "energy_rel_rms_err",
];

impl SimBenchRow {
    /// The row's fields as CSV strings, in [`SIM_BENCH_HEADER`] order.
    pub fn csv_fields(&self) -> Vec<String> {
        let mut v = vec![
            self.scheme.name().to_string(),
            self.dt.to_string(),
            self.tol.map_or(String::new(), |t| t.to_string()),
            self.space.name().to_string(),
        ];
        v.extend(
            [
                self.resolution,
                self.wall_30_s,
                self.wall_70_s,
                self.peak_force,
                self.peak_force_rel_err,
                self.peak_time_err,
                self.plateau_30_rel_err,
                self.plateau_70_rel_err,
                self.energy_rel_rms_err,
            ]
            .iter()
            .map(|x| x.to_string()),
        );
        v
    }

    /// One line of the printed table.
    pub fn table_line(&self) -> String {
        format!(
            "{:<6} {:>8} {:<5} {:>4} {:>8.3} {:>8.3} {:>9.4} {:>+9.3}% {:>+8.4} {:>+8.3}% {:>+8.3}% {:>8.2e}",
            self.scheme.name(),
            match self.tol {
                Some(t) => format!("tol {t:.0e}"),
                None => format!("{:.4}", self.dt),
            },
            match self.space {
                Space::Trapezoid => "trap",
                Space::HermiteSimpson => "h-s",
            },
            self.resolution,
            self.wall_30_s,
            self.wall_70_s,
            self.peak_force,
            100.0 * self.peak_force_rel_err,
            self.peak_time_err,
            100.0 * self.plateau_30_rel_err,
            100.0 * self.plateau_70_rel_err,
            self.energy_rel_rms_err,
        )
    }

    /// Header of the printed table.
    pub fn table_header() -> &'static str {
        "scheme  dt (tol) space  n/l wall30 s wall70 s      peak  peak err   dt_peak  p13-30 err p30-70 err  E rms err"
    }
}

/// One hard case of the simulator at one tolerance, against its converged
/// peak.
#[derive(Debug, Clone, PartialEq)]
pub struct SimToleranceRow {
    /// Requested local error tolerance.
    pub tol: f64,
    /// Initial curvature (1/l).
    pub kappa0: f64,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
    /// Converged force peak (B/l^2): fixed BDF2 steps of
    /// [`SIM_CONVERGED_DT`] on 8 nodes per l.
    pub converged_peak: f64,
    /// Force peak at the tolerance (B/l^2), at the default mesh.
    pub peak: f64,
    /// Relative error of the peak.
    pub peak_rel_err: f64,
    /// Implicit steps tried (accepted and rejected) to t* = [`SIM_HARD_T_END`].
    pub steps: u32,
    /// Wall time to t* = [`SIM_HARD_T_END`] (s).
    pub wall_s: f64,
}

/// The hard cases of the tolerance table: kappa0 (1/l) and drag ratio.
pub fn sim_hard_cases() -> Vec<(f64, f64)> {
    let mut cases = Vec::new();
    for kappa0 in [1e-6, 1e-3, 0.1, 1.0] {
        for drag_ratio in [1.0, 2.0, 4.0] {
            cases.push((kappa0, drag_ratio));
        }
    }
    cases
}

/// Last time of the hard cases (l/U): every one peaks before t* = 13.
pub const SIM_HARD_T_END: f64 = 20.0;
/// Fixed step of the converged reference (l/U): BDF2's error there is some
/// (0.04 / 0.0025)^2 = 256 times below the fixed default's 0.1-0.2 %.
pub const SIM_CONVERGED_DT: f64 = 0.0025;

/// Every hard case at every tolerance of `tolerances`, each against its
/// own converged run, calling `progress` after each row.
pub fn bench_sim_tolerance(
    tolerances: &[f64],
    mut progress: impl FnMut(&SimToleranceRow),
) -> Result<Vec<SimToleranceRow>, SimError> {
    let mut rows = Vec::new();
    for (kappa0, drag_ratio) in sim_hard_cases() {
        let base = SimParams {
            kappa0,
            drag_ratio,
            t_end: SIM_HARD_T_END,
            ..SimParams::default()
        };
        let converged = SimParams {
            dt: SIM_CONVERGED_DT,
            tol: None,
            resolution: 8.0,
            ..base.clone()
        };
        let (records, _, _) = timed(&converged)?;
        let (_, converged_peak) = force_peak(&records).unwrap_or((f64::NAN, f64::NAN));
        for &tol in tolerances {
            let params = SimParams {
                tol: Some(tol),
                ..base.clone()
            };
            let (records, _, wall_s) = timed(&params)?;
            let (_, peak) = force_peak(&records).unwrap_or((f64::NAN, f64::NAN));
            let row = SimToleranceRow {
                tol,
                kappa0,
                drag_ratio,
                converged_peak,
                peak,
                peak_rel_err: peak / converged_peak - 1.0,
                steps: records.iter().map(|r| r.substeps).sum(),
                wall_s,
            };
            progress(&row);
            rows.push(row);
        }
    }
    Ok(rows)
}

/// Column names of [`SimToleranceRow`] as written to CSV.
pub const SIM_TOLERANCE_HEADER: [&str; 8] = [
    "tol",
    "kappa0_star",
    "drag_ratio",
    "converged_peak_force_star",
    "peak_force_star",
    "peak_force_rel_err",
    "steps",
    "wall_s",
];

impl SimToleranceRow {
    /// The row's fields as CSV strings, in [`SIM_TOLERANCE_HEADER`] order.
    pub fn csv_fields(&self) -> Vec<String> {
        vec![
            self.tol.to_string(),
            self.kappa0.to_string(),
            self.drag_ratio.to_string(),
            self.converged_peak.to_string(),
            self.peak.to_string(),
            self.peak_rel_err.to_string(),
            self.steps.to_string(),
            self.wall_s.to_string(),
        ]
    }
}
