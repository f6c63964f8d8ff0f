//! The simulator at the campaign's dimensionless settings, for comparison
//! with the master curves, and the initial curvature fitted to the measured
//! critical lengths (real wires differ in their imperfection; the critical
//! length falls as kappa0 grows).

use crate::simulate::elastica::KAPPA;
use crate::simulate::{self, Scheme, SimError, SimParams, Space, StepRecord};

/// The simulator's discretisation and drag, all dimensionless.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelSettings {
    /// Time step (l/U).
    pub dt: f64,
    /// Nodes per bending length.
    pub resolution: f64,
    /// Rule on the mesh's intervals.
    pub space: Space,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
}

/// A simulated run.
#[derive(Debug, Clone)]
pub struct Model {
    /// Initial curvature at t* = 1 (1/l).
    pub kappa0: f64,
    pub records: Vec<StepRecord>,
    /// Length at the force peak (l), when it peaks and falls 2 % before `t_end`.
    pub critical_length_star: Option<f64>,
    /// Curvature along the beam at every `snapshot_every`-th step:
    /// `(t*, [(s*, kappa*)])`, s from the nozzle.
    pub curvature: Vec<(f64, Vec<(f64, f64)>)>,
}

/// Simulate from t* = 1 to `t_end`.
pub fn model(kappa0: f64, t_end: f64, settings: &ModelSettings) -> Result<Model, SimError> {
    let ModelSettings {
        dt,
        resolution,
        space,
        drag_ratio,
    } = *settings;
    let params = SimParams {
        kappa0,
        t_end: t_end.max(1.0 + dt),
        dt,
        scheme: Scheme::Bdf2,
        resolution,
        space,
        drag_ratio,
    };
    let every = ((0.25 / dt).round() as usize).max(1);
    let mut curvature = Vec::new();
    let mut step = 0usize;
    let records = simulate::simulate(&params, |_, state| {
        if step % every == 0 {
            // Nodes, and Hermite-Simpson's midpoints between them (twice
            // the samples of a coarse mesh), from the nozzle out.
            let mut profile: Vec<(f64, f64)> = Vec::with_capacity(2 * state.s.len());
            for (i, (s, u)) in state.s.iter().zip(&state.nodes).enumerate() {
                profile.push((*s, u[KAPPA]));
                if let (Some(m), Some(next)) = (state.mid.get(i), state.s.get(i + 1)) {
                    profile.push((0.5 * (s + next), m[KAPPA]));
                }
            }
            profile.reverse();
            curvature.push((state.time, profile));
        }
        step += 1;
    })?;
    let (critical, _) = crate::synth::critical_length(&records);
    Ok(Model {
        kappa0,
        records,
        critical_length_star: critical,
        curvature,
    })
}

/// The kappa0 (1/l, positive) whose simulated critical length is `target`
/// (l): bisection in log kappa0 on [1e-6, 0.5]. `None` when the target
/// lies outside what that range gives.
pub fn fit_kappa0(target: f64, t_end: f64, settings: &ModelSettings) -> Option<f64> {
    let lc = |log_k: f64| -> Option<f64> {
        model(10f64.powf(log_k), t_end, settings)
            .ok()?
            .critical_length_star
    };
    let (mut lo, mut hi) = (-6.0f64, 0.5f64.log10());
    let (l_lo, l_hi) = (lc(lo)?, lc(hi)?);
    // Larger kappa0, earlier buckling.
    if !(l_hi <= target && target <= l_lo) {
        return None;
    }
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        match lc(mid) {
            Some(l) if l > target => lo = mid,
            Some(_) => hi = mid,
            None => lo = mid,
        }
        if hi - lo < 1e-3 {
            break;
        }
    }
    Some(10f64.powf(0.5 * (lo + hi)))
}

/// The paper's trichocyst estimate: bending rigidity (N um^2) of a filament
/// that buckles at `critical_length_um` (um) when extruded against `zeta_u`
/// = zeta U (N/um), with L_cr / l = `ratio`: B = (L_cr / ratio)^3 zeta U.
pub fn rigidity_for(critical_length_um: f64, zeta_u_n_per_um: f64, ratio: f64) -> f64 {
    (critical_length_um / ratio).powi(3) * zeta_u_n_per_um
}

/// The inverse: the critical length (um) of a filament of rigidity `b` (N um^2).
pub fn critical_length_for(b_n_um2: f64, zeta_u_n_per_um: f64, ratio: f64) -> f64 {
    ratio * (b_n_um2 / zeta_u_n_per_um).cbrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_trichocyst() {
        // L = 40 um, zeta U = 17.5e-12 N/um, L/l = 7: B = (40/7)^3 * 17.5e-12 = 3.27e-9 N um^2.
        let b = rigidity_for(40.0, 17.5e-12, 7.0);
        assert!((b - 3.265e-9).abs() < 0.005e-9, "{b}");
        assert!((critical_length_for(b, 17.5e-12, 7.0) - 40.0).abs() < 1e-9);
    }

    #[test]
    fn kappa0_fit_recovers_a_simulated_critical_length() {
        let settings = ModelSettings {
            dt: 0.04,
            resolution: 3.0,
            space: Space::HermiteSimpson,
            drag_ratio: 2.0,
        };
        let truth = model(0.01, 12.0, &settings).unwrap();
        let lc = truth.critical_length_star.unwrap();
        let k = fit_kappa0(lc, 12.0, &settings).unwrap();
        assert!((k.log10() - (-2.0)).abs() < 0.05, "{k}");
    }
}
