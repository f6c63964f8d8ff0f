//! The simulator against independent truth: the straight beam's exact force,
//! the heavy column's critical load, an independent implementation's
//! numbers for the paper's runs, observed convergence orders, and hard cases.

use spaghetti::physics::buckling::force_peak;
use spaghetti::simulate::{self, dead_load_determinant_sign, Scheme, SimParams, Space, StepRecord};

fn run(params: &SimParams) -> Vec<StepRecord> {
    let records = simulate::simulate(params, |_, _| {}).expect("simulation runs");
    for r in &records {
        for v in [r.force, r.energy, r.base_curvature, r.tip_x, r.tip_y] {
            assert!(v.is_finite(), "non-finite output at t* = {}: {r:?}", r.time);
        }
    }
    records
}

fn params(kappa0: f64, t_end: f64) -> SimParams {
    SimParams {
        kappa0,
        t_end,
        ..SimParams::default()
    }
}

/// Mean force over `lo < t <= hi`.
fn mean_force(records: &[StepRecord], lo: f64, hi: f64) -> f64 {
    let window: Vec<f64> = records
        .iter()
        .filter(|r| r.time > lo && r.time <= hi + 1e-9)
        .map(|r| r.force)
        .collect();
    window.iter().sum::<f64>() / window.len() as f64
}

/// Force at time `t` (an output time).
fn force_at(records: &[StepRecord], t: f64) -> f64 {
    records
        .iter()
        .find(|r| (r.time - t).abs() < 1e-9)
        .unwrap_or_else(|| panic!("no output at t* = {t}"))
        .force
}

#[test]
fn straight_beam_needs_exactly_the_friction_force() {
    // kappa0 = 0: C(0) = zeta U L = t in these units, and no bending.
    for (scheme, space) in [
        (Scheme::Euler, Space::Trapezoid),
        (Scheme::Bdf2, Space::Trapezoid),
        (Scheme::Bdf2, Space::HermiteSimpson),
    ] {
        for (dt, resolution) in [(0.1, 20.0), (0.37, 7.0), (0.05, 13.0), (0.05, 3.0)] {
            let p = SimParams {
                kappa0: 0.0,
                t_end: 15.0,
                dt,
                tol: None,
                scheme,
                resolution,
                space,
                ..SimParams::default()
            };
            for r in run(&p).iter().skip(1) {
                assert!(
                    (r.force - r.time).abs() < 1e-8 * r.time,
                    "{scheme:?} {space:?} dt {dt} res {resolution}: force {} at t {}",
                    r.force,
                    r.time
                );
                assert_eq!(r.energy, 0.0);
                assert!((r.tip_x - r.time).abs() < 1e-9 && r.tip_y == 0.0);
            }
        }
    }
}

