//! `runs/<id>/frame_overlay.png`: one raw frame of a run near its force
//! peak (or its last measured frame), both views side by side at twice
//! their size, with the traced centreline (red dots, one per row) and the
//! mode fit (green dashed rails either side of it, so that the dots stay
//! in sight where the two agree) on the pixels, and a key below: what the
//! numbers rest on.

use std::path::Path;

use image::{GrayImage, Luma};

use super::plot::{self, PlotError};
use crate::campaign::scaling::ScaledRun;
use crate::physics::FrameResult;
use crate::recording::{self, Dataset, Frame};

/// Upscaling of the frame's pixels.
const SCALE: u32 = 2;
/// Pixels between the two views.
const GAP: u32 = 8;
/// The key's strip below the views (px): two lines of text.
const KEY_HEIGHT: u32 = 40;
/// The key's text size (px).
const KEY_TEXT_PX: f32 = 14.0;
/// The fit is drawn as two dashed rails this far either side of it
/// (overlay px), so that the trace between them stays in sight: on the
/// fit itself the two marks hid each other.
const RAIL_PX: f32 = 4.0;
/// The rails' dashes: drawn for this many px of its length, then left out
/// for [`DASH_OFF`] px.
const DASH_ON: f32 = 6.0;
/// See [`DASH_ON`].
const DASH_OFF: f32 = 5.0;

/// The overlay is drawn in palette indices (an indexed PNG, a byte a
/// pixel: a third of the RGB image's bytes to filter and pack):
/// [`GREYS`] levels of grey, then the two marks.
const GREYS: u32 = 254;
/// The traced points' index (red).
const TRACE: u8 = GREYS as u8;
/// The mode fit's index (green).
const FIT: u8 = GREYS as u8 + 1;

/// The palette index of a grey level (0 to 255): the nearest of the
/// [`GREYS`] levels, shown within one grey level of it.
fn grey_index(level: f32) -> u8 {
    let g = level.clamp(0.0, 255.0) as u32;
    ((g * (GREYS - 1) + 127) / 255) as u8
}

/// The factor a frame's greys are shown at: the largest power of two that
/// keeps the brightest pixel of its views within 255, so that a frame
/// filling a small part of its range (a 12-bit sensor written as 16-bit
/// frames, a dim exposure) is seen as a full one is; 1 for a frame that
/// fills half its range or more.
fn display_gain(frame: &Frame, views: &[crate::recording::format::View]) -> f32 {
    let mut row = Vec::new();
    let mut white = 0.0f32;
    for v in views {
        for span in v.roi.row_spans(frame.width) {
            row.clear();
            frame.extend_grey(span.start, span.len(), &mut row);
            white = row.iter().copied().fold(white, f32::max);
        }
    }
    let mut gain = 1.0f32;
    while white > 0.0 && 2.0 * gain * white <= 255.0 && gain < 256.0 {
        gain *= 2.0;
    }
    gain
}

/// The palette, RGB triples: the greys evenly from 0 to 255, red, green.
fn palette() -> Vec<u8> {
    let mut rgb: Vec<u8> = (0..GREYS)
        .flat_map(|i| [((i * 255 + (GREYS - 1) / 2) / (GREYS - 1)) as u8; 3])
        .collect();
    rgb.extend([220, 0, 0, 0, 170, 0]);
    rgb
}

/// The frame shown: the measured frame nearest the force peak, else the
/// last measured frame before the stop.
fn chosen_frame<'a>(p: &'a ScaledRun) -> Option<&'a FrameResult> {
    let mut measured = p.run.frames.iter().filter(|f| f.energies.is_some());
    match p.scaled.peak {
        Some(peak) => measured.min_by(|a, b| {
            let da = (a.measurement.time_s - peak.time_s).abs();
            let db = (b.measurement.time_s - peak.time_s).abs();
            da.total_cmp(&db)
        }),
        None => measured.next_back(),
    }
}

