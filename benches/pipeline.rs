//! Hot kernels of the pipeline: evaluating the cantilever modes, the
//! least-squares fit of one view, and the centreline of one frame (both
//! views), on data-samples.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use spaghetti::physics::fit::{self, ModeChoice};
use spaghetti::physics::modes;
use spaghetti::recording::{self, Dataset};
use spaghetti::vision::{self, TraceSettings, ViewSpec};

fn mode_evaluation(c: &mut Criterion) {
    let m = modes::modes(10);
    c.bench_function("10 modes with 2 derivatives at 300 points", |b| {
        b.iter(|| {
            let mut s = 0.0;
            for i in 0..300 {
                let xi = i as f64 / 299.0;
                for mode in &m {
                    s += mode.eval(std::hint::black_box(xi))[2];
                }
            }
            s
        })
    });
}

fn mode_fit(c: &mut Criterion) {
    // A bent view: 300 rows, a mix of modes plus a little noise.
    let m = modes::modes(6);
    let pts: Vec<[f64; 2]> = (1..=300)
        .map(|i| {
            let x = i as f64 * 0.73;
            let w: f64 = m
                .iter()
                .enumerate()
                .map(|(k, mode)| mode.eval(x / 219.0)[0] / (k + 1) as f64)
                .sum();
            [x, w + 0.03 * ((i * 7919) % 13) as f64 / 13.0]
        })
        .collect();
    c.bench_function("fit one view, up to 10 modes by BIC", |b| {
        b.iter(|| fit::fit_modes(std::hint::black_box(&pts), 219.0, 10, ModeChoice::Bic))
    });
}

fn centreline(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("data-samples");
    let dataset = Dataset::open(&root).unwrap();
    let run = recording::open_run(&dataset, "u360_r01").unwrap();
    let setup = &dataset.setup;
    let specs: Vec<ViewSpec> = setup
        .camera
        .view
        .iter()
        .map(|v| ViewSpec::new(v, setup.camera.led.roi))
        .collect();
    let mut bg = vision::BackgroundSum::new(&specs);
    for k in 0..4 {
        bg.add(&recording::read_frame(&run, k).unwrap().0, &specs);
    }
    let bg = bg.background();
    // A bent frame near the end of the extrusion.
    let frame = recording::read_frame(&run, 25).unwrap().0;
    let settings = TraceSettings::default();
    c.bench_function("decode one frame", |b| {
        b.iter(|| recording::read_frame(&run, 25).unwrap())
    });
    c.bench_function("centreline of one frame, both views", |b| {
        b.iter(|| {
            specs
                .iter()
                .zip(&bg)
                .map(|(s, g)| {
                    vision::trace_view(std::hint::black_box(&frame), g, s, &settings)
                        .points
                        .len()
                })
                .sum::<usize>()
        })
    });
}

criterion_group!(benches, mode_evaluation, mode_fit, centreline);
criterion_main!(benches);
