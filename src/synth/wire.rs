//! One run's true wire motion in lab units (mm, s, N), from the simulator's
//! dimensionless solution.
//!
//! The simulator solves the constant-speed problem in units of the bending
//! length `l` and the time `l / U`, where the extruded length is `L* = t*`.
//! A real motor ramps up, so the run's extruded length is
//! `L(t) = U (t - tau (1 - exp(-t / tau)))` until it reaches the extrusion
//! length, when the motor stops. The wire's state at a time `t` is taken as
//! the simulated state at the same extruded length, `t* = L(t) / l`, and the
//! force as the simulated force times the speed ratio `1 - exp(-t / tau)`.
//! For a straight wire that is exact (`C0 = zeta U(t) L(t)`); the ramp is
//! over (five time constants, a fraction of a bending length) long before
//! the wire bends, so the approximation never touches the bent wire.
//! Before `t* = 1` (where the simulation starts) the wire is the
//! simulator's initial arc, of curvature `kappa_n + kappa0` (the natural
//! curvature and the perturbation), cut to its length.
//! After the stop the shape is frozen and the force decays with
//! [`STOP_DECAY_S`].

use crate::simulate::elastica::{KAPPA, THETA, X, Y};
use crate::simulate::{self, BeamState, Scheme, SimError, SimParams, StepRecord};

/// Time constant of the load cell's force drop after the motor stops (s).
pub const STOP_DECAY_S: f64 = 0.008;

/// One run's true motion.
#[derive(Debug, Clone)]
pub struct WireMotion {
    /// Steady extrusion speed U (mm/s).
    pub speed_mm_s: f64,
    /// Bending length l = (B / (zeta U))^(1/3) (mm).
    pub bending_length_mm: f64,
    /// Bending rigidity B (N mm^2).
    pub bending_rigidity_n_mm2: f64,
    /// Motor ramp time constant (s).
    pub tau_s: f64,
    /// Length fed before the motor stops (mm).
    pub extrusion_length_mm: f64,
    /// Run time at which the motor stops (s).
    pub stop_time_s: f64,
    /// The wire's curvatures.
    pub curvature: WireCurvature,
    /// Angle of the deformation plane to the front view's plane (rad):
    /// y = w cos(angle), z = w sin(angle) for the in-plane deflection w.
    pub plane_angle_rad: f64,
    /// Simulated states at t* = 1, 1 + dt, ..., beyond the stop.
    states: Vec<BeamState>,
    /// One record per state.
    records: Vec<StepRecord>,
}

/// A run's wire: its natural curvature and the perturbation of its
/// initial shape (1/l, signed, in the deformation plane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireCurvature {
    /// The initial arc's curvature beyond the natural one, at t* = 1 (1/l).
    pub kappa0_star: f64,
    /// The wire's uniform natural curvature (1/l); 0: a straight wire.
    pub natural_star: f64,
}

impl WireCurvature {
    /// The initial arc's curvature (1/l).
    pub fn initial_star(self) -> f64 {
        self.natural_star + self.kappa0_star
    }
}

/// The simulator's settings for a synthetic campaign.
#[derive(Debug, Clone, Copy)]
pub struct SimSettings {
    /// Time step (l/U).
    pub dt: f64,
    /// Nodes per bending length.
    pub resolution: f64,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
}

