//! The recording format of `docs/recording-format.md`: the contents of
//! `setup.toml` and `run.toml`, and the fixed names of the dataset layout.
//!
//! These types are what the synthetic-campaign writer serialises and what the
//! recording reader parses, so the two cannot disagree on a key's name or
//! unit. Every field carries its unit in its name, as the files do.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// `setup.toml`: the rig constants shared by every run of a campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// `[wire]`.
    pub wire: Wire,
    /// `[fluid]`.
    pub fluid: Fluid,
    /// `[camera]` with its views and LED.
    pub camera: Camera,
    /// `[daq]`.
    pub daq: Daq,
}

/// `[wire]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wire {
    /// Wire diameter (mm).
    pub diameter_mm: f64,
    /// Bending rigidity B (N mm^2).
    pub bending_rigidity_n_mm2: f64,
    /// Length fed before the motor stops (mm).
    pub extrusion_length_mm: f64,
}

/// `[fluid]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fluid {
    /// Dynamic viscosity (Pa s).
    pub viscosity_pa_s: f64,
    /// Density (kg/m^3).
    pub density_kg_m3: f64,
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Frames per second (1/s); frame k's exposure is centred on video time k / fps.
    pub fps: f64,
    /// Exposure (s); frame k integrates light over k/fps -/+ exposure_s / 2.
    /// Absent means 1 / fps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exposure_s: Option<f64>,
    /// The views, each known by its `name`: listed in setup.toml in either
    /// order, the front first once read.
    pub view: Vec<View>,
    /// The sync LED.
    pub led: Led,
}

impl Camera {
    /// Index of the front view (the x-y plane); the other is the mirror.
    pub fn front_view(&self) -> usize {
        self.view
            .iter()
            .position(|v| v.name == "front")
            .unwrap_or(0)
    }

    /// The exposure (s): `exposure_s`, or one frame period when absent.
    pub fn exposure(&self) -> f64 {
        self.exposure_s.unwrap_or(1.0 / self.fps)
    }
}

/// `[[camera.view]]`: one view of the wire, a rectangle of the frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct View {
    /// `front` (the x-y plane) or `mirror` (the x-z plane).
    pub name: String,
    /// `[col, row, width, height]` in the full frame (px).
    pub roi: Roi,
    /// `[col, row]` of the nozzle outlet (px, pixel centres, sub-pixel).
    pub nozzle_px: [f64; 2],
    /// Scale along rows and columns alike (mm/px).
    pub mm_per_px: f64,
    /// `false`: lateral = +(col - nozzle_col) * mm_per_px; `true`: the minus sign.
    pub mirrored: bool,
}

impl View {
    /// Beam-axis coordinate x (mm) of a row (px).
    pub fn x_mm(&self, row: f64) -> f64 {
        (row - self.nozzle_px[1]) * self.mm_per_px
    }
    /// Lateral coordinate (mm: y in the front view, z in the mirror) of a column (px).
    pub fn lateral_mm(&self, col: f64) -> f64 {
        let sign = if self.mirrored { -1.0 } else { 1.0 };
        sign * (col - self.nozzle_px[0]) * self.mm_per_px
    }
    /// Row (px) of the beam-axis coordinate `x_mm`.
    pub fn row(&self, x_mm: f64) -> f64 {
        self.nozzle_px[1] + x_mm / self.mm_per_px
    }
    /// Column (px) of the lateral coordinate `lateral_mm`.
    pub fn col(&self, lateral_mm: f64) -> f64 {
        let sign = if self.mirrored { -1.0 } else { 1.0 };
        self.nozzle_px[0] + sign * lateral_mm / self.mm_per_px
    }
}

/// A rectangle of the frame, written `[col, row, width, height]` (px) in
/// setup.toml: columns `col..col + width`, rows `row..row + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "[u32; 4]", into = "[u32; 4]")]
pub struct Roi {
    /// First column (px).
    pub col: u32,
    /// First row (px).
    pub row: u32,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
}

impl From<[u32; 4]> for Roi {
    fn from([col, row, width, height]: [u32; 4]) -> Self {
        Self {
            col,
            row,
            width,
            height,
        }
    }
}

impl From<Roi> for [u32; 4] {
    fn from(r: Roi) -> Self {
        [r.col, r.row, r.width, r.height]
    }
}

impl std::fmt::Display for Roi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "[{}, {}, {}, {}]",
            self.col, self.row, self.width, self.height
        )
    }
}

impl Roi {
    /// Pixels inside (px^2).
    pub fn area(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Whether it is non-empty and lies inside a `width` x `height` frame
    /// (in 64 bits: a width near `u32::MAX` must not wrap).
    pub fn fits_in(&self, width: u32, height: u32) -> bool {
        self.width > 0
            && self.height > 0
            && u64::from(self.col) + u64::from(self.width) <= u64::from(width)
            && u64::from(self.row) + u64::from(self.height) <= u64::from(height)
    }

    /// Each of its rows as the range of sample indices it covers in a
    /// row-major frame `frame_width` (px) wide, top row first.
    pub fn row_spans(&self, frame_width: u32) -> impl Iterator<Item = std::ops::Range<usize>> {
        let (c0, w, fw) = (self.col as usize, self.width as usize, frame_width as usize);
        (self.row as usize..(self.row + self.height) as usize).map(move |r| {
            let start = r * fw + c0;
            start..start + w
        })
    }

    /// `[col, row, width, height]` as numbers (px).
    pub fn to_f64(&self) -> [f64; 4] {
        <[u32; 4]>::from(*self).map(f64::from)
    }

    /// Whether the point `(col, row)` (px, continuous) lies inside.
    pub fn contains(&self, col: f64, row: f64) -> bool {
        let (c0, r0) = (f64::from(self.col), f64::from(self.row));
        c0 <= col
            && col < c0 + f64::from(self.width)
            && r0 <= row
            && row < r0 + f64::from(self.height)
    }
}

/// `[camera.led]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Led {
    /// `[col, row, width, height]` of the LED's spot in the full frame (px).
    pub roi: Roi,
}

