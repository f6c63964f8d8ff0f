//! The LED while the frames stream: its ROI's mean brightness per frame,
//! and whether a frame shows it lit, judged on the dark frames' own noise
//! (no grey level is assumed: frames of any depth and exposure are judged
//! alike). The exact switch-on comes afterwards from every frame
//! ([`crate::recording::sync::video_edge`]); this decides only which frames
//! make the background and from which one the wire is traced.

use crate::recording::format::Roi;
use crate::recording::Frame;

/// A frame is lit once its LED ROI's mean is this many of the dark frames'
/// noise sigmas (of a mean over the ROI) above their median...
const LIT_SIGMAS: f64 = 10.0;
/// ...and this fraction of that median above it: the frame-to-frame
/// flicker of the light moves the mean by a few tenths of a percent, which
/// the pixels' noise does not measure.
const LIT_FRACTION: f64 = 0.02;

/// Mean brightness of the LED's ROI (grey levels).
pub(super) fn led_mean(frame: &Frame, roi: Roi) -> f64 {
    let pixels = led_pixels(frame, roi);
    pixels.iter().map(|&p| f64::from(p)).sum::<f64>() / roi.area() as f64
}

/// The LED ROI's pixels (grey levels), row by row.
pub(super) fn led_pixels(frame: &Frame, roi: Roi) -> Vec<f32> {
    let mut out = Vec::with_capacity(roi.area());
    for span in roi.row_spans(frame.width) {
        frame.extend_grey(span.start, span.len(), &mut out);
    }
    out
}

/// The dark LED, frame by frame: its ROI's mean in each dark frame, and
/// its pixels' noise from the differences of consecutive dark frames.
#[derive(Debug, Clone, Default)]
pub(super) struct DarkLed {
    /// The ROI's mean in each dark frame (grey levels).
    means: Vec<f64>,
    /// The last dark frame's pixels.
    last: Option<Vec<f32>>,
    /// Per pair of consecutive dark frames, the pixels' noise sigma (grey
    /// levels): the RMS of their differences over the square root of 2.
    pair_sigmas: Vec<f64>,
}

impl DarkLed {
    /// Whether a frame whose LED ROI has mean `mean` (grey levels) shows
    /// the LED lit. Never before two dark frames have measured the noise.
    pub fn is_lit(&self, mean: f64) -> bool {
        if self.pair_sigmas.is_empty() {
            return false;
        }
        let dark = crate::stats::median(&self.means);
        let n = self.last.as_ref().map_or(1, Vec::len).max(1) as f64;
        let sigma_mean = crate::stats::median(&self.pair_sigmas) / n.sqrt();
        mean - dark > (LIT_SIGMAS * sigma_mean).max(LIT_FRACTION * dark.abs())
    }

    /// A frame judged dark: its LED ROI's `mean` and `pixels` (grey levels).
    pub fn add(&mut self, mean: f64, pixels: Vec<f32>) {
        if let Some(last) = &self.last {
            let sq: f64 = last
                .iter()
                .zip(&pixels)
                .map(|(a, b)| f64::from(a - b).powi(2))
                .sum();
            self.pair_sigmas
                .push((sq / (2.0 * pixels.len().max(1) as f64)).sqrt());
        }
        self.means.push(mean);
        self.last = Some(pixels);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An LED ROI of `n` pixels at `level` with noise of about `sigma`.
    fn pixels(level: f32, sigma: f32, seed: u32, n: usize) -> Vec<f32> {
        let mut next = crate::vision::testing::xorshift(seed);
        (0..n)
            .map(|_| level + sigma * ((next() % 2001) as f32 / 1000.0 - 1.0) * 1.73)
            .collect()
    }

    #[test]
    fn a_lit_frame_is_judged_on_the_dark_frames_noise_at_any_scale() {
        // The same LED as an 8-bit camera and as a 12-bit one in 16-bit
        // files (grey levels divided by 257: 16 times smaller).
        for scale in [1.0f32, 4095.0 / 65535.0] {
            let mut dark = DarkLed::default();
            let (level, sigma) = (40.0 * scale, 2.0 * scale);
            let mean = |p: &[f32]| p.iter().map(|&x| f64::from(x)).sum::<f64>() / p.len() as f64;
            for k in 0..6 {
                let p = pixels(level, sigma, 10 + k, 144);
                assert!(!dark.is_lit(mean(&p)), "dark frame {k} at scale {scale}");
                dark.add(mean(&p), p);
            }
            // 10 % brighter is lit; a frame within the noise is not.
            let brighter = f64::from(level) * 1.1;
            assert!(dark.is_lit(brighter), "scale {scale}");
            assert!(
                !dark.is_lit(f64::from(level + 0.5 * sigma)),
                "scale {scale}"
            );
        }
    }

    #[test]
    fn no_frame_is_lit_before_two_dark_frames() {
        let mut dark = DarkLed::default();
        assert!(!dark.is_lit(1e9));
        dark.add(10.0, vec![10.0; 4]);
        assert!(!dark.is_lit(1e9));
        dark.add(10.0, vec![10.0; 4]);
        assert!(dark.is_lit(11.0));
    }
}
