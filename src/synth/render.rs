//! Rendering a frame as the rig's camera records it.
//!
//! The tank is backlit: every pixel is the background's brightness times the
//! fraction of light that gets through. The wire is an opaque cylinder of
//! diameter `d`, so its shadow has width `d` across its projected centreline.
//! The camera integrates that shadow over each pixel's square, after the
//! optics have blurred it with a Gaussian of standard deviation `sigma`, and
//! over the exposure time. The wire is far thinner than `sigma` (0.3 px
//! against 1 px), so its blurred shadow is that of a line of weight `d`:
//! the darkening of pixel (c, r) is `d * integral over the centreline of
//! Bx(c) By(r) dl`, with `Bx(c) = Phi((c + 1/2 - x) / sigma) - Phi((c - 1/2 -
//! x) / sigma)` the Gaussian integrated over the pixel's width (the limit of
//! rendering infinitely finer than a pixel and integrating). The line
//! integral is a sum over centreline samples a quarter pixel apart, and the
//! exposure an average over shapes at evenly spaced times.
//!
//! Static parts (nozzle, tank edge, dust) are blurred with the same optics
//! and multiply the background; the LED adds light; sensor noise is
//! Gaussian; the result is rounded to 8 bits, or to 16 (times 257).

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::recording::format::View;

/// Light on the 8-bit scale (grey levels) rounded to 8 bits.
pub fn quantise_8bit(light: &[f64]) -> Vec<u8> {
    light
        .iter()
        .map(|&l| l.round().clamp(0.0, 255.0) as u8)
        .collect()
}

/// The standard normal cumulative distribution function.
pub fn phi(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// `Phi` tabulated with linear interpolation: the renderer evaluates it tens
/// of millions of times per run. Error below 1e-7.
struct PhiTable {
    values: Vec<f64>,
}

const PHI_RANGE: f64 = 7.0;
const PHI_STEP: f64 = 1e-3;

impl PhiTable {
    fn new() -> Self {
        let n = (2.0 * PHI_RANGE / PHI_STEP).round() as usize;
        Self {
            values: (0..=n)
                .map(|i| phi(-PHI_RANGE + i as f64 * PHI_STEP))
                .collect(),
        }
    }
    fn eval(&self, x: f64) -> f64 {
        let u = (x + PHI_RANGE) / PHI_STEP;
        if u <= 0.0 {
            return 0.0;
        }
        let i = u as usize;
        if i + 1 >= self.values.len() {
            return 1.0;
        }
        let w = u - i as f64;
        self.values[i] + w * (self.values[i + 1] - self.values[i])
    }
}

/// A dust speck on the tank wall: a Gaussian spot of darkening.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct Dust {
    /// Centre `[col, row]` in the full frame (px).
    pub centre_px: [f64; 2],
    /// Radius (standard deviation of its profile before the optics) (px).
    pub radius_px: f64,
    /// Peak fraction of light it stops, before the optics' blur.
    pub opacity: f64,
}

/// The tank's edge: a dark line, nearly vertical, beyond which the glass
/// lets a little less light through.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct TankEdge {
    /// Column (px) of the edge at the view's top row.
    pub col_px: f64,
    /// Columns per row.
    pub slope: f64,
    /// +1 when the tank wall lies toward larger columns.
    pub side: f64,
}

/// What a view shows apart from the wire.
#[derive(Debug, Clone)]
pub struct ViewLook {
    /// The view's geometry.
    pub view: View,
    /// Which centreline component is this view's lateral axis (1: y, 2: z).
    pub lateral_axis: usize,
    /// Optical blur (px).
    pub sigma_px: f64,
    /// Wire diameter in this view (px).
    pub wire_width_px: f64,
    /// Background brightness at the view's centre (grey levels).
    pub brightness: f64,
    /// Illumination `[slope across, slope down, vignetting]`: brightness
    /// times `1 + a u + b v - c (u^2 + v^2)`, u, v in -1/2..1/2 over the view.
    pub illumination: [f64; 3],
    /// Diameter of the nozzle's tube (px).
    pub nozzle_width_px: f64,
    /// The tank's edge.
    pub tank_edge: TankEdge,
    /// Dust specks.
    pub dust: Vec<Dust>,
}