impl WireMotion {
    /// Simulate a run: the constant-speed solution to the extrusion length.
    #[allow(clippy::too_many_arguments)]
    pub fn simulate(
        speed_mm_s: f64,
        bending_rigidity_n_mm2: f64,
        zeta_n_s_mm2: f64,
        tau_s: f64,
        extrusion_length_mm: f64,
        curvature: WireCurvature,
        plane_angle_rad: f64,
        sim: SimSettings,
    ) -> Result<Self, SimError> {
        let l = (bending_rigidity_n_mm2 / (zeta_n_s_mm2 * speed_mm_s)).cbrt();
        let t_end = (extrusion_length_mm / l).max(1.0) + 2.0 * sim.dt;
        let params = SimParams {
            kappa0: curvature.kappa0_star,
            natural_curvature: curvature.natural_star,
            t_end,
            dt: sim.dt,
            // Fixed steps: a seed gives the same recordings as ever.
            tol: None,
            scheme: Scheme::Bdf2,
            resolution: sim.resolution,
            // the trapezoidal rule: a campaign's seed gives the same recordings as
            // when data-samples/ was made.
            space: simulate::Space::Trapezoid,
            drag_ratio: sim.drag_ratio,
        };
        let mut states = Vec::new();
        let records = simulate::simulate(&params, |_, state| states.push(state.clone()))?;
        Ok(Self {
            speed_mm_s,
            bending_length_mm: l,
            bending_rigidity_n_mm2,
            tau_s,
            extrusion_length_mm,
            stop_time_s: stop_time(speed_mm_s, tau_s, extrusion_length_mm),
            curvature,
            plane_angle_rad,
            states,
            records,
        })
    }

    /// Extruded length (mm) at run time `t_s` (s).
    pub fn length_mm(&self, t_s: f64) -> f64 {
        if t_s <= 0.0 {
            0.0
        } else if t_s >= self.stop_time_s {
            self.extrusion_length_mm
        } else {
            ramp_length(self.speed_mm_s, self.tau_s, t_s)
        }
    }

    /// The motor's speed over its steady speed at run time `t_s` (s).
    pub fn speed_fraction(&self, t_s: f64) -> f64 {
        if t_s <= 0.0 || t_s > self.stop_time_s {
            0.0
        } else {
            -(-t_s / self.tau_s).exp_m1()
        }
    }

    /// Dimensionless time (= extruded length over l) of the state shown at `t_s`.
    fn t_star(&self, t_s: f64) -> f64 {
        self.length_mm(t_s) / self.bending_length_mm
    }

    /// Interpolation in the stored states: index and weight of the later one.
    fn bracket(&self, t_star: f64) -> (usize, f64) {
        let n = self
            .states
            .partition_point(|s| s.time <= t_star)
            .clamp(1, self.states.len() - 1);
        let (t0, t1) = (self.states[n - 1].time, self.states[n].time);
        (n, ((t_star - t0) / (t1 - t0)).clamp(0.0, 1.0))
    }

    /// Extrusion force (N) at run time `t_s` (s).
    pub fn force_n(&self, t_s: f64) -> f64 {
        let scale = self.bending_rigidity_n_mm2 / self.bending_length_mm.powi(2);
        if t_s <= 0.0 {
            return 0.0;
        }
        if t_s > self.stop_time_s {
            return self.force_n(self.stop_time_s)
                * (-(t_s - self.stop_time_s) / STOP_DECAY_S).exp();
        }
        let ts = self.t_star(t_s);
        let force_star = if ts <= 1.0 {
            ts
        } else {
            let (n, w) = self.bracket(ts);
            (1.0 - w) * self.records[n - 1].force + w * self.records[n].force
        };
        scale * force_star * self.speed_fraction(t_s)
    }

    /// Bending energy (N mm) of the wire [`Self::centreline`] draws at run
    /// time `t_s` (s). The deformation is planar, so the 3-D curvature is
    /// the in-plane one.
    ///
    /// Between two stored states the drawn wire is their blend,
    /// `(1 - w) a + w b`, whose curvature is the blend of theirs. Its
    /// energy is `(1 - w) E_a + w E_b - w (1 - w) D`, with
    /// `D = 1/2 * integral of (kappa_a - kappa_b)^2 ds`, second order in
    /// the states' difference: negligible where the wire evolves smoothly,
    /// but not over the first step, where the initial arc relaxes: there
    /// the blend of energies alone overstates the drawn wire's
    /// (docs/benchmarks.md, session 18).
    pub fn energy_n_mm(&self, t_s: f64) -> f64 {
        let scale = self.bending_rigidity_n_mm2 / self.bending_length_mm;
        let ts = self.t_star(t_s);
        let energy_star = if ts <= 1.0 {
            0.5 * self.curvature.initial_star().powi(2) * ts
        } else {
            let (n, w) = self.bracket(ts);
            let (a, b) = (&self.states[n - 1], &self.states[n]);
            (1.0 - w) * self.records[n - 1].energy + w * self.records[n].energy
                - w * (1.0 - w) * curvature_difference_energy(a, b)
        };
        scale * energy_star
    }

