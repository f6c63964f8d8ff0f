//! The few statistics every stage shares, written once: the median, the
//! mean with its sample standard deviation, and the least-squares line.

use std::cmp::Ordering;

/// The upper median of `values` (the element at `len / 2` once sorted by
/// `cmp`), found by selection in place; `None` when empty.
pub fn median_by<T: Copy>(values: &mut [T], cmp: impl FnMut(&T, &T) -> Ordering) -> Option<T> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    Some(*values.select_nth_unstable_by(mid, cmp).1)
}

/// The upper median of `values` (same unit); NaN when empty.
pub fn median(values: &[f64]) -> f64 {
    median_by(&mut values.to_vec(), f64::total_cmp).unwrap_or(f64::NAN)
}

/// Mean and sample standard deviation (n - 1) of `v`; the deviation needs two values.
pub fn mean_std(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.len() > 1)
        .then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), std)
}

/// A least-squares line `y = mean_y + slope (x - mean_x)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// dy/dx (y unit per x unit).
    pub slope: f64,
    /// Mean of the x values.
    pub mean_x: f64,
    /// Mean of the y values.
    pub mean_y: f64,
    /// Standard error of the slope from the residuals, as if independent
    /// (NaN with fewer than three points).
    pub slope_se: f64,
}

impl Line {
    /// The x where the line reaches `y`.
    pub fn x_at(&self, y: f64) -> f64 {
        self.mean_x + (y - self.mean_y) / self.slope
    }
}

/// The least-squares line through `points` `(x, y)`; `None` when the x
/// values do not spread (fewer than two distinct).
pub fn line_fit(points: &[(f64, f64)]) -> Option<Line> {
    let n = points.len() as f64;
    let (mean_x, mean_y) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = points.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    (sxx > 0.0).then(|| {
        let slope = sxy / sxx;
        let rss: f64 = points
            .iter()
            .map(|p| (p.1 - mean_y - slope * (p.0 - mean_x)).powi(2))
            .sum();
        let slope_se = if points.len() > 2 {
            (rss / (n - 2.0) / sxx).sqrt()
        } else {
            f64::NAN
        };
        Line {
            slope,
            mean_x,
            mean_y,
            slope_se,
        }
    })
}

/// Robust standard deviation of `values`: 1.4826 times the median absolute
/// deviation from the median (the standard deviation for Gaussian noise,
/// blind to a few outliers); NaN when empty.
pub fn robust_sigma(values: &[f64]) -> f64 {
    let centre = median(values);
    let deviations: Vec<f64> = values.iter().map(|x| (x - centre).abs()).collect();
    1.4826 * median(&deviations)
}

/// The upper median of `values` in `f32::total_cmp`'s order (0 when
/// empty), selected on that order's integer keys: the same element, and
/// integers compare faster (the tracer takes several medians a view).
pub fn median_f32(values: &[f32]) -> f32 {
    // total_cmp's key: the bits as i32, the magnitude bits flipped for
    // negative numbers. The map is its own inverse.
    let key = |bits: i32| bits ^ ((((bits >> 31) as u32) >> 1) as i32);
    let mut keys: Vec<i32> = values.iter().map(|v| key(v.to_bits() as i32)).collect();
    if keys.is_empty() {
        return 0.0;
    }
    let mid = keys.len() / 2;
    let k = *keys.select_nth_unstable(mid).1;
    f32::from_bits(key(k) as u32)
}

/// The lag-one correlation of neighbouring residuals `r` (rows of a
/// trace, frames of a run); `None` for an exact fit.
pub fn lag_one_correlation(r: &[f64]) -> Option<f64> {
    let num: f64 = r.windows(2).map(|p| p[0] * p[1]).sum();
    let den: f64 = r.iter().map(|v| v * v).sum();
    (den > 0.0).then(|| num / den)
}

/// How much errors correlated as `residuals` are (lag-one correlation
/// `rho`, at least 0, at most 0.95) inflate a least-squares variance:
/// `(1 + rho) / (1 - rho)`, neighbours counting as one (the tracer smooths
/// over a row or two and the lens blurs; the force estimator's window
/// spans frames).
pub fn correlation_inflation(residuals: &[f64]) -> f64 {
    let rho = lag_one_correlation(residuals).map_or(0.0, |r| r.clamp(0.0, 0.95));
    (1.0 + rho) / (1.0 - rho)
}