/// Write the overlay of run `p` into `path`; returns the frame's number and
/// time (s), or `None` (nothing written) when the run has no fitted frame
/// or its frame cannot be read again.
pub(super) fn write_overlay(
    dest: crate::outputs::Dest,
    path: &Path,
    dataset: &Dataset,
    p: &ScaledRun,
) -> Result<Option<(usize, f64)>, PlotError> {
    let Some(f) = chosen_frame(p) else {
        return Ok(None);
    };
    let k = f.measurement.index;
    let Ok(files) = recording::open_run(dataset, p.id()) else {
        return Ok(None);
    };
    let Ok((frame, _)) = recording::read_frame(&files, k) else {
        return Ok(None);
    };
    let views = &dataset.setup.camera.view;
    let width: u32 = views.iter().map(|v| v.roi.width * SCALE + GAP).sum::<u32>() - GAP;
    let views_height = views
        .iter()
        .map(|v| v.roi.height * SCALE)
        .max()
        .unwrap_or(1);
    let height = views_height + KEY_HEIGHT;
    // Palette indices: the frame's greys and the two marks.
    let mut img = GrayImage::from_pixel(width, height, Luma([grey_index(255.0)]));
    let gain = display_gain(&frame, views);
    let mut left = 0u32;
    for (v, view) in views.iter().enumerate() {
        let roi = view.roi;
        // Each frame pixel SCALE x SCALE pixels, a frame row at a time
        // into the raster (not a put_pixel per pixel, with its bounds
        // checks).
        const PX: usize = SCALE as usize;
        let stride = width as usize;
        let raster: &mut [u8] = &mut img;
        let mut pixels = Vec::with_capacity(roi.width as usize);
        for (fr, span) in (0u32..).zip(roi.row_spans(frame.width)) {
            pixels.clear();
            frame.extend_grey(span.start, span.len(), &mut pixels);
            let top = (fr * SCALE) as usize * stride + left as usize;
            let row = top..top + pixels.len() * PX;
            let (cells, _) = raster[row.clone()].as_chunks_mut::<PX>();
            for (cell, &p) in cells.iter_mut().zip(&pixels) {
                *cell = [grey_index(gain * p); PX];
            }
            for k in 1..SCALE as usize {
                raster.copy_within(row.clone(), top + k * stride);
            }
        }
        // Frame px to overlay px: pixel coordinates name pixel centres
        // (pixel c covers c - 0.5 .. c + 0.5), the overlay's pixel k covers k .. k + 1.
        let to_img = |col: f64, row: f64| {
            (
                left as f32 + ((col + 0.5 - roi.col as f64) * SCALE as f64) as f32,
                ((row + 0.5 - roi.row as f64) * SCALE as f64) as f32,
            )
        };
        if let Some(Some(fit)) = f.fits.get(v) {
            let tilt_rad = p.run.nozzle_tilt_rad.get(v).copied().unwrap_or(0.0);
            let n = 200;
            let mut pts: Vec<[f64; 2]> = (0..=n)
                .map(|i| {
                    let x = fit.x_tip_mm * i as f64 / n as f64;
                    [x, fit.eval(x)[0]]
                })
                .collect();
            crate::physics::tilt(&mut pts, tilt_rad);
            let line: Vec<(f32, f32)> = pts
                .iter()
                .map(|p| to_img(view.col(p[1]), view.row(p[0])))
                .collect();
            for side in [-1.0, 1.0] {
                draw_dashed(&mut img, &beside(&line, side * RAIL_PX), views_height, FIT);
            }
        }
        if let Some(trace) = f.measurement.traces.get(v) {
            for &[col, row] in &trace.raw_points {
                // A frame pixel's 2 x 2 cell, centred on the point.
                let (x, y) = to_img(col, row);
                let half = SCALE as f32 / 2.0;
                fill_cell(
                    &mut img,
                    (x - half).round() as i64,
                    (y - half).round() as i64,
                    views_height,
                    TRACE,
                );
            }
        }
        left += roi.width * SCALE + GAP;
    }
    draw_key(&mut img, views_height);
    plot::write_indexed_png_to(dest, path, &img, &palette())?;
    Ok(Some((k, f.measurement.time_s)))
}

/// Set the `SCALE` x `SCALE` cell from (`x`, `y`) to palette index `mark`,
/// where it lies above row `bottom`.
fn fill_cell(img: &mut GrayImage, x: i64, y: i64, bottom: u32, mark: u8) {
    for dy in 0..SCALE as i64 {
        for dx in 0..SCALE as i64 {
            let (px, py) = (x + dx, y + dy);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < bottom {
                img.put_pixel(px as u32, py as u32, Luma([mark]));
            }
        }
    }
}