    /// The constant-speed force history (t*, force*) up to the extrusion
    /// length, for the critical length.
    pub fn force_records_to_stop(&self) -> Vec<StepRecord> {
        let t_end = self.extrusion_length_mm / self.bending_length_mm;
        self.records
            .iter()
            .copied()
            .filter(|r| r.time <= t_end + 1e-12)
            .collect()
    }

    /// The 3-D centreline (mm: x down from the nozzle, y toward the front
    /// view's +col, z the mirror's) at run time `t_s`, sampled from the
    /// nozzle to the tip at arc-length spacing at most `ds_mm`; empty
    /// before the wire comes out.
    pub fn centreline(&self, t_s: f64, ds_mm: f64) -> Vec<[f64; 3]> {
        let length = self.length_mm(t_s);
        if length <= 0.0 {
            return Vec::new();
        }
        let l = self.bending_length_mm;
        let n = (length / ds_mm).ceil().max(1.0) as usize;
        let ds_star = length / l / n as f64;
        let ts = length / l;
        let planar: Vec<[f64; 2]> = if ts <= 1.0 {
            (0..=n)
                .map(|i| arc_point(self.curvature.initial_star(), i as f64 * ds_star))
                .collect()
        } else {
            let (k, w) = self.bracket(ts);
            let a = sample_state(&self.states[k - 1], ds_star, n);
            let b = sample_state(&self.states[k], ds_star, n);
            a.iter()
                .zip(&b)
                .map(|(p, q)| [(1.0 - w) * p[0] + w * q[0], (1.0 - w) * p[1] + w * q[1]])
                .collect()
        };
        let (sin, cos) = self.plane_angle_rad.sin_cos();
        planar
            .iter()
            .map(|p| [l * p[0], l * p[1] * cos, l * p[1] * sin])
            .collect()
    }
}

/// Length fed (mm) at run time `t_s` (s) by a motor reaching `speed` (mm/s)
/// with time constant `tau` (s).
fn ramp_length(speed: f64, tau: f64, t_s: f64) -> f64 {
    // t - tau (1 - exp(-t/tau)), written without cancellation for t << tau.
    let x = t_s / tau;
    let lag = if x < 1e-3 {
        tau * (x * x / 2.0 - x * x * x / 6.0)
    } else {
        t_s - tau * (-(-x).exp_m1())
    };
    speed * lag
}

/// Run time (s) at which the ramped motor has fed `length` (mm).
fn stop_time(speed: f64, tau: f64, length: f64) -> f64 {
    // The length is increasing and convex: Newton from the right converges.
    let mut t = length / speed + tau;
    for _ in 0..50 {
        let f = ramp_length(speed, tau, t) - length;
        let df = speed * (-(-t / tau).exp_m1());
        let step = f / df;
        t -= step;
        if step.abs() < 1e-14 * t {
            break;
        }
    }
    t
}

/// Point at arc length `s` (l) of the arc of curvature `kappa` (1/l) from the origin along x.
fn arc_point(kappa: f64, s: f64) -> [f64; 2] {
    let ks = kappa * s;
    if ks.abs() < 1e-4 {
        [s - kappa * kappa * s.powi(3) / 6.0, 0.5 * kappa * s * s]
    } else {
        [ks.sin() / kappa, (1.0 - ks.cos()) / kappa]
    }
}

