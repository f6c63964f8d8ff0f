//! The tip: where the darkness along the wire's last rows falls to half
//! its level upstream (a blurred line ends at its half level), fitted over
//! the ramp a fast tip's motion blur makes.

use super::smooth::{self, Smoothed};

/// The tip: where the darkness along the wire's last rows falls to half
/// its level upstream (a blurred line ends at its half level). The level
/// is taken far enough up the wire to be clear of the blur of a tip that
/// ran along its own axis during the exposure. Returns `[col, row]` and
/// the first row of the fall (where the darkness is below 80 % of the
/// level): the rows from there on saw the wire for part of the exposure
/// only, and their darkest pixel leans toward the wire upstream.
pub(super) fn tip(
    smooth: &mut Smoothed<impl smooth::Rows>,
    peaks: &[(usize, f32, f64)],
    last_row: usize,
) -> Option<([f64; 2], f64)> {
    let n = peaks.len();
    if n < 8 {
        return None;
    }
    let upper = &peaks[n.saturating_sub(TIP_LEVEL_FROM).min(n / 2)
        ..n.saturating_sub(TIP_LEVEL_TO).max(n / 2 + 1)];
    let mut levels: Vec<f32> = upper.iter().map(|p| p.1).collect();
    let half = 0.5 * crate::stats::median_by(&mut levels, f32::total_cmp)?;
    let &(r_last, _, c_last) = peaks.last()?;
    let (w, h) = smooth.size();
    // Below the traced rows, continue the last column.
    let mut value = |r: usize| -> f32 {
        if r >= h {
            return 0.0;
        }
        if let Some(p) = peaks.iter().rev().find(|p| p.0 == r) {
            return p.1;
        }
        smooth.get(r, (c_last.round() as usize).min(w - 1))
    };
    // The last row at or above half level, walking down from upstream.
    let end = r_last.max(last_row) + 3;
    let start = peaks[n.saturating_sub(TIP_LEVEL_TO)].0;
    let mut r = start;
    while r < end && value(r + 1) >= half {
        r += 1;
    }
    // A moving tip's end is a long ramp: fit a line to the ramp's rows
    // between 20 and 80 % of the level, so that the noise of every row
    // averages out; a sharp tip leaves two or three rows, where the fit is
    // the interpolation between them.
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
                return Some(([c_last, crossing], a as f64));
            }
        }
    }
    let (above, below) = (f64::from(value(r)), f64::from(value(r + 1)));
    let frac = if above > below {
        ((above - f64::from(half)) / (above - below)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Some(([c_last, r as f64 + frac], a as f64))
}

/// The tip's level comes from the rows this far (from..to) above the last.
const TIP_LEVEL_FROM: usize = 40;

const TIP_LEVEL_TO: usize = 16;
