//! The centreline, row by row: each row of the wire gives the column of
//! its darkest pixel, refined to sub-pixel by a parabola through it and its
//! neighbours (on the logarithm: exact for a Gaussian profile); a row the
//! wire crosses twice (an overhang) or too obliquely is flagged instead.
//! Then a local quadratic in row, over the rows either side, averages the
//! rows' noise without bias from the wire's curvature ([`local_quadratic`],
//! tested against the least-squares quadratic of each window).

use super::fill::Run;
use super::smooth::{self, Smoothed, LANES};
use super::{Subpixel, TraceSettings, ViewTrace};

/// Row by row from `first`, the wire's runs: a row with two runs of wire
/// (not counting a gap of one pixel) flags an overhang, one wider than
/// `max_run_px` a flat wire, one at the view's side a wire leaving it;
/// otherwise its darkest pixel, refined to sub-pixel. Returns the trace
/// with its points in view coordinates (px), the peaks `(row, darkness,
/// col)` and the last row with wire.
pub(super) fn trace_rows(
    smooth: &mut Smoothed<impl smooth::Rows>,
    wire: &[Run],
    first: usize,
    settings: &TraceSettings,
) -> (ViewTrace, Vec<(usize, f32, f64)>, usize) {
    let (wu, _) = smooth.size();
    // At most a point a row of wire.
    let rows = wire.last().map_or(0, |run| run.0 + 1).saturating_sub(first);
    let mut trace = ViewTrace {
        points: Vec::with_capacity(rows),
        ..Default::default()
    };
    let mut peaks: Vec<(usize, f32, f64)> = Vec::with_capacity(rows);
    let mut last_row = first;
    // The row's runs, those a pixel apart merged.
    let mut runs: Vec<(usize, usize)> = Vec::new();
    // The smoothed darkness of the row's run and its sides.
    let mut values: Vec<f32> = Vec::with_capacity(settings.max_run_px + 2);
    let start = wire.partition_point(|run| run.0 < first);
    for row in wire[start..].chunk_by(|x, y| x.0 == y.0) {
        let r = row[0].0;
        runs.clear();
        for &(_, a, b) in row {
            match runs.last_mut() {
                Some((_, end)) if *end + 2 >= a => *end = b,
                _ => runs.push((a, b)),
            }
        }
        last_row = r;
        if runs.iter().any(|&(a, b)| a == 0 || b == wu - 1) {
            trace.leaves_roi = true;
        }
        if runs.len() > 1 {
            trace.overhang = true;
            continue;
        }
        let (a, b) = runs[0];
        if b - a + 1 > settings.max_run_px {
            trace.too_oblique = true;
            continue;
        }
        // The run and a pixel either side (fewer at the ROI's border),
        // read a piece at a time.
        let (lo, hi) = (a.saturating_sub(1), (b + 1).min(wu - 1));
        values.clear();
        for p in lo / LANES..=hi / LANES {
            let piece = smooth.piece(r, p);
            values.extend_from_slice(
                &piece[lo.max(p * LANES) - p * LANES..=hi.min(p * LANES + LANES - 1) - p * LANES],
            );
        }
        // The darkest pixel (the last of equals, as `max_by`).
        let (mut best, mut peak) = (a, values[a - lo]);
        for (c, &v) in (a..=b).zip(&values[a - lo..=b - lo]) {
            if v.total_cmp(&peak).is_ge() {
                (best, peak) = (c, v);
            }
        }
        // It and its neighbours.
        let (l, h) = (best.saturating_sub(1), (best + 1).min(wu - 1));
        let around = &values[l - lo..=h - lo];
        let col = best as f64 + refine(around, best - l, settings.subpixel);
        peaks.push((r, peak, col));
        trace.points.push([col, r as f64]);
    }
    (trace, peaks, last_row)
}

/// A wire's centreline continued past its last traced row: the
/// least-squares polynomial in the row (px) through its last rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Continuation {
    /// The last row (px) the polynomial went through.
    last_row: f64,
    /// Its coefficients in the row from `last_row`, lowest power first.
    coefficients: Vec<f64>,
}

