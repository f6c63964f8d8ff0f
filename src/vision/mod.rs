//! The wire's centreline in one view of one frame.
//!
//! The tank is backlit and the wire dark, and everything else that is dark
//! (nozzle, tank edge, dust) stays put while the wire moves. So each view is
//! divided by its background, the mean of the frames before the LED
//! switches on (the wire is not out yet): what is left is the fraction of
//! light the wire stops, with the uneven lighting and the static clutter
//! gone. That darkness is smoothed lightly (a Gaussian of about a pixel,
//! along and across the wire alike), thresholded at a multiple of its own
//! noise, and only the pixels connected to the nozzle's outlet are the wire.
//! Each row of the wire then gives its lateral position: the darkest pixel,
//! refined to sub-pixel precision by a fit through it and its neighbours. A
//! row crossed twice by the wire (an overhang) is flagged, not traced.

mod background;
mod centreline;
mod fill;
mod gain;
mod smooth;
mod threshold;
mod tip;

pub use background::{crop, Background, BackgroundMethod, BackgroundSum, MEDIAN_FRAMES};
pub use centreline::local_quadratic;
pub use smooth::{Smoothed, LANES};

use centreline::trace_rows;
use fill::flood_fill;
use gain::inverse_gain;
use threshold::darkness_threshold;

use crate::recording::format::{Roi, View};
use crate::recording::frames::roi_is_blank;
use crate::recording::{Frame, Grey, Samples};

/// How the row's darkest pixel is refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Subpixel {
    /// The darkest pixel itself.
    Pixel,
    /// The vertex of the parabola through it and its two neighbours.
    Parabola,
    /// The same on the logarithm: exact for a Gaussian profile.
    Gaussian,
}

/// Settings of the tracer.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TraceSettings {
    /// Gaussian smoothing across rows, i.e. along a hanging wire (px); 0 for none.
    pub smoothing_px: f32,
    /// Gaussian smoothing along rows, i.e. across a hanging wire (px); 0 for none.
    pub smoothing_across_px: f32,
    /// Threshold over the darkness's noise (standard deviations).
    pub threshold_sigma: f32,
    /// How the darkest pixel of a row is refined to sub-pixel.
    pub subpixel: Subpixel,
    /// Half-width (rows) of the local quadratic fit of column against row
    /// that smooths the per-row positions along the wire; 0 for none. It
    /// shrinks where the wire is steep (col changing fast with row).
    pub fit_half_rows: usize,
    /// A row whose wire is wider than this (px) crosses the wire too
    /// obliquely for a row-wise position: it is left out and flagged.
    pub max_run_px: usize,
}

impl Default for TraceSettings {
    fn default() -> Self {
        Self {
            smoothing_px: 1.0,
            smoothing_across_px: 1.0,
            threshold_sigma: 4.0,
            subpixel: Subpixel::Gaussian,
            fit_half_rows: 12,
            max_run_px: 12,
        }
    }
}

/// A view's geometry in the frame and what to ignore in it.
#[derive(Debug, Clone)]
pub struct ViewSpec {
    /// The view's geometry.
    pub view: View,
    /// Per row of the ROI, the columns (of the ROI) to ignore: the LED's
    /// and, at or above the nozzle's outlet, all (one span a row, as
    /// spans: a mask of every pixel was as much memory to read as the
    /// frame's samples).
    pub ignore: Vec<std::ops::Range<usize>>,
}

impl ViewSpec {
    /// The view, ignoring the LED's ROI where it overlaps and every row at
    /// or above the nozzle's outlet.
    pub fn new(view: &View, led_roi: Roi) -> Self {
        let Roi {
            col: c0,
            row: r0,
            width: w,
            height: h,
        } = view.roi;
        let Roi {
            col: lc,
            row: lr,
            width: lw,
            height: lh,
        } = led_roi;
        let first = first_row(view);
        let ignore = (r0..r0 + h)
            .map(|fr| {
                if i64::from(fr) < first {
                    return 0..w as usize;
                }
                // The LED's ROI and two pixels around it.
                if fr + 2 >= lr && fr < lr + lh + 2 {
                    let (a, b) = ((lc.saturating_sub(2)).max(c0), (lc + lw + 2).min(c0 + w));
                    if a < b {
                        return (a - c0) as usize..(b - c0) as usize;
                    }
                }
                0..0
            })
            .collect();
        Self {
            view: view.clone(),
            ignore,
        }
    }
}

