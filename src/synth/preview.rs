//! Preview figures of a synthetic campaign: its true force and energy
//! curves, and a frame's views as recorded and contrast-stretched.

use std::path::Path;

use crate::outputs::plot::{panels, ramp_colour, write_png_image, Panel, PlotError, Series};
use crate::recording::format::View;
use crate::synth::truth::Truth;

/// The truth of a campaign: force and energy against time, one curve per
/// run from time zero to the motor's stop, coloured by speed.
pub fn truth_curves(truth: &Truth, path: &Path) -> Result<(), PlotError> {
    let mut speeds: Vec<f64> = truth.runs.iter().map(|r| r.nominal_speed_mm_s).collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    let mut force = Vec::new();
    let mut energy = Vec::new();
    for run in &truth.runs {
        let i = speeds
            .iter()
            .position(|&u| u == run.nominal_speed_mm_s)
            .unwrap_or(0);
        let colour = ramp_colour(i, speeds.len());
        let frames: Vec<_> = run
            .frames
            .iter()
            .filter(|f| f.time_s >= 0.0 && f.time_s <= run.stop_time_s)
            .collect();
        // One label per speed: on its first repeat.
        let first = truth
            .runs
            .iter()
            .find(|r| r.nominal_speed_mm_s == run.nominal_speed_mm_s)
            .map(|r| &r.run_id)
            == Some(&run.run_id);
        let label = first.then(|| format!("{:.0} mm/s", run.nominal_speed_mm_s));
        force.push(Series {
            label: label.clone(),
            colour,
            width: 2,
            points: frames.iter().map(|f| (f.time_s, f.force_n)).collect(),
            ..Default::default()
        });
        energy.push(Series {
            label,
            colour,
            width: 2,
            points: frames.iter().map(|f| (f.time_s, f.energy_n_mm)).collect(),
            ..Default::default()
        });
    }
    panels(
        path,
        (1200, 480),
        vec![
            Panel {
                title: "true extrusion force".into(),
                x_label: "time (s)".into(),
                y_label: "force (N)".into(),
                series: force,
                ..Default::default()
            },
            Panel {
                title: "true bending energy".into(),
                x_label: "time (s)".into(),
                y_label: "energy (N mm)".into(),
                series: energy,
                ..Default::default()
            },
        ],
    )
}

/// Each view of a frame cropped to its ROI, scaled `scale` times (nearest
/// pixel), as recorded (top) and contrast-stretched to its own grey range
/// (bottom), side by side.
pub fn view_strip(
    frame: &image::GrayImage,
    views: &[View],
    scale: u32,
    path: &Path,
) -> Result<(), PlotError> {
    let gap = 4 * scale;
    let width: u32 = views.iter().map(|v| v.roi.width * scale + gap).sum::<u32>() - gap;
    let height: u32 = views.iter().map(|v| v.roi.height).max().unwrap_or(0) * scale * 2 + gap;
    let mut out = image::GrayImage::from_pixel(width.max(1), height.max(1), image::Luma([255]));
    let mut x0 = 0;
    for v in views {
        let [c0, r0, w, h]: [u32; 4] = v.roi.into();
        let crop = image::imageops::crop_imm(frame, c0, r0, w, h).to_image();
        let (lo, hi) = crop
            .pixels()
            .fold((255u8, 0u8), |(lo, hi), p| (lo.min(p[0]), hi.max(p[0])));
        let span = f64::from(hi.saturating_sub(lo).max(1));
        for (x, y, p) in crop.enumerate_pixels() {
            let stretched = ((f64::from(p[0] - lo)) / span * 255.0).round() as u8;
            for dy in 0..scale {
                for dx in 0..scale {
                    out.put_pixel(x0 + x * scale + dx, y * scale + dy, *p);
                    out.put_pixel(
                        x0 + x * scale + dx,
                        h * scale + gap + y * scale + dy,
                        image::Luma([stretched]),
                    );
                }
            }
        }
        x0 += w * scale + gap;
    }
    write_png_image(path, &image::DynamicImage::ImageLuma8(out))
}
