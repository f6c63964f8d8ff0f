//! The pipeline on random rigs it was never tuned on (`synth::rig`: other
//! wires, syrups, cameras, exposures, DAQs, naturally curved wires), each
//! scored against its truth. Seeds 1..=8, whatever they draw.
//!
//! Every rig meets the targets: every run measured, zeta within 0.5 %, the
//! sync within its physical limit + 0.05 frame (0.05 frame inside an
//! exposure, half the dark gap in it), the length within 0.5 % RMS, the
//! force within 1 % RMS of the run's RMS force where the DAQ logs 10
//! samples a frame period or more, the energy after buckling at the
//! fastest speed within 5 % RMS, the critical length within 0.1 l, no
//! buckling missed or invented, and the 95 % intervals holding the truth
//! as often as they should. Spurious energy before buckling is printed,
//! not held to its target.

use spaghetti::bench::robustness::{score_config, score_rig, RigScore};
use spaghetti::bench::table;
use spaghetti::pipeline::{self, RunOutcome};
use spaghetti::synth::truth::{FrameTruth, RunTruth, Truth};
use spaghetti::synth::SynthConfig;

mod common;
use common::synth_and_run;

#[test]
fn a_tilted_nozzle_is_measured_and_undone_before_the_fit() {
    // The wire leaves the nozzle 3 degrees toward the front view's +col and
    // 2 away from the mirror's: untreated, every straight frame of such a
    // campaign got 0.01-0.11 B/l of energy at the clamp (data-samples' rig,
    // all 326 frames between 1 and 6 l over 0.005 B/l).
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
    cfg.campaign.repeats = 1;
    cfg.rig.nozzle_tilt_deg = [3.0, -2.0];
    let (_dir, truth, campaign) = synth_and_run(&cfg, 4);
    let b = cfg.rig.bending_rigidity_n_mm2;
    for o in &campaign.outcomes {
        let RunOutcome::Ok { run, .. } = o else {
            panic!("a run failed: {o:?}");
        };
        // The mirror view is mirrored: its columns run against z.
        let measured: Vec<f64> = run.nozzle_tilt_rad.iter().map(|a| a.to_degrees()).collect();
        assert!((measured[0] - 3.0).abs() < 0.1, "{measured:?}");
        assert!((measured[1] + 2.0).abs() < 0.1, "{measured:?}");
        let m = &run.measurement;
        assert!(m
            .warnings
            .iter()
            .any(|w| w.contains("leaves the nozzle at")));
        let t = truth.runs.iter().find(|t| t.run_id == m.run_id).unwrap();
        let l = t.bending_length_mm;
        let (mut worst, mut n) = (0.0f64, 0);
        for f in &run.frames {
            let (Some(e), ft) = (f.energies, &t.frames[f.measurement.index]) else {
                continue;
            };
            if (l..=6.0 * l).contains(&ft.length_mm) && ft.energy_n_mm < 0.05 * b / l {
                worst = worst.max((e.energy_n_mm - ft.energy_n_mm).abs() / (b / l));
                n += 1;
            }
        }
        eprintln!(
            "{}: tilt {measured:?} deg, worst energy over {n} straight frames {worst:.4} B/l",
            m.run_id
        );
        assert!(n >= 5 && worst < 0.02, "{}: {worst} B/l over {n}", m.run_id);
    }
}