/// `1/2 * integral of (kappa_a - kappa_b)^2 ds` (B/l) from the nozzle to
/// the farther tip, each state's curvature linear between its nodes and
/// zero beyond its tip (where [`sample_state`] runs straight on). On the
/// merged nodes the difference is linear on every interval, so the
/// integral of its square, `h/3 (d0^2 + d0 d1 + d1^2)`, is exact.
fn curvature_difference_energy(a: &BeamState, b: &BeamState) -> f64 {
    let mut knots: Vec<f64> = a.s.iter().chain(&b.s).copied().collect();
    knots.sort_by(f64::total_cmp);
    knots.dedup();
    knots
        .windows(2)
        .map(|k| {
            let (s0, s1) = (k[0], k[1]);
            let d0 = curvature_on(a, s0, s1, s0) - curvature_on(b, s0, s1, s0);
            let d1 = curvature_on(a, s0, s1, s1) - curvature_on(b, s0, s1, s1);
            0.5 * (s1 - s0) / 3.0 * (d0 * d0 + d0 * d1 + d1 * d1)
        })
        .sum()
}

/// A state's curvature (1/l) at `s` (l) on the interval `[s0, s1]` of a
/// mesh holding its nodes: linear between nodes, zero on an interval beyond
/// its tip (one-sided, so a tip curvature, the initial arc's, stays inside).
fn curvature_on(state: &BeamState, s0: f64, s1: f64, s: f64) -> f64 {
    let (sn, u) = (&state.s, &state.nodes);
    if 0.5 * (s0 + s1) > sn[0] {
        return 0.0;
    }
    // Nodes run from the tip (largest s) to the nozzle: the first node at
    // or below s, and the one before it above.
    let j = sn.partition_point(|&x| x > s).clamp(1, sn.len() - 1);
    let (hi, lo) = (sn[j - 1], sn[j]);
    let t = if hi > lo { (s - lo) / (hi - lo) } else { 0.0 };
    (1.0 - t) * u[j][KAPPA] + t * u[j - 1][KAPPA]
}

