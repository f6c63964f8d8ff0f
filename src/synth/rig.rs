//! Random rigs: a synthetic campaign's parameters drawn from documented
//! ranges, so the pipeline is tried on wires, syrups, cameras and DAQs it
//! was never tuned on.
//!
//! Drawn, independently: B 5-60 N mm^2, d 0.1-0.5 mm, 0.2-1.0 mm/px (the
//! mirror view 0-8 % coarser), an exposure of 0.2-1.0 of the frame period,
//! a DAQ of 500-10 000 Hz and 10-16 bits, kappa0 within 1e-4 to 0.5 /l,
//! 1-3 repeats, the LED anywhere beside the wire's path, noise 1-4 grey
//! levels, illumination slopes and blur, 8- or 16-bit frames. Derived so that the campaign can
//! be measured and is small enough to test: the views are 250-400 px tall
//! and the extrusion fills them; the slowest run extrudes about 6 of its
//! bending lengths (so its friction window, 1 to 5, has room), the fastest
//! about 9.5 (so it buckles before the stop, whatever kappa0); the speeds
//! are U, 2 U and 4 U with U 20-150 mm/s, which sets zeta; the frame rate
//! (25-500 fps) gives the slowest run 80-150 frames.
//! Frames are 8- or 16-bit, one rig in two; the nozzle is tilted by up to
//! 3 degrees toward each view.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::SynthConfig;
use crate::recording::format::View;

/// The most viscous syrup drawn (Pa s of zeta).
const ZETA_MAX_PA_S: f64 = 1000.0;

fn uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

fn log_uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    uniform(rng, lo.ln(), hi.ln()).exp()
}

