//! pipeline.toml over its whole space: every value either refused with the
//! key named, or run through the pipeline without a panic.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use proptest::prelude::*;
use spaghetti::config::PipelineConfig;
use spaghetti::pipeline::{self, Silent};
use spaghetti::synth::{self, SynthConfig};

/// A one-run campaign (90 mm/s, 50 mm), made once.
fn campaign() -> &'static Path {
    static C: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &C.get_or_init(|| {
        let mut cfg = SynthConfig::default();
        cfg.campaign.speeds_mm_s = vec![90.0];
        cfg.campaign.repeats = 1;
        cfg.rig.extrusion_length_mm = 50.0;
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("c");
        synth::write_campaign(&cfg, 4, "test", &root, &Silent).unwrap();
        (dir, root)
    })
    .1
}

/// Mostly a sensible value in `lo..hi`, sometimes the absurd (edges,
/// negatives, NaN, infinities, huge), so that both the refusals and the
/// runs of valid configurations are exercised.
fn number(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    let absurd = prop_oneof![
        Just(0.0),
        Just(-1.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(1e300),
        -1e3..1e3f64,
    ];
    prop_oneof![30 => lo..hi, 1 => absurd]
}

fn count(lo: usize, hi: usize) -> impl Strategy<Value = usize> {
    let absurd = prop_oneof![Just(0usize), Just(usize::MAX), 0..100_000usize];
    prop_oneof![30 => lo..hi, 1 => absurd]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    #[test]
    fn no_value_panics(
        pairing in number(0.5, 5.0),
        fraction in number(0.05, 0.6),
        smoothing in number(0.0, 3.0),
        threshold in number(2.0, 8.0),
        min_l in number(0.0, 2.0),
        max_l in number(2.0, 8.0),
        dt in number(0.02, 0.2),
        resolution in number(1.0, 6.0),
        kappa0 in number(1e-4, 0.5),
        chunk in count(1, 64),
        max_run in count(2, 30),
        block in count(1, 10),
        samples in count(10, 300),
        modes in count(1, 11),
    ) {
        let mut cfg = PipelineConfig::default();
        cfg.measure.pairing_step_mm = pairing;
        cfg.measure.speed_fit_min_fraction = fraction;
        cfg.measure.trace.smoothing_px = smoothing as f32;
        cfg.measure.trace.threshold_sigma = threshold as f32;
        cfg.measure.chunk_frames = chunk;
        cfg.measure.trace.max_run_px = max_run;
        cfg.friction.min_length_l = min_l;
        cfg.friction.max_length_l = max_l;
        cfg.friction.block_frames = block;
        cfg.friction.bootstrap_samples = samples;
        cfg.simulation.dt = Some(dt);
        cfg.simulation.resolution = resolution;
        cfg.simulation.kappa0 = kappa0;
        cfg.modes.max_modes = modes;
        match cfg.validate(Path::new("pipeline.toml")) {
            Err(e) => {
                // Refused, naming the file and a key.
                let text = e.to_string();
                prop_assert!(text.starts_with("pipeline.toml: ") && text.contains(" = "), "{}", text);
            }
            Ok(()) => {
                let dir = tempfile::tempdir().unwrap();
                cfg.data = campaign().to_path_buf();
                cfg.out = dir.path().join("out");
                // Slow settings stay bounded on this tiny campaign.
                cfg.simulation.dt = cfg.simulation.dt.map(|dt| dt.max(0.02));
                cfg.simulation.resolution = cfg.simulation.resolution.min(10.0);
                pipeline::run_into(&cfg, &Silent, &mut spaghetti::outputs::Output::new()).unwrap();
            }
        }
    }
}

#[test]
fn the_keys_of_the_issue_are_refused_with_their_range() {
    let refused = |edit: fn(&mut PipelineConfig), key: &str| {
        let mut cfg = PipelineConfig::default();
        edit(&mut cfg);
        let e = cfg
            .validate(Path::new("pipeline.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(key) && e.contains("must be"), "{e}");
    };
    refused(
        |c| c.measure.pairing_step_mm = 0.0,
        "measure.pairing_step_mm",
    );
    refused(|c| c.simulation.dt = Some(0.0), "simulation.dt");
    refused(|c| c.simulation.tol = Some(0.0), "simulation.tol");
    refused(
        |c| {
            c.simulation.dt = Some(0.04);
            c.simulation.tol = Some(1e-4);
        },
        "simulation.tol",
    );
    refused(|c| c.simulation.resolution = 0.0, "simulation.resolution");
    refused(
        |c| c.measure.trace.smoothing_px = -1.0,
        "measure.trace.smoothing_px",
    );
    refused(|c| c.friction.max_length_l = 0.0, "friction.max_length_l");
}
