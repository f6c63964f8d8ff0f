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

use crate::recording::format::{Roi, View};
use crate::recording::{Frame, Grey, Samples};

mod smooth;
pub use smooth::{Smoothed, LANES};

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

/// Crop a view's ROI out of a frame, as grey levels on the 8-bit scale.
pub fn crop(frame: &Frame, view: &View) -> Vec<f32> {
    let Roi {
        col: c0,
        row: r0,
        width: w,
        height: h,
    } = view.roi;
    let mut out = Vec::with_capacity((w * h) as usize);
    for r in r0..r0 + h {
        frame.extend_grey((r * frame.width + c0) as usize, w as usize, &mut out);
    }
    out
}

/// How the wire-free frames are combined into the background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundMethod {
    /// Their mean: the least noise.
    #[default]
    Mean,
    /// Each pixel's median over the last [`MEDIAN_FRAMES`] of them: robust
    /// to something passing through a few of them (a bubble, a hand).
    Median,
}

/// The median background keeps at most this many frames (bounded memory).
pub const MEDIAN_FRAMES: usize = 31;

/// A background per view, accumulated frame by frame.
#[derive(Debug, Clone)]
pub struct BackgroundSum {
    method: BackgroundMethod,
    /// Mean only: per view, the sums of each pixel over the frames added.
    sums: Vec<Sums>,
    /// Each view's ROI.
    rois: Vec<Roi>,
    /// Median only: the last frames' crops, per frame per view.
    kept: std::collections::VecDeque<Vec<Vec<f32>>>,
    count: usize,
}

/// One view's sums of its pixels over the frames added.
#[derive(Debug, Clone)]
enum Sums {
    /// Of 8-bit samples, exact (255 times 16 million frames fit): half
    /// the memory of `f64` sums, which every frame is added to in turn and
    /// which were evicted from the cache between frames.
    Eight(Vec<u32>),
    /// Of grey levels (a 16-bit frame has come).
    Grey(Vec<f64>),
}

impl BackgroundSum {
    /// A mean background.
    pub fn new(views: &[ViewSpec]) -> Self {
        Self::with_method(views, BackgroundMethod::Mean)
    }
    /// An empty sum for `views`, combined by `method`.
    pub fn with_method(views: &[ViewSpec], method: BackgroundMethod) -> Self {
        let rois: Vec<Roi> = views.iter().map(|v| v.view.roi).collect();
        Self {
            method,
            sums: rois
                .iter()
                .map(|r| Sums::Eight(vec![0; r.area()]))
                .collect(),
            rois,
            kept: std::collections::VecDeque::new(),
            count: 0,
        }
    }
    /// Add a frame known to hold no wire.
    pub fn add(&mut self, frame: &Frame, views: &[ViewSpec]) {
        match self.method {
            BackgroundMethod::Mean => {
                for (sum, v) in self.sums.iter_mut().zip(views) {
                    sum.add(frame, v.view.roi);
                }
            }
            BackgroundMethod::Median => {
                if self.kept.len() == MEDIAN_FRAMES {
                    self.kept.pop_front();
                }
                self.kept
                    .push_back(views.iter().map(|v| crop(frame, &v.view)).collect());
            }
        }
        self.count += 1;
    }
    /// Frames added so far.
    pub fn count(&self) -> usize {
        self.count
    }
    /// The background, per view, floored at one grey level.
    pub fn background(&self) -> Vec<Background> {
        let means: Vec<Vec<f32>> = match self.method {
            BackgroundMethod::Mean => {
                let n = self.count.max(1) as f64;
                self.sums
                    .iter()
                    .map(|s| match s {
                        Sums::Eight(s) => s.iter().map(|&v| (f64::from(v) / n) as f32).collect(),
                        Sums::Grey(s) => s.iter().map(|v| (v / n) as f32).collect(),
                    })
                    .collect()
            }
            BackgroundMethod::Median => (0..self.rois.len())
                .map(|view| {
                    let mut column = Vec::with_capacity(self.kept.len());
                    (0..self.rois[view].area())
                        .map(|i| {
                            column.clear();
                            column.extend(self.kept.iter().map(|f| f[view][i]));
                            if column.is_empty() {
                                return 0.0;
                            }
                            let mid = column.len() / 2;
                            *column.select_nth_unstable_by(mid, f32::total_cmp).1
                        })
                        .collect()
                })
                .collect(),
        };
        means
            .into_iter()
            .zip(&self.rois)
            .map(|(m, roi)| {
                let grey: Vec<f32> = m.into_iter().map(|v| v.max(1.0)).collect();
                let inverse: Vec<f32> = grey.iter().map(|g| 1.0 / g).collect();
                let (w, h) = (roi.width as usize, roi.height as usize);
                let mut gain_inverse = Vec::new();
                gain_sample(w, h, |r, c| gain_inverse.push(inverse[r * w + c]));
                Background {
                    grey,
                    inverse,
                    gain_inverse,
                }
            })
            .collect()
    }
}