impl Continuation {
    /// The centreline through the last rows of `points` (`[col, row]`, rows
    /// increasing): a quadratic through as many as [`local_quadratic`]'s
    /// window at `half` (fewer on a steep wire, whose column changes
    /// fast), a line through fewer than six, the last column through
    /// fewer than two; `None` without a point.
    pub fn through(points: &[[f64; 2]], half: usize) -> Option<Self> {
        let &[last_col, last_row] = points.last()?;
        let n = points.len();
        let slope = if n >= 3 {
            (points[n - 1][0] - points[n - 3][0]) / (points[n - 1][1] - points[n - 3][1])
        } else {
            0.0
        };
        let half = (half as f64 / (1.0 + slope * slope)).round() as usize;
        let tail = &points[n.saturating_sub(2 * half + 1)..];
        let terms = match tail.len() {
            0..=1 => {
                return Some(Self {
                    last_row,
                    coefficients: vec![last_col],
                })
            }
            2..=5 => 2,
            _ => 3,
        };
        let a = nalgebra::DMatrix::from_fn(tail.len(), terms, |i, k| {
            (tail[i][1] - last_row).powi(k as i32)
        });
        let b = nalgebra::DVector::from_iterator(tail.len(), tail.iter().map(|p| p[0]));
        let c = a.svd(true, true).solve(&b, 1e-12).ok()?;
        Some(Self {
            last_row,
            coefficients: c.iter().copied().collect(),
        })
    }

    /// The column (px) at `row` (px).
    pub fn at(&self, row: f64) -> f64 {
        let x = row - self.last_row;
        self.coefficients
            .iter()
            .rev()
            .fold(0.0, |acc, c| acc * x + c)
    }

    /// The column's rate of change with the row at `row` (px/px).
    pub fn slope_at(&self, row: f64) -> f64 {
        let x = row - self.last_row;
        self.coefficients
            .iter()
            .enumerate()
            .skip(1)
            .rev()
            .fold(0.0, |acc, (k, c)| acc * x + k as f64 * c)
    }
}

