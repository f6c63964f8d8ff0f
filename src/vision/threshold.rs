//! The darkness a wire pixel exceeds, measured on the view itself: the
//! median darkness of bands of rows spread over the view, plus a multiple of
//! their robust noise (1.4826 median absolute deviations). The wire covers
//! a few percent of the view, so the bands' median is the background's
//! level and their deviation the sensor's noise after the smoothing,
//! whatever the camera's depth and exposure.

use super::smooth::{self, Smoothed, LANES};
use super::ViewSpec;
use crate::stats::median_f32;

/// The darkness a wire pixel exceeds: the median darkness plus
/// `threshold_sigma` robust noise sigmas (1.4826 median absolute
/// deviations), measured on every other pixel of bands of rows spread over
/// the view below row `first` (the wire covers a few % of the view, and the
/// smoothing of other rows is then left to where the wire is).
pub(super) fn darkness_threshold(
    smooth: &mut Smoothed<impl smooth::Rows>,
    spec: &ViewSpec,
    first: usize,
    threshold_sigma: f32,
) -> f32 {
    let (wu, hu) = smooth.size();
    // Room for every band's every other pixel (grown from empty, it was
    // reallocated a dozen times a view).
    let bands = (hu - first.min(hu)).div_ceil(NOISE_BAND_EVERY) + 1;
    let mut considered: Vec<f32> = Vec::with_capacity(bands * NOISE_BAND_ROWS * wu.div_ceil(2));
    for r in (first..hu)
        .filter(|r| (r - first + NOISE_BAND_EVERY / 2) % NOISE_BAND_EVERY < NOISE_BAND_ROWS)
    {
        // The even columns, a piece at a time (LANES is even: a piece's
        // even lanes are even columns), but those ignored: the row's
        // columns less its ignored span are one or two ranges.
        let ignore = &spec.ignore[r];
        let kept = if ignore.is_empty() {
            [0..wu, 0..0]
        } else {
            [0..ignore.start.min(wu), ignore.end.min(wu)..wu]
        };
        for p in 0..smooth.pieces() {
            let (c0, c1) = (p * LANES, ((p + 1) * LANES).min(wu));
            let piece = smooth.piece(r, p);
            for span in &kept {
                // The even columns of the piece within the span.
                let (a, b) = (span.start.max(c0), span.end.min(c1));
                if a < b {
                    let a = a.next_multiple_of(2);
                    if a < b {
                        considered.extend(piece[a - c0..b - c0].iter().step_by(2));
                    }
                }
            }
        }
    }
    let centre = median_f32(&considered);
    let deviations: Vec<f32> = considered.iter().map(|d| (d - centre).abs()).collect();
    let sigma = 1.4826 * median_f32(&deviations);
    centre + threshold_sigma * sigma.max(1e-4)
}

/// The darkness's noise comes from bands of this many rows...
pub(super) const NOISE_BAND_ROWS: usize = 4;

/// ...one every this many rows.
pub(super) const NOISE_BAND_EVERY: usize = 48;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::format::View;
    use crate::vision::testing::xorshift;
    use crate::vision::{gaussian_kernel, separable_filter};

    #[test]
    fn the_noise_threshold_is_that_of_the_bands_even_pixels_not_ignored() {
        // Against the samples taken pixel by pixel, on random views and
        // ignored spans (none, inside, at either side, the whole row).
        let mut next = xorshift(5);
        for _ in 0..40 {
            let (w, h) = (1 + (next() % 100) as usize, 1 + (next() % 300) as usize);
            let image: Vec<f32> = (0..w * h).map(|_| (next() % 1000) as f32 * 1e-3).collect();
            let ignore: Vec<std::ops::Range<usize>> = (0..h)
                .map(|_| {
                    let (a, b) = ((next() as usize) % (w + 1), (next() as usize) % (w + 1));
                    match next() % 4 {
                        0 => 0..0,
                        1 => 0..w,
                        _ => a.min(b)..a.max(b),
                    }
                })
                .collect();
            let spec = ViewSpec {
                view: View {
                    name: "front".into(),
                    roi: [0, 0, w as u32, h as u32].into(),
                    nozzle_px: [1.0, 1.0],
                    mm_per_px: 1.0,
                    mirrored: false,
                },
                ignore,
            };
            let kernel = gaussian_kernel(1.0);
            let first = (next() as usize) % h;
            let whole = separable_filter(&image, w, h, &kernel, &kernel);
            let mut samples = Vec::new();
            for r in first..h {
                if (r - first + NOISE_BAND_EVERY / 2) % NOISE_BAND_EVERY < NOISE_BAND_ROWS {
                    for c in (0..w).step_by(2) {
                        if !spec.ignore[r].contains(&c) {
                            samples.push(whole[r * w + c]);
                        }
                    }
                }
            }
            let centre = median_f32(&samples);
            let deviations: Vec<f32> = samples.iter().map(|d| (d - centre).abs()).collect();
            let expected = centre + 4.0 * (1.4826 * median_f32(&deviations)).max(1e-4);
            let mut smooth = smooth::from_image(&image, w, h, &kernel, &kernel);
            let got = darkness_threshold(&mut smooth, &spec, first, 4.0);
            assert_eq!(
                got.to_bits(),
                expected.to_bits(),
                "{w} x {h} from row {first}"
            );
        }
    }
}
