//! The tip: where the darkness along the wire's last rows falls to half
//! its level upstream (a blurred line ends at its half level), fitted over
//! the ramp a fast tip's motion blur makes. The darkness is read on the
//! ridge along the centreline continued past the fall: on a slanted wire
//! a row's darkest pixel beyond the end is off the line, on the blur of
//! its side, and darker than the line's continuation, so the row peaks
//! would put the tip too far down (docs/benchmarks.md, session 21).

use super::centreline::Continuation;
use super::smooth::{self, Smoothed};

/// The tip: where the darkness along the wire's last rows falls to half
/// its level upstream (a blurred line ends at its half level). The level
/// is taken far enough up the wire to be clear of the blur of a tip that
/// ran along its own axis during the exposure. Returns `[col, row]` and
/// the first row of the fall (where the darkness is below 80 % of the
/// level): the rows from there on saw the wire for part of the exposure
/// only, and their darkest pixel leans toward the wire upstream.
///
/// Found twice: first on the rows' peaks (below the traced rows, the last
/// column), which gives the fall; then from the fall on along the
/// centreline through the rows before it, continued ([`Continuation`] at
/// `half_rows`), the tip on it.
pub(super) fn tip(
    smooth: &mut Smoothed<impl smooth::Rows>,
    peaks: &[(usize, f32, f64)],
    last_row: usize,
    half_rows: usize,
) -> Option<([f64; 2], f64)> {
    let n = peaks.len();
    if n < 8 {
        return None;
    }
    let upper = &peaks[n.saturating_sub(TIP_LEVEL_FROM).min(n / 2)
        ..n.saturating_sub(TIP_LEVEL_TO).max(n / 2 + 1)];
    let &(r_last, _, c_last) = peaks.last()?;
    let (w, h) = smooth.size();
    let rows = Rows {
        start: peaks[n.saturating_sub(TIP_LEVEL_TO)].0,
        end: r_last.max(last_row) + 3,
    };
    let mut levels: Vec<f32> = upper.iter().map(|p| p.1).collect();
    let half = 0.5 * crate::stats::median_by(&mut levels, f32::total_cmp)?;
    // Below the traced rows, continue the last column.
    let peak = |smooth: &mut Smoothed<_>, r: usize| -> f32 {
        if r >= h {
            return 0.0;
        }
        if let Some(p) = peaks.iter().rev().find(|p| p.0 == r) {
            return p.1;
        }
        smooth.get(r, (c_last.round() as usize).min(w - 1))
    };
    let (row, fall) = rows.crossing(&mut |r| peak(smooth, r), half)?;
    let before: Vec<[f64; 2]> = peaks
        .iter()
        .filter(|p| (p.0 as f64) < fall)
        .map(|p| [p.2, p.0 as f64])
        .collect();
    let Some(line) = Continuation::through(&before, half_rows) else {
        return Some(([c_last, row], fall));
    };
    let mut levels: Vec<f32> = upper
        .iter()
        .map(|p| ridge(smooth, p.0, p.2, line.slope_at(p.0 as f64)))
        .collect();
    let half = 0.5 * crate::stats::median_by(&mut levels, f32::total_cmp)?;
    // The traced rows before the fall at their own column (the
    // continuation is a fit to their last few only), the rest on it.
    let along = |smooth: &mut Smoothed<_>, r: usize| -> f32 {
        let traced = peaks.iter().rev().find(|p| p.0 == r);
        match traced {
            Some(p) if (r as f64) < fall => ridge(smooth, r, p.2, line.slope_at(r as f64)),
            _ => ridge(smooth, r, line.at(r as f64), line.slope_at(r as f64)),
        }
    };
    let (row, fall) = rows.crossing(&mut |r| along(smooth, r), half)?;
    Some(([line.at(row), row], fall))
}

