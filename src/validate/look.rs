//! How a campaign's camera sees, measured on its own frames, in the terms
//! the synthetic renderer takes ([`crate::synth::render`]): the light at a
//! view's centre and its slopes, the sensor's noise and bits, the
//! frame-to-frame flicker, the optics' blur, the wire's shadow, the lit
//! LED and the level outside the views.
//!
//! Light is on the 8-bit scale of the sensor's full range: an 8-bit frame's
//! grey levels, or a 16-bit frame's counts times 255 / (2^bits - 1) for a
//! sensor of `bits` significant bits (the renderer's inverse), so that a
//! twin written at those bits holds the same counts.

use nalgebra::{DMatrix, DVector};

use crate::stats::median;

use crate::measure::{FrameMeasurement, RunMeasurement};
use crate::physics::RunResult;
use crate::recording::format::{Roi, Setup};
use crate::recording::{self, Dataset, Frame, RunFiles, Samples};

/// Frames before the LED's switch-on averaged into the background.
const BACKGROUND_FRAMES: usize = 8;
/// Columns either side of the traced centreline summed for the wire's
/// shadow (px): the blur's reach, 4 sigmas of up to 1.5 px.
const SHADOW_HALF_WIDTH: i64 = 6;
/// Columns beyond those, either side, whose mean is the row's own level.
const BASELINE_PX: i64 = 2;
/// Residuals beyond this many robust sigmas left out of the illumination's
/// fit (the nozzle, dust, the tank's edge).
const ILLUMINATION_REJECT_SIGMAS: f64 = 3.0;

/// What the camera shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// The file's bits per sample: 8 or 16.
    pub bit_depth: u32,
    /// The sensor's significant bits (8 for 8-bit files; 8 to 16 in
    /// 16-bit ones, from the largest count seen).
    pub sensor_bits: u32,
    /// The background's light at a view's centre (8-bit scale), the mean
    /// over the views.
    pub brightness: f64,
    /// The illumination's slopes across and down a view, the smallest and
    /// largest magnitude over the views (fraction of the centre's light
    /// per view width or height).
    pub slopes: [f64; 2],
    /// The sensor's noise (8-bit scale), the smallest and largest over the
    /// runs.
    pub noise_sigma: [f64; 2],
    /// Frame-to-frame flicker of the light (relative standard deviation);
    /// `None` with fewer than 3 dark frames.
    pub flicker: Option<f64>,
    /// The optics' blur (px) per view, as setup.toml lists them; `None`
    /// when no traced frame could be read.
    pub blur_sigma_px: Option<Vec<f64>>,
    /// The wire's shadow: its darkening summed across it (px of full
    /// darkness), per view, as the renderer's line of weight d sees it.
    pub shadow_px: Option<Vec<f64>>,
    /// The light the lit LED adds at its brightest (8-bit scale).
    pub led_peak: Option<f64>,
    /// The light outside every view and the LED (8-bit scale); `None` when
    /// the views and the LED fill the frame.
    pub outside: Option<f64>,
    /// The frame's size (px).
    pub frame_size: (u32, u32),
}

/// A frame's light, row-major (8-bit scale of the sensor's range).
struct Light {
    width: u32,
    values: Vec<f32>,
}

impl Light {
    fn of(frame: &Frame, scale: f32) -> Self {
        let mut values = Vec::with_capacity((frame.width * frame.height) as usize);
        frame.extend_grey(0, (frame.width * frame.height) as usize, &mut values);
        for v in &mut values {
            *v *= scale;
        }
        Self {
            width: frame.width,
            values,
        }
    }

    fn at(&self, col: i64, row: i64) -> Option<f32> {
        let w = i64::from(self.width);
        let h = self.values.len() as i64 / w.max(1);
        (0..w)
            .contains(&col)
            .then_some(())
            .filter(|()| (0..h).contains(&row))
            .map(|()| self.values[(row * w + col) as usize])
    }

