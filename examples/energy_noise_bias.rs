//! How the trace's noise and the camera's look bias the energy of a small
//! bend: a clamped-free first-mode shape (mm) of data-samples' look
//! rendered 20 times (each its own noise), traced and fitted as the
//! pipeline does, its energy against the shape's own. docs/benchmarks.md
//! (session 16) quotes it:
//!
//!     cargo run --release --example energy_noise_bias

use rand::SeedableRng;
use spaghetti::physics::{energy, fit, geometry};
use spaghetti::recording::Frame;
use spaghetti::synth::render::{LedLook, Scene, TankEdge, ViewLook};
use spaghetti::vision::{self, TraceSettings, ViewSpec};

/// The sample rig's two views and a scene of this look.
fn setup(
    sigma: f64,
    width_mm: f64,
    illum: [f64; 3],
    noise: f64,
) -> (Vec<spaghetti::recording::format::View>, Scene) {
    let v = spaghetti::synth::SynthConfig::default().camera.view;
    let look = |view: spaghetti::recording::format::View, axis| {
        let [c0, _, w, _]: [u32; 4] = view.roi.into();
        ViewLook {
            lateral_axis: axis,
            sigma_px: sigma,
            wire_width_px: width_mm / view.mm_per_px,
            brightness: 215.0,
            illumination: illum,
            nozzle_width_px: 1.6 / view.mm_per_px,
            tank_edge: TankEdge {
                col_px: f64::from(c0 + w) - 6.0,
                slope: 0.0,
                side: 1.0,
            },
            dust: vec![],
            view,
        }
    };
    let scene = Scene::new(
        (192, 322),
        vec![look(v[0].clone(), 1), look(v[1].clone(), 2)],
        LedLook {
            roi: [178, 2, 12, 12].into(),
            peak: 180.0,
        },
        noise,
        20.0,
    );
    (v, scene)
}

/// The first mode's shape, tip deflection `d` (mm) over `len` (mm), in the
/// y-z plane at 45 degrees, and its energy (N mm, B = 22 N mm^2).
fn mode1(d: f64, len: f64) -> (Vec<[f64; 3]>, f64) {
    let b = 1.8751040687119611f64;
    let s = (b.cosh() + b.cos()) / (b.sinh() + b.sin());
    let phi = |xi: f64| (b * xi).cosh() - (b * xi).cos() - s * ((b * xi).sinh() - (b * xi).sin());
    let phi2 = |xi: f64| {
        b * b * ((b * xi).cosh() + (b * xi).cos() - s * ((b * xi).sinh() + (b * xi).sin()))
    };
    let a = d / phi(1.0);
    let n = 4000;
    let shape = (0..=n)
        .map(|i| {
            let x = len * i as f64 / n as f64;
            let w = a * phi(x / len);
            [
                x,
                w * std::f64::consts::FRAC_1_SQRT_2,
                w * std::f64::consts::FRAC_1_SQRT_2,
            ]
        })
        .collect();
    let e: f64 = (0..n)
        .map(|i| {
            let xi = (i as f64 + 0.5) / n as f64;
            let k = a * phi2(xi) / (len * len);
            0.5 * 22.0 * k * k * len / n as f64
        })
        .sum();
    (shape, e)
}

/// The mean relative energy error and its standard deviation over 20
/// renders: blur `sigma` (px), wire `width_mm`, illumination `illum`, noise
/// `noise` (grey levels), tip deflection `d` (mm) over 50 mm.
fn bias(sigma: f64, width_mm: f64, illum: [f64; 3], noise: f64, d: f64) -> (f64, f64) {
    let (v, scene) = setup(sigma, width_mm, illum, noise);
    let specs: Vec<ViewSpec> = v
        .iter()
        .map(|x| ViewSpec::new(x, [178, 2, 12, 12].into()))
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let to_frame = |p: Vec<u8>| Frame::eight(192, 322, p);
    let mut bg = vision::BackgroundSum::new(&specs);
    for _ in 0..8 {
        bg.add(&to_frame(scene.render(&[], 0.0, 1.0, &mut rng)), &specs);
    }
    let bg = bg.background();
    let (shape, e_true) = mode1(d, 50.0);
    let mut ratios = Vec::new();
    for _ in 0..20 {
        let frame = to_frame(scene.render(std::slice::from_ref(&shape), 0.0, 1.0, &mut rng));
        let fits: Vec<Option<fit::ModeFit>> = specs
            .iter()
            .zip(&bg)
            .map(|(spec, b)| {
                let t = vision::trace_view(&frame, b, spec, &TraceSettings::default());
                let tip_x = spec.view.x_mm(t.tip_px?[1]);
                fit::fit_modes(
                    &geometry::to_mm(&spec.view, &t.raw_points),
                    tip_x,
                    10,
                    fit::ModeChoice::Bic,
                )
            })
            .collect();
        if let [Some(a), Some(b)] = &fits[..] {
            ratios.push(energy::energies(a, b, 22.0).energy_n_mm / e_true);
        }
    }
    let m = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let sd = (ratios.iter().map(|r| (r - m).powi(2)).sum::<f64>() / ratios.len() as f64).sqrt();
    (m - 1.0, sd)
}

fn main() {
    let illum = [0.12, -0.1, 0.15];
    println!("look (blur px, wire px, noise grey, tip deflection mm over 50 mm): energy's bias over 20 renders");
    for (name, sigma, w, il, noise, d) in [
        (
            "data-samples' (0.95, 0.3, 2.5, 2.5)",
            0.95,
            0.22,
            illum,
            2.5,
            2.5,
        ),
        (
            "twice the bend (0.95, 0.3, 2.5, 5.0)",
            0.95,
            0.22,
            illum,
            2.5,
            5.0,
        ),
        (
            "low noise (0.95, 0.3, 0.3, 2.5)",
            0.95,
            0.22,
            illum,
            0.3,
            2.5,
        ),
        (
            "even light (0.95, 0.3, 2.5, 2.5)",
            0.95,
            0.22,
            [0.0, 0.0, 0.0],
            2.5,
            2.5,
        ),
        (
            "thick wire (0.95, 0.82, 2.5, 2.5)",
            0.95,
            0.6,
            illum,
            2.5,
            2.5,
        ),
        (
            "sharp lens (0.3, 0.3, 2.5, 2.5)",
            0.3,
            0.22,
            illum,
            2.5,
            2.5,
        ),
    ] {
        let (b, sd) = bias(sigma, w, il, noise, d);
        println!("{name}: {:+.1} % (sd {:.1} %)", 100.0 * b, 100.0 * sd);
    }
}