/// The LED: a dark housing with a bright spot when lit.
#[derive(Debug, Clone, Copy)]
pub struct LedLook {
    /// `[col, row, width, height]` (px).
    pub roi: crate::recording::format::Roi,
    /// Grey levels the lit spot adds at its centre.
    pub peak: f64,
}

/// Everything that is the same in every frame of a run.
pub struct Scene {
    /// Frame width (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// Per view, what it shows.
    pub views: Vec<ViewLook>,
    /// The sync LED.
    pub led: LedLook,
    /// Sensor noise (grey levels).
    pub noise_sigma: f64,
    /// The static image: background times the static parts' transmission.
    base: Vec<f32>,
    /// The lit LED's added light per pixel (grey levels).
    led_light: Vec<f32>,
    phi: PhiTable,
}

impl Scene {
    /// Precompute what every frame of a run shares: a `width x height`
    /// frame (px), its views, its LED, its sensor noise and the grey level
    /// outside every view (both on the 8-bit scale).
    pub fn new(
        (width, height): (u32, u32),
        views: Vec<ViewLook>,
        led: LedLook,
        noise_sigma: f64,
        outside: f64,
    ) -> Self {
        let table = PhiTable::new();
        let (w, h) = (width as usize, height as usize);
        let mut base = vec![outside as f32; w * h];
        for look in &views {
            let [c0, r0, vw, vh]: [u32; 4] = look.view.roi.into();
            for r in r0..(r0 + vh).min(height) {
                for c in c0..(c0 + vw).min(width) {
                    base[r as usize * w + c as usize] =
                        look.static_value(c as f64, r as f64, &table) as f32;
                }
            }
        }
        // The LED housing is a dark disc; the lit LED a bright disc inside
        // it, never bright enough to saturate (the partly lit frame's
        // brightness must stay proportional to its lit time).
        let mut led_light = vec![0.0f32; w * h];
        let [lc, lr, lw, lh]: [u32; 4] = led.roi.into();
        let (cx, cy) = (
            lc as f64 + (lw as f64 - 1.0) / 2.0,
            lr as f64 + (lh as f64 - 1.0) / 2.0,
        );
        let radius = 0.4 * lw.min(lh) as f64;
        for r in lr..(lr + lh).min(height) {
            for c in lc..(lc + lw).min(width) {
                let d = ((c as f64 - cx).powi(2) + (r as f64 - cy).powi(2)).sqrt();
                let i = r as usize * w + c as usize;
                let housing = 1.0 - 0.7 * (1.0 - table.eval((d - radius) / 0.8));
                base[i] *= housing as f32;
                led_light[i] = (led.peak * (1.0 - table.eval((d - 0.8 * radius) / 0.8))) as f32;
            }
        }
        Self {
            width,
            height,
            views,
            led,
            noise_sigma,
            base,
            led_light,
            phi: table,
        }
    }

    /// Render one frame: `shapes` are the 3-D centrelines (mm) at evenly
    /// spaced times over the exposure, `led_fraction` the fraction of the
    /// exposure the LED was lit, `gain` the illumination's flicker factor.
    pub fn render(
        &self,
        shapes: &[Vec<[f64; 3]>],
        led_fraction: f64,
        gain: f64,
        rng: &mut impl Rng,
    ) -> Vec<u8> {
        quantise_8bit(&self.render_light(shapes, led_fraction, gain, rng))
    }

    /// [`Scene::render`] before rounding: the light each pixel records,
    /// noise included, on the 8-bit scale (grey levels, not clamped).
    pub fn render_light(
        &self,
        shapes: &[Vec<[f64; 3]>],
        led_fraction: f64,
        gain: f64,
        rng: &mut impl Rng,
    ) -> Vec<f64> {
        let w = self.width as usize;
        let mut light: Vec<f64> = self.base.iter().map(|&b| gain * b as f64).collect();
        for look in &self.views {
            let darkening = self.wire_darkening(look, shapes);
            let [c0, r0, vw, vh]: [u32; 4] = look.view.roi.into();
            for (k, d) in darkening.iter().enumerate() {
                let (r, c) = (r0 as usize + k / vw as usize, c0 as usize + k % vw as usize);
                light[r * w + c] *= 1.0 - d.min(0.95);
            }
            debug_assert_eq!(darkening.len(), (vw * vh) as usize);
        }
        if led_fraction > 0.0 {
            for (l, &e) in light.iter_mut().zip(&self.led_light) {
                *l += led_fraction * e as f64;
            }
        }
        let noise = Normal::new(0.0, self.noise_sigma).expect("noise sigma is finite and positive");
        light.iter().map(|&l| l + noise.sample(rng)).collect()
    }

