//! `runs/<id>/frame_overlay.png`: one raw frame of a run near its force
//! peak (or its last measured frame), both views side by side at twice
//! their size, with the traced centreline (red dots, one per row) and the
//! mode fit (green line) drawn on the pixels: what the numbers rest on.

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
    let height = views
        .iter()
        .map(|v| v.roi.height * SCALE)
        .max()
        .unwrap_or(1);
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
            for w in pts.windows(2) {
                let a = to_img(view.col(w[0][1]), view.row(w[0][0]));
                let b = to_img(view.col(w[1][1]), view.row(w[1][0]));
                imageproc::drawing::draw_line_segment_mut(&mut img, a, b, Luma([FIT]));
            }
        }
        if let Some(trace) = f.measurement.traces.get(v) {
            for &[col, row] in &trace.raw_points {
                let (x, y) = to_img(col, row);
                let (x, y) = (x.round() as i32, y.round() as i32);
                if x >= 0 && y >= 0 && (x as u32) < width && (y as u32) < height {
                    img.put_pixel(x as u32, y as u32, Luma([TRACE]));
                }
            }
        }
        left += roi.width * SCALE + GAP;
    }
    plot::write_indexed_png_to(dest, path, &img, &palette())?;
    Ok(Some((k, f.measurement.time_s)))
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