/// The polyline `line` moved `offset` px along its normal (to the right of
/// its direction for a positive offset).
fn beside(line: &[(f32, f32)], offset: f32) -> Vec<(f32, f32)> {
    (0..line.len())
        .map(|i| {
            let (a, b) = (line[i.saturating_sub(1)], line[(i + 1).min(line.len() - 1)]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let norm = dx.hypot(dy);
            if norm == 0.0 {
                return line[i];
            }
            (
                line[i].0 - offset * dy / norm,
                line[i].1 + offset * dx / norm,
            )
        })
        .collect()
}

/// The polyline `line` (overlay px) in dashes of index `mark`, above row
/// `bottom`: each segment cut into pieces of at most a pixel, those in the
/// "on" part of the pattern drawn, the pattern running on along the line.
fn draw_dashed(img: &mut GrayImage, line: &[(f32, f32)], bottom: u32, mark: u8) {
    let period = DASH_ON + DASH_OFF;
    let mut along = 0.0f32;
    for w in line.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        let length = (x1 - x0).hypot(y1 - y0);
        let pieces = length.ceil().max(1.0) as usize;
        for i in 0..pieces {
            let t = (i as f32 + 0.5) / pieces as f32;
            if (along + t * length) % period < DASH_ON {
                let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < bottom {
                    img.put_pixel(x as u32, y as u32, Luma([mark]));
                }
            }
        }
        along += length;
    }
}

/// The key in the strip from row `top`: red dots and "traced
/// centreline", the green rails and "mode fit". The text is drawn into a
/// coverage mask and shown as greys on the white strip (the overlay is in
/// palette indices, which cannot be blended).
fn draw_key(img: &mut GrayImage, top: u32) {
    let font =
        ab_glyph::FontRef::try_from_slice(plot::FONT_BYTES).expect("the built-in font parses");
    let mut mask = GrayImage::new(img.width(), KEY_HEIGHT);
    let line_px = KEY_HEIGHT / 2;
    let text_x = 28;
    for (i, label) in [
        "traced centreline, a dot per row",
        "mode fit, midway between the dashes",
    ]
    .iter()
    .enumerate()
    {
        let y = (i as u32 * line_px + (line_px - KEY_TEXT_PX as u32) / 2) as i32;
        imageproc::drawing::draw_text_mut(
            &mut mask,
            Luma([255]),
            text_x,
            y,
            KEY_TEXT_PX,
            &font,
            label,
        );
    }
    for (x, y, m) in mask.enumerate_pixels() {
        if m.0[0] > 0 {
            img.put_pixel(x, top + y, Luma([grey_index(255.0 - f32::from(m.0[0]))]));
        }
    }
    let middle = |i: u32| top + i * line_px + line_px / 2;
    for dx in (4..20).step_by(5) {
        fill_cell(img, dx, i64::from(middle(0)) - 1, top + KEY_HEIGHT, TRACE);
    }
    let dashes = [(4.0, middle(1) as f32), (22.0, middle(1) as f32)];
    for side in [-1.0, 1.0] {
        draw_dashed(
            img,
            &beside(&dashes, side * RAIL_PX / 2.0),
            top + KEY_HEIGHT,
            FIT,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_grey_level_is_drawn_within_one_level_and_the_marks_in_colour() {
        let rgb = palette();
        assert_eq!(rgb.len(), 3 * 256);
        for level in 0..=255u8 {
            let i = usize::from(grey_index(f32::from(level)));
            assert!(i < GREYS as usize);
            let shown = &rgb[3 * i..3 * i + 3];
            assert!(shown[0] == shown[1] && shown[1] == shown[2]);
            assert!(
                shown[0].abs_diff(level) <= 1,
                "{level} shown as {}",
                shown[0]
            );
        }
        // Black and white exactly; out-of-range levels clamped.
        assert_eq!(rgb[3 * usize::from(grey_index(0.0))], 0);
        assert_eq!(rgb[3 * usize::from(grey_index(255.0))], 255);
        assert_eq!(grey_index(300.0), grey_index(255.0));
        assert_eq!(grey_index(-4.0), grey_index(0.0));
        assert_eq!(&rgb[3 * usize::from(TRACE)..][..3], &[220, 0, 0]);
        assert_eq!(&rgb[3 * usize::from(FIT)..][..3], &[0, 170, 0]);
    }
}