/// The first pixel row strictly below the nozzle's outlet.
pub fn first_row(view: &View) -> i64 {
    view.nozzle_px[1].floor() as i64 + 1
}

/// One view's trace in one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ViewTrace {
    /// `[col, row]` of the centreline in each traced row (px, full frame),
    /// from the nozzle down to the tip's fall (`fall_row`), smoothed along
    /// the wire by the local quadratic fit; rows the wire crosses twice are
    /// left out.
    pub points: Vec<[f64; 2]>,
    /// The same before the smoothing along the wire: each row on its own,
    /// so its errors are independent from row to row (what the mode fit's
    /// choice of the number of modes assumes).
    pub raw_points: Vec<[f64; 2]>,
    /// `[col, row]` of the tip (px), when found.
    pub tip_px: Option<[f64; 2]>,
    /// The row (px, full frame) where the darkness starts to fall toward
    /// the tip, when found: the rows from there on saw the wire for part of
    /// the exposure only, and their darkest pixel leans toward the wire
    /// upstream (a curved tip looks straighter), so the mode fit stops
    /// before them.
    pub fall_row: Option<f64>,
    /// Some row is crossed twice by the wire.
    pub overhang: bool,
    /// Some row crosses the wire too obliquely to trace (wider than `max_run_px`).
    pub too_oblique: bool,
    /// The wire touches the ROI's left or right border.
    pub leaves_roi: bool,
    /// Nothing connected to the nozzle is dark enough to be wire.
    pub no_wire: bool,
    /// The frame is flat (all white or all black): nothing can be traced.
    pub unusable: bool,
}

/// Trace the wire in one view.
pub fn trace_view(
    frame: &Frame,
    background: &Background,
    spec: &ViewSpec,
    settings: &TraceSettings,
) -> ViewTrace {
    // Compiled once per sample depth: the loops over the frame's samples
    // read them as they are.
    match &frame.samples {
        Samples::Eight(s) => trace_samples(s, frame.width, background, spec, settings),
        Samples::Sixteen(s) => trace_samples(s, frame.width, background, spec, settings),
    }
}

