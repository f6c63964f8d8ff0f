//! Hot kernels of the simulator: the block LU of one Newton matrix on a long
//! beam, and a short simulation end to end.

use criterion::{criterion_group, criterion_main, Criterion};
use spaghetti::simulate::blocks::{BlockLu, BlockSystem};
use spaghetti::simulate::elastica::{self, NodeLoad};
use spaghetti::simulate::{self, BeamState, SimParams};

/// The state at t* = `t_end` of the default run.
fn state_at(t_end: f64) -> BeamState {
    let mut last = None;
    let params = SimParams {
        t_end,
        ..SimParams::default()
    };
    simulate::simulate(&params, |_, s| last = Some(s.clone())).unwrap();
    last.unwrap()
}

fn newton_matrix(c: &mut Criterion) {
    let state = state_at(30.0);
    // The drag of a backward-Euler step of 0.05 from a state at rest.
    let loads: Vec<NodeLoad> = state
        .nodes
        .iter()
        .map(|u| NodeLoad::Drag {
            drag_ratio: 2.0,
            a: 20.0,
            bx: -20.0 * u[elastica::X],
            by: -20.0 * u[elastica::Y],
        })
        .collect();
    let mut residual = Vec::new();
    let mut system = BlockSystem::default();
    let mut lu = BlockLu::default();
    let nodes = state.nodes.len();
    // Hermite-Simpson's midpoints with the neighbouring nodes' drag.
    let mid_loads: Vec<NodeLoad> = loads.windows(2).map(|w| w[0]).collect();
    for (name, mid) in [
        ("trapezoid", None),
        ("hermite-simpson", Some(&mid_loads[..])),
    ] {
        c.bench_function(&format!("assemble {nodes} nodes, {name}"), |b| {
            b.iter(|| {
                elastica::assemble(
                    &state.s,
                    &state.nodes,
                    &loads,
                    mid,
                    0.0,
                    &mut residual,
                    Some(&mut system),
                )
            })
        });
    }
    c.bench_function(&format!("factorize {nodes} nodes"), |b| {
        b.iter(|| system.factorize_into(&mut lu).unwrap())
    });
    c.bench_function(&format!("solve {nodes} nodes"), |b| {
        b.iter(|| {
            let mut r = residual.clone();
            lu.solve(&mut r);
            r
        })
    });
}

fn short_run(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulate");
    group.sample_size(10);
    group.bench_function("kappa0 0.001 to t* = 12", |b| b.iter(|| state_at(12.0)));
    group.finish();
}

criterion_group!(benches, newton_matrix, short_run);
criterion_main!(benches);