impl Sums {
    /// Add the ROI `roi` of `frame`.
    fn add(&mut self, frame: &Frame, roi: Roi) {
        fn rows<T: Grey, S>(
            samples: &[T],
            width: u32,
            roi: Roi,
            sums: &mut [S],
            add: impl Fn(&mut S, T),
        ) {
            let w = roi.width as usize;
            for (r, sums) in (roi.row..).zip(sums.chunks_exact_mut(w.max(1))) {
                let start = (r * width + roi.col) as usize;
                for (s, &p) in sums.iter_mut().zip(&samples[start..start + w]) {
                    add(s, p);
                }
            }
        }
        let width = frame.width;
        match &frame.samples {
            Samples::Eight(p) => match self {
                Sums::Eight(sums) => rows(p, width, roi, sums, |s, p| *s += u32::from(p)),
                Sums::Grey(sums) => rows(p, width, roi, sums, |s, p| *s += f64::from(p.grey())),
            },
            Samples::Sixteen(p) => {
                if let Sums::Eight(sums) = self {
                    *self = Sums::Grey(sums.iter().map(|&v| f64::from(v)).collect());
                }
                if let Sums::Grey(sums) = self {
                    rows(p, width, roi, sums, |s, p| *s += f64::from(p.grey()));
                }
            }
        }
    }
}

/// One view's background: the mean (or median) of its wire-free frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    /// Per pixel of the ROI, row-major (grey levels, at least 1).
    pub grey: Vec<f32>,
    /// Its reciprocal (1 / grey level): every frame is divided by the
    /// background, and a multiply costs a fraction of a divide.
    pub inverse: Vec<f32>,
    /// The reciprocal at the pixels of [`gain_sample`], in its order: the
    /// frame's gain is measured there before anything else of the view is
    /// read, and gathering these from `inverse` read a third of its
    /// memory.
    pub gain_inverse: Vec<f32>,
}

/// One view's trace in one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ViewTrace {
    /// `[col, row]` of the centreline in each traced row (px, full frame),
    /// from the nozzle down, smoothed along the wire by the local quadratic
    /// fit; rows the wire crosses twice are left out.
    pub points: Vec<[f64; 2]>,
    /// The same before the smoothing along the wire: each row on its own,
    /// so its errors are independent from row to row (what the mode fit's
    /// choice of the number of modes assumes).
    pub raw_points: Vec<[f64; 2]>,
    /// `[col, row]` of the tip (px), when found.
    pub tip_px: Option<[f64; 2]>,
    /// Some row is crossed twice by the wire.
    pub overhang: bool,
    /// Some row crosses the wire too obliquely to trace (wider than `max_run_px`).
    pub flat: bool,
    /// The wire touches the ROI's left or right border.
    pub leaves_roi: bool,
    /// Nothing connected to the nozzle is dark enough to be wire.
    pub no_wire: bool,
    /// The frame is flat (all white or all black): nothing can be traced.
    pub unusable: bool,
}