    /// Fraction of light the wire stops in each pixel of a view's ROI
    /// (row-major), averaged over the exposure's shapes.
    fn wire_darkening(&self, look: &ViewLook, shapes: &[Vec<[f64; 3]>]) -> Vec<f64> {
        let [c0, r0, vw, vh]: [u32; 4] = look.view.roi.into();
        let (vw, vh) = (vw as usize, vh as usize);
        let mut dark = vec![0.0; vw * vh];
        if shapes.is_empty() {
            return dark;
        }
        let sigma = look.sigma_px;
        let reach = (4.5 * sigma).ceil() as i64;
        let per_shape = look.wire_width_px / shapes.len() as f64;
        let mut bx = vec![0.0; 2 * reach as usize + 2];
        let mut by = vec![0.0; 2 * reach as usize + 2];
        for shape in shapes {
            let pts: Vec<[f64; 2]> = shape
                .iter()
                .map(|p| {
                    [
                        look.view.col(p[look.lateral_axis]) - c0 as f64,
                        look.view.row(p[0]) - r0 as f64,
                    ]
                })
                .collect();
            for i in 0..pts.len() {
                // Trapezoid weights on the projected length.
                let seg = |a: usize, b: usize| {
                    ((pts[a][0] - pts[b][0]).powi(2) + (pts[a][1] - pts[b][1]).powi(2)).sqrt()
                };
                let mut dl = 0.0;
                if i > 0 {
                    dl += 0.5 * seg(i, i - 1);
                }
                if i + 1 < pts.len() {
                    dl += 0.5 * seg(i, i + 1);
                }
                if dl == 0.0 {
                    continue;
                }
                let [x, y] = pts[i];
                let (cx, cy) = (x.round() as i64, y.round() as i64);
                let (ca, cb) = ((cx - reach).max(0), (cx + reach).min(vw as i64 - 1));
                let (ra, rb) = ((cy - reach).max(0), (cy + reach).min(vh as i64 - 1));
                if ca > cb || ra > rb {
                    continue;
                }
                fill_box_weights(&self.phi, x, sigma, ca, cb, &mut bx);
                fill_box_weights(&self.phi, y, sigma, ra, rb, &mut by);
                let weight = per_shape * dl;
                for (jr, r) in (ra..=rb).enumerate() {
                    let wy = weight * by[jr];
                    let row = &mut dark[r as usize * vw..(r as usize + 1) * vw];
                    for (jc, c) in (ca..=cb).enumerate() {
                        row[c as usize] += wy * bx[jc];
                    }
                }
            }
        }
        dark
    }
}

/// `out[j] = Phi((a + j + 1/2 - x) / sigma) - Phi((a + j - 1/2 - x) / sigma)`
/// for pixels `a..=b`: the Gaussian's integral over each pixel.
fn fill_box_weights(table: &PhiTable, x: f64, sigma: f64, a: i64, b: i64, out: &mut [f64]) {
    let mut lower = table.eval((a as f64 - 0.5 - x) / sigma);
    for (j, p) in (a..=b).enumerate() {
        let upper = table.eval((p as f64 + 0.5 - x) / sigma);
        out[j] = upper - lower;
        lower = upper;
    }
}

