//! Random rigs: a synthetic campaign's parameters drawn from documented
//! ranges, so the pipeline is tried on wires, syrups, cameras and DAQs it
//! was never tuned on.
//!
//! Drawn, independently: B 5-60 N mm^2, d 0.1-0.5 mm, 0.2-1.0 mm/px (the
//! mirror view 0-8 % coarser), an exposure of 0.2-1.0 of the frame period,
//! a DAQ of 500-10 000 Hz and 10-24 bits with mains hum of 0-2 noise sigmas
//! at 50 or 60 Hz, kappa0 within 1e-4 to 0.5 /l, 1-3 repeats; the camera
//! 8-bit, or 16-bit files with 8 to 16 significant bits, its background 30
//! grey levels (of 255) to near saturation, its noise 1-4 grey levels at a
//! bright exposure (less at a dim one), illumination slopes and blur; the
//! mirror view left or right of the front, the views listed in either
//! order, the LED beside the wire's path in a view, between the views or
//! below them. Derived so that the campaign can
//! be measured and is small enough to test: the views are 250-400 px tall
//! and the extrusion fills them; the slowest run extrudes about 6 of its
//! bending lengths (so its friction window, 1 to 5, has room), the fastest
//! about 9.5 (so it buckles before the stop, whatever kappa0); the speeds
//! are U, 2 U and 4 U with U 20-150 mm/s, which sets zeta; the frame rate
//! (25-500 fps) gives the slowest run 80-150 frames.
//! The nozzle is tilted by up to 3 degrees toward each view.
//! [`random_curved_rig`] is the same rig with a naturally curved wire
//! (and next to no initial arc beyond it).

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

/// The depth of a wire's shadow at its centre, as a fraction of the light,
/// per pixel of its width (a blur of about a pixel).
const WIRE_SHADOW: f64 = 0.4;
/// The wire's shadow is at least this many noise sigmas deep.
const MIN_WIRE_CONTRAST: f64 = 5.0;

/// How a rig's camera sees: its depth and exposure.
struct Look {
    /// The file's bits per sample: 8 or 16.
    bit_depth: u32,
    /// The sensor's significant bits: 8, or 8 to 16 in a 16-bit file.
    sensor_bits: u32,
    /// The background at a view's centre (8-bit scale): 30 to near
    /// saturation, its brightest corner below 97 % of the range.
    brightness: f64,
    /// The illumination's slope across and down a view (fraction).
    slope: f64,
}

fn draw_look(rng: &mut impl Rng) -> Look {
    let bit_depth = if rng.random::<bool>() { 16 } else { 8 };
    let sensor_bits = if bit_depth == 16 {
        rng.random_range(8..=16u32)
    } else {
        8
    };
    let slope = uniform(rng, 0.02, 0.2);
    // The brightest corner: the slopes across and down, 1.3 times the
    // lower one at most, each over half a view.
    let brightest = 1.0 + 1.3 * slope;
    let brightness = log_uniform(rng, 30.0, 0.97 * 255.0 / brightest);
    Look {
        bit_depth,
        sensor_bits,
        brightness,
        slope,
    }
}