/// [`trace_view`] on a frame's samples, `width` (px) a row.
fn trace_samples<T: Grey>(
    samples: &[T],
    width: u32,
    background: &Background,
    spec: &ViewSpec,
    settings: &TraceSettings,
) -> ViewTrace {
    let view = &spec.view;
    let (c0, r0) = (view.roi.col, view.roi.row);
    let (wu, hu) = (view.roi.width as usize, view.roi.height as usize);
    let width = width as usize;
    let unusable = ViewTrace {
        unusable: true,
        ..Default::default()
    };
    if wu == 0 || hu == 0 || roi_is_blank(samples, width, view.roi) {
        return unusable;
    }
    let Some(inv_gain) = inverse_gain(samples, width, background, view.roi) else {
        return unusable;
    };
    let across = gaussian_kernel(settings.smoothing_across_px);
    let along = gaussian_kernel(settings.smoothing_px);
    let darkness = Darkness {
        pixels: &samples[r0 as usize * width + c0 as usize..],
        width,
        wu,
        inverse: &background.inverse,
        ignore: &spec.ignore,
        inv_gain,
    };
    let mut smooth = Smoothed::new(wu, hu, &across, &along, darkness);
    let first = (first_row(view) - i64::from(r0)).max(0) as usize;
    let threshold = darkness_threshold(&mut smooth, spec, first, settings.threshold_sigma);

    // The wire is what is connected to the outlet: the dark pixels of the
    // first rows below the nozzle, within a few pixels of its column, and
    // every dark pixel 8-connected to them.
    let nozzle_col = view.nozzle_px[0] - f64::from(c0);
    let seeds: Vec<usize> = (first..(first + 4).min(hu))
        .flat_map(|r| (0..wu).map(move |c| (r, c)))
        .filter(|&(_, c)| (c as f64 - nozzle_col).abs() <= 4.0)
        .filter(|&(r, c)| smooth.get(r, c) > threshold)
        .map(|(r, c)| r * wu + c)
        .collect();
    if seeds.is_empty() {
        return ViewTrace {
            no_wire: true,
            ..Default::default()
        };
    }
    let wire = flood_fill(&mut smooth, threshold, &seeds);
    let (mut trace, peaks, last_row) = trace_rows(&mut smooth, &wire, first, settings);
    let offset = |[c, r]: [f64; 2]| [c + f64::from(c0), r + f64::from(r0)];
    trace.points = trace.points.into_iter().map(offset).collect();
    let found = tip::tip(&mut smooth, &peaks, last_row, settings.fit_half_rows);
    trace.tip_px = found.map(|(px, _)| offset(px));
    trace.raw_points = trace.points.clone();
    // Rows past the tip hold only its blur. The rows from the fall on saw
    // the wire for part of the exposure only: their darkest pixel leans
    // toward the wire upstream (sideways on a slanted wire), so the
    // centreline stops before them and goes on straight to the tip, which
    // lies on its continuation.
    if let Some(([_, tip_row], fall_row)) = found {
        let tip_row = tip_row + f64::from(r0);
        let fall = (fall_row + f64::from(r0)).min(tip_row);
        trace.raw_points.retain(|p| p[1] <= tip_row);
        trace.points.retain(|p| p[1] < fall);
        trace.fall_row = Some(fall);
    }
    if settings.fit_half_rows > 0 {
        trace.points = local_quadratic(&trace.points, settings.fit_half_rows);
    }
    trace
}

/// A view's darkness, the fraction of its background's light a pixel
/// stops (0 where ignored), row by row.
struct Darkness<'a, T> {
    /// The frame's samples from the view's first.
    pixels: &'a [T],
    /// The frame's width (px).
    width: usize,
    /// The view's width (px).
    wu: usize,
    /// The background's reciprocal, per pixel of the view.
    inverse: &'a [f32],
    /// The columns to ignore, per row of the view.
    ignore: &'a [std::ops::Range<usize>],
    /// The frame's gain against its background, inverted.
    inv_gain: f32,
}

impl<T: Grey> smooth::Rows for Darkness<'_, T> {
    #[inline(always)]
    fn fill(&mut self, r: usize, c: usize, out: &mut [f32]) {
        let n = out.len();
        let row = &self.pixels[r * self.width + c..][..n];
        let inverse = &self.inverse[r * self.wu + c..][..n];
        for ((d, &p), &inv) in out.iter_mut().zip(row).zip(inverse) {
            *d = 1.0 - p.grey() * inv * self.inv_gain;
        }
        let ignore = &self.ignore[r];
        let (a, b) = (ignore.start.max(c), ignore.end.min(c + n));
        if a < b {
            out[a - c..b - c].fill(0.0);
        }
    }
}

/// Correlate a row-major `w x h` image with `across` along its rows and
/// `along` down its columns (odd, centred kernels), borders clamped: the
/// whole of a [`Smoothed`].
pub fn separable_filter(
    image: &[f32],
    w: usize,
    h: usize,
    across: &[f32],
    along: &[f32],
) -> Vec<f32> {
    smooth::from_image(image, w, h, across, along).into_image()
}

