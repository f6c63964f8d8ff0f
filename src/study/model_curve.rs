//! The model's critical length against the initial curvature kappa0: the
//! curve every campaign of a study sits on if the wires differ only in
//! their imperfection (the paper's 7 +/- 1 is a spread of kappa0). One
//! simulation per kappa0, from t* = 1 until the force has peaked and
//! fallen, log-spaced kappa0 simulated in parallel.

use rayon::prelude::*;

use crate::model::{self, ModelSettings};

/// The smallest and largest kappa0 of the curve (1/l): the kappa0 fit's
/// own range.
pub const KAPPA0_SPAN: [f64; 2] = model::KAPPA0_RANGE;

/// Points on the curve: four a decade over its six, ends included.
pub const POINTS: usize = 25;

/// How far a simulation goes (l) before it is extended: past the critical
/// length of the smallest kappa0 (about 10.3 l at 1e-6 /l) and the 2 %
/// fall after it.
const HORIZON: f64 = 13.0;

/// `n` kappa0 (1/l) log-spaced over [`KAPPA0_SPAN`], ends included.
pub fn kappa0_grid(n: usize) -> Vec<f64> {
    let [a, b] = KAPPA0_SPAN.map(f64::log10);
    (0..n)
        .map(|i| 10f64.powf(a + (b - a) * i as f64 / (n - 1).max(1) as f64))
        .collect()
}

/// The model's critical length (l) at `kappa0` (1/l): simulated to
/// [`HORIZON`], then twice as far if it has not yet buckled there;
/// `None` when it never does or the simulation fails.
pub fn critical_length_star(kappa0: f64, settings: &ModelSettings) -> Option<f64> {
    let mut horizon = HORIZON;
    for _ in 0..2 {
        let m = model::model(kappa0, horizon, settings).ok()?;
        if m.critical_length_star.is_some() {
            return m.critical_length_star;
        }
        horizon *= 2.0;
    }
    None
}

/// `(kappa0, critical length)` at each of `kappa0s` (1/l, l), simulated in
/// parallel (the same numbers on any number of threads: each point is
/// its own simulation).
pub fn curve(kappa0s: &[f64], settings: &ModelSettings) -> Vec<(f64, Option<f64>)> {
    kappa0s
        .par_iter()
        .map(|&k| (k, critical_length_star(k, settings)))
        .collect()
}

/// The model's critical length at `kappa0` read off `curve` (linear in
/// log kappa0 between its points); `None` outside it.
pub fn interpolate(curve: &[(f64, Option<f64>)], kappa0: f64) -> Option<f64> {
    let points: Vec<(f64, f64)> = curve
        .iter()
        .filter_map(|&(k, lc)| Some((k.log10(), lc?)))
        .collect();
    crate::campaign::master::interpolate(&points, kappa0.log10())
}

/// The kappa0 (1/l) at which `curve` reaches the critical length `lc`
/// (l), linear in log kappa0 between its points (the curve falls as
/// kappa0 grows); `None` outside it.
pub fn kappa0_at(curve: &[(f64, Option<f64>)], lc: f64) -> Option<f64> {
    // Ascending in the critical length: the curve read from its far end.
    let points: Vec<(f64, f64)> = curve
        .iter()
        .rev()
        .filter_map(|&(k, l)| Some((l?, k.log10())))
        .collect();
    crate::campaign::master::interpolate(&points, lc).map(|x| 10f64.powf(x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimulationConfig;
    use crate::simulate::Space;

    #[test]
    fn the_grid_is_log_spaced_over_six_decades() {
        let g = kappa0_grid(POINTS);
        assert_eq!(g.len(), 25);
        assert!((g[0] / 1e-6 - 1.0).abs() < 1e-12 && (g[24] - 1.0).abs() < 1e-12);
        // Four points a decade.
        assert!((g[4] / 1e-5 - 1.0).abs() < 1e-9, "{}", g[4]);
        for w in g.windows(2) {
            assert!((w[1] / w[0] - 10f64.powf(0.25)).abs() < 1e-9);
        }
    }

    /// The curve at the default tolerance against the simulator converged
    /// (a 200 times tighter tolerance on a mesh twice as fine): within
    /// 0.1 %, from the nearly straight wire to a strongly curved one; and
    /// the critical length falls as kappa0 grows, from about 10.3 l at
    /// 1e-6 /l (the paper's 7 +/- 1 lies between 1e-2 and 1 /l).
    #[test]
    fn the_curve_is_converged_to_a_tenth_of_a_percent_and_falls_with_kappa0() {
        let default = ModelSettings::from_config(&SimulationConfig::default());
        let converged = ModelSettings {
            tol: Some(1e-7),
            resolution: 2.0 * default.resolution,
            space: Space::HermiteSimpson,
            ..default
        };
        let ks = [1e-6, 1e-4, 1e-2, 0.3, 1.0];
        let a = curve(&ks, &default);
        let b = curve(&ks, &converged);
        for ((k, lc), (_, lc_conv)) in a.iter().zip(&b) {
            let (lc, lc_conv) = (lc.unwrap(), lc_conv.unwrap());
            let rel = (lc / lc_conv - 1.0).abs();
            assert!(
                rel < 1e-3,
                "kappa0 {k}: {lc} against {lc_conv} converged ({:.3} %)",
                100.0 * rel
            );
        }
        let lcs: Vec<f64> = a.iter().map(|p| p.1.unwrap()).collect();
        assert!(lcs.windows(2).all(|w| w[1] < w[0]), "{lcs:?}");
        assert!((10.0..10.6).contains(&lcs[0]), "{}", lcs[0]);
        assert!(lcs[2] < 8.0 + 0.5 && lcs[4] > 6.0 - 0.5, "{lcs:?}");
    }

    #[test]
    fn interpolation_is_linear_in_log_kappa0() {
        let c = [(1e-3, Some(9.0)), (1e-1, Some(7.0)), (1.0, None)];
        assert!((interpolate(&c, 1e-2).unwrap() - 8.0).abs() < 1e-12);
        assert_eq!(interpolate(&c, 1e-4), None);
        assert!((kappa0_at(&c, 8.0).unwrap() / 1e-2 - 1.0).abs() < 1e-12);
        assert_eq!(kappa0_at(&c, 9.5), None);
    }
}