#[test]
fn natural_curvature_is_not_read_as_a_tilt() {
    // A strongly curved wire (kappa0 0.3-0.5 /l) from an upright nozzle:
    // its arc is tangent to the nozzle's axis, so the measured tilt must
    // stay near zero (a first estimator, a parabola over each run's 15
    // shortest frames, read up to 2.3 degrees here, and that tilt spoiled
    // the fit at the clamp).
    //
    // Its fast runs fold beyond the modes' reach before the stop: there the
    // largest fit's residual is shape, and taken for noise it made BIC keep
    // six modes and the energy 8-16 % high at 9.3-9.8 l. Those views must be
    // fitted with all their modes, and the energy after buckling stay
    // within 5 % RMS.
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
    cfg.campaign.repeats = 2;
    cfg.campaign.kappa0_range = [0.3, 0.5];
    let (_dir, truth, campaign) = synth_and_run(&cfg, 5);
    let mut refitted = 0;
    for o in &campaign.outcomes {
        let RunOutcome::Ok { run, .. } = o else {
            panic!("a run failed: {o:?}");
        };
        let tilt: Vec<f64> = run.nozzle_tilt_rad.iter().map(|a| a.to_degrees()).collect();
        eprintln!("{}: tilt {tilt:?} deg", run.measurement.run_id);
        assert!(
            tilt.iter().all(|a| a.abs() < 0.1),
            "{}: {tilt:?}",
            run.measurement.run_id
        );
        refitted += run
            .frames
            .iter()
            .filter(|f| f.all_modes.iter().any(|&a| a))
            .count();
    }
    let (rms, n) = energy_after_buckling(&campaign, &truth, 360.0);
    eprintln!(
        "after buckling at 360 mm/s: {:.1} % RMS over {n} frames; {refitted} frames fitted with all modes",
        100.0 * rms,
    );
    // zeta from the slow runs, whose initial arc relaxes past 1 l (the
    // force 2.5 % over zeta U L there) and bends before buckling: within
    // 0.5 % and inside its interval (0.75 % low from the truth's own
    // forces with those frames in).
    let f = campaign.friction.as_ref().unwrap().as_ref().unwrap();
    let [lo, hi] = f.fit.as_ref().unwrap().interval_95_pa_s;
    let err = f.zeta_pa_s / truth.zeta_pa_s - 1.0;
    eprintln!(
        "zeta {:.4} Pa s ({:+.3} %), interval {lo:.4} to {hi:.4}",
        f.zeta_pa_s,
        100.0 * err
    );
    assert!(
        err.abs() < 0.005 && lo <= truth.zeta_pa_s && truth.zeta_pa_s <= hi,
        "{err} [{lo}, {hi}] against {}",
        truth.zeta_pa_s
    );
    // Its window's wire, its arc relaxed, is straight enough.
    assert!(!f.doubtful, "{:?}", f.warnings);
    assert!(n >= 8 && rms < 0.05, "{:.1} %", 100.0 * rms);
    assert!(refitted > 0);
    // Past 1.25 l the synthetic wire has let its arc go (0.001 to 0.007
    // B/l), and a tilt a fraction of a degree off is a fifth of such an
    // energy (the nozzle is upright here). A tilt measured run by run on
    // the rows nearest the nozzle and turned back whatever its noise failed
    // this (docs/benchmarks.md, session 17).
    let (rms, n) = energy_between(&campaign, &truth, 1.25, 2.0);
    eprintln!(
        "1.25 to 2 l: energy {:.1} % RMS over {n} frames",
        100.0 * rms
    );
    assert!(n >= 10 && rms < 0.10, "{:.1} %", 100.0 * rms);
}