impl ViewLook {
    /// The static image at pixel (c, r) of the full frame (grey levels).
    fn static_value(&self, c: f64, r: f64, table: &PhiTable) -> f64 {
        let [c0, r0, vw, vh]: [u32; 4] = self.view.roi.into();
        let u = (c - c0 as f64) / vw as f64 - 0.5;
        let v = (r - r0 as f64) / vh as f64 - 0.5;
        let [a, b, vig] = self.illumination;
        let mut value = self.brightness * (1.0 + a * u + b * v - vig * (u * u + v * v));
        let s = self.sigma_px;
        let band = |x: f64, lo: f64, hi: f64| table.eval((x - lo) / s) - table.eval((x - hi) / s);
        // The nozzle: a tube down to the outlet, under a wider holder.
        let [nc, nr] = self.view.nozzle_px;
        let half = 0.5 * self.nozzle_width_px;
        let tube = 0.92 * band(c, nc - half, nc + half) * table.eval((nr - r) / s);
        let holder_row = nr - 6.0;
        let holder =
            0.9 * band(c, nc - 4.0 * half, nc + 4.0 * half) * table.eval((holder_row - r) / s);
        value *= (1.0 - tube) * (1.0 - holder);
        // The tank edge: a dark line, and a slightly darker wall beyond it.
        let e = self.tank_edge.col_px + self.tank_edge.slope * (r - r0 as f64);
        let line = 0.4 * band(c, e - 0.75, e + 0.75);
        let wall = 0.06 * table.eval(self.tank_edge.side * (c - e) / s);
        value *= (1.0 - line) * (1.0 - wall);
        // Dust: each speck's darkening, blurred by the optics.
        for d in &self.dust {
            let var = d.radius_px * d.radius_px + s * s;
            let mass = d.opacity * d.radius_px * d.radius_px;
            let d2 = (c - d.centre_px[0]).powi(2) + (r - d.centre_px[1]).powi(2);
            if d2 < 50.0 * var {
                value *= 1.0 - (mass / var * (-d2 / (2.0 * var)).exp()).min(0.9);
            }
        }
        value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn phi_table_matches_erf() {
        let t = PhiTable::new();
        for x in [-8.0, -3.3, -1.0, -0.123, 0.0, 0.5, 2.7, 6.99, 9.0] {
            assert!((t.eval(x) - phi(x)).abs() < 1e-7, "{x}");
        }
        // Phi(1) = 0.8413447460685429 (tables).
        assert!((phi(1.0) - 0.841_344_746_068_542_9).abs() < 1e-15);
    }

    fn look(sigma: f64) -> ViewLook {
        ViewLook {
            view: View {
                name: "front".into(),
                roi: [0, 0, 40, 60].into(),
                nozzle_px: [20.3, 5.0],
                mm_per_px: 0.5,
                mirrored: false,
            },
            lateral_axis: 1,
            sigma_px: sigma,
            wire_width_px: 0.4,
            brightness: 200.0,
            illumination: [0.0, 0.0, 0.0],
            nozzle_width_px: 2.0,
            tank_edge: TankEdge {
                col_px: 1000.0,
                slope: 0.0,
                side: 1.0,
            },
            dust: vec![],
        }
    }

    #[test]
    fn wire_shadow_conserves_its_area_and_centre() {
        // A straight vertical wire at lateral 1.35 mm (col 23): the summed
        // darkening of a row is the wire's width (0.4 px), its centroid the
        // wire's column, and its peak d / (sqrt(2 pi) sigma) reduced a little
        // by the pixel integration.
        let sigma = 1.0;
        let scene = Scene::new(
            (40, 60),
            vec![look(sigma)],
            LedLook {
                roi: [0, 0, 0, 0].into(),
                peak: 0.0,
            },
            1.0,
            20.0,
        );
        let shape: Vec<[f64; 3]> = (0..=200).map(|i| [i as f64 * 0.1, 1.35, 0.0]).collect();
        let dark = scene.wire_darkening(&scene.views[0], &[shape]);
        let row = &dark[30 * 40..31 * 40];
        let sum: f64 = row.iter().sum();
        let centroid: f64 = row
            .iter()
            .enumerate()
            .map(|(c, d)| c as f64 * d)
            .sum::<f64>()
            / sum;
        assert!((sum - 0.4).abs() < 1e-3, "{sum}");
        assert!((centroid - 23.0).abs() < 1e-3, "{centroid}");
        let peak = row.iter().cloned().fold(0.0, f64::max);
        let expected = 0.4 * (phi(0.5 / sigma) - phi(-0.5 / sigma));
        assert!(
            (peak - expected).abs() < 2e-3 * expected,
            "{peak} vs {expected}"
        );
    }

    #[test]
    fn rendering_is_deterministic_for_a_seed() {
        let scene = Scene::new(
            (40, 60),
            vec![look(0.9)],
            LedLook {
                roi: [30, 50, 8, 8].into(),
                peak: 150.0,
            },
            2.5,
            20.0,
        );
        let shape: Vec<[f64; 3]> = (0..=100).map(|i| [i as f64 * 0.2, 0.0, 0.0]).collect();
        let a = scene.render(
            std::slice::from_ref(&shape),
            0.5,
            1.0,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(7),
        );
        let b = scene.render(
            &[shape],
            0.5,
            1.0,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(7),
        );
        assert_eq!(a, b);
    }
}