/// Smooth per-row positions `[col, row]` along the wire: each column is
/// replaced by the value at its row of the least-squares quadratic through
/// the rows within `half` of it (fewer at the ends, and never across a gap
/// in the rows). A quadratic follows the wire's curvature without bias, so
/// only the noise is averaged.
pub fn local_quadratic(points: &[[f64; 2]], half: usize) -> Vec<[f64; 2]> {
    let mut out = points.to_vec();
    let mut prefix: Vec<[f64; 3]> = Vec::with_capacity(points.len() + 1);
    // Runs of consecutive rows.
    let mut start = 0;
    while start < points.len() {
        let mut end = start + 1;
        while end < points.len() && (points[end][1] - points[end - 1][1] - 1.0).abs() < 1e-9 {
            end += 1;
        }
        let run = &points[start..end];
        // Prefix sums of v, j v and j^2 v over the run's rows, j counted
        // from its middle and v the column less the first row's, so that
        // the sums stay small and their differences keep their precision
        // (1e-9 px on a wire 400 rows long and 370 px wide).
        let (reference, middle) = (run[0][0], (run.len() / 2) as f64);
        prefix.clear();
        prefix.push([0.0; 3]);
        for (j, q) in run.iter().enumerate() {
            let (v, j) = (q[0] - reference, j as f64 - middle);
            let last = prefix[prefix.len() - 1];
            prefix.push([last[0] + v, last[1] + j * v, last[2] + j * j * v]);
        }
        // The last window's sums of powers and determinant: most windows
        // have the same extent about their row as the one before.
        let mut cached: Option<((i64, i64), [f64; 5], f64)> = None;
        for i in 0..run.len() {
            // Steep wire: col changes fast with row, and a quadratic in row
            // fits it over fewer rows.
            let (l, r) = (i.saturating_sub(2), (i + 2).min(run.len() - 1));
            let slope = if r > l {
                (run[r][0] - run[l][0]) / (r - l) as f64
            } else {
                0.0
            };
            // Rounded (half up, without a call to libm's round: they differ
            // only below 1, which the floor of 2 takes up).
            let half = ((half as f64 / (1.0 + slope * slope) + 0.5) as usize).max(2);
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(run.len()));
            if b - a < 5 {
                continue;
            }
            // Normal equations of a 3-parameter fit on centred rows: at most
            // 2 * half + 1 points a pixel apart, well conditioned. The rows
            // are consecutive, so the sums of powers of x are those of the
            // integers a - i ..= b - 1 - i, in closed form; and the moments
            // of the columns are differences of the prefix sums, expanded
            // from powers of j to powers of x = j - i.
            // A short window (a steep wire) is summed directly: there the
            // value at the centre is ten times more sensitive to the
            // moments, and the differences' rounding would show (1e-8 px).
            let extent = (a as i64 - i as i64, (b - 1) as i64 - i as i64);
            let m = if b - a < DIRECT_WINDOW {
                let mut m = [0.0f64; 3];
                for q in &run[a..b] {
                    let (x, v) = (q[1] - run[i][1], q[0] - reference);
                    m[0] += v;
                    m[1] += x * v;
                    m[2] += x * x * v;
                }
                m
            } else {
                let t: [f64; 3] = std::array::from_fn(|k| prefix[b][k] - prefix[a][k]);
                let fi = i as f64 - middle;
                [
                    t[0],
                    t[1] - fi * t[0],
                    t[2] - 2.0 * fi * t[1] + fi * fi * t[0],
                ]
            };
            // The value at the centre, a0, by Cramer's rule on the 3 x 3
            // Hankel system (a general LU was a visible share of the time).
            let det = |a: [[f64; 3]; 3]| {
                a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                    - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                    + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
            };
            let (s, full) = match cached {
                Some((e, s, full)) if e == extent => (s, full),
                _ => {
                    let s = power_sums(extent.0, extent.1);
                    let full = det([[s[0], s[1], s[2]], [s[1], s[2], s[3]], [s[2], s[3], s[4]]]);
                    cached = Some((extent, s, full));
                    (s, full)
                }
            };
            if full.abs() > 1e-12 {
                let first = det([[m[0], s[1], s[2]], [m[1], s[2], s[3]], [m[2], s[3], s[4]]]);
                out[start + i][0] = reference + first / full;
            }
        }
        start = end;
    }
    out
}

/// [`local_quadratic`]'s windows of fewer rows than this are summed
/// directly, longer ones from prefix sums.
const DIRECT_WINDOW: usize = 13;

/// The sums of x^k over the integers x = lo..=hi (lo <= 0 <= hi), for k = 0
/// to 4, exactly (Faulhaber's formulas on each side of zero).
fn power_sums(lo: i64, hi: i64) -> [f64; 5] {
    // Sum of x^k for x = 1..=n.
    let from_one = |n: i64| -> [i64; 5] {
        let t = n * (n + 1) / 2;
        [
            n,
            t,
            n * (n + 1) * (2 * n + 1) / 6,
            t * t,
            n * (n + 1) * (2 * n + 1) * (3 * n * n + 3 * n - 1) / 30,
        ]
    };
    let (up, down) = (from_one(hi), from_one(-lo));
    let mut s = [0.0; 5];
    for k in 0..5 {
        let sign = if k % 2 == 0 { 1 } else { -1 };
        s[k] = (up[k] + sign * down[k] + i64::from(k == 0)) as f64;
    }
    s
}

