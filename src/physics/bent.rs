//! Cantilever modes bent along a naturally curved wire's arc.
//!
//! A wire of natural curvature `kappa` (1/mm) that the flow bends further
//! has the tangent angle `theta(s) = kappa s + delta(s)` along its arc
//! length `s`, with `delta` a clamped-free shape: `delta(s) = sum a_n
//! phi_n'(s / s_T) / s_T` keeps the clamp (no angle at the nozzle) and the
//! moment-free tip (the curvature `theta' = kappa + sum a_n phi_n'' / s_T^2`
//! is `kappa` at `s_T`, every mode's `phi''` being 0 at 1). To first order
//! in `a`, the wire moves off its arc by the normal displacement
//! `u(s) = integral_0^s delta(t) cos(kappa (s - t)) dt`, whose curvature is
//! `u'' + kappa^2 u = delta'`.
//!
//! A view sees the wire as a function of the height `x`, and the arc
//! leaves the nozzle straight down: `x = sin(kappa s) / kappa`. At a fixed
//! `x`, a normal displacement `u` moves the lateral coordinate by
//! `u / cos(kappa s)` (the arc's tangent is tilted by `kappa s`). So the
//! mode bent along the arc is `psi_n(x) = u_n(s(x)) / cos(kappa s(x))`,
//! `s_T = s(x_T)`. For `kappa -> 0` it is the mode itself, `phi_n(x / x_T)`.
//!
//! Beside the arc `h(x)`, the plain modes `phi_n(x / x_T)` make the wrong
//! shape where the arc slopes: their sum with the arc has the curvature
//! `kappa ((1 + h'^2) / (1 + w'^2))^(3/2)` at the tip, not `kappa`, and the
//! energy of a naturally curved wire past 1.5 l read high whatever the
//! number of modes (`scripts/fit-natural-centreline.py`; docs/benchmarks.md,
//! session 20).
//!
//! `u = cos(kappa s) C(s) + sin(kappa s) S(s)` with `C`, `S` the integrals
//! of `delta cos(kappa t)` and `delta sin(kappa t)`, in closed form
//! ([`crate::physics::modes::Mode::slope_moments`], with the mode itself
//! from the same sine and exponentials). With `N = u' cos +
//! kappa u sin`, whose derivative is `delta' cos(kappa s)`, the derivatives
//! in `x` are `psi' = N / cos^3` and `psi'' = delta' / cos^3 + 3 kappa N
//! sin / cos^5`.

use crate::physics::modes::{self, Parts, MAX_MODES};

/// The first `n` modes bent along an arc of curvature `kappa` (1/mm) up
/// to the height `x_T` (mm): each mode's lateral shape (dimensionless per
/// mm of amplitude) and its first two derivatives in `x`.
#[derive(Debug, Clone)]
pub struct BentModes {
    kappa: f64,
    s_tip: f64,
    n: usize,
}

impl BentModes {
    /// The first `n` (at most [`MAX_MODES`]) modes on an arc of curvature
    /// `kappa` (1/mm, either sign) whose tip is at the height `x_tip_mm`
    /// (mm), with `|kappa| x_T < 1` (the arc a function of the height).
    pub fn new(kappa: f64, x_tip_mm: f64, n: usize) -> Self {
        let kappa = kappa.abs();
        let s_tip = if kappa * x_tip_mm < 1e-9 {
            x_tip_mm
        } else {
            (kappa * x_tip_mm).min(1.0 - 1e-9).asin() / kappa
        };
        Self {
            kappa,
            s_tip,
            n: n.min(MAX_MODES),
        }
    }

    /// Arc length (mm) of the arc's point at height `x_mm`.
    fn arc_length(&self, x_mm: f64) -> f64 {
        let u = self.kappa * x_mm;
        if u.abs() < 1e-9 {
            x_mm
        } else {
            u.clamp(-1.0 + 1e-12, 1.0 - 1e-12).asin() / self.kappa
        }
    }