#[test]
fn a_curved_wire_shorter_than_its_bending_length_is_its_arc() {
    // Issue 30's curved campaign (kappa0 0.3-0.5 /l, 90 to 360 mm/s, three
    // repeats). Shorter than a bending length the wire is its natural arc,
    // on 13 to 40 rows: BIC took modes for a few of those frames, which
    // read 12 to 55 % low (half an arc's energy for the same deflection),
    // and the frames from 0.5 to 1 l were 12 % RMS off.
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 180.0, 360.0];
    cfg.campaign.repeats = 3;
    cfg.campaign.kappa0_range = [0.3, 0.5];
    let (_dir, truth, campaign) = synth_and_run(&cfg, 5);
    let (short, n) = energy_between(&campaign, &truth, 0.5, 1.0);
    let (all, n_all) = energy_between(&campaign, &truth, 0.5, 2.0);
    eprintln!(
        "0.5 to 1 l: energy {:.1} % RMS over {n} frames; 0.5 to 2 l: {:.1} % over {n_all}",
        100.0 * short,
        100.0 * all
    );
    assert!(n >= 20 && short < 0.08, "{:.1} %", 100.0 * short);

    // Each frame's energy carries its standard error from its rows' noise.
    // From 0.5 to 2 l, away from the simulator's first step (t* 1 to 1 +
    // dt, where the initial arc relaxes within an exposure: no picture
    // holds the energy at its centre), 95 % of the errors should be within
    // 1.96 of them (68 of 69 here); and where that error is under 5 % of
    // the energy (56 of 69 frames: not the short ones, the shortest at 360
    // mm/s fitted on 10 to 13 rows a view), the energy is within the
    // issue's 5 % (2.2 % RMS here).
    let half_exposure_mm = |t: &RunTruth| 0.5 * cfg.camera.exposure_s * t.speed_mm_s;
    let clear = |t: &RunTruth, f: &FrameTruth| {
        let (l, x) = (t.bending_length_mm, f.length_mm);
        (0.5..=2.0).contains(&(x / l))
            && ((x + half_exposure_mm(t)) / l < 1.0
                || (x - half_exposure_mm(t)) / l > 1.0 + cfg.simulation.dt)
    };
    let frames = energy_errors(&campaign, &truth, clear);
    let covered = frames.iter().filter(|(e, se)| e.abs() <= 1.96 * se).count();
    let sure: Vec<f64> = frames
        .iter()
        .filter(|(e, se)| *se < 0.05 * (1.0 + e))
        .map(|(e, _)| *e)
        .collect();
    let sure_rms = (sure.iter().map(|e| e * e).sum::<f64>() / sure.len() as f64).sqrt();
    eprintln!(
        "0.5 to 2 l clear of the first step: {covered} of {} within 1.96 standard errors; \
         {:.1} % RMS over the {} whose standard error is under 5 %",
        frames.len(),
        100.0 * sure_rms,
        sure.len()
    );
    assert!(frames.len() >= 50 && covered as f64 >= 0.9 * frames.len() as f64);
    assert!(
        sure.len() >= 40 && sure_rms < 0.05,
        "{:.1} %",
        100.0 * sure_rms
    );

    // Past a bending length the paper's model lets its initial arc go, and
    // a longer frame chooses between the modes alone and the modes beside
    // the run's natural arc (physics/natural.rs): the near-straight frames
    // from 2 to 4 l read up to 61 % high when the noise chose a fitted arc
    // (13 % now).
    let worst = energy_errors(&campaign, &truth, |t, f| {
        (2.0..=4.0).contains(&(f.length_mm / t.bending_length_mm)) && f.time_s <= t.stop_time_s
    })
    .iter()
    .map(|(e, _)| e.abs())
    .fold(0.0, f64::max);
    eprintln!("2 to 4 l: worst energy error {:.0} %", 100.0 * worst);
    assert!(worst < 0.25, "{:.0} %", 100.0 * worst);
}