/// The darkness on the wire's ridge at row `r`, column `c` (px), where
/// the wire's column changes by `slope` a row: three samples across it
/// (along its normal, a pixel apart, bilinear in the smoothed image) and
/// the peak of the parabola through them. A blurred line is darkest on
/// itself whatever its slope, and its end at half its level; read a
/// fraction of a pixel beside it (the continuation's error) the darkness
/// is lower, and the tip early.
fn ridge(smooth: &mut Smoothed<impl smooth::Rows>, r: usize, c: f64, slope: f64) -> f32 {
    let norm = slope.hypot(1.0);
    let (nc, nr) = (1.0 / norm, -slope / norm);
    let mut at = |u: f64| bilinear(smooth, r as f64 + u * nr, c + u * nc);
    let (a, b, d) = (at(-1.0), at(0.0), at(1.0));
    let bend = a - 2.0 * b + d;
    let peak = 0.5 * (a - d) / bend;
    if bend < 0.0 && peak.abs() <= 1.0 {
        b - 0.125 * (d - a) * (d - a) / bend
    } else {
        a.max(b).max(d)
    }
}

/// The smoothed darkness at row `r`, column `c` (px, sub-pixel), bilinear
/// between the four pixels around; columns clamped to the view, 0 outside
/// its rows.
fn bilinear(smooth: &mut Smoothed<impl smooth::Rows>, r: f64, c: f64) -> f32 {
    let (w, h) = smooth.size();
    if r < 0.0 || r > (h - 1) as f64 || w < 2 {
        return 0.0;
    }
    let c = c.clamp(0.0, (w - 1) as f64);
    let (r0, c0) = (
        (r as usize).min(h.saturating_sub(2)),
        (c as usize).min(w - 2),
    );
    let (fr, fc) = ((r - r0 as f64) as f32, (c - c0 as f64) as f32);
    let r1 = (r0 + 1).min(h - 1);
    let top = (1.0 - fc) * smooth.get(r0, c0) + fc * smooth.get(r0, c0 + 1);
    let bottom = (1.0 - fc) * smooth.get(r1, c0) + fc * smooth.get(r1, c0 + 1);
    (1.0 - fr) * top + fr * bottom
}

/// The rows the tip is looked for in: from `start` (the level's rows'
/// end) down to `end` (a few rows past the last with wire).
struct Rows {
    start: usize,
    end: usize,
}

impl Rows {
    /// Where `value` (the darkness by row) falls through `half`, walking
    /// down from `start`, and the first row of its fall (below 80 % of the
    /// level), both rows (px).
    fn crossing(&self, value: &mut impl FnMut(usize) -> f32, half: f32) -> Option<(f64, f64)> {
        let (start, end) = (self.start, self.end);
        let mut r = start;
        while r < end && value(r + 1) >= half {
            r += 1;
        }
        // A moving tip's end is a long ramp: fit a line to the ramp's rows
        // between 20 and 80 % of the level, so that the noise of every row
        // averages out; a sharp tip leaves two or three rows, where the fit
        // is the interpolation between them.
        let (hi, lo) = (1.6 * half, 0.4 * half);
        let mut a = r;
        while a > start && value(a) < hi && value(a - 1) < hi {
            a -= 1;
        }
        let mut b = r + 1;
        while b < end + 3 && value(b + 1) > lo {
            b += 1;
        }
        let ramp: Vec<(f64, f64)> = (a..=b)
            .map(|q| (q as f64, f64::from(value(q))))
            .filter(|&(_, v)| v > f64::from(lo) && v < f64::from(hi))
            .collect();
        if ramp.len() >= 3 {
            if let Some(line) = crate::stats::line_fit(&ramp).filter(|l| l.slope < 0.0) {
                let crossing = line.x_at(f64::from(half));
                if (crossing - r as f64).abs() <= 2.0 {
                    return Some((crossing, a as f64));
                }
            }
        }
        let (above, below) = (f64::from(value(r)), f64::from(value(r + 1)));
        let frac = if above > below {
            ((above - f64::from(half)) / (above - below)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some((r as f64 + frac, a as f64))
    }
}

/// The tip's level comes from the rows this far (from..to) above the last.
const TIP_LEVEL_FROM: usize = 40;

const TIP_LEVEL_TO: usize = 16;