/// A normalised Gaussian kernel of standard deviation `sigma` (px), to 3 sigma.
pub(crate) fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let radius = (3.0 * sigma).ceil() as i32;
    let k: Vec<f32> = (-radius..=radius)
        .map(|i| (-(i as f32).powi(2) / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f32 = k.iter().sum();
    k.iter().map(|v| v / sum).collect()
}

/// Test data shared by the tracer's files.
#[cfg(test)]
pub(crate) mod testing {
    /// Marsaglia's xorshift32 from `seed`: test data, the same on every machine.
    pub fn xorshift(seed: u32) -> impl FnMut() -> u32 {
        let mut x = seed;
        move || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::testing::xorshift;

    #[test]
    fn the_ignored_spans_are_the_led_and_the_rows_down_to_the_outlet() {
        // Against the rule pixel by pixel, on random geometries: ignored
        // are the LED's ROI with two pixels around it, and every row above
        // the first one below the nozzle's outlet.
        let mut next = xorshift(11);
        let mut n = |m: u32| next() % m;
        let (mut led_seen, mut top_seen) = (0, 0);
        for _ in 0..300 {
            let roi: Roi = [n(50), n(50), 1 + n(40), 1 + n(40)].into();
            let led: Roi = [n(100), n(100), 1 + n(15), 1 + n(15)].into();
            let view = View {
                name: "front".into(),
                roi,
                nozzle_px: [f64::from(roi.col) + 3.0, f64::from(roi.row + n(10)) - 2.7],
                mm_per_px: 1.0,
                mirrored: false,
            };
            let spec = ViewSpec::new(&view, led);
            let first = first_row(&view);
            for r in 0..roi.height {
                for c in 0..roi.width {
                    let (fc, fr) = (roi.col + c, roi.row + r);
                    let in_led = fc + 2 >= led.col
                        && fc < led.col + led.width + 2
                        && fr + 2 >= led.row
                        && fr < led.row + led.height + 2;
                    let above = i64::from(fr) < first;
                    led_seen += usize::from(in_led && !above);
                    top_seen += usize::from(above);
                    assert_eq!(
                        spec.ignore[r as usize].contains(&(c as usize)),
                        in_led || above,
                        "{roi:?} {led:?} row {r} col {c}"
                    );
                }
            }
        }
        // Both rules were met, many times.
        assert!(led_seen > 1000 && top_seen > 1000, "{led_seen} {top_seen}");
    }

    #[test]
    fn lazy_smoothing_does_not_depend_on_what_was_asked_first() {
        let (w, h) = (96usize, 50usize);
        let img: Vec<f32> = (0..w * h).map(|i| ((i * 53) % 17) as f32 * 0.3).collect();
        let k = gaussian_kernel(1.0);
        let whole = separable_filter(&img, w, h, &k, &k);
        // Pixels asked for one by one, in a scattered order.
        let mut lazy = smooth::from_image(&img, w, h, &k, &k);
        for i in 0..w * h {
            let j = (i * 7919) % (w * h);
            let v = lazy.get(j / w, j % w);
            assert_eq!(v.to_bits(), whole[j].to_bits(), "pixel {j}");
        }
    }

    #[test]
    fn separable_filter_matches_imageproc() {
        // Images wider and narrower than the kernels and than the blocks
        // of outputs computed together (exactly a block, a block and a
        // remainder, several), odd and even tap counts.
        for (w, h, sa, sb) in [
            (96usize, 40usize, 1.0, 1.0),
            (2 * 3 + LANES, 9, 1.0, 1.0),
            (LANES, 12, 0.0, 1.0),
            (71, 33, 1.0, 0.7),
            (23, 17, 1.0, 0.7),
            (5, 40, 1.0, 1.0),
            (40, 4, 0.5, 1.0),
            (3, 3, 1.0, 1.0),
            (9, 8, 0.0, 1.0),
        ] {
            let img: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 11) as f32 * 0.1).collect();
            let (a, b) = (gaussian_kernel(sa), gaussian_kernel(sb));
            let ours = separable_filter(&img, w, h, &a, &b);
            let buf =
                image::ImageBuffer::<image::Luma<f32>, Vec<f32>>::from_raw(w as u32, h as u32, img)
                    .unwrap();
            let theirs = imageproc::filter::separable_filter(&buf, &a, &b).into_raw();
            assert_eq!(ours.len(), theirs.len());
            for (x, y) in ours.iter().zip(&theirs) {
                assert!((x - y).abs() < 1e-5, "{w}x{h}: {x} vs {y}");
            }
        }
    }
}