    fn roi(&self, roi: Roi) -> impl Iterator<Item = (u32, u32, f32)> + '_ {
        roi.row_spans(self.width)
            .zip(roi.row..)
            .flat_map(move |(span, row)| {
                (roi.col..)
                    .zip(&self.values[span])
                    .map(move |(col, &v)| (col, row, v))
            })
    }
}

/// The largest sample of `frame` (counts) and its depth.
fn largest_count(frame: &Frame) -> (u32, u32) {
    match &frame.samples {
        Samples::Eight(s) => (u32::from(s.iter().copied().max().unwrap_or(0)), 8),
        Samples::Sixteen(s) => (u32::from(s.iter().copied().max().unwrap_or(0)), 16),
    }
}

/// The run whose frames the look is measured on: the slowest measured run
/// (its wire moves least within an exposure), and its files.
fn slowest<'a>(
    dataset: &Dataset,
    runs: &[&'a RunMeasurement],
) -> Result<(&'a RunMeasurement, RunFiles), String> {
    let m = runs
        .iter()
        .min_by(|a, b| a.nominal_speed_mm_s.total_cmp(&b.nominal_speed_mm_s))
        .ok_or("no run was measured: nothing to measure the camera on")?;
    let files = recording::open_run(dataset, &m.run_id).map_err(|e| e.to_string())?;
    Ok((m, files))
}

/// Measure the look of `dataset`'s camera on the frames of its measured
/// `runs`; the notes say what could not be measured.
pub fn measure(dataset: &Dataset, results: &[&RunResult]) -> Result<(Look, Vec<String>), String> {
    let setup = &dataset.setup;
    let mut notes = Vec::new();
    let runs: Vec<&RunMeasurement> = results.iter().map(|r| &r.measurement).collect();
    let runs = &runs[..];
    let (run, files) = slowest(dataset, runs)?;
    let frames: Vec<&FrameMeasurement> = results
        .iter()
        .find(|r| r.measurement.run_id == run.run_id)
        .map(|r| r.frames.iter().map(|f| &f.measurement).collect())
        .unwrap_or_default();
    let read = |files: &RunFiles, k: usize| {
        recording::read_frame(files, k)
            .map(|(f, _)| f)
            .map_err(|e| e.to_string())
    };
    let dark = run.video_edge.first_lit_frame.min(BACKGROUND_FRAMES);
    if dark < 2 {
        return Err(format!(
            "{}: fewer than 2 frames before the LED: no background to measure the camera on",
            run.run_id
        ));
    }
    let dark_frames: Vec<Frame> = (0..dark)
        .map(|k| read(&files, k))
        .collect::<Result<_, _>>()?;
    let lit_index = (run.video_edge.first_lit_frame + 2).min(files.frame_count - 1);
    let lit = read(&files, lit_index)?;
    // The sensor's bits: the largest count seen, lit LED included.
    let (bit_depth, sensor_bits) = {
        let (mut most, mut depth) = (0, 8);
        for f in dark_frames.iter().chain([&lit]) {
            let (m, d) = largest_count(f);
            most = most.max(m);
            depth = d;
        }
        let bits = if depth == 8 {
            8
        } else {
            (f64::from(most) + 1.0).log2().ceil().clamp(8.0, 16.0) as u32
        };
        (depth, bits)
    };
    let scale = if bit_depth == 16 {
        (65535.0 / (2f64.powi(sensor_bits as i32) - 1.0)) as f32
    } else {
        1.0
    };
    let lights: Vec<Light> = dark_frames.iter().map(|f| Light::of(f, scale)).collect();
    let background = mean_light(&lights);
    let (brightness, slopes) = illumination(&background, setup)?;
    let lsb = 255.0 / (2f64.powi(sensor_bits as i32) - 1.0);
    let noise_sigma = noise_over_runs(dataset, runs, scale, lsb, &mut notes)?;
    let flicker = flicker(&lights, setup);
    if flicker.is_none() {
        notes.push("fewer than 3 dark frames: the flicker is the renderer's default".into());
    }
    let led_peak = led_peak(&Light::of(&lit, scale), &background, setup.camera.led.roi);
    let (blur, shadow) = match shadow(dataset, frames, &files, &background, scale) {
        Ok((b, s)) => (Some(b), Some(s)),
        Err(why) => {
            notes.push(format!(
                "the wire's blur and shadow not measured ({why}): the renderer's defaults and setup.toml's diameter"
            ));
            (None, None)
        }
    };
    let look = Look {
        bit_depth,
        sensor_bits,
        brightness,
        slopes,
        noise_sigma,
        flicker,
        blur_sigma_px: blur,
        shadow_px: shadow,
        led_peak,
        outside: outside(&background, setup),
        frame_size: (lit.width, lit.height),
    };
    Ok((look, notes))
}

