//! `spaghetti bench sim`: the simulator's scheme, step and mesh against a
//! converged reference (peak force, its time, the plateau, the energy
//! curve), and the adaptive step's tolerance against the error it achieves
//! on hard cases.

use std::path::Path;

use anyhow::Context;
use std::collections::HashMap;
use std::time::Instant;

use super::pareto;
use super::table::{self, Column, Shown, Table};
use crate::physics::buckling::force_peak;
use crate::simulate::{
    simulate, Scheme, SimError, SimParams, Space, StepRecord, DEFAULT_RESOLUTION, DEFAULT_SPACE,
    DEFAULT_TOL,
};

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

impl Table for SimBenchRow {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "scheme",
            head: "scheme",
            width: -6,
            shown: Shown::Plain,
            value: |r| r.scheme.name().into(),
        },
        Column {
            csv: "dt_star",
            head: "dt",
            width: 6,
            shown: Shown::Fixed(4),
            value: |r| r.dt.into(),
        },
        Column {
            csv: "tol",
            head: "tol",
            width: 7,
            shown: Shown::Sci(0),
            value: |r| r.tol.into(),
        },
        Column {
            csv: "space",
            head: "space",
            width: -15,
            shown: Shown::Plain,
            value: |r| r.space.name().into(),
        },
        Column {
            csv: "nodes_per_l",
            head: "n/l",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.resolution.into(),
        },
        Column {
            csv: "wall_30_s",
            head: "wall30 s",
            width: 8,
            shown: Shown::Fixed(3),
            value: |r| r.wall_30_s.into(),
        },
        Column {
            csv: "wall_70_s",
            head: "wall70 s",
            width: 8,
            shown: Shown::Fixed(3),
            value: |r| r.wall_70_s.into(),
        },
        Column {
            csv: "peak_force_star",
            head: "peak",
            width: 8,
            shown: Shown::Fixed(4),
            value: |r| r.peak_force.into(),
        },
        Column {
            csv: "peak_force_rel_err",
            head: "peak err",
            width: 9,
            shown: Shown::SignedPercent(3),
            value: |r| r.peak_force_rel_err.into(),
        },
        Column {
            csv: "peak_time_err_star",
            head: "dt_peak",
            width: 8,
            shown: Shown::Signed(4),
            value: |r| r.peak_time_err.into(),
        },
        Column {
            csv: "plateau_13_30_rel_err",
            head: "p13-30 err",
            width: 10,
            shown: Shown::SignedPercent(3),
            value: |r| r.plateau_30_rel_err.into(),
        },
        Column {
            csv: "plateau_30_70_rel_err",
            head: "p30-70 err",
            width: 10,
            shown: Shown::SignedPercent(3),
            value: |r| r.plateau_70_rel_err.into(),
        },
        Column {
            csv: "energy_rel_rms_err",
            head: "E rms err",
            width: 9,
            shown: Shown::Sci(2),
            value: |r| r.energy_rel_rms_err.into(),
        },
    ];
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

impl Table for SimToleranceRow {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "tol",
            head: "tol",
            width: 7,
            shown: Shown::Sci(0),
            value: |r| r.tol.into(),
        },
        Column {
            csv: "kappa0_star",
            head: "kappa0",
            width: 7,
            shown: Shown::Sci(0),
            value: |r| r.kappa0.into(),
        },
        Column {
            csv: "drag_ratio",
            head: "drag",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.drag_ratio.into(),
        },
        Column {
            csv: "converged_peak_force_star",
            head: "converged",
            width: 9,
            shown: Shown::Fixed(4),
            value: |r| r.converged_peak.into(),
        },
        Column {
            csv: "peak_force_star",
            head: "peak",
            width: 8,
            shown: Shown::Fixed(4),
            value: |r| r.peak.into(),
        },
        Column {
            csv: "peak_force_rel_err",
            head: "peak err",
            width: 9,
            shown: Shown::SignedPercent(4),
            value: |r| r.peak_rel_err.into(),
        },
        Column {
            csv: "steps",
            head: "steps",
            width: 6,
            shown: Shown::Plain,
            value: |r| r.steps.into(),
        },
        Column {
            csv: "wall_s",
            head: "wall s",
            width: 7,
            shown: Shown::Fixed(3),
            value: |r| r.wall_s.into(),
        },
    ];
}