    /// `[psi_n, dpsi_n/dx, d2psi_n/dx2]` (1, 1/mm, 1/mm^2) at height `x_mm`
    /// for the first `out.len()` modes.
    pub fn eval_all(&self, x_mm: f64, out: &mut [[f64; 3]]) {
        let n = out.len();
        assert!(n <= self.n, "{n} bent modes asked of {}", self.n);
        let s = self.arc_length(x_mm).clamp(0.0, self.s_tip);
        let xi = s / self.s_tip;
        let k = self.kappa;
        let (sin, cos) = (k * s).sin_cos();
        let b = k * self.s_tip;
        let modes = &modes::first_modes()[..n];
        let mut parts = [Parts::default(); MAX_MODES];
        modes::parts_all(modes, xi, &mut parts[..n]);
        for ((o, mode), p) in out.iter_mut().zip(modes).zip(parts) {
            let (v, (c_int, s_int)) = mode.eval_with_moments(p, b, (sin, cos));
            let delta = v[1] / self.s_tip;
            let delta_prime = v[2] / (self.s_tip * self.s_tip);
            let u = cos * c_int + sin * s_int;
            let du = k * (cos * s_int - sin * c_int) + delta;
            let big_n = du * cos + k * u * sin;
            let cos3 = cos * cos * cos;
            *o = [
                u / cos,
                big_n / cos3,
                delta_prime / cos3 + 3.0 * k * big_n * sin / (cos3 * cos * cos),
            ];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::BentModes;
    use crate::physics::fit::arc_shape;
    use crate::physics::modes::{first_modes, MAX_MODES};

    /// On a straight wire the bent modes are the modes.
    #[test]
    fn on_a_straight_wire_they_are_the_modes() {
        let x_t = 40.0;
        let bent = BentModes::new(0.0, x_t, MAX_MODES);
        let mut out = [[0.0; 3]; MAX_MODES];
        for i in 0..=20 {
            let x = x_t * i as f64 / 20.0;
            bent.eval_all(x, &mut out);
            for (o, mode) in out.iter().zip(first_modes()) {
                let [p, d, c] = mode.eval(x / x_t);
                let scale = mode.eval(1.0)[0].abs().max(1.0);
                // The values are the slope's integral in closed form.
                assert!((o[0] - p).abs() < 1e-12 * scale, "{x}: {} {p}", o[0]);
                assert!((o[1] - d / x_t).abs() < 1e-12 * scale * mode.beta / x_t);
                let curvature_scale = scale * (mode.beta / x_t).powi(2);
                assert!((o[2] - c / (x_t * x_t)).abs() < 1e-12 * curvature_scale);
            }
        }
    }

    /// On an arc of 0.02 / mm reaching 0.8 of its radius, a bent mode of
    /// amplitude `a` changes the curvature at the point of arc length s by
    /// `a phi''(s / s_T) / s_T^2` (to first order: the central difference
    /// in `a` here), so the tip keeps the arc's curvature, as a naturally
    /// curved wire's moment-free end does. The curvature is measured on the
    /// lateral shape as a function of height, `w'' / (1 + w'^2)^(3/2)`.
    #[test]
    fn a_bent_mode_changes_the_arcs_curvature_by_its_own() {
        let (kappa, x_t): (f64, f64) = (0.02, 40.0);
        let s_t = (kappa * x_t).asin() / kappa;
        let bent = BentModes::new(kappa, x_t, MAX_MODES);
        let mut out = [[0.0; 3]; MAX_MODES];
        let curvature = |x: f64, a: f64, d: [f64; 3]| {
            let c = (1.0 - (kappa * x).powi(2)).sqrt();
            let (dw, ddw) = (kappa * x / c + a * d[1], kappa / c.powi(3) + a * d[2]);
            ddw / (1.0 + dw * dw).powf(1.5)
        };
        let a = 1e-4;
        for (n, mode) in first_modes().iter().enumerate() {
            let scale = mode.beta * mode.beta / (s_t * s_t);
            for i in 0..=10 {
                let s = s_t * i as f64 / 10.0;
                let x = (kappa * s).sin() / kappa;
                bent.eval_all(x, &mut out);
                let change = (curvature(x, a, out[n]) - curvature(x, -a, out[n])) / (2.0 * a);
                let expected = mode.eval(s / s_t)[2] / (s_t * s_t);
                assert!(
                    (change - expected).abs() < 1e-6 * scale,
                    "mode {} at s {s:.1} mm: {change} against {expected} /mm^2",
                    n + 1
                );
            }
        }
    }

    /// A wire of natural curvature 0.45 / l that the flow straightens
    /// (tangent angle `kappa s + delta(s)`, `delta` mode 1's slope turning
    /// the tip back by 0.05 rad, as the simulator's wire is at 1.9 l: 0.83
    /// rad against its arc's 0.88), 1.9 l long, its exact centreline traced
    /// every 0.5 mm in two views at 35 degrees to its plane: the arc
    /// (fixed) and two bent modes give the energy `B/2 integral (kappa +
    /// delta')^2 ds` within 1.5 %; the plain modes beside the arc read it 5 %
    /// high or more (docs/benchmarks.md, session 20).
    #[test]
    fn a_bent_wire_is_fitted_by_its_arc_and_bent_modes() {
        use crate::physics::energy::energies;
        use crate::physics::fit::{fit_families, fit_families_beside, ModeChoice};
        use crate::physics::modes::composite_gauss;
        let (l, b) = (30.0, 22.0);
        let (kappa, length) = (0.45 / l, 1.9 * l);
        let mode = &first_modes()[0];
        let a = -0.05 * length / mode.eval(1.0)[1];
        let theta = |s: f64| kappa * s + a * mode.eval(s / length)[1] / length;
        // The centreline by the midpoint rule on 20000 steps.
        let steps = 20_000;
        let ds = length / steps as f64;
        let mut curve = vec![[0.0, 0.0]];
        for i in 0..steps {
            let t = theta((i as f64 + 0.5) * ds);
            let [x, w] = curve[i];
            curve.push([x + ds * t.cos(), w + ds * t.sin()]);
        }
        let x_tip = curve[steps][0];
        let w_at = |x: f64| {
            let i = curve.partition_point(|p| p[0] < x).clamp(1, steps);
            let (p, q) = (curve[i - 1], curve[i]);
            p[1] + (q[1] - p[1]) * (x - p[0]) / (q[0] - p[0])
        };
        let settings = (2, ModeChoice::Fixed);
        let fits = |projection: f64| {
            let points: Vec<[f64; 2]> = (1..=(x_tip / 0.5) as usize)
                .map(|i| [i as f64 * 0.5, projection * w_at(i as f64 * 0.5)])
                .collect();
            // The view sees the arc as c h(x), h = 2 (1 - cos) / kappa^2.
            let c = 0.5 * kappa * projection;
            let bent = fit_families_beside(&points, x_tip, settings, 0.0, (c, kappa));
            // The plain modes fitted to what the arc leaves, the arc put back.
            let rest: Vec<[f64; 2]> = points
                .iter()
                .map(|p| [p[0], p[1] - c * arc_shape(p[0], kappa)[0]])
                .collect();
            let mut plain = fit_families(&rest, x_tip, settings, 0.0, 0.0)
                .unwrap()
                .plain
                .unwrap()
                .0;
            plain.arc_mm = c * x_tip * x_tip;
            plain.arc_kappa_per_mm = kappa;
            (bent.unwrap().natural.unwrap().0, plain)
        };
        let angle = 35f64.to_radians();
        let ((front, front_plain), (mirror, mirror_plain)) = (fits(angle.cos()), fits(angle.sin()));
        let truth: f64 = composite_gauss(0.0, length, 16, 8)
            .iter()
            .map(|&(s, w)| {
                w * 0.5 * b * (kappa + a * mode.eval(s / length)[2] / length.powi(2)).powi(2)
            })
            .sum();
        let bent = energies(&front, &mirror, b).energy_n_mm / truth - 1.0;
        let plain = energies(&front_plain, &mirror_plain, b).energy_n_mm / truth - 1.0;
        assert!(bent.abs() < 0.015, "bent modes: {bent:+.4}");
        assert!(plain > 0.05, "plain modes: {plain:+.4}");
    }
}