/// The pixel-wise mean of `lights`.
fn mean_light(lights: &[Light]) -> Light {
    let n = lights.len() as f32;
    let mut values = vec![0.0f32; lights[0].values.len()];
    for l in lights {
        for (m, v) in values.iter_mut().zip(&l.values) {
            *m += v / n;
        }
    }
    Light {
        width: lights[0].width,
        values,
    }
}

/// The background's light at each view's centre (their mean) and the
/// illumination's slopes: per view a least-squares fit of `c (1 + a u + b
/// v - g (u^2 + v^2))`, u and v from -1/2 to 1/2 across and down, twice,
/// the second time without the pixels the first left 3 robust sigmas off
/// (the nozzle, dust, the tank's edge).
fn illumination(background: &Light, setup: &Setup) -> Result<(f64, [f64; 2]), String> {
    let mut centres = Vec::new();
    let mut slopes = Vec::new();
    for view in &setup.camera.view {
        let roi = view.roi;
        // About 20 000 pixels of each view.
        let step = ((f64::from(roi.width) * f64::from(roi.height) / 20_000.0)
            .sqrt()
            .ceil() as u32)
            .max(1);
        let points: Vec<[f64; 3]> = background
            .roi(roi)
            .filter(|(c, r, _)| (c - roi.col) % step == 0 && (r - roi.row) % step == 0)
            .map(|(c, r, v)| {
                [
                    (f64::from(c - roi.col) + 0.5) / f64::from(roi.width) - 0.5,
                    (f64::from(r - roi.row) + 0.5) / f64::from(roi.height) - 0.5,
                    f64::from(v),
                ]
            })
            .collect();
        let mut keep = vec![true; points.len()];
        let mut coef = [0.0; 4];
        for _ in 0..2 {
            let rows: Vec<&[f64; 3]> = points
                .iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(p, _)| p)
                .collect();
            if rows.len() < 8 {
                return Err(format!(
                    "view `{}`: too few pixels to fit its illumination",
                    view.name
                ));
            }
            let a = DMatrix::from_fn(rows.len(), 4, |i, j| {
                let [u, v, _] = *rows[i];
                [1.0, u, v, u * u + v * v][j]
            });
            let y = DVector::from_iterator(rows.len(), rows.iter().map(|p| p[2]));
            let x = a
                .svd(true, true)
                .solve(&y, 1e-12)
                .map_err(|e| format!("view `{}`: illumination fit: {e}", view.name))?;
            coef = [x[0], x[1], x[2], x[3]];
            let model = |p: &[f64; 3]| {
                coef[0] + coef[1] * p[0] + coef[2] * p[1] + coef[3] * (p[0] * p[0] + p[1] * p[1])
            };
            let residuals: Vec<f64> = points.iter().map(|p| (p[2] - model(p)).abs()).collect();
            let sigma = 1.4826 * median(&residuals);
            for (k, p) in keep.iter_mut().zip(&points) {
                *k = (p[2] - model(p)).abs() <= ILLUMINATION_REJECT_SIGMAS * sigma.max(1e-9);
            }
        }
        if !(coef[0].is_finite() && coef[0] > 0.0) {
            return Err(format!("view `{}`: no light in its background", view.name));
        }
        centres.push(coef[0]);
        slopes.push((coef[1] / coef[0]).abs());
        slopes.push((coef[2] / coef[0]).abs());
    }
    let lo = slopes.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = slopes.iter().copied().fold(0.0, f64::max);
    Ok((centres.iter().sum::<f64>() / centres.len() as f64, [lo, hi]))
}