/// Offset (px) of the refined extremum from pixel `i` of `row`.
pub(super) fn refine(row: &[f32], i: usize, method: Subpixel) -> f64 {
    if method == Subpixel::Pixel || i == 0 || i + 1 >= row.len() {
        return 0.0;
    }
    let (mut a, mut b, mut c) = (
        f64::from(row[i - 1]),
        f64::from(row[i]),
        f64::from(row[i + 1]),
    );
    if method == Subpixel::Gaussian {
        if a <= 0.0 || b <= 0.0 || c <= 0.0 {
            return refine(row, i, Subpixel::Parabola);
        }
        (a, b, c) = (a.ln(), b.ln(), c.ln());
    }
    let denom = a - 2.0 * b + c;
    if denom >= 0.0 {
        return 0.0;
    }
    (0.5 * (a - c) / denom).clamp(-0.5, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::testing::xorshift;

    #[test]
    fn the_local_quadratic_is_the_least_squares_quadratic_of_each_window() {
        // A wire 400 rows long far from column 0 (large sums of powers),
        // with a gap, noise on every row, a steep stretch (smaller windows).
        let mut next = xorshift(0x1234_5678);
        let mut noise = || (next() % 1000) as f64 / 1000.0 - 0.5;
        let points: Vec<[f64; 2]> = (0..400)
            .filter(|&r| !(150..153).contains(&r))
            .map(|r| {
                let y = f64::from(r) + 700.0;
                let steep = if r > 300 {
                    2.5 * f64::from(r - 300)
                } else {
                    0.0
                };
                [
                    900.0 + 0.002 * (y - 800.0).powi(2) + steep + 0.3 * noise(),
                    y,
                ]
            })
            .collect();
        let ours = local_quadratic(&points, 12);
        // Each point against the normal equations solved directly (nalgebra)
        // over the same window, chosen as the function chooses it.
        let runs: Vec<&[[f64; 2]]> = points
            .chunk_by(|p, q| (q[1] - p[1] - 1.0).abs() < 1e-9)
            .collect();
        let mut k = 0;
        let mut checked = 0;
        for run in runs {
            for i in 0..run.len() {
                let (l, r) = (i.saturating_sub(2), (i + 2).min(run.len() - 1));
                let slope = (run[r][0] - run[l][0]) / (r - l) as f64;
                let half = ((12.0 / (1.0 + slope * slope)).round() as usize).max(2);
                let (a, b) = (i.saturating_sub(half), (i + half + 1).min(run.len()));
                let expected = if b - a < 5 {
                    run[i][0]
                } else {
                    let rows = &run[a..b];
                    let design = nalgebra::DMatrix::from_fn(rows.len(), 3, |j, c| {
                        (rows[j][1] - run[i][1]).powi(c as i32)
                    });
                    let cols =
                        nalgebra::DVector::from_iterator(rows.len(), rows.iter().map(|q| q[0]));
                    let coef = design.svd(true, true).solve(&cols, 1e-12).unwrap();
                    checked += 1;
                    coef[0]
                };
                assert!(
                    (ours[k][0] - expected).abs() < 1e-9,
                    "row {}: {} against {expected}",
                    run[i][1],
                    ours[k][0]
                );
                assert_eq!(ours[k][1], run[i][1]);
                k += 1;
            }
        }
        assert_eq!(k, points.len());
        assert!(checked > 380, "{checked}");
    }

    #[test]
    fn power_sums_are_the_sums() {
        for (lo, hi) in [(0, 0), (-12, 12), (-3, 7), (0, 9), (-25, 0)] {
            let s = power_sums(lo, hi);
            for (k, &sk) in s.iter().enumerate() {
                let direct: i64 = (lo..=hi).map(|x: i64| x.pow(k as u32)).sum();
                assert_eq!(sk, direct as f64, "k = {k} over {lo}..={hi}");
            }
        }
    }

    #[test]
    fn refinement_finds_a_sampled_gaussian_peak() {
        for centre in [10.0, 10.2, 10.37, 9.6] {
            let row: Vec<f32> = (0..20)
                .map(|c| (-(c as f64 - centre).powi(2) / (2.0 * 1.3f64.powi(2))).exp() as f32)
                .collect();
            let i = centre.round() as usize;
            let g = i as f64 + refine(&row, i, Subpixel::Gaussian);
            assert!((g - centre).abs() < 1e-5, "{g} vs {centre}");
            let p = i as f64 + refine(&row, i, Subpixel::Parabola);
            assert!((p - centre).abs() < 0.05, "{p} vs {centre}");
        }
    }
}