/// `spaghetti bench sim`: every setting of [`sim_grid`] against
/// [`sim_reference`], its Pareto front, then the tolerances on the hard
/// cases; tables printed, `bench_sim.csv`, `bench_sim_tol.csv` and
/// `bench_sim.png/svg` into `out`.
pub fn command(out: &Path) -> anyhow::Result<()> {
    let reference = sim_reference();
    eprintln!(
        "reference: {} dt {} with {} nodes/l, kappa0 = 0.001, t* = 1 to 70 (single thread)",
        reference.scheme.name(),
        reference.dt,
        reference.resolution
    );
    println!("{}", table::header::<SimBenchRow>());
    let rows = bench_sim(&reference, &sim_grid(), |row| {
        println!("{}", table::line(row))
    })
    .context("benchmark simulation failed")?;
    let path = out.join("bench_sim.csv");
    table::write_csv(&path, &rows)?;
    let growth: Vec<f64> = rows.iter().map(|r| r.wall_70_s / r.wall_30_s).collect();
    let mean_growth = growth.iter().sum::<f64>() / growth.len() as f64;
    println!(
        "cost growth t*=30 -> 70: {:.2}x on average (nodes grow like L, so O(L) per step predicts {:.2}x)",
        mean_growth,
        (70.0f64.powi(2) - 1.0) / (30.0f64.powi(2) - 1.0)
    );
    sim_front(&rows, out)?;
    eprintln!("wrote {} and bench_sim.png/svg", path.display());
    let tol_rows = tolerance_table(&rows)?;
    let path = out.join("bench_sim_tol.csv");
    table::write_csv(&path, &tol_rows)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// The settings' Pareto front of peak force error against time, printed
/// and drawn into `out/bench_sim.png/svg`.
fn sim_front(rows: &[SimBenchRow], out: &Path) -> anyhow::Result<()> {
    let points: Vec<pareto::Point> = rows
        .iter()
        .map(|r| pareto::Point {
            name: match r.tol {
                Some(tol) => format!(
                    "{} tol {tol:e} {} res {}",
                    r.scheme.name(),
                    r.space.name(),
                    r.resolution
                ),
                None => format!(
                    "{} dt {} {} res {}",
                    r.scheme.name(),
                    r.dt,
                    r.space.name(),
                    r.resolution
                ),
            },
            cost: r.wall_70_s,
            error: r.peak_force_rel_err.abs().max(1e-6),
            default: r.tol == Some(DEFAULT_TOL)
                && r.space == DEFAULT_SPACE
                && r.resolution == DEFAULT_RESOLUTION,
        })
        .collect();
    let on_front = pareto::front_names(&points);
    println!(
        "Pareto front (peak force error against time to t* = 70): {}",
        on_front.join(", ")
    );
    pareto::save(
        &out.join("bench_sim"),
        &pareto::ParetoFigure {
            title: "simulator: peak force error against wall time (t* = 1 to 70)".into(),
            cost_label: "wall time (s)".into(),
            error_label: "|relative peak force error|".into(),
            points: &points,
        },
    )?;
    Ok(())
}

/// The tolerance against what it achieves on the hard cases: a line per
/// case, a column per tolerance, then each tolerance's worst error, steps
/// and wall time to t* = 70 (from `rows`).
fn tolerance_table(rows: &[SimBenchRow]) -> anyhow::Result<Vec<SimToleranceRow>> {
    let tolerances = SIM_TOLERANCES;
    println!(
        "\nrequested tolerance against achieved peak force error, t* = 1 to {} \
         (converged: fixed BDF2 dt {} with 8 nodes/l; {} nodes/l at every tolerance)",
        SIM_HARD_T_END, SIM_CONVERGED_DT, DEFAULT_RESOLUTION
    );
    let mut header = format!("{:>8} {:>5} {:>10}", "kappa0", "drag", "converged");
    for tol in tolerances {
        header += &format!(" {:>12}", format!("tol {tol:.0e}"));
    }
    println!("{header}");
    let mut line = String::new();
    let tol_rows = bench_sim_tolerance(&tolerances, |r| {
        if r.tol == tolerances[0] {
            line = format!(
                "{:>8.0e} {:>5} {:>10.4}",
                r.kappa0, r.drag_ratio, r.converged_peak
            );
        }
        line += &format!(" {:>+11.4}%", 100.0 * r.peak_rel_err);
        if r.tol == tolerances[tolerances.len() - 1] {
            println!("{line}");
        }
    })
    .context("benchmark simulation failed")?;
    let mut worst = format!("{:>25}", "worst |error|");
    let mut steps = format!("{:>25}", "mean steps tried");
    let mut wall = format!("{:>25}", "t* 1-70, kappa0 1e-3 (s)");
    let wall_70 = |tol: f64| {
        rows.iter()
            .find(|r| r.tol == Some(tol))
            .map_or(f64::NAN, |r| r.wall_70_s)
    };
    for tol in tolerances {
        let of: Vec<&SimToleranceRow> = tol_rows.iter().filter(|r| r.tol == tol).collect();
        let w = of.iter().map(|r| r.peak_rel_err.abs()).fold(0.0, f64::max);
        let n = of.iter().map(|r| f64::from(r.steps)).sum::<f64>() / of.len() as f64;
        worst += &format!(" {:>11.4}%", 100.0 * w);
        steps += &format!(" {n:>12.0}");
        wall += &format!(" {:>12.3}", wall_70(tol));
    }
    println!("{worst}\n{steps}\n{wall}");
    let fixed = rows
        .iter()
        .find(|r| {
            r.tol.is_none()
                && r.dt == 0.04
                && r.resolution == 3.0
                && r.space == Space::HermiteSimpson
        })
        .map_or(f64::NAN, |r| r.wall_70_s);
    println!("fixed BDF2 dt 0.04 with 3 nodes/l (Hermite-Simpson), t* 1-70: {fixed:.3} s");
    Ok(tol_rows)
}