/// A random rig and campaign, the same for the same `seed`.
pub fn random_rig(seed: u64) -> SynthConfig {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0005_eed0_fa11_71c5);
    let mut cfg = SynthConfig::default();
    // Drawn until the syrup they imply is one a lab could have.
    let (b, mm_per_px, height, extrusion, u_slow, zeta_pa_s) = loop {
        let b = uniform(&mut rng, 5.0, 60.0);
        let mm_per_px = uniform(&mut rng, 0.2, 1.0);
        let height = rng.random_range(250..=400u32);
        let extrusion = 0.85 * f64::from(height) * mm_per_px;
        // The slowest run extrudes ~6 l, the fastest (4x faster) ~9.5 l.
        let l_slow = extrusion / 6.0;
        let u = uniform(&mut rng, 20.0, 150.0);
        let zeta_pa_s = b / (l_slow.powi(3) * u) * 1e6;
        if (0.5..=ZETA_MAX_PA_S).contains(&zeta_pa_s) {
            break (b, mm_per_px, height, extrusion, u, zeta_pa_s);
        }
    };
    cfg.rig.bending_rigidity_n_mm2 = b;
    cfg.rig.diameter_mm = uniform(&mut rng, 0.1, 0.5);
    cfg.rig.zeta_pa_s = zeta_pa_s;
    cfg.rig.viscosity_pa_s = zeta_pa_s / 1.4;
    cfg.rig.extrusion_length_mm = extrusion;
    cfg.campaign.speeds_mm_s = vec![u_slow, 2.0 * u_slow, 4.0 * u_slow];
    cfg.campaign.repeats = rng.random_range(1..=3);
    let k_mid = log_uniform(&mut rng, 3e-4, 0.17);
    cfg.campaign.kappa0_range = [(k_mid / 3.0).max(1e-4), (k_mid * 3.0).min(0.5)];
    let slow_s = extrusion / u_slow;
    let fast_s = slow_s / 4.0;
    cfg.campaign.motor_tau_s = (0.03f64).min(0.05 * fast_s);
    // 80-150 frames in the slowest run, 25-500 fps.
    let fps = uniform(&mut rng, 80.0 / slow_s, 150.0 / slow_s).clamp(25.0, 500.0);
    cfg.camera.fps = fps;
    cfg.camera.exposure_s = uniform(&mut rng, 0.2, 1.0) / fps;
    cfg.camera.pre_roll_s_range = [10.0 / fps, 16.0 / fps];
    cfg.camera.post_roll_s_range = [3.0 / fps, 5.0 / fps];
    // Two views side by side, the LED beside the wire's path in either.
    let view_w = (0.4 * f64::from(height)).round() as u32;
    let mirror_scale = mm_per_px * uniform(&mut rng, 1.0, 1.08);
    let nozzle = |rng: &mut ChaCha8Rng, c0: u32| {
        [
            f64::from(c0) + f64::from(view_w) / 2.0 + uniform(rng, -3.0, 3.0),
            uniform(rng, 5.0, 12.0),
        ]
    };
    let front_nozzle = nozzle(&mut rng, 0);
    let mirror_nozzle = nozzle(&mut rng, view_w);
    cfg.camera.width = 2 * view_w;
    cfg.camera.height = height;
    cfg.camera.view = vec![
        View {
            name: "front".into(),
            roi: [0, 0, view_w, height].into(),
            nozzle_px: front_nozzle,
            mm_per_px,
            mirrored: false,
        },
        View {
            name: "mirror".into(),
            roi: [view_w, 0, view_w, height].into(),
            nozzle_px: mirror_nozzle,
            mm_per_px: mirror_scale,
            mirrored: true,
        },
    ];
    let led = 12;
    let led_col = if rng.random::<bool>() {
        rng.random_range(2..view_w / 4)
    } else {
        rng.random_range(2 * view_w - view_w / 4..2 * view_w - led - 2)
    };
    let led_row = rng.random_range(2..height - led - 2);
    cfg.camera.led_roi = [led_col, led_row, led, led].into();
    cfg.render.noise_sigma_range = {
        let n = uniform(&mut rng, 1.0, 4.0);
        [n, n * 1.2]
    };
    cfg.render.blur_sigma_px_range = {
        let s = uniform(&mut rng, 0.6, 1.3);
        [s, s * 1.1]
    };
    cfg.render.illumination_slope_range = {
        let s = uniform(&mut rng, 0.02, 0.2);
        [s, s * 1.3]
    };
    cfg.render.brightness = uniform(&mut rng, 150.0, 230.0);
    // The DAQ: its counts span about twice the largest force.
    let bits = rng.random_range(10..=16u32);
    let full = f64::from(1u32 << bits);
    let f_max = zeta_pa_s * 1e-6 * 4.0 * u_slow * extrusion * 1.6;
    cfg.daq.bits = bits;
    cfg.daq.rate_hz = log_uniform(&mut rng, 500.0, 10_000.0).round();
    cfg.daq.load_n_per_count = f_max / (0.5 * full);
    cfg.daq.tare_count_range = [0.1 * full, 0.2 * full];
    cfg.daq.load_noise_counts = uniform(&mut rng, 0.5, 2.0) * (full / 1024.0).sqrt();
    cfg.daq.led_counts = [0.03 * full, 0.86 * full];
    // Drawn last, so that the draws above stay those of earlier rigs.
    cfg.render.bit_depth = if rng.random::<bool>() { 16 } else { 8 };
    cfg.rig.nozzle_tilt_deg = [uniform(&mut rng, -3.0, 3.0), uniform(&mut rng, -3.0, 3.0)];
    cfg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_rigs_are_valid_and_within_their_ranges() {
        let sixteen = (0..200)
            .filter(|&s| random_rig(s).render.bit_depth == 16)
            .count();
        assert!(
            (70..=130).contains(&sixteen),
            "{sixteen} of 200 rigs 16-bit"
        );
        for seed in 0..200 {
            let c = random_rig(seed);
            c.validate("random").unwrap();
            let b = c.rig.bending_rigidity_n_mm2;
            assert!((5.0..=60.0).contains(&b));
            assert!((0.1..=0.5).contains(&c.rig.diameter_mm));
            assert!((25.0..=500.0).contains(&c.camera.fps), "{}", c.camera.fps);
            let e = c.camera.exposure_s * c.camera.fps;
            assert!((0.2..=1.0).contains(&e));
            assert!((500.0..=10_000.0).contains(&c.daq.rate_hz));
            assert!((10..=16).contains(&c.daq.bits));
            assert!(c.rig.nozzle_tilt_deg.iter().all(|a| a.abs() <= 3.0));
            assert!(c.campaign.kappa0_range[0] >= 1e-4 && c.campaign.kappa0_range[1] <= 0.5);
            // The fastest run extrudes ~9.5 of its bending lengths.
            let u = c.campaign.speeds_mm_s[2];
            let l = (b / (c.rig.zeta_pa_s * 1e-6 * u)).cbrt();
            assert!((c.rig.extrusion_length_mm / l - 9.52).abs() < 0.05);
        }
    }
}