/// The sensor's noise of each measured run with two dark frames: the
/// spread of the first two frames' difference over the views (its median,
/// the flicker's share, taken out), over the square root of 2; `lsb` is
/// one count of the files (8-bit scale of the sensor's range).
fn noise_over_runs(
    dataset: &Dataset,
    runs: &[&RunMeasurement],
    scale: f32,
    lsb: f64,
    notes: &mut Vec<String>,
) -> Result<[f64; 2], String> {
    let mut sigmas = Vec::new();
    for m in runs {
        if m.video_edge.first_lit_frame < 2 {
            continue;
        }
        let Ok(files) = recording::open_run(dataset, &m.run_id) else {
            continue;
        };
        let (Ok((a, _)), Ok((b, _))) = (
            recording::read_frame(&files, 0),
            recording::read_frame(&files, 1),
        ) else {
            notes.push(format!(
                "{}: its first two frames could not be read: its noise not measured",
                m.run_id
            ));
            continue;
        };
        let (a, b) = (Light::of(&a, scale), Light::of(&b, scale));
        let mut diff: Vec<f64> = Vec::new();
        for view in &dataset.setup.camera.view {
            diff.extend(
                a.roi(view.roi)
                    .zip(b.roi(view.roi))
                    .map(|((_, _, x), (_, _, y))| f64::from(y - x)),
            );
        }
        // A robust spread of whole counts is itself quantised (1.4826
        // counts over the square root of 2 for any noise under about a
        // count): the plain variance, within 5 robust sigmas of the
        // median, less each frame's rounding (lsb^2 / 12).
        let centre = median(&diff);
        let spread: Vec<f64> = diff.iter().map(|d| (d - centre).abs()).collect();
        let clip = 5.0 * (1.4826 * median(&spread)).max(lsb);
        let kept: Vec<f64> = diff
            .into_iter()
            .filter(|d| (d - centre).abs() <= clip)
            .collect();
        let (_, Some(sd)) = crate::stats::mean_std(&kept) else {
            continue;
        };
        let var = sd * sd / 2.0 - lsb * lsb / 12.0;
        sigmas.push(var.max((0.1 * lsb).powi(2)).sqrt());
    }
    let lo = sigmas.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = sigmas.iter().copied().fold(0.0, f64::max);
    if sigmas.is_empty() {
        return Err("no run has two dark frames to measure the sensor's noise on".into());
    }
    Ok([lo, hi])
}

/// The relative standard deviation of the dark frames' mean light over the
/// views; `None` with fewer than 3 of them.
fn flicker(lights: &[Light], setup: &Setup) -> Option<f64> {
    if lights.len() < 3 {
        return None;
    }
    let means: Vec<f64> = lights
        .iter()
        .map(|l| {
            let (mut s, mut n) = (0.0, 0usize);
            for view in &setup.camera.view {
                for (_, _, v) in l.roi(view.roi) {
                    s += f64::from(v);
                    n += 1;
                }
            }
            s / n.max(1) as f64
        })
        .collect();
    let (mean, sd) = crate::stats::mean_std(&means);
    Some(sd? / mean?)
}