/// Independent measurements `(value, standard error)` of one quantity
/// whose standard errors may understate their disagreement (each holds an
/// error of its own that its standard error does not see), combined as
/// `(value, standard error)`: the DerSimonian-Laird random-effects mean.
/// The spread `tau^2` beyond their standard errors is estimated from
/// Cochran's `Q` (0 when they agree as well as they say), and each is
/// weighted by `1 / (se^2 + tau^2)`: where they agree, the
/// inverse-variance mean; where they do not, no one of them outweighs the
/// rest by its own precision alone. The standard error is Knapp and
/// Hartung's, from the weighted scatter about the mean, where that is
/// larger than the weights' own (the "modified" rule: `tau^2` from a few
/// measurements is itself uncertain, and their scatter shows it). Pairs
/// that are not finite, or whose error is not positive, are left out;
/// `None` when none is left.
pub fn random_effects_mean(values: &[(f64, f64)]) -> Option<(f64, f64)> {
    let v: Vec<(f64, f64)> = values
        .iter()
        .copied()
        .filter(|(x, se)| x.is_finite() && se.is_finite() && *se > 0.0)
        .collect();
    if v.is_empty() {
        return None;
    }
    // The weighted mean at a spread tau^2, its weights' total, and the
    // weighted squares about it.
    let mean = |tau2: f64| {
        let w: Vec<f64> = v.iter().map(|(_, se)| 1.0 / (se * se + tau2)).collect();
        let total: f64 = w.iter().sum();
        let m = v.iter().zip(&w).map(|((x, _), w)| x * w).sum::<f64>() / total;
        let q: f64 = v
            .iter()
            .zip(&w)
            .map(|((x, _), w)| w * (x - m).powi(2))
            .sum();
        (m, total, q, w)
    };
    let freedom = (v.len() - 1) as f64;
    let (_, total, q, w) = mean(0.0);
    let scale = total - w.iter().map(|w| w * w).sum::<f64>() / total;
    let excess = q - freedom;
    let tau2 = if excess > 0.0 && scale > 0.0 {
        excess / scale
    } else {
        0.0
    };
    let (value, total, q, _) = mean(tau2);
    let scatter = if freedom > 0.0 { q / freedom } else { 0.0 };
    Some((value, (scatter.max(1.0) / total).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_mean_std_and_line_by_hand() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 3.0);
        assert!(median(&[]).is_nan());
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, Some(2.5));
        assert!((s.unwrap() - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!(mean_std(&[7.0]), (Some(7.0), None));
        let line = line_fit(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]).unwrap();
        assert!((line.slope - 2.0).abs() < 1e-15 && (line.x_at(4.0) - 1.5).abs() < 1e-15);
        assert_eq!(line_fit(&[(1.0, 1.0), (1.0, 2.0)]), None);
        // Residuals +1, -2, +1 about y = x: rss 6, sxx 2, se = sqrt(6 / 1 / 2).
        let line = line_fit(&[(0.0, 1.0), (1.0, -1.0), (2.0, 3.0)]).unwrap();
        assert!((line.slope - 1.0).abs() < 1e-15);
        assert!(
            (line.slope_se - 3f64.sqrt()).abs() < 1e-12,
            "{}",
            line.slope_se
        );
    }

    #[test]
    fn the_random_effects_mean_by_hand() {
        // Agreeing better than they say (Q = 0.2 < 1): the inverse-variance
        // mean, (1 * 4 + 1.5 * 1) / 5, and its error 1 / sqrt(5), the
        // weights' own, above the scatter's sqrt(0.2 / 5).
        let (m, se) = random_effects_mean(&[(1.0, 0.5), (1.5, 1.0)]).unwrap();
        assert!((m - 1.1).abs() < 1e-15 && (se - 0.2f64.sqrt()).abs() < 1e-15);
        // 0 and 4, each +/- 1: Q = 8 over 1 degree of freedom and the scale
        // W - sum w^2 / W = 1, so tau^2 = 7; the mean 2, its weights' error
        // sqrt(8 / 2) = 2, as the scatter's.
        let (m, se) = random_effects_mean(&[(0.0, 1.0), (4.0, 1.0)]).unwrap();
        assert!(
            (m - 2.0).abs() < 1e-15 && (se - 2.0).abs() < 1e-14,
            "{m} {se}"
        );
        assert_eq!(random_effects_mean(&[(1.0, 0.0), (f64::NAN, 1.0)]), None);
        assert_eq!(random_effects_mean(&[(3.0, 0.5)]), Some((3.0, 0.5)));
    }

    /// Nine measurements whose stated errors (0.05 to 0.4) miss an error
    /// of 0.2 each holds of its own, over 4000 such sets: the
    /// random-effects mean states its scatter, where the inverse-variance
    /// mean's error falls far short of it.
    #[test]
    fn the_random_effects_error_is_its_scatter() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let (mut sq, mut stated, mut fixed) = (0.0, 0.0, 0.0);
        let sets = 4000;
        for _ in 0..sets {
            let v: Vec<(f64, f64)> = (0..9)
                .map(|i| {
                    let se = 0.05 + 0.35 * f64::from(i) / 8.0;
                    (se * unit.sample(&mut rng) + 0.2 * unit.sample(&mut rng), se)
                })
                .collect();
            let (m, se) = random_effects_mean(&v).unwrap();
            sq += m * m;
            stated += se * se;
            fixed += 1.0 / v.iter().map(|(_, se)| se.powi(-2)).sum::<f64>();
        }
        let n = sets as f64;
        let (scatter, said, fixed) = ((sq / n).sqrt(), (stated / n).sqrt(), (fixed / n).sqrt());
        assert!(
            (said / scatter - 1.0).abs() < 0.15,
            "stated {said}, scatter {scatter}"
        );
        assert!(
            fixed < 0.5 * scatter,
            "inverse-variance {fixed}, scatter {scatter}"
        );
    }

    #[test]
    fn the_integer_key_median_is_the_total_order_median() {
        // Negative, positive, zeros of both signs, ties, odd and even counts.
        let mut x = 0x2545_f491_u32;
        for n in [1usize, 2, 3, 10, 101, 1000, 1700, 4099] {
            let values: Vec<f32> = (0..n)
                .map(|i| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    match i % 7 {
                        0 => -0.0,
                        1 => 0.0,
                        2 => 0.25,
                        _ => (x as f32 / u32::MAX as f32 - 0.5) * 3.0,
                    }
                })
                .collect();
            let mut sorted = values.clone();
            sorted.sort_by(f32::total_cmp);
            assert_eq!(
                median_f32(&values).to_bits(),
                sorted[n / 2].to_bits(),
                "n = {n}"
            );
        }
        assert_eq!(median_f32(&[]), 0.0);
    }
}
