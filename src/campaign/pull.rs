//! A naturally curved wire's pull on the nozzle before it buckles.
//!
//! A straight wire is dragged along itself: it pulls `C0 = zeta U L`. A
//! wire with a natural arc of curvature `kappa_n` is dragged along a
//! curved path, and the nozzle feels that drag projected on its axis: a
//! rigid arc would pull `zeta U sin(kappa_n L) / kappa_n`, and the load,
//! bending the wire back toward the axis, brings it part of the way back
//! to `zeta U L`. The simulator (the lengthening elastica in resistive
//! force theory, `[simulation]`'s settings) gives the factor between,
//! `g(L*) = F* / L*` at `kappa_n* = kappa_n l`, and the friction fit takes
//! `C0 = zeta U L g(L / l)`; `g = 1` for a straight wire.

use crate::model::ModelSettings;
use crate::simulate::{self, Scheme, SimError, SimParams};

/// The factor `g` of one run's pull, `C0 = zeta U L g(L / l)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PullFactor {
    /// The bending length l (mm) the factor was simulated at.
    pub bending_length_mm: f64,
    /// The natural curvature (1/l) simulated; 0 for a straight wire.
    pub natural_curvature_star: f64,
    /// `(L*, g)` after the simulation's start at `L* = 1`, in order;
    /// empty for a straight wire.
    table: Vec<(f64, f64)>,
}

impl PullFactor {
    /// A straight wire's: `g = 1` at every length.
    pub fn straight() -> Self {
        Self {
            bending_length_mm: f64::NAN,
            natural_curvature_star: 0.0,
            table: Vec::new(),
        }
    }

    /// The factor of a wire of natural curvature `kappa_per_mm` (1/mm, its
    /// sign irrelevant) at bending length `bending_length_mm` (mm), up to
    /// `max_length_star` bending lengths, simulated from a stress-free
    /// natural arc at `L* = 1` (no perturbation beyond it).
    pub fn simulate(
        kappa_per_mm: f64,
        bending_length_mm: f64,
        max_length_star: f64,
        settings: &ModelSettings,
    ) -> Result<Self, SimError> {
        let kappa_star = (kappa_per_mm * bending_length_mm).abs();
        if kappa_star == 0.0 {
            return Ok(Self::straight());
        }
        let params = SimParams {
            kappa0: 0.0,
            natural_curvature: kappa_star,
            t_end: max_length_star.max(1.0) + settings.dt,
            dt: settings.dt,
            tol: settings.tol,
            scheme: Scheme::Bdf2,
            resolution: settings.resolution,
            space: settings.space,
            drag_ratio: settings.drag_ratio,
        };
        let records = simulate::simulate(&params, |_, _| {})?;
        // The first record is the start's, which takes the straight
        // wire's force (the simulation has not yet solved for one).
        let table = records
            .iter()
            .filter(|r| r.time > 1.0)
            .map(|r| (r.time, r.force / r.time))
            .collect();
        Ok(Self {
            bending_length_mm,
            natural_curvature_star: kappa_star,
            table,
        })
    }

    /// `g` at extruded length `length_mm` (mm): interpolated in the
    /// simulation's rows; before its first row, `1 - (1 - g_1) (L* /
    /// L*_1)^2`, the short wire's law (a rigid arc's `1 - (kappa L)^2 / 6`,
    /// scaled to the first row); after its last, the last.
    pub fn at_length_mm(&self, length_mm: f64) -> f64 {
        let Some(&(t1, g1)) = self.table.first() else {
            return 1.0;
        };
        let t = length_mm / self.bending_length_mm;
        if t <= t1 {
            return 1.0 - (1.0 - g1) * (t / t1).powi(2);
        }
        let n = self.table.partition_point(|r| r.0 <= t);
        if n == self.table.len() {
            return self.table[n - 1].1;
        }
        let ((ta, ga), (tb, gb)) = (self.table[n - 1], self.table[n]);
        ga + (gb - ga) * (t - ta) / (tb - ta)
    }

    /// Whether the factor is a straight wire's (`g = 1`).
    pub fn is_straight(&self) -> bool {
        self.table.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimulationConfig;

    fn settings() -> ModelSettings {
        ModelSettings::from_config(&SimulationConfig::default())
    }

    #[test]
    fn a_straight_wire_pulls_zeta_u_l() {
        let g = PullFactor::simulate(0.0, 20.0, 5.0, &settings()).unwrap();
        assert!(g.is_straight());
        assert_eq!(g.at_length_mm(57.0), 1.0);
    }

    #[test]
    fn a_curved_wire_pulls_between_a_rigid_arc_and_a_straight_wire() {
        // A rigid arc, dragged along itself, pulls sin(k L) / (k L) of
        // zeta U L; the load bends the wire back toward the axis, so the
        // factor lies between that and 1, nearer the arc while short.
        let l = 20.0;
        for k in [0.2, 0.45] {
            let g = PullFactor::simulate(k / l, l, 3.0, &settings()).unwrap();
            for len in [1.1f64, 1.5, 2.0, 3.0] {
                let rigid = (k * len).sin() / (k * len);
                let at = g.at_length_mm(len * l);
                assert!(
                    at > rigid && at < 1.0,
                    "{k} /l at {len} l: g {at}, rigid arc {rigid}"
                );
                if len <= 1.5 {
                    assert!(
                        at - rigid < 1.0 - at,
                        "{k} /l at {len} l: g {at}, rigid arc {rigid}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_factor_falls_with_length_and_curvature() {
        let l = 20.0;
        let weak = PullFactor::simulate(0.3 / l, l, 4.0, &settings()).unwrap();
        let strong = PullFactor::simulate(-0.5 / l, l, 4.0, &settings()).unwrap();
        assert_eq!(strong.natural_curvature_star, 0.5);
        let mut last = 1.0;
        for len in [0.5, 1.0, 1.5, 2.0, 3.0, 4.0] {
            let (w, s) = (weak.at_length_mm(len * l), strong.at_length_mm(len * l));
            assert!(s < w && w < last, "at {len} l: {s} {w} {last}");
            last = w;
        }
    }
}