/// The frame's layout: the two views side by side, the mirror left or
/// right, listed in setup.toml in either order, and the LED inside a view
/// beside the wire's path, between the views or below them.
fn layout(cfg: &mut SynthConfig, rng: &mut impl Rng, height: u32, mm_per_px: f64) {
    let view_w = (0.4 * f64::from(height)).round() as u32;
    let mirror_scale = mm_per_px * uniform(rng, 1.0, 1.08);
    let led = 12;
    let place = rng.random_range(0..3u8);
    let gap = if place == 1 { led + 8 } else { 0 };
    let strip = if place == 2 { led + 6 } else { 0 };
    let mirror_left = rng.random::<bool>();
    let (front_c0, mirror_c0) = if mirror_left {
        (view_w + gap, 0)
    } else {
        (0, view_w + gap)
    };
    let mut nozzle = |c0: u32| {
        [
            f64::from(c0) + f64::from(view_w) / 2.0 + uniform(rng, -3.0, 3.0),
            uniform(rng, 5.0, 12.0),
        ]
    };
    let (front_nozzle, mirror_nozzle) = (nozzle(front_c0), nozzle(mirror_c0));
    cfg.camera.width = 2 * view_w + gap;
    cfg.camera.height = height + strip;
    let front = View {
        name: "front".into(),
        roi: [front_c0, 0, view_w, height].into(),
        nozzle_px: front_nozzle,
        mm_per_px,
        mirrored: false,
    };
    let mirror = View {
        name: "mirror".into(),
        roi: [mirror_c0, 0, view_w, height].into(),
        nozzle_px: mirror_nozzle,
        mm_per_px: mirror_scale,
        mirrored: true,
    };
    cfg.camera.view = if rng.random::<bool>() {
        vec![mirror, front]
    } else {
        vec![front, mirror]
    };
    let (led_col, led_row) = match place {
        // Beside the wire's path, in the outer strip of either view.
        0 => (
            if rng.random::<bool>() {
                rng.random_range(2..view_w / 4)
            } else {
                rng.random_range(2 * view_w - view_w / 4..2 * view_w - led - 2)
            },
            rng.random_range(2..height - led - 2),
        ),
        // Between the views.
        1 => (view_w + 4, rng.random_range(2..height - led - 2)),
        // Below them.
        _ => (rng.random_range(2..2 * view_w - led - 2), height + 3),
    };
    cfg.camera.led_roi = [led_col, led_row, led, led].into();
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
    let mut look = draw_look(&mut rng);
    layout(&mut cfg, &mut rng, height, mm_per_px);
    // Sensor noise: 1-4 grey levels at a bright exposure, less at a dim
    // one (shot noise grows as the light's square root). A lab films the
    // wire with a contrast it can see: its shadow's depth at least
    // `MIN_WIRE_CONTRAST` times the noise, the exposure raised (then the
    // noise lowered) where the draw gave less.
    let n0 = uniform(&mut rng, 1.0, 4.0) * 1.2;
    let w_px = cfg.rig.diameter_mm / (mm_per_px * 1.08);
    let contrast = |b: f64, n0: f64| WIRE_SHADOW * w_px * b / (n0 * (b / 200.0).sqrt());
    let bright_cap = 0.97 * 255.0 / (1.0 + 1.3 * look.slope);
    let needed = 200.0 * (MIN_WIRE_CONTRAST * n0 / (WIRE_SHADOW * w_px * 200.0)).powi(2);
    look.brightness = look.brightness.max(needed).min(bright_cap);
    let n0 = n0.min(n0 * contrast(look.brightness, n0) / MIN_WIRE_CONTRAST);
    cfg.render.noise_sigma_range = {
        let n = n0 / 1.2 * (look.brightness / 200.0).sqrt();
        [n, n * 1.2]
    };
    cfg.render.blur_sigma_px_range = {
        let s = uniform(&mut rng, 0.6, 1.3);
        [s, s * 1.1]
    };
    cfg.render.illumination_slope_range = [look.slope, look.slope * 1.3];
    cfg.render.brightness = look.brightness;
    cfg.render.bit_depth = look.bit_depth;
    cfg.render.significant_bits = Some(look.sensor_bits);
    // The LED: a light of its own, as bright as it can be without
    // saturating over its housing (a third of the background).
    cfg.render.led_peak = 0.7 * (255.0 - 0.3 * look.brightness);
    cfg.render.outside = 0.093 * look.brightness;
    // The DAQ: its counts span about twice the largest force.
    let bits = rng.random_range(10..=24u32);
    let full = f64::from(1u32 << bits);
    let f_max = zeta_pa_s * 1e-6 * 4.0 * u_slow * extrusion * 1.6;
    cfg.daq.bits = bits;
    cfg.daq.rate_hz = log_uniform(&mut rng, 500.0, 10_000.0).round();
    cfg.daq.load_n_per_count = f_max / (0.5 * full);
    cfg.daq.tare_count_range = [0.1 * full, 0.2 * full];
    cfg.daq.load_noise_counts = uniform(&mut rng, 0.5, 2.0) * (full / 1024.0).sqrt();
    cfg.daq.led_counts = [0.03 * full, 0.86 * full];
    // Mains hum of 0 to 2 noise sigmas, at 50 or 60 Hz.
    cfg.daq.hum_counts = uniform(&mut rng, 0.0, 2.0) * cfg.daq.load_noise_counts;
    cfg.daq.hum_hz = if rng.random::<bool>() { 50.0 } else { 60.0 };
    cfg.rig.nozzle_tilt_deg = [uniform(&mut rng, -3.0, 3.0), uniform(&mut rng, -3.0, 3.0)];
    cfg
}

/// The natural curvatures (1/l) a curved rig's wire is drawn within: from
/// barely bent over the friction window to a curl of half a turn by 6 l.
pub const NATURAL_CURVATURE_STAR: [f64; 2] = [0.1, 0.5];

/// The initial arcs (1/l) beyond its natural curvature a curved rig's
/// wire starts with: next to none. A naturally curved wire is its own
/// imperfection, and what it shows shorter than its bending length is its
/// natural arc; the straight rig's initial arc (up to 0.5 /l), which the
/// simulator relaxes in its first step, would be drawn on top of it there.
pub const CURVED_KAPPA0_STAR: [f64; 2] = [1e-4, 1e-3];

