//! The pipeline on random rigs it was never tuned on (`synth::rig`: other
//! wires, syrups, cameras, exposures, DAQs, naturally curved wires), each
//! scored against its truth. Seeds 1..=8, whatever they draw.
//!
//! Every rig: never silently wrong. A run measured without a word of doubt
//! meets the targets: sync within the physical limit + 0.1 frame (0.05
//! frame inside an exposure, half the dark gap in it), a buckling neither
//! missed nor invented unless its message says it was borderline. A
//! campaign that reports nothing wrong (every run measured, no
//! campaign-level problem) also has zeta within 1 % and its critical
//! lengths within 0.3 l, the energy after buckling at the fastest speed
//! within 5 % RMS. What the pipeline cannot measure (a wire far thinner than
//! a pixel) it must say: a failed run or a campaign-level problem.
//! Spurious energy before buckling is printed, not held to its target.

use spaghetti::bench::robustness::{score_rig, table_header};

#[test]
fn random_rigs_meet_the_targets_or_say_why_not() {
    let dir = tempfile::tempdir().unwrap();
    eprintln!("{}", table_header());
    let mut clean = 0;
    for seed in 1..=8 {
        let s = score_rig(seed, dir.path()).unwrap();
        eprintln!("{}", s.table_line());
        let says_so = s.runs_ok < s.runs || !s.problems.is_empty();
        assert!(
            s.sync_err_frames <= s.sync_limit_frames + 0.1,
            "rig {seed}: sync off by {:.3} frames (limit {:.3})",
            s.sync_err_frames,
            s.sync_limit_frames
        );
        assert_eq!(
            s.critical_wrong, s.critical_wrong_flagged,
            "rig {seed}: a buckling missed or invented without a word"
        );
        if says_so {
            continue;
        }
        clean += 1;
        assert!(
            s.zeta_rel_err.abs() < 0.01,
            "rig {seed}: zeta off by {:.3} %",
            100.0 * s.zeta_rel_err
        );
        assert!(
            s.critical_err.is_nan() || s.critical_err < 0.3,
            "rig {seed}: critical length off by {:.3} l",
            s.critical_err
        );
        assert!(
            s.energy_after_rms.is_nan() || s.energy_after_rms < 0.05,
            "rig {seed}: energy after buckling {:.1} % RMS",
            100.0 * s.energy_after_rms
        );
        let _ = std::fs::remove_dir_all(dir.path().join(format!("rig{seed}")));
    }
    // The targets bind: most random rigs are measured without doubt.
    assert!(clean >= 6, "only {clean} of 8 rigs measured without doubt");
}