/// `[daq]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Daq {
    /// Sample rate (1/s).
    pub rate_hz: f64,
    /// ADC resolution (bits): counts run from 0 to 2^bits - 1.
    pub bits: u32,
    /// Load-cell scale (N per count, after taring).
    pub load_n_per_count: f64,
}

/// `run.toml`: one run's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    /// The speed the motor was set to (mm/s).
    pub nominal_speed_mm_s: f64,
    /// Repeat number at this speed.
    pub repeat: u32,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
}

/// The header of `daq.csv`.
pub const DAQ_HEADER: [&str; 3] = ["time_s", "load_count", "led_count"];

/// The file names of a dataset, relative to its root.
pub mod layout {
    use super::*;

    /// `<dataset>/setup.toml`.
    pub fn setup(dataset: &Path) -> PathBuf {
        dataset.join("setup.toml")
    }
    /// `<dataset>/runs`.
    pub fn runs(dataset: &Path) -> PathBuf {
        dataset.join("runs")
    }
    /// `<dataset>/runs/<id>`.
    pub fn run_dir(dataset: &Path, run_id: &str) -> PathBuf {
        runs(dataset).join(run_id)
    }
    /// `<run>/run.toml`.
    pub fn run_settings(run_dir: &Path) -> PathBuf {
        run_dir.join("run.toml")
    }
    /// `<run>/daq.csv`.
    pub fn daq(run_dir: &Path) -> PathBuf {
        run_dir.join("daq.csv")
    }
    /// `<run>/frames`.
    pub fn frames(run_dir: &Path) -> PathBuf {
        run_dir.join("frames")
    }
    /// `<run>/frames/frame_NNNNNN.<ext>`.
    pub fn frame(run_dir: &Path, index: usize, ext: &str) -> PathBuf {
        frames(run_dir).join(frame_name(index, ext))
    }
    /// `frame_NNNNNN.<ext>`: six digits, from 000000 (the inverse of
    /// [`parse_frame_name`]).
    pub fn frame_name(index: usize, ext: &str) -> String {
        format!("frame_{index:06}.{ext}")
    }
    /// The extensions a frame file may have: PNG or TIFF.
    pub const FRAME_EXTENSIONS: [&str; 3] = ["png", "tif", "tiff"];
    /// The frame number and extension of a file named `frame_NNNNNN.<ext>`
    /// with `ext` one of [`FRAME_EXTENSIONS`]; `None` for any other name.
    pub fn parse_frame_name(name: &str) -> Option<(usize, &str)> {
        let (stem, ext) = name.strip_prefix("frame_")?.split_once('.')?;
        if stem.len() != 6 || !FRAME_EXTENSIONS.contains(&ext) {
            return None;
        }
        Some((stem.parse().ok()?, ext))
    }
    /// Whether `id` is a valid run id: `[A-Za-z0-9_-]+`.
    pub fn is_run_id(id: &str) -> bool {
        !id.is_empty()
            && id
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn front() -> View {
        View {
            name: "front".into(),
            roi: [0, 0, 240, 640].into(),
            nozzle_px: [120.0, 20.0],
            mm_per_px: 0.40,
            mirrored: false,
        }
    }

    #[test]
    fn view_coordinates_follow_the_format() {
        let v = front();
        // x = (row - nozzle_row) * mm_per_px, y = +(col - nozzle_col) * mm_per_px
        assert!((v.x_mm(45.0) - 10.0).abs() < 1e-12);
        assert!((v.lateral_mm(125.0) - 2.0).abs() < 1e-12);
        let m = View {
            mirrored: true,
            nozzle_px: [361.5, 24.0],
            mm_per_px: 0.43,
            ..v.clone()
        };
        assert!((m.lateral_mm(371.5) + 4.3).abs() < 1e-12);
        for (x, y) in [(0.0, 0.0), (3.7, -1.25), (200.0, 31.0)] {
            assert!((v.x_mm(v.row(x)) - x).abs() < 1e-12);
            assert!((m.lateral_mm(m.col(y)) - y).abs() < 1e-12);
        }
    }

    #[test]
    fn an_rois_row_spans_are_its_pixels_row_by_row() {
        let roi: Roi = [2, 1, 3, 2].into();
        let spans: Vec<_> = roi.row_spans(10).collect();
        assert_eq!(spans, [12..15, 22..25]);
    }

    #[test]
    fn run_ids() {
        assert!(layout::is_run_id("u090_r1-b"));
        assert!(!layout::is_run_id(""));
        assert!(!layout::is_run_id("a b"));
        assert!(!layout::is_run_id("../x"));
        assert_eq!(layout::frame_name(12, "png"), "frame_000012.png");
        assert_eq!(
            layout::parse_frame_name("frame_000012.tif"),
            Some((12, "tif"))
        );
    }
}