/// The most light the lit LED adds over its dark frames: the largest 3 x 3
/// mean of the difference in its ROI (a single pixel's would add the
/// noise's largest draw).
fn led_peak(lit: &Light, dark: &Light, roi: Roi) -> Option<f64> {
    let mut best: Option<f64> = None;
    for r in i64::from(roi.row) + 1..i64::from(roi.row + roi.height) - 1 {
        for c in i64::from(roi.col) + 1..i64::from(roi.col + roi.width) - 1 {
            let mut s = 0.0;
            for (dc, dr) in (-1..=1).flat_map(|dc| (-1..=1).map(move |dr| (dc, dr))) {
                s += f64::from(lit.at(c + dc, r + dr)? - dark.at(c + dc, r + dr)?);
            }
            best = Some(best.map_or(s / 9.0, |b: f64| b.max(s / 9.0)));
        }
    }
    best.filter(|p| *p > 0.0)
}

/// The median light outside every view and the LED.
fn outside(background: &Light, setup: &Setup) -> Option<f64> {
    let mut inside = vec![false; background.values.len()];
    let rois = setup
        .camera
        .view
        .iter()
        .map(|v| v.roi)
        .chain([setup.camera.led.roi]);
    for roi in rois {
        for span in roi.row_spans(background.width) {
            for i in span {
                if let Some(x) = inside.get_mut(i) {
                    *x = true;
                }
            }
        }
    }
    let rest: Vec<f64> = background
        .values
        .iter()
        .zip(&inside)
        .filter(|(_, i)| !**i)
        .map(|(v, _)| f64::from(*v))
        .collect();
    (!rest.is_empty()).then(|| median(&rest))
}

/// The optics' blur (px) and the wire's shadow per view (px of full darkness across it), from the slow
/// run's frames between 30 and 70 % of its longest measured length (its
/// wire straight and moving along itself): on the middle 60 % of each
/// frame's traced rows, the darkening `1 - light / background` less the
/// row's own level at the profile's ends, binned by its offset from the
/// traced centre; the mean profile fitted with the renderer's, a line of
/// weight d blurred by a Gaussian of sigma and integrated over each pixel,
/// `d (Phi((o + 1/2) / sigma) - Phi((o - 1/2) / sigma))`.
fn shadow(
    dataset: &Dataset,
    frames: Vec<&FrameMeasurement>,
    files: &RunFiles,
    background: &Light,
    scale: f32,
) -> Result<(Vec<f64>, Vec<f64>), String> {
    let longest = frames
        .iter()
        .filter_map(|f| f.length_mm)
        .fold(0.0, f64::max);
    let chosen: Vec<&FrameMeasurement> = frames
        .iter()
        .copied()
        .filter(|f| {
            f.length_mm
                .is_some_and(|l| (0.3 * longest..=0.7 * longest).contains(&l))
                && f.traces.iter().all(|t| t.raw_points.len() >= 20)
        })
        .collect();
    if chosen.is_empty() {
        return Err("no frame with the wire traced in both views".into());
    }
    let views = &dataset.setup.camera.view;
    let mut profiles = vec![Profile::default(); views.len()];
    // At most SHADOW_FRAMES of them, evenly spread.
    let every = chosen.len().div_ceil(SHADOW_FRAMES);
    for frame in chosen.iter().step_by(every) {
        let (f, _) = recording::read_frame(files, frame.index).map_err(|e| e.to_string())?;
        let light = Light::of(&f, scale);
        for ((view, trace), profile) in views.iter().zip(&frame.traces).zip(&mut profiles) {
            let mut points = trace.raw_points.clone();
            points.sort_by(|a, b| a[1].total_cmp(&b[1]));
            let (from, to) = (points.len() / 5, points.len() * 4 / 5);
            for &[col, row] in &points[from..to] {
                profile.add_row(&light, background, view.roi, col, row.round() as i64);
            }
        }
    }
    let mut blurs = Vec::new();
    let mut shadows = Vec::new();
    for (view, profile) in views.iter().zip(&profiles) {
        if profile.rows < 50 {
            return Err(format!(
                "view `{}`: fewer than 50 rows of the wire clear of its ROI's edges",
                view.name
            ));
        }
        let (sigma, weight) = profile.fit();
        if weight.is_nan() || weight <= 0.0 {
            return Err(format!(
                "view `{}`: no shadow beside the traced centreline",
                view.name
            ));
        }
        blurs.push(sigma);
        shadows.push(weight);
    }
    Ok((blurs, shadows))
}