/// Positions (l) at `s = i ds`, `i = 0..=n`, from the nozzle: cubic Hermite
/// between nodes (positions and unit tangents), and straight along the tip's
/// tangent beyond the tip (the state at the earlier of two times is shorter).
fn sample_state(state: &BeamState, ds: f64, n: usize) -> Vec<[f64; 2]> {
    let (s, u) = (&state.s, &state.nodes);
    let last = s.len() - 1;
    let mut out = Vec::with_capacity(n + 1);
    // Walk the intervals from the nozzle (index `last`) toward the tip (0).
    let mut j = last;
    for i in 0..=n {
        let si = i as f64 * ds;
        while j > 0 && s[j - 1] < si {
            j -= 1;
        }
        if j == 0 {
            let (sin, cos) = u[0][THETA].sin_cos();
            let d = si - s[0];
            out.push([u[0][X] + d * cos, u[0][Y] + d * sin]);
            continue;
        }
        // Interval from node j (lower s) to node j-1.
        let (s0, s1) = (s[j], s[j - 1]);
        let h = s1 - s0;
        let t = ((si - s0) / h).clamp(0.0, 1.0);
        out.push(simulate::hermite_position(&u[j], &u[j - 1], h, t));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motion(speed: f64, kappa0: f64) -> WireMotion {
        WireMotion::simulate(
            speed,
            22.0,
            6.12e-6,
            0.03,
            225.0,
            WireCurvature {
                kappa0_star: kappa0,
                natural_star: 0.0,
            },
            0.5,
            SimSettings {
                dt: 0.05,
                resolution: 20.0,
                drag_ratio: 2.0,
            },
        )
        .unwrap()
    }

    #[test]
    fn ramp_and_stop() {
        let m = motion(90.0, 1e-3);
        // l = (22 / (6.12e-6 * 90))^(1/3) = 39942^(1/3) = 34.183 mm, by hand.
        assert!(
            (m.bending_length_mm - 34.183).abs() < 1e-3,
            "{}",
            m.bending_length_mm
        );
        // The motor lags U t by U tau once the ramp is over: stop at L/U + tau.
        assert!((m.stop_time_s - (225.0 / 90.0 + 0.03)).abs() < 1e-9);
        assert!((m.length_mm(m.stop_time_s) - 225.0).abs() < 1e-9);
        assert!((m.length_mm(1.0) - 90.0 * (1.0 - 0.03)).abs() < 1e-6);
        // Early on the motor accelerates uniformly: L = U t^2 / (2 tau).
        let early = 1e-5;
        let uniform = 90.0 * early * early / (2.0 * 0.03);
        assert!((m.length_mm(early) - uniform).abs() < 1e-3 * uniform);
    }

    #[test]
    fn straight_wire_force_is_zeta_u_l() {
        // While straight, C0 = zeta U(t) L(t) in newtons: 6.12e-6 N s/mm^2.
        let m = motion(90.0, 1e-3);
        for t in [0.01, 0.1, 0.5, 1.0, 2.0] {
            let expected = 6.12e-6 * 90.0 * m.speed_fraction(t) * m.length_mm(t);
            let f = m.force_n(t);
            assert!(
                (f - expected).abs() < 2e-3 * expected,
                "t {t}: {f} vs {expected}"
            );
        }
        // At 2 s: 0.1 N within 0.3 %, by hand: 6.12e-6 * 90 * 177.3 = 0.0977 N.
        assert!((m.force_n(2.0) - 0.0977).abs() < 3e-4);
    }

    #[test]
    fn centreline_has_the_extruded_arc_length() {
        let m = motion(360.0, 1e-2);
        for t in [0.05, 0.3, 0.5, m.stop_time_s] {
            let c = m.centreline(t, 0.1);
            let arc = crate::physics::geometry::arc_length(&c);
            let l = m.length_mm(t);
            assert!((arc - l).abs() < 2e-3 * l, "t {t}: arc {arc} vs {l}");
            assert_eq!(c[0], [0.0, 0.0, 0.0]);
            // The plane at 0.5 rad: z / y = tan 0.5 everywhere.
            let tip = c.last().unwrap();
            assert!((tip[2] - tip[1] * 0.5f64.tan()).abs() < 1e-9);
        }
    }

    /// The energy the truth states is the drawn wire's: 1/2 * sum of
    /// (turning angle / spacing)^2 * spacing along `centreline`, over the
    /// first step (where the initial arc of 0.4 /l relaxes, and the blend of
    /// the two states' energies read 15 % high at its middle) and later.
    #[test]
    fn energy_is_the_drawn_centrelines() {
        let m = motion(90.0, 0.4);
        let (l, b) = (m.bending_length_mm, m.bending_rigidity_n_mm2);
        // The run time (s) at which the wire is t_star bending lengths long.
        let time_at = |t_star: f64| {
            let (mut lo, mut hi) = (0.0, m.stop_time_s);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if m.length_mm(mid) / l < t_star {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        for t_star in [0.8, 1.01, 1.025, 1.04, 3.02] {
            let t = time_at(t_star);
            let c = m.centreline(t, 0.02);
            let drawn: f64 = c
                .windows(3)
                .map(|w| {
                    let d1: Vec<f64> = (0..3).map(|k| w[1][k] - w[0][k]).collect();
                    let d2: Vec<f64> = (0..3).map(|k| w[2][k] - w[1][k]).collect();
                    let norm = |d: &[f64]| d.iter().map(|x| x * x).sum::<f64>().sqrt();
                    let (n1, n2) = (norm(&d1), norm(&d2));
                    let cos = (0..3).map(|k| d1[k] * d2[k]).sum::<f64>() / (n1 * n2);
                    let ds = 0.5 * (n1 + n2);
                    0.5 * b * (cos.clamp(-1.0, 1.0).acos() / ds).powi(2) * ds
                })
                .sum();
            let stated = m.energy_n_mm(t);
            assert!(
                (stated / drawn - 1.0).abs() < 0.005,
                "t* {t_star}: stated {stated} N mm, drawn {drawn} N mm"
            );
        }
    }
}