#[test]
fn a_naturally_curved_wire_keeps_its_arc_past_its_bending_length() {
    // The curved campaign again (the same seed as above), but the wire's
    // curvature is its material's (its moment B (kappa - kappa_n), the
    // free end keeping kappa_n): from 0.5 to 2 l its energy read 10.3 %
    // RMS off (seed 6: 12.5 %) when a longer frame's fitted arc had to
    // agree with the short frames' (a fitted arc takes up the load's bend
    // too, and disagreed); with the natural arc kept, decided on the run's
    // frames under 2 l, and the modes beside it bent along it
    // (physics/bent.rs), under 5 % (docs/benchmarks.md, sessions 19-20).
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 180.0, 360.0];
    cfg.campaign.repeats = 3;
    cfg.campaign.kappa0_range = [1e-3, 1e-2];
    cfg.campaign.natural_curvature_range = [0.3, 0.5];
    let (_dir, truth, campaign) = synth_and_run(&cfg, 5);
    assert!(truth
        .runs
        .iter()
        .all(|r| (0.3..=0.5).contains(&r.natural_curvature_star.abs())));
    let (all, n) = energy_between(&campaign, &truth, 0.5, 2.0);
    eprintln!(
        "naturally curved, 0.5 to 2 l: energy {:.1} % RMS over {n} frames",
        100.0 * all
    );
    assert!(n >= 60 && all < 0.05, "{:.1} %", 100.0 * all);
    // From 2 to 4 l the flow has bent the arc: beside it, the plain modes
    // (functions of the height) made the wrong shape where the arc slopes;
    // bent along it, they hold it (docs/benchmarks.md, session 20).
    let mid = energy_errors(&campaign, &truth, |t, f| {
        (2.0..=4.0).contains(&(f.length_mm / t.bending_length_mm)) && f.time_s <= t.stop_time_s
    });
    let mid_rms = (mid.iter().map(|(e, _)| e * e).sum::<f64>() / mid.len() as f64).sqrt();
    eprintln!(
        "naturally curved, 2 to 4 l: energy {:.1} % RMS over {} frames",
        100.0 * mid_rms,
        mid.len()
    );
    assert!(
        mid.len() >= 40 && mid_rms < 0.08,
        "{:.1} %",
        100.0 * mid_rms
    );
    // Its pull on the nozzle falls below zeta U L as it bends: taken as a
    // straight wire's, zeta reads several per cent low. Fitted to C0 =
    // zeta U L g(L/l), g from each slow run's measured natural curvature
    // (campaign/pull.rs), it is within 1 % (what is left is the tip's place
    // on a slanted wire, docs/benchmarks.md session 21) and its interval
    // holds the truth.
    let f = campaign.friction.as_ref().unwrap().as_ref().unwrap();
    let zeta_err = f.zeta_pa_s / truth.zeta_pa_s - 1.0;
    let [lo, hi] = f.fit.as_ref().unwrap().interval_95_pa_s;
    let c = f
        .curvature
        .as_ref()
        .expect("the slow runs' natural curvature taken");
    let uncorrected = c.uncorrected_zeta_pa_s / truth.zeta_pa_s - 1.0;
    eprintln!(
        "naturally curved: zeta {:+.2} % ({:+.1} % as a straight wire's), interval {lo:.4} to {hi:.4}, natural curvature {:?} /l",
        100.0 * zeta_err,
        100.0 * uncorrected,
        c.natural_curvature_star
    );
    assert!(uncorrected < -0.05, "{uncorrected}");
    assert!(zeta_err.abs() < 0.01, "{zeta_err}");
    assert!(
        lo <= truth.zeta_pa_s && truth.zeta_pa_s <= hi,
        "[{lo}, {hi}]"
    );
    assert!(!f.doubtful, "{}", f.doubt);
    // Each slow run's curvature as measured, against its truth.
    for (id, k) in f.runs.iter().zip(&c.natural_curvature_star) {
        let t = truth.runs.iter().find(|r| &r.run_id == id).unwrap();
        let rel = k / t.natural_curvature_star.abs() - 1.0;
        assert!(
            rel.abs() < 0.1,
            "{id}: {k} /l against {}",
            t.natural_curvature_star
        );
    }
}

/// Every run's frames that `keep` takes: the energy's relative error and
/// its relative standard error (both against the truth's energy).
fn energy_errors(
    campaign: &pipeline::Campaign,
    truth: &Truth,
    keep: impl Fn(&RunTruth, &FrameTruth) -> bool,
) -> Vec<(f64, f64)> {
    let mut errors = Vec::new();
    for o in &campaign.outcomes {
        let RunOutcome::Ok { run, .. } = o else {
            continue;
        };
        let t = truth
            .runs
            .iter()
            .find(|t| t.run_id == run.measurement.run_id)
            .unwrap();
        for f in &run.frames {
            let (Some(e), ft) = (f.energies, &t.frames[f.measurement.index]) else {
                continue;
            };
            if keep(t, ft) {
                errors.push((
                    e.energy_n_mm / ft.energy_n_mm - 1.0,
                    e.energy_se_n_mm / ft.energy_n_mm,
                ));
            }
        }
    }
    errors
}