/// Frames of the slow run whose shadows are measured.
const SHADOW_FRAMES: usize = 12;
/// The mean profile's bins (px).
const PROFILE_BIN_PX: f64 = 0.1;

/// The wire's mean darkening by offset from its traced centre.
#[derive(Debug, Clone, Default)]
struct Profile {
    /// Per bin of offset, the darkening's sum and count.
    sums: Vec<(f64, usize)>,
    rows: usize,
}

impl Profile {
    fn bins() -> usize {
        (2.0 * SHADOW_HALF_WIDTH as f64 / PROFILE_BIN_PX).round() as usize + 1
    }

    /// One row's darkening about the centre `col` (px), its level taken
    /// from the mean of the [`BASELINE_PX`] columns beyond each end.
    fn add_row(&mut self, light: &Light, background: &Light, roi: Roi, col: f64, row: i64) {
        if self.sums.is_empty() {
            self.sums = vec![(0.0, 0); Self::bins()];
        }
        let c0 = col.round() as i64;
        let reach = SHADOW_HALF_WIDTH + BASELINE_PX;
        let mut darkening = Vec::new();
        for c in c0 - reach..=c0 + reach {
            if !roi.contains(c as f64, row as f64) {
                return;
            }
            let (Some(v), Some(b)) = (light.at(c, row), background.at(c, row)) else {
                return;
            };
            darkening.push((c as f64 - col, 1.0 - f64::from(v) / f64::from(b).max(1e-6)));
        }
        // The flicker moves the whole row's light.
        let ends = BASELINE_PX as usize;
        let n = darkening.len();
        let level = darkening[..ends]
            .iter()
            .chain(&darkening[n - ends..])
            .map(|p| p.1)
            .sum::<f64>()
            / (2 * ends) as f64;
        for &(offset, f) in &darkening[ends..n - ends] {
            let bin = ((offset + SHADOW_HALF_WIDTH as f64) / PROFILE_BIN_PX).round();
            if let Some(s) = self.sums.get_mut(bin as usize).filter(|_| bin >= 0.0) {
                s.0 += f - level;
                s.1 += 1;
            }
        }
        self.rows += 1;
    }

    /// The blur sigma (px) and the shadow's weight d (px) of the
    /// renderer's profile nearest the mean one in least squares: sigma on
    /// a grid of 0.01 px from 0.2 to 3 px, d solved for at each.
    fn fit(&self) -> (f64, f64) {
        let points: Vec<(f64, f64)> = self
            .sums
            .iter()
            .enumerate()
            .filter(|(_, s)| s.1 > 0)
            .map(|(i, s)| {
                (
                    i as f64 * PROFILE_BIN_PX - SHADOW_HALF_WIDTH as f64,
                    s.0 / s.1 as f64,
                )
            })
            .collect();
        let phi = crate::synth::render::phi;
        let mut best = (f64::INFINITY, 0.0, 0.0);
        for k in 20..=300 {
            let sigma = f64::from(k) * 0.01;
            let shape: Vec<f64> = points
                .iter()
                .map(|(o, _)| phi((o + 0.5) / sigma) - phi((o - 0.5) / sigma))
                .collect();
            let ss: f64 = shape.iter().map(|g| g * g).sum();
            let d = points.iter().zip(&shape).map(|(p, g)| p.1 * g).sum::<f64>() / ss;
            let residual: f64 = points
                .iter()
                .zip(&shape)
                .map(|(p, g)| (p.1 - d * g).powi(2))
                .sum();
            if residual < best.0 {
                best = (residual, sigma, d);
            }
        }
        (best.1, best.2)
    }
}