/// The upper median of `values` in `f32::total_cmp`'s order (0 when
/// empty), selected on that order's integer keys: the same element, and
/// integers compare several times faster (the medians were a tenth of the
/// tracer's time).
fn median_f32(values: &[f32]) -> f32 {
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
    if wu == 0 || hu == 0 || view_is_flat(samples, width, view.roi) {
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
    trace.tip_px = tip(&mut smooth, &peaks, last_row).map(offset);
    trace.raw_points = trace.points.clone();
    if settings.fit_half_rows > 0 {
        trace.points = local_quadratic(&trace.points, settings.fit_half_rows);
    }
    // Rows past the tip hold only its blur.
    if let Some([_, tip_row]) = trace.tip_px {
        trace.points.retain(|p| p[1] <= tip_row);
        trace.raw_points.retain(|p| p[1] <= tip_row);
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

/// A frame or a view whose grey levels span less than this is flat (all
/// white or all black: a dropped or saturated frame), grey levels.
pub const FLAT_SPAN: f32 = 2.0;

/// Whether a view's grey levels span less than [`FLAT_SPAN`]. A usable
/// view shows it within its first rows, where the scan stops.
fn view_is_flat<T: Grey>(samples: &[T], width: usize, roi: Roi) -> bool {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for r in 0..roi.height as usize {
        let start = (roi.row as usize + r) * width + roi.col as usize;
        for &p in &samples[start..start + roi.width as usize] {
            let p = p.grey();
            lo = if p < lo { p } else { lo };
            hi = if p > hi { p } else { hi };
        }
        if hi - lo >= FLAT_SPAN {
            break;
        }
    }
    hi - lo < FLAT_SPAN
}

/// A frame whose light is below this fraction of its background's is too
/// dark to trace.
const MIN_GAIN: f32 = 0.05;

/// The columns between two of [`gain_sample`]'s pixels in a row.
const GAIN_COL_STEP: usize = 6;

/// The rows of a `w x h` view that [`gain_sample`] takes pixels from, each
/// with its first column (inside the view): every 3rd row, the first
/// column shifted from row to row.
fn gain_rows(w: usize, h: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..h)
        .step_by(3)
        .map(|r| (r, (r / 3) % GAIN_COL_STEP))
        .filter(move |&(_, first)| first < w)
}

/// The pixels `(row, col)` of a `w x h` view the frame's gain is measured
/// on: every 6th pixel of every 3rd row, the columns shifted from row to
/// row.
#[inline(always)]
fn gain_sample(w: usize, h: usize, mut pixel: impl FnMut(usize, usize)) {
    for (r, first) in gain_rows(w, h) {
        for c in (first..w).step_by(GAIN_COL_STEP) {
            pixel(r, c);
        }
    }
}

/// The inverse of the frame's overall gain against its background
/// (flicker): the median ratio to it of the pixels of [`gain_sample`].
/// `None` when the frame is too dark ([`MIN_GAIN`]).
fn inverse_gain<T: Grey>(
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

/// The darkness a wire pixel exceeds: the median darkness plus
/// `threshold_sigma` robust noise sigmas (1.4826 median absolute
/// deviations), measured on every other pixel of bands of rows spread over
/// the view below row `first` (the wire covers a few % of the view, and the
/// smoothing of other rows is then left to where the wire is).
fn darkness_threshold(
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

/// Row by row from `first`, the wire's runs: a row with two runs of wire
/// (not counting a gap of one pixel) flags an overhang, one wider than
/// `max_run_px` a flat wire, one at the view's side a wire leaving it;
/// otherwise its darkest pixel, refined to sub-pixel. Returns the trace
/// with its points in view coordinates (px), the peaks `(row, darkness,
/// col)` and the last row with wire.
fn trace_rows(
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
            trace.flat = true;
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

/// A maximal run of wire pixels in one row: `(row, first col, last col)`.
type Run = (usize, usize, usize);

/// Which pixels of a [`Smoothed`] are above a threshold, one bit per pixel
/// (a piece's `LANES` pixels in one word, computed when first asked), and
/// which of them the flood fill has reached.
struct AboveMask<'s, F> {
    values: &'s mut Smoothed<F>,
    threshold: f32,
    w: usize,
    pieces: usize,
    /// Per piece (row-major): its bits, or [`NO_BITS`] when not computed.
    bits: Vec<u64>,
    /// Per piece: the pixels already in the wire.
    reached: Vec<u32>,
}

/// Marks a piece's bits not computed yet (a real mask fits in 32 bits).
const NO_BITS: u64 = u64::MAX;

// A piece's pixels are the bits of one u32.
const _: () = assert!(LANES == 32);

impl<'s, F: smooth::Rows> AboveMask<'s, F> {
    fn new(values: &'s mut Smoothed<F>, threshold: f32) -> Self {
        let ((w, h), pieces) = (values.size(), values.pieces());
        Self {
            values,
            threshold,
            w,
            pieces,
            bits: vec![NO_BITS; pieces * h],
            reached: vec![0; pieces * h],
        }
    }

    /// The above-threshold bits of piece `p` of row `r` (bit `l` is column
    /// `LANES * p + l`; none past the width).
    #[inline]
    fn piece(&mut self, r: usize, p: usize) -> u32 {
        let slot = r * self.pieces + p;
        if self.bits[slot] == NO_BITS {
            let values = self.values.piece(r, p);
            let mut m = 0u32;
            for (l, &v) in values.iter().enumerate() {
                m |= u32::from(v > self.threshold) << l;
            }
            let valid = (self.w - p * LANES).min(LANES);
            if valid < LANES {
                m &= (1u32 << valid) - 1;
            }
            self.bits[slot] = u64::from(m);
        }
        self.bits[slot] as u32
    }

    /// The maximal run of above-threshold pixels of row `r` through column
    /// `c` (which is above it).
    fn run_through(&mut self, r: usize, c: usize) -> (usize, usize) {
        // Down from c: the ones at and below c's bit, piece by piece.
        let mut a = c;
        loop {
            let (p, l) = (a / LANES, a % LANES);
            // (The shift fills with zeros, counted as ones: hence the cap.)
            let ones = ((!self.piece(r, p) << (LANES - 1 - l)).leading_zeros() as usize).min(l + 1);
            a -= ones - 1;
            if ones <= l || p == 0 {
                break;
            }
            // The run reaches the piece's first pixel: is the one before it above?
            if self.piece(r, p - 1) >> (LANES - 1) & 1 == 0 {
                break;
            }
            a -= 1;
        }
        let mut b = c;
        loop {
            let (p, l) = (b / LANES, b % LANES);
            let ones = ((!self.piece(r, p) >> l).trailing_zeros() as usize).min(LANES - l);
            b += ones - 1;
            if l + ones < LANES || p + 1 == self.pieces {
                break;
            }
            if self.piece(r, p + 1) & 1 == 0 {
                break;
            }
            b += 1;
        }
        (a, b)
    }

    /// Mark columns `a..=b` of row `r` reached.
    fn reach(&mut self, r: usize, a: usize, b: usize) {
        for p in a / LANES..=b / LANES {
            self.reached[r * self.pieces + p] |= piece_span(p, a, b);
        }
    }

    /// The first column of `from..=to` in row `r` above the threshold and
    /// not reached yet.
    fn first_new(&mut self, r: usize, from: usize, to: usize) -> Option<usize> {
        for p in from / LANES..=to / LANES {
            let span = piece_span(p, from, to);
            let new = self.piece(r, p) & !self.reached[r * self.pieces + p] & span;
            if new != 0 {
                return Some(p * LANES + new.trailing_zeros() as usize);
            }
        }
        None
    }
}

/// The bits of piece `p` that are columns `a..=b` (which overlap it).
fn piece_span(p: usize, a: usize, b: usize) -> u32 {
    let lo = a.max(p * LANES) - p * LANES;
    let hi = b.min(p * LANES + LANES - 1) - p * LANES;
    (u32::MAX >> (LANES - 1 - (hi - lo))) << lo
}

/// The pixels above `threshold` 8-connected to `seeds` (indices into the
/// row-major image), as maximal runs of each row, sorted by row and column.
/// The fill moves by runs: a run reaches, in the rows above and below it,
/// every run that overlaps it or touches its corners. Only the wire and its
/// border are looked at, where labelling every component of the view would
/// look at every pixel; and a piece's comparisons with the threshold are
/// made at once, into a word of bits, where a pixel-by-pixel fill spent a
/// third of the tracer's time on its eight neighbours' branches.
fn flood_fill(
    values: &mut Smoothed<impl smooth::Rows>,
    threshold: f32,
    seeds: &[usize],
) -> Vec<Run> {
    let (w, h) = values.size();
    let mut mask = AboveMask::new(values, threshold);
    let mut stack: Vec<Run> = Vec::with_capacity(64);
    let mut runs: Vec<Run> = Vec::with_capacity(2 * h);
    for &s in seeds {
        let (r, c) = (s / w, s % w);
        if mask.first_new(r, c, c).is_some() {
            let (a, b) = mask.run_through(r, c);
            mask.reach(r, a, b);
            stack.push((r, a, b));
        }
    }
    while let Some((r, a, b)) = stack.pop() {
        runs.push((r, a, b));
        let (lo, hi) = (a.saturating_sub(1), (b + 1).min(w - 1));
        for rr in [r.wrapping_sub(1), r + 1] {
            if rr >= h {
                continue;
            }
            let mut from = lo;
            while from <= hi {
                let Some(c) = mask.first_new(rr, from, hi) else {
                    break;
                };
                let (ra, rb) = mask.run_through(rr, c);
                mask.reach(rr, ra, rb);
                stack.push((rr, ra, rb));
                from = rb + 2;
            }
        }
    }
    // By row (a counting sort over the rows the runs span: few and
    // known), then by column within each row (most rows hold one run).
    let Some(top) = runs.iter().map(|run| run.0).min() else {
        return runs;
    };
    let rows = runs.iter().map(|run| run.0).max().unwrap_or(top) - top + 1;
    let mut starts = vec![0usize; rows + 1];
    for run in &runs {
        starts[run.0 - top + 1] += 1;
    }
    for r in 0..rows {
        starts[r + 1] += starts[r];
    }
    let mut sorted = vec![(0, 0, 0); runs.len()];
    let mut next = starts.clone();
    for run in runs {
        sorted[next[run.0 - top]] = run;
        next[run.0 - top] += 1;
    }
    for r in 0..rows {
        if starts[r + 1] - starts[r] > 1 {
            sorted[starts[r]..starts[r + 1]].sort_unstable();
        }
    }
    sorted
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

/// The darkness's noise comes from bands of this many rows...
const NOISE_BAND_ROWS: usize = 4;
/// ...one every this many rows.
const NOISE_BAND_EVERY: usize = 48;

/// Offset (px) of the refined extremum from pixel `i` of `row`.
fn refine(row: &[f32], i: usize, method: Subpixel) -> f64 {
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

/// The tip: where the darkness along the wire's last rows falls to half
/// its level upstream (a blurred line ends at its half level). The level
/// is taken far enough up the wire to be clear of the blur of a tip that
/// ran along its own axis during the exposure.
fn tip(
    smooth: &mut Smoothed<impl smooth::Rows>,
    peaks: &[(usize, f32, f64)],
    last_row: usize,
) -> Option<[f64; 2]> {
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
                return Some([c_last, crossing]);
            }
        }
    }
    let (above, below) = (f64::from(value(r)), f64::from(value(r + 1)));
    let frac = if above > below {
        ((above - f64::from(half)) / (above - below)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Some([c_last, r as f64 + frac])
}

/// The tip's level comes from the rows this far (from..to) above the last.
const TIP_LEVEL_FROM: usize = 40;
const TIP_LEVEL_TO: usize = 16;

/// A normalised Gaussian kernel of standard deviation `sigma` (px), to 3 sigma.
fn gaussian_kernel(sigma: f32) -> Vec<f32> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Marsaglia's xorshift32 from `seed`: test data, the same on every machine.
    fn xorshift(seed: u32) -> impl FnMut() -> u32 {
        let mut x = seed;
        move || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        }
    }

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

    #[test]
    fn median_background_ignores_what_passes_through_a_few_frames() {
        let view = View {
            name: "front".into(),
            roi: [0, 0, 4, 3].into(),
            nozzle_px: [2.0, 0.0],
            mm_per_px: 1.0,
            mirrored: false,
        };
        let specs = [ViewSpec::new(&view, [100, 100, 2, 2].into())];
        let frame = |level: u8, blob: bool| {
            Frame::eight(
                4,
                3,
                (0..12)
                    .map(|i| if blob && i == 5 { 20 } else { level + i })
                    .collect(),
            )
        };
        let (mut mean, mut median) = (
            BackgroundSum::new(&specs),
            BackgroundSum::with_method(&specs, BackgroundMethod::Median),
        );
        // Five frames at 100 + i grey levels; a dark blob on pixel 5 in one.
        for blob in [false, false, true, false, false] {
            mean.add(&frame(100, blob), &specs);
            median.add(&frame(100, blob), &specs);
        }
        let (mean, median) = (&mean.background()[0], &median.background()[0]);
        assert_eq!(median.grey[5], 105.0);
        assert_eq!(median.grey[0], 100.0);
        assert!((mean.grey[5] - (4.0 * 105.0 + 20.0) / 5.0).abs() < 1e-4);
        assert!((median.inverse[5] - 1.0 / 105.0).abs() < 1e-9);
    }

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

    #[test]
    fn flood_fill_keeps_only_what_touches_the_seeds() {
        // Two blobs; the seed is in the first.
        let (w, h) = (8usize, 5usize);
        let mut v = vec![0.0f32; w * h];
        for i in [9, 10, 17, 18, 26, 14, 15, 23] {
            v[i] = 1.0;
        }
        // Unsmoothed (one-tap kernels): the values as they are.
        let mut values = smooth::from_image(&v, w, h, &[1.0], &[1.0]);
        let runs = flood_fill(&mut values, 0.5, &[9]);
        assert_eq!(runs, vec![(1, 1, 2), (2, 1, 2), (3, 2, 2)]);
    }

    /// The pixel-by-pixel 8-connected fill the run fill replaced: the
    /// pixels it reaches, per row.
    fn pixel_fill(v: &[f32], w: usize, h: usize, t: f32, seeds: &[usize]) -> Vec<Vec<bool>> {
        let mut inside = vec![vec![false; w]; h];
        let mut stack: Vec<(usize, usize)> = seeds.iter().map(|&s| (s / w, s % w)).collect();
        while let Some((r, c)) = stack.pop() {
            if inside[r][c] || v[r * w + c] <= t {
                continue;
            }
            inside[r][c] = true;
            for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                    stack.push((rr, cc));
                }
            }
        }
        inside
    }

    #[test]
    fn the_run_fill_reaches_the_pixels_an_eight_connected_fill_does() {
        // Random fields over several pieces' widths (runs across pieces'
        // borders, a last piece cut short), thresholds leaving from sparse
        // specks to one big component, seeds anywhere.
        let mut next = xorshift(0x9e37_79b9);
        for (w, h) in [
            (8usize, 5usize),
            (LANES, 9),
            (LANES + 1, 7),
            (3 * LANES - 5, 20),
            (70, 40),
        ] {
            for t in [0.3f32, 0.5, 0.7] {
                let v: Vec<f32> = (0..w * h)
                    .map(|_| (next() % 1000) as f32 / 1000.0)
                    .collect();
                let seeds: Vec<usize> = (0..4)
                    .map(|_| next() as usize % (w * h))
                    .filter(|&s| v[s] > t)
                    .collect();
                let truth = pixel_fill(&v, w, h, t, &seeds);
                let mut values = smooth::from_image(&v, w, h, &[1.0], &[1.0]);
                let runs = flood_fill(&mut values, t, &seeds);
                let mut ours = vec![vec![false; w]; h];
                for &(r, a, b) in &runs {
                    for (c, pixel) in ours[r].iter_mut().enumerate().take(b + 1).skip(a) {
                        assert!(!*pixel, "{w}x{h}: pixel ({r}, {c}) in two runs");
                        *pixel = true;
                    }
                    // Maximal: the pixels either side are below.
                    assert!(a == 0 || v[r * w + a - 1] <= t);
                    assert!(b == w - 1 || v[r * w + b + 1] <= t);
                }
                assert_eq!(ours, truth, "{w}x{h} at {t}");
                let mut sorted = runs.clone();
                sorted.sort_unstable();
                assert_eq!(runs, sorted);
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
