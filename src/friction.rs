//! The longitudinal friction coefficient from the slow runs: while the wire
//! stays straight, the extrusion force is `C0 = zeta U L(t)`, a line
//! through the origin in `U L`.
//!
//! The least-squares slope has a standard error from the residuals, but the
//! residuals of neighbouring frames are correlated (the same wire, the same
//! drift), so the interval reported is a bootstrap: repeats drawn with
//! replacement, and within each the frames in moving blocks.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One frame's contribution: the product U L (mm^2/s) and the force (N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub u_l_mm2_s: f64,
    pub force_n: f64,
}

/// The fit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrictionFit {
    /// zeta (Pa s = N s/m^2 = 1e-6 N s/mm^2).
    pub zeta_pa_s: f64,
    /// Standard error of the slope from the residuals, as if independent (Pa s).
    pub standard_error_pa_s: f64,
    /// 95 % bootstrap interval (Pa s).
    pub interval_95_pa_s: [f64; 2],
    /// Bootstrap resamples.
    pub bootstrap_samples: usize,
    /// Frames per bootstrap block.
    pub block_frames: usize,
    /// Frames used, over all runs.
    pub frames: usize,
    /// RMS of the force residuals (N).
    pub residual_rms_n: f64,
}

/// Slope through the origin (N s/mm^2).
fn slope(points: impl Iterator<Item = Point> + Clone) -> Option<f64> {
    let sxx: f64 = points.clone().map(|p| p.u_l_mm2_s * p.u_l_mm2_s).sum();
    let sxy: f64 = points.map(|p| p.u_l_mm2_s * p.force_n).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Pa s per N s/mm^2.
pub const PA_S_PER_N_S_MM2: f64 = 1e6;

/// Fit zeta over `runs` (each a run's frames in time order).
pub fn fit(
    runs: &[Vec<Point>],
    block_frames: usize,
    samples: usize,
    seed: u64,
) -> Option<FrictionFit> {
    let all: Vec<Point> = runs.iter().flatten().copied().collect();
    if all.len() < 3 {
        return None;
    }
    let zeta = slope(all.iter().copied())?;
    let rss: f64 = all
        .iter()
        .map(|p| (p.force_n - zeta * p.u_l_mm2_s).powi(2))
        .sum();
    let sxx: f64 = all.iter().map(|p| p.u_l_mm2_s.powi(2)).sum();
    let n = all.len();
    let se = (rss / (n - 1) as f64 / sxx).sqrt();

    let block = block_frames.max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut estimates = Vec::with_capacity(samples);
    let mut resample = Vec::with_capacity(n);
    for _ in 0..samples {
        resample.clear();
        for _ in 0..runs.len() {
            let run = &runs[rng.random_range(0..runs.len())];
            if run.is_empty() {
                continue;
            }
            // Moving blocks of frames, as many as the run has frames.
            let b = block.min(run.len());
            let mut taken = 0;
            while taken < run.len() {
                let start = rng.random_range(0..=run.len() - b);
                let take = b.min(run.len() - taken);
                resample.extend_from_slice(&run[start..start + take]);
                taken += take;
            }
        }
        if let Some(z) = slope(resample.iter().copied()) {
            estimates.push(z);
        }
    }
    estimates.sort_by(f64::total_cmp);
    let at = |q: f64| estimates[((estimates.len() - 1) as f64 * q).round() as usize];
    let interval = if estimates.is_empty() {
        [f64::NAN; 2]
    } else {
        [at(0.025), at(0.975)]
    };
    Some(FrictionFit {
        zeta_pa_s: zeta * PA_S_PER_N_S_MM2,
        standard_error_pa_s: se * PA_S_PER_N_S_MM2,
        interval_95_pa_s: interval.map(|z| z * PA_S_PER_N_S_MM2),
        bootstrap_samples: estimates.len(),
        block_frames: block,
        frames: n,
        residual_rms_n: (rss / n as f64).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_wire_gives_back_its_zeta() {
        // C0 = zeta U L with zeta = 6.12 Pa s = 6.12e-6 N s/mm^2 at 90 mm/s:
        // at L = 200 mm the force is 6.12e-6 * 90 * 200 = 0.110 N, by hand.
        let zeta = 6.12e-6;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let runs: Vec<Vec<Point>> = (0..2)
            .map(|_| {
                (10..75)
                    .map(|k| {
                        let l = 3.0 * k as f64;
                        let noise = 0.002 * (rng.random::<f64>() - 0.5);
                        Point {
                            u_l_mm2_s: 90.0 * l,
                            force_n: zeta * 90.0 * l + noise,
                        }
                    })
                    .collect()
            })
            .collect();
        assert!((zeta * 90.0 * 200.0 - 0.110).abs() < 5e-4);
        let f = fit(&runs, 5, 400, 7).unwrap();
        assert!((f.zeta_pa_s - 6.12).abs() < 0.02, "{f:?}");
        assert!(
            f.interval_95_pa_s[0] < 6.12 && 6.12 < f.interval_95_pa_s[1],
            "{f:?}"
        );
        assert_eq!(f.frames, 130);
    }
}
