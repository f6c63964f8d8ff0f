//! The friction fit's line: one slope through every run's points, each
//! run its own offset, and its bootstrap interval (the parent module says
//! why both).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::PA_S_PER_N_S_MM2;

/// One frame's contribution: the product U L (mm^2/s) and the force (N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// U L (mm^2/s), times the pull factor `g(L / l)` of a naturally
    /// curved wire.
    pub u_l_mm2_s: f64,
    /// Extrusion force (N).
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

/// The slope of force against U L within runs (N s/mm^2): each run its own
/// offset, so a length bias constant over a run (where its tip is placed
/// in the blur, a tare error) does not bias zeta.
pub(super) fn within_slope(groups: &[&[Point]]) -> Option<f64> {
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for g in groups.iter().filter(|g| g.len() >= 2) {
        let (mx, my) = means(g);
        for p in g.iter() {
            sxx += (p.u_l_mm2_s - mx).powi(2);
            sxy += (p.u_l_mm2_s - mx) * (p.force_n - my);
        }
    }
    (sxx > 0.0).then(|| sxy / sxx)
}

/// A run's mean U L (mm^2/s) and mean force (N); zeros when empty.
fn means(run: &[Point]) -> (f64, f64) {
    let n = run.len().max(1) as f64;
    (
        run.iter().map(|p| p.u_l_mm2_s).sum::<f64>() / n,
        run.iter().map(|p| p.force_n).sum::<f64>() / n,
    )
}

/// Fit zeta over `runs` (each a run's frames in time order), whose speeds
/// have relative standard errors `speed_rel_se` (one per run; empty: none).
/// The bootstrap draws runs with replacement, frames in moving blocks, and
/// each drawn run's speed from its error, so the interval holds both.
pub fn fit(
    runs: &[Vec<Point>],
    speed_rel_se: &[f64],
    block_frames: usize,
    samples: usize,
    seed: u64,
) -> Option<FrictionFit> {
    let all: Vec<Point> = runs.iter().flatten().copied().collect();
    if all.len() < 3 {
        return None;
    }
    let groups: Vec<&[Point]> = runs.iter().map(|r| r.as_slice()).collect();
    let zeta = within_slope(&groups)?;
    // Residuals about each run's own line.
    let mut rss = 0.0;
    let mut sxx = 0.0;
    for g in &groups {
        let (mx, _) = means(g);
        for (p, r) in g.iter().zip(run_residuals(g, zeta)) {
            rss += r.powi(2);
            sxx += (p.u_l_mm2_s - mx).powi(2);
        }
    }
    let n = all.len();
    // One slope and one offset per run are fitted: that many fewer degrees of freedom.
    let fitted = 1 + groups.iter().filter(|g| !g.is_empty()).count();
    let se = (rss / n.saturating_sub(fitted).max(1) as f64 / sxx).sqrt();

    let block = block_frames.max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut estimates = Vec::with_capacity(samples);
    let mut resample = Vec::with_capacity(n);
    let mut bounds: Vec<usize> = Vec::with_capacity(runs.len() + 1);
    for _ in 0..samples {
        resample.clear();
        bounds.clear();
        bounds.push(0);
        for _ in 0..runs.len() {
            let i = rng.random_range(0..runs.len());
            let run = &runs[i];
            if run.is_empty() {
                continue;
            }
            // The run's speed as it might have been measured.
            let rel = speed_rel_se
                .get(i)
                .copied()
                .filter(|e| e.is_finite())
                .unwrap_or(0.0);
            let factor = 1.0 + rel * rng.sample::<f64, _>(rand_distr::StandardNormal);
            // Moving blocks of frames, as many as the run has frames.
            let b = block.min(run.len());
            let mut taken = 0;
            let from = resample.len();
            while taken < run.len() {
                let start = rng.random_range(0..=run.len() - b);
                let take = b.min(run.len() - taken);
                resample.extend_from_slice(&run[start..start + take]);
                taken += take;
            }
            for p in &mut resample[from..] {
                p.u_l_mm2_s *= factor;
            }
            bounds.push(resample.len());
        }
        let groups: Vec<&[Point]> = bounds.windows(2).map(|w| &resample[w[0]..w[1]]).collect();
        if let Some(z) = within_slope(&groups) {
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

/// Each run's residuals about its own line of slope `zeta` (N).
pub(super) fn run_residuals(run: &[Point], zeta: f64) -> Vec<f64> {
    let (mx, my) = means(run);
    run.iter()
        .map(|p| p.force_n - my - zeta * (p.u_l_mm2_s - mx))
        .collect()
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
        let f = fit(&runs, &[], 5, 400, 7).unwrap();
        assert!((f.zeta_pa_s - 6.12).abs() < 0.02, "{f:?}");
        assert!(
            f.interval_95_pa_s[0] < 6.12 && 6.12 < f.interval_95_pa_s[1],
            "{f:?}"
        );
        assert_eq!(f.frames, 130);
    }

    #[test]
    fn the_standard_error_is_the_spread_of_zeta_over_repeated_campaigns() {
        // Four runs of 8 frames with white force noise: 5 parameters (one
        // slope, four offsets), 27 degrees of freedom. Over 4000 campaigns
        // the mean squared standard error must match the variance of the
        // fitted zeta (n - 1 degrees of freedom would make it 13 % low).
        let zeta = 6.12e-6;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut estimates, mut se2) = (Vec::new(), 0.0);
        let trials = 4000;
        for _ in 0..trials {
            let runs: Vec<Vec<Point>> = (0..4)
                .map(|r| {
                    let offset = 0.01 * r as f64;
                    (0..8)
                        .map(|k| {
                            let ul = 90.0 * (30.0 + 20.0 * k as f64);
                            let noise: f64 = rng.sample(rand_distr::StandardNormal);
                            Point {
                                u_l_mm2_s: ul,
                                force_n: zeta * ul + offset + 0.002 * noise,
                            }
                        })
                        .collect()
                })
                .collect();
            let f = fit(&runs, &[], 1, 1, 1).unwrap();
            estimates.push(f.zeta_pa_s);
            se2 += f.standard_error_pa_s.powi(2) / trials as f64;
        }
        let (mean, sd) = crate::stats::mean_std(&estimates);
        let var = sd.unwrap().powi(2);
        assert!((mean.unwrap() / 6.12 - 1.0).abs() < 0.01);
        assert!(
            (se2 / var - 1.0).abs() < 0.07,
            "mean SE^2 / variance = {}",
            se2 / var
        );
    }
}
