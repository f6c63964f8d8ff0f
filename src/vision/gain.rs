//! The frame's gain against its background: the light source flickers
//! from frame to frame, by a fraction of a percent, which the division by
//! the background would read as darkness everywhere. The gain is the median
//! ratio of frame to background over a sparse grid of the view's pixels
//! (the wire covers a few percent of them), measured before anything else
//! of the view is read.

use super::Background;
use crate::recording::format::Roi;
use crate::recording::Grey;
use crate::stats::median_f32;

/// A frame whose light is below this fraction of its background's is too
/// dark to trace.
pub(super) const MIN_GAIN: f32 = 0.05;

/// The columns between two of [`gain_sample`]'s pixels in a row.
pub(super) const GAIN_COL_STEP: usize = 6;

/// The rows of a `w x h` view that [`gain_sample`] takes pixels from, each
/// with its first column (inside the view): every 3rd row, the first
/// column shifted from row to row.
pub(super) fn gain_rows(w: usize, h: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..h)
        .step_by(3)
        .map(|r| (r, (r / 3) % GAIN_COL_STEP))
        .filter(move |&(_, first)| first < w)
}

/// The pixels `(row, col)` of a `w x h` view the frame's gain is measured
/// on: every 6th pixel of every 3rd row, the columns shifted from row to
/// row.
#[inline(always)]
pub(super) fn gain_sample(w: usize, h: usize, mut pixel: impl FnMut(usize, usize)) {
    for (r, first) in gain_rows(w, h) {
        for c in (first..w).step_by(GAIN_COL_STEP) {
            pixel(r, c);
        }
    }
}

/// The inverse of the frame's overall gain against its background
/// (flicker): the median ratio to it of the pixels of [`gain_sample`].
/// `None` when the frame is too dark ([`MIN_GAIN`]).
pub(super) fn inverse_gain<T: Grey>(
    samples: &[T],
    width: usize,
    background: &Background,
    roi: Roi,
) -> Option<f32> {
    let (wu, hu) = (roi.width as usize, roi.height as usize);
    let (r0, c0) = (roi.row as usize, roi.col as usize);
    let mut ratios: Vec<f32> = Vec::with_capacity(background.gain_inverse.len());
    // The pixels of `gain_sample`, a row at a time (through its closure,
    // a pixel at a time, they cost as much as the median).
    let mut inverse = &background.gain_inverse[..];
    for (r, first) in gain_rows(wu, hu) {
        let n = (wu - first).div_ceil(GAIN_COL_STEP).min(inverse.len());
        let row = &samples[(r0 + r) * width + c0 + first..][..wu - first];
        let (now, rest) = inverse.split_at(n);
        ratios.extend(
            row.iter()
                .step_by(GAIN_COL_STEP)
                .zip(now)
                .map(|(p, &inv)| p.grey() * inv),
        );
        inverse = rest;
    }
    let gain = median_f32(&ratios);
    (gain >= MIN_GAIN).then(|| 1.0 / gain)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::testing::xorshift;

    #[test]
    fn the_gain_is_the_median_ratio_on_the_gain_samples_pixels() {
        let mut rand = xorshift(7);
        for (w, h) in [(96, 322), (13, 30), (5, 7), (3, 10), (1, 4)] {
            let (width, c0, r0) = (w + 9, 4usize, 2usize);
            let samples: Vec<u8> = (0..width * (h + 5))
                .map(|_| 60 + (rand() % 150) as u8)
                .collect();
            let inverse: Vec<f32> = (0..w * h)
                .map(|_| 1.0 / (100.0 + (rand() % 100) as f32))
                .collect();
            let mut gain_inverse = Vec::new();
            gain_sample(w, h, |r, c| gain_inverse.push(inverse[r * w + c]));
            let mut ratios = Vec::new();
            gain_sample(w, h, |r, c| {
                ratios.push(samples[(r0 + r) * width + c0 + c].grey() * inverse[r * w + c])
            });
            let background = Background {
                grey: vec![0.0; w * h],
                inverse,
                gain_inverse,
            };
            let roi = Roi {
                col: c0 as u32,
                row: r0 as u32,
                width: w as u32,
                height: h as u32,
            };
            let gain = median_f32(&ratios);
            assert_eq!(
                inverse_gain(&samples, width, &background, roi),
                Some(1.0 / gain),
                "{w} x {h}"
            );
        }
    }
}