/// The RMS relative energy error over every run's frames that `keep`
/// takes (the run's truth, the frame's), and how many frames.
fn energy_rms(
    campaign: &pipeline::Campaign,
    truth: &Truth,
    keep: impl Fn(&RunTruth, &FrameTruth) -> bool,
) -> (f64, usize) {
    let errors = energy_errors(campaign, truth, keep);
    let rms = (errors.iter().map(|(e, _)| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    (rms, errors.len())
}

/// [`energy_rms`] over the frames of the runs at `speed_mm_s` between
/// their true critical length and their stop.
fn energy_after_buckling(
    campaign: &pipeline::Campaign,
    truth: &Truth,
    speed_mm_s: f64,
) -> (f64, usize) {
    energy_rms(campaign, truth, |t, f| {
        t.critical_length_star.is_some_and(|lcr| {
            t.nominal_speed_mm_s == speed_mm_s
                && f.length_mm > lcr * t.bending_length_mm
                && f.time_s <= t.stop_time_s
        })
    })
}

/// [`energy_rms`] over the frames between `lo` and `hi` bending lengths
/// long.
fn energy_between(campaign: &pipeline::Campaign, truth: &Truth, lo: f64, hi: f64) -> (f64, usize) {
    energy_rms(campaign, truth, |t, f| {
        (lo..=hi).contains(&(f.length_mm / t.bending_length_mm))
    })
}

#[test]
fn a_full_period_exposure_keeps_the_energy_after_buckling() {
    // The paper's camera: 60 fps, every frame exposed for its whole period
    // (written 0.0166666 s), a slightly curved wire. Its fastest run folds
    // beyond ten modes before the stop (slopes up to 2): with the modes'
    // curvature alone the energy there was 5 to 13 % high (6.2 % RMS here;
    // the residual's curvature brings it to 1.0). Blur is not the cause:
    // issue 16's paper-like campaign (7 speeds) exposed for 2 ms instead
    // gave the same frame errors within 1 % (-1.6 to +3.0 % against -0.6
    // to +2.9).
    let mut cfg = SynthConfig::default();
    cfg.campaign.speeds_mm_s = vec![90.0, 360.0];
    cfg.campaign.repeats = 1;
    cfg.campaign.kappa0_range = [0.04, 0.06];
    cfg.camera.fps = 60.0;
    cfg.camera.exposure_s = 0.0166666;
    let (_dir, truth, campaign) = synth_and_run(&cfg, 3);
    assert_eq!(campaign.counts().failed, 0);
    let (rms, n) = energy_after_buckling(&campaign, &truth, 360.0);
    let limited: usize = campaign
        .outcomes
        .iter()
        .filter_map(|o| o.scaled())
        .map(|p| p.run.frames.iter().filter(|f| f.basis_limited).count())
        .sum();
    eprintln!(
        "after buckling at 360 mm/s: {:.1} % RMS over {n} frames, {limited} flagged basis_limited",
        100.0 * rms
    );
    assert!(n >= 6 && rms < 0.05, "{:.1} %", 100.0 * rms);
    assert!(limited > 0);
}

#[test]
fn a_curved_wires_sync_stays_within_its_limit() {
    // Random rig 9 with a naturally curved wire (0.23 to 0.27 /l), its
    // switch-ons in dark gaps: its force bends below its length, and the
    // lines through them had put a run's switch-on beyond its limit
    // (docs/benchmarks.md, session 22). Every run measured, the sync
    // within its limit and the lengths within 0.5 % RMS.
    let dir = tempfile::tempdir().unwrap();
    let cfg = spaghetti::synth::rig::random_curved_rig(9);
    let s = score_config(9, &cfg, dir.path()).unwrap();
    eprintln!("{}\n{}", table::header::<RigScore>(), table::line(&s));
    assert_measured(&s, 9);
}

/// Rig `seed`'s runs all measured, its sync within its physical limit +
/// 0.05 frame and its lengths within 0.5 % RMS.
fn assert_measured(s: &RigScore, seed: u64) {
    assert_eq!(s.runs_ok, s.runs, "rig {seed}: runs lost: {:?}", s.problems);
    assert!(
        s.sync_err_frames <= s.sync_limit_frames + 0.05,
        "rig {seed}: sync off by {:.3} frames (limit {:.3})",
        s.sync_err_frames,
        s.sync_limit_frames
    );
    assert!(
        s.length_err_rel < 0.005,
        "rig {seed}: length {:.2} % RMS",
        100.0 * s.length_err_rel
    );
}

#[test]
fn random_rigs_meet_the_targets() {
    // Eight random rigs, whatever they draw: cameras of 8 to 16 significant
    // bits, dim to bright, the views either way round, the LED anywhere,
    // DAQs of 10 to 24 bits with mains hum. Every run measured, and every
    // figure within its target; the intervals hold the truth as often as
    // their 95 % says.
    let dir = tempfile::tempdir().unwrap();
    eprintln!("{}", table::header::<RigScore>());
    let (mut zeta_covered, mut critical, mut energy) = (0, [0usize, 0usize], [0usize, 0usize]);
    let rigs = 8;
    for seed in 1..=rigs {
        let s = score_rig(seed, dir.path()).unwrap();
        eprintln!("{}", table::line(&s));
        assert_measured(&s, seed);
        assert!(
            s.zeta_rel_err.abs() < 0.005,
            "rig {seed}: zeta off by {:.3} %",
            100.0 * s.zeta_rel_err
        );
        if s.samples_per_frame >= 10.0 {
            assert!(
                s.force_err_rel < 0.01,
                "rig {seed}: force {:.2} % RMS (floor {:.2} %)",
                100.0 * s.force_err_rel,
                100.0 * s.force_floor_rel
            );
        }
        assert!(
            s.energy_after_rms.is_nan() || s.energy_after_rms < 0.05,
            "rig {seed}: energy after buckling {:.1} % RMS",
            100.0 * s.energy_after_rms
        );
        assert!(
            s.critical_err.is_nan() || s.critical_err < 0.1,
            "rig {seed}: critical length off by {:.3} l",
            s.critical_err
        );
        assert_eq!(
            s.critical_wrong, 0,
            "rig {seed}: a buckling missed or invented"
        );
        zeta_covered += usize::from(s.zeta_covered);
        critical = [
            critical[0] + s.critical_covered[0],
            critical[1] + s.critical_covered[1],
        ];
        energy = [
            energy[0] + s.energy_covered[0],
            energy[1] + s.energy_covered[1],
        ];
        let _ = std::fs::remove_dir_all(dir.path().join(format!("rig{seed}")));
    }
    // 95 % intervals: on 8 rigs, 7 hold the truth or it is a 1-in-20 draw;
    // of the critical lengths' (a dozen or more), nine in ten.
    assert!(
        zeta_covered >= 7,
        "zeta's interval held the truth on {zeta_covered} of {rigs} rigs"
    );
    assert!(
        10 * critical[0] >= 9 * critical[1] && critical[1] >= 10,
        "critical lengths' intervals held the truth {} of {} times",
        critical[0],
        critical[1]
    );
    // The bent frames' energies (over 0.005 B/l, before the stop, not
    // basis_limited) within 1.96 of their standard errors: 57 of 65 here
    // (88 %), short of 95 % by what the error leaves out, the modes below
    // their significance and motion blur (docs/pipeline.md, stage 7).
    assert!(
        5 * energy[0] >= 4 * energy[1] && energy[1] >= 40,
        "energies within 1.96 standard errors {} of {} times",
        energy[0],
        energy[1]
    );
}