/// The length at which the straight beam under a dead axial load q = 1
/// (q = zeta U) first loses stability, by bisection on the sign of the
/// linearised problem's determinant.
fn heavy_column_critical_length(resolution: f64, space: Space) -> f64 {
    let sign = |l: f64| dead_load_determinant_sign(l, 1.0, resolution, space);
    let (mut lo, mut hi) = (1.0, 3.0);
    assert_ne!(sign(lo), sign(hi), "one sign change between L = 1 and 3");
    let s_lo = sign(lo);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if sign(mid) == s_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn heavy_column_buckles_at_7_837() {
    // Timoshenko & Gere: a clamped column under its own weight q buckles at
    // q L^3 / B = 7.837 (L/l = 1.986 with q = zeta U). At the default 20
    // nodes per bending length the discretisation is 0.11 % high (second
    // order, below); 40 nodes bring it within 0.1 %.
    // Hermite-Simpson is there at 4 nodes per bending length.
    for (resolution, space) in [(40.0, Space::Trapezoid), (4.0, Space::HermiteSimpson)] {
        let critical = heavy_column_critical_length(resolution, space);
        let load = critical.powi(3);
        assert!(
            (load / 7.837 - 1.0).abs() < 1e-3,
            "{space:?} at {resolution}: q L^3 / B = {load}, L/l = {critical}"
        );
        assert!((critical - 1.986).abs() < 2e-3);
    }
}

#[test]
fn heavy_column_converges_at_second_and_fourth_order_in_space() {
    for (space, expected, resolutions) in [
        (Space::Trapezoid, 2.0, [10.0, 20.0, 40.0]),
        (Space::HermiteSimpson, 4.0, [2.0, 4.0, 8.0]),
    ] {
        let l = resolutions.map(|r| heavy_column_critical_length(r, space));
        let order = ((l[0] - l[1]) / (l[1] - l[2])).abs().log2();
        assert!(
            (order - expected).abs() < 0.2,
            "{space:?}: observed order {order} from {l:?}"
        );
    }
}

#[test]
fn paper_run_converged_peak_and_plateau() {
    // Independent implementation, converged: peak 8.68 to 8.69 at 8.83,
    // plateau mean over 30 < t <= 70 of 3.55.
    let records = run(&params(0.001, 70.0));
    let (t_peak, f_peak) = force_peak(&records).unwrap();
    assert!(
        (f_peak / 8.68 - 1.0).abs() < 5e-3,
        "peak {f_peak} at {t_peak}"
    );
    assert!((t_peak - 8.83).abs() < 0.05, "peak time {t_peak}");
    let plateau = mean_force(&records, 30.0, 70.0);
    assert!((plateau / 3.55 - 1.0).abs() < 5e-3, "plateau {plateau}");
}

#[test]
fn paper_setting_backward_euler_at_dt_0_1() {
    // Independent implementation, backward Euler at dt = 0.1: a peak of 8.39
    // to 8.52 (fixed-s to material forms) at t = 8.5 to 8.65; the energy
    // below 1e-3 until t = 8 and passing 0.1 between t = 8.9 and 9.3.
    let p = SimParams {
        scheme: Scheme::Euler,
        dt: 0.1,
        tol: None,
        t_end: 12.0,
        ..SimParams::default()
    };
    let records = run(&p);
    let sampled = records
        .iter()
        .max_by(|a, b| a.force.total_cmp(&b.force))
        .unwrap();
    assert!(
        (8.39..=8.52).contains(&sampled.force),
        "sampled peak {} at {}",
        sampled.force,
        sampled.time
    );
    // The peak's time read between samples (a sampled time is only known
    // to half a step, 0.05).
    let (t_peak, _) = force_peak(&records).unwrap();
    assert!(
        (8.5 - 0.05..=8.65 + 0.05).contains(&t_peak),
        "peak time {t_peak}"
    );
    for r in &records {
        if r.time <= 8.0 + 1e-9 {
            assert!(r.energy < 1e-3, "energy {} at {}", r.energy, r.time);
        }
    }
    let crossing = records.iter().find(|r| r.energy > 0.1).unwrap().time;
    assert!(
        (8.9..=9.3 + 1e-9).contains(&crossing),
        "energy passes 0.1 at {crossing}"
    );
}

#[test]
fn large_imperfection_peaks_lower_and_earlier() {
    // Independent implementation: kappa0 = 1 converges to 5.62 at 6.30
    // (not the paper's 6.3 at 6.8).
    let records = run(&params(1.0, 12.0));
    let (t_peak, f_peak) = force_peak(&records).unwrap();
    assert!((f_peak / 5.62 - 1.0).abs() < 5e-3, "peak {f_peak}");
    assert!((t_peak - 6.30).abs() < 0.05, "peak time {t_peak}");
}

/// Observed order of convergence from three runs with the setting halved
/// twice, on the force at a fixed time after the peak.
fn observed_order(forces: [f64; 3]) -> f64 {
    ((forces[0] - forces[1]) / (forces[1] - forces[2]))
        .abs()
        .log2()
}

#[test]
fn time_convergence_orders() {
    for (scheme, expected, dts) in [
        (Scheme::Euler, 1.0, [0.025, 0.0125, 0.00625]),
        (Scheme::Bdf2, 2.0, [0.05, 0.025, 0.0125]),
    ] {
        // t = 9, just after the peak (8.8), where the force changes fastest:
        // later the dt-error changes sign and the steps must be much
        // shorter before the asymptotic order shows.
        let forces = dts.map(|dt| {
            let p = SimParams {
                scheme,
                dt,
                tol: None,
                resolution: 10.0,
                t_end: 9.0,
                ..SimParams::default()
            };
            force_at(&run(&p), 9.0)
        });
        let order = observed_order(forces);
        assert!(
            (order - expected).abs() < 0.2,
            "{scheme:?}: order {order} from {forces:?}"
        );
    }
}

#[test]
fn space_convergence_orders() {
    for (space, expected, resolutions) in [
        (Space::Trapezoid, 2.0, [10.0, 20.0, 40.0]),
        (Space::HermiteSimpson, 4.0, [2.0, 4.0, 8.0]),
    ] {
        let forces = resolutions.map(|resolution| {
            let p = SimParams {
                dt: 0.05,
                tol: None,
                resolution,
                space,
                t_end: 12.0,
                ..SimParams::default()
            };
            force_at(&run(&p), 12.0)
        });
        let order = observed_order(forces);
        assert!(
            (order - expected).abs() < 0.3,
            "{space:?}: order {order} from {forces:?}"
        );
    }
}

#[test]
fn nearly_perfect_beam_buckles_later() {
    let peak_time = |kappa0| force_peak(&run(&params(kappa0, 16.0))).unwrap().0;
    let (t6, t9) = (peak_time(1e-6), peak_time(1e-9));
    assert!(t9 > t6 + 0.1, "kappa0 1e-9 peaks at {t9}, 1e-6 at {t6}");
}

#[test]
fn opposite_imperfection_is_the_mirror_image() {
    let up = run(&params(0.001, 20.0));
    let down = run(&params(-0.001, 20.0));
    for (a, b) in up.iter().zip(&down) {
        assert!((a.force - b.force).abs() < 1e-9, "force at {}", a.time);
        assert!((a.tip_y + b.tip_y).abs() < 1e-9, "tip y at {}", a.time);
        assert!((a.base_curvature + b.base_curvature).abs() < 1e-9);
        assert!((a.energy - b.energy).abs() < 1e-9);
    }
}

#[test]
fn large_imperfection_runs_to_70_without_newton_failure() {
    let records = run(&SimParams {
        tol: None,
        ..params(1.0, 70.0)
    });
    assert!(
        records.iter().all(|r| r.substeps <= 1),
        "a step was retried"
    );
    assert!((records.last().unwrap().time - 70.0).abs() < 1e-12);
}

#[test]
fn any_step_from_0_01_to_0_5_and_drag_ratio_1_to_4() {
    for scheme in [Scheme::Euler, Scheme::Bdf2] {
        for dt in [0.01, 0.2, 0.5] {
            let p = SimParams {
                scheme,
                dt,
                tol: None,
                t_end: 15.0,
                ..SimParams::default()
            };
            let (_, f) = force_peak(&run(&p)).unwrap();
            // Coarse steps move the peak, not the physics: it stays near 8.7.
            assert!((7.0..9.5).contains(&f), "{scheme:?} dt {dt}: peak {f}");
        }
    }
    let mut peaks = Vec::new();
    for drag_ratio in [1.0, 2.0, 4.0] {
        let p = SimParams {
            drag_ratio,
            t_end: 20.0,
            ..SimParams::default()
        };
        peaks.push(force_peak(&run(&p)).unwrap().1);
    }
    // More normal drag resists the lateral motion: it delays buckling and
    // raises the force peak.
    assert!(peaks[0] < peaks[1] && peaks[1] < peaks[2], "{peaks:?}");
}

#[test]
fn failing_step_is_an_error_that_names_the_time() {
    // An arc wound 1e6 times round at t = 1 cannot be relaxed.
    let err = simulate::simulate(&params(1e6, 3.0), |_, _| {}).unwrap_err();
    let message = err.to_string();
    assert!(message.contains("t* = 1.0"), "{message}");
    assert!(
        message.contains("Newton") || message.contains("singular"),
        "{message}"
    );
}

#[test]
fn invalid_settings_are_refused() {
    for p in [
        SimParams {
            dt: 0.0,
            ..SimParams::default()
        },
        SimParams {
            tol: Some(0.0),
            ..SimParams::default()
        },
        SimParams {
            tol: Some(-1e-4),
            ..SimParams::default()
        },
        SimParams {
            scheme: Scheme::Euler,
            ..SimParams::default()
        },
        SimParams {
            t_end: 0.5,
            ..SimParams::default()
        },
        SimParams {
            resolution: f64::NAN,
            ..SimParams::default()
        },
        SimParams {
            drag_ratio: -1.0,
            ..SimParams::default()
        },
    ] {
        assert!(matches!(
            simulate::simulate(&p, |_, _| {}),
            Err(simulate::SimError::InvalidParameter { .. })
        ));
    }
}

#[test]
fn straight_beam_at_a_tolerance_needs_exactly_the_friction_force() {
    // Adaptive steps on the straight beam: nothing to estimate but rounding,
    // so the steps grow to their longest, and C(0) = L still holds exactly.
    let p = SimParams {
        kappa0: 0.0,
        t_end: 15.0,
        ..SimParams::default()
    };
    let records = run(&p);
    for r in records.iter().skip(1) {
        assert!((r.force - r.time).abs() < 1e-8 * r.time, "{r:?}");
        assert_eq!(r.energy, 0.0);
    }
    let steps: u32 = records.iter().map(|r| r.substeps).sum();
    assert!(steps < 40, "{steps} steps for a straight beam");
}

#[test]
fn adaptive_rows_are_evenly_spaced_and_end_at_t_end() {
    let p = SimParams {
        dt: 0.1,
        t_end: 30.05,
        ..SimParams::default()
    };
    let records = run(&p);
    assert_eq!(records.len(), 292);
    for (i, r) in records.iter().enumerate().take(291) {
        assert!(
            (r.time - (1.0 + 0.1 * i as f64)).abs() < 1e-9,
            "{i}: {}",
            r.time
        );
    }
    assert_eq!(records.last().unwrap().time, 30.05);
    // The steps follow the physics, not the rows: short through buckling,
    // several rows per step before it.
    let steps_in = |lo: f64, hi: f64| -> u32 {
        records
            .iter()
            .filter(|r| (lo..hi).contains(&r.time))
            .map(|r| r.substeps)
            .sum()
    };
    let (around_peak, before) = (steps_in(8.0, 10.0), steps_in(3.0, 5.0));
    assert!(around_peak > 20, "{around_peak} steps through the peak");
    assert!(
        before > 0 && before < around_peak,
        "{before} steps at t* 3-5"
    );
}

#[test]
fn default_tolerance_reaches_the_converged_peak_on_hard_cases() {
    // Each case against its own converged run (fixed BDF2 at dt 0.0025 on
    // 8 nodes per l, some 1e-5 of the peak off): within 0.05 % at the
    // default tolerance, from the most nearly straight wire to the most
    // curved, at the lowest and highest drag ratios.
    for (kappa0, drag_ratio) in [
        (1e-6, 2.0),
        (1e-3, 1.0),
        (1e-3, 4.0),
        (0.1, 2.0),
        (1.0, 4.0),
    ] {
        let base = SimParams {
            kappa0,
            drag_ratio,
            t_end: 15.0,
            ..SimParams::default()
        };
        let converged = SimParams {
            dt: 0.0025,
            tol: None,
            resolution: 8.0,
            ..base.clone()
        };
        let (_, truth) = force_peak(&run(&converged)).unwrap();
        let (_, peak) = force_peak(&run(&base)).unwrap();
        let coarse = SimParams {
            tol: Some(1e-3),
            ..base.clone()
        };
        let (_, coarse_peak) = force_peak(&run(&coarse)).unwrap();
        let err = peak / truth - 1.0;
        assert!(
            err.abs() < 5e-4,
            "kappa0 {kappa0} drag {drag_ratio}: {peak} against {truth}"
        );
        // And the tolerance is what buys it.
        assert!(
            (coarse_peak / truth - 1.0).abs() > err.abs(),
            "kappa0 {kappa0} drag {drag_ratio}: tol 1e-3 {coarse_peak}, default {peak}, converged {truth}"
        );
    }
}

#[test]
fn a_naturally_curved_wire_keeps_its_free_ends_curvature() {
    use spaghetti::simulate::elastica::KAPPA;
    // Its moment B (kappa - kappa_n) vanishes at the free end, so the tip
    // keeps the natural curvature at every step, where the paper's straight
    // wire lets an initial arc of the same curvature go (kappa = 0 there).
    for (natural, kappa0) in [(0.3, 0.0), (-0.3, 0.01), (0.0, 0.3)] {
        let p = SimParams {
            kappa0,
            natural_curvature: natural,
            t_end: 3.0,
            ..SimParams::default()
        };
        let mut tips = Vec::new();
        simulate::simulate(&p, |_, state| {
            tips.push((state.time, state.nodes[0][KAPPA]))
        })
        .unwrap();
        assert!((tips[0].1 - (natural + kappa0)).abs() < 1e-12);
        for &(t, tip) in &tips[1..] {
            assert!((tip - natural).abs() < 1e-9, "t* {t}: tip curvature {tip}");
        }
    }
}

#[test]
fn a_naturally_curved_wire_starts_as_its_arc_and_responds_linearly() {
    // Just past the start the wire is still nearly its natural arc: the
    // load bends it by a fraction of order (L / l)^3, so its energy is
    // kappa_n^2 L / 2 within a few per cent.
    let natural = 0.4;
    let p = SimParams {
        kappa0: 0.0,
        natural_curvature: natural,
        t_end: 1.2,
        ..SimParams::default()
    };
    let records = run(&p);
    let early = records.iter().find(|r| r.time >= 1.04).unwrap();
    let arc = 0.5 * natural * natural * early.time;
    assert!(
        (early.energy / arc - 1.0).abs() < 0.05,
        "energy {} against the arc's {arc}",
        early.energy
    );
    // Small natural curvatures bend the wire in proportion before it
    // buckles: the equations are linear in the lateral deflection there.
    let tip = |natural: f64| {
        let p = SimParams {
            kappa0: 0.0,
            natural_curvature: natural,
            t_end: 4.0,
            ..SimParams::default()
        };
        run(&p).last().unwrap().tip_y
    };
    let (one, two) = (tip(1e-4), tip(2e-4));
    assert!(one.abs() > 1e-5, "{one}");
    assert!((two / one - 2.0).abs() < 1e-3, "{two} / {one}");
}