/// Random rig `seed` ([`random_rig`], every other draw the same) with a
/// naturally curved wire: its runs' natural curvatures within 20 % of one
/// drawn log-uniformly in [`NATURAL_CURVATURE_STAR`], from a stream of its
/// own, and initial arcs of [`CURVED_KAPPA0_STAR`] beyond them.
pub fn random_curved_rig(seed: u64) -> SynthConfig {
    let mut cfg = random_rig(seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0000_c011_ed0f_a7c5);
    let [lo, hi] = NATURAL_CURVATURE_STAR;
    let k = log_uniform(&mut rng, lo, hi / 1.2);
    cfg.campaign.natural_curvature_range = [k, 1.2 * k];
    cfg.campaign.kappa0_range = CURVED_KAPPA0_STAR;
    cfg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_curved_rig_is_its_straight_rig_with_a_natural_curvature() {
        // Its natural curvature and next to no initial arc beyond it.
        for seed in 1..=50 {
            let (straight, curved) = (random_rig(seed), random_curved_rig(seed));
            assert_eq!(straight.campaign.natural_curvature_range, [0.0, 0.0]);
            let [lo, hi] = curved.campaign.natural_curvature_range;
            assert!(lo >= 0.1 && hi <= 0.5 + 1e-12 && (hi / lo - 1.2).abs() < 1e-12);
            assert_eq!(curved.campaign.kappa0_range, CURVED_KAPPA0_STAR);
            let mut back = curved.clone();
            back.campaign.natural_curvature_range = [0.0, 0.0];
            back.campaign.kappa0_range = straight.campaign.kappa0_range;
            assert_eq!(back, straight);
        }
    }

    #[test]
    fn random_rigs_are_valid_and_within_their_ranges() {
        let rigs: Vec<SynthConfig> = (0..200).map(random_rig).collect();
        let count = |f: &dyn Fn(&SynthConfig) -> bool| rigs.iter().filter(|c| f(c)).count();
        let sixteen = count(&|c| c.render.bit_depth == 16);
        assert!(
            (70..=130).contains(&sixteen),
            "{sixteen} of 200 rigs 16-bit"
        );
        // Every kind the ranges name is drawn, many times.
        let mirror = |c: &SynthConfig| c.camera.view.iter().find(|v| v.name == "mirror").cloned();
        let kinds: [(&str, usize); 8] = [
            (
                "12 bits or fewer in 16",
                count(&|c| c.render.bit_depth == 16 && c.render.sensor_bits() <= 12),
            ),
            (
                "dim, under 50 of 255",
                count(&|c| c.render.brightness < 50.0),
            ),
            ("bright, over 180", count(&|c| c.render.brightness > 180.0)),
            (
                "mirror on the left",
                count(&|c| mirror(c).unwrap().roi.col == 0),
            ),
            (
                "mirror listed first",
                count(&|c| c.camera.view[0].name == "mirror"),
            ),
            (
                "LED between the views",
                count(&|c| {
                    let m = mirror(c).unwrap().roi;
                    let led = c.camera.led_roi;
                    c.camera
                        .view
                        .iter()
                        .all(|v| !v.roi.contains(f64::from(led.col), f64::from(led.row)))
                        && led.row < m.height
                }),
            ),
            ("a DAQ over 20 bits", count(&|c| c.daq.bits > 20)),
            ("60 Hz hum", count(&|c| c.daq.hum_hz == 60.0)),
        ];
        for (kind, n) in kinds {
            assert!(n >= 15, "{kind}: {n} of 200 rigs");
        }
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
            assert!((10..=24).contains(&c.daq.bits));
            let sensor = c.render.sensor_bits();
            assert!((8..=c.render.bit_depth).contains(&sensor));
            assert!((30.0..=0.97 * 255.0).contains(&c.render.brightness));
            assert!(c.daq.hum_counts <= 2.0 * c.daq.load_noise_counts);
            assert!([50.0, 60.0].contains(&c.daq.hum_hz));
            let front = c.camera.view.iter().find(|v| v.name == "front").unwrap();
            let mirror = c.camera.view.iter().find(|v| v.name == "mirror").unwrap();
            assert_ne!(front.roi.col, mirror.roi.col);
            assert!(c.rig.nozzle_tilt_deg.iter().all(|a| a.abs() <= 3.0));
            assert!(c.campaign.kappa0_range[0] >= 1e-4 && c.campaign.kappa0_range[1] <= 0.5);
            // The fastest run extrudes ~9.5 of its bending lengths.
            let u = c.campaign.speeds_mm_s[2];
            let l = (b / (c.rig.zeta_pa_s * 1e-6 * u)).cbrt();
            assert!((c.rig.extrusion_length_mm / l - 9.52).abs() < 0.05);
        }
    }
}
