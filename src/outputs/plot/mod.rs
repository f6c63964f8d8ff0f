//! Figures, drawn with `plotters` into memory and written as PNG atomically.
//!
//! The font (DejaVu Sans, Bitstream Vera licence, beside this file) is built
//! into the binary, so a figure looks the same on a machine without fonts.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw {path}: {message}")]
    /// Drawing failed.
    Draw {
        /// The figure's file.
        path: String,
        /// The backend's message.
        message: String,
    },
    /// Writing the file failed.
    #[error(transparent)]
    Output(#[from] crate::outputs::OutputError),
}

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The bytes are a valid font; failure here is a build defect.
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("DejaVuSans.ttf"),
        )
        .map_err(|_| "invalid font")
        .expect("the built-in font parses");
    });
}

/// One curve of a panel.
pub struct Series {
    /// Legend entry; `None`: not in the legend.
    pub label: Option<String>,
    /// Line colour.
    pub colour: RGBColor,
    /// Line width (px).
    pub width: u32,
    /// `(x, y)` in the axes' units.
    pub points: Vec<(f64, f64)>,
}

/// One panel: axes and curves.
pub struct Panel {
    /// Caption.
    pub title: String,
    /// x-axis label, with its unit.
    pub x_label: String,
    /// y-axis label, with its unit.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
}

/// Colour `i` of `n`, from dark blue to yellow (viridis-like).
pub fn ramp_colour(i: usize, n: usize) -> RGBColor {
    let t = if n > 1 {
        i as f64 / (n - 1) as f64
    } else {
        0.0
    };
    // Hand-picked stops of matplotlib's viridis.
    let stops = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (220.0, 200.0, 30.0),
    ];
    let x = t * (stops.len() - 1) as f64;
    let k = (x.floor() as usize).min(stops.len() - 2);
    let w = x - k as f64;
    let (a, b) = (stops[k], stops[k + 1]);
    let mix = |p: f64, q: f64| (p + w * (q - p)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A figure that can be drawn on any plotters backend: PNG and SVG alike.
pub trait Figure {
    /// Size (px).
    fn size(&self) -> (u32, u32);
    /// Draw on `root`.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String>;
}

/// Panels of line plots side by side.
pub struct Panels {
    /// Figure size (px).
    pub size: (u32, u32),
    /// Panels, side by side.
    pub panels: Vec<Panel>,
}

fn range_of(series: &[Series]) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite())
    {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 >= x1 {
        (x0, x1) = (
            if x0.is_finite() { x0 } else { 0.0 },
            if x0.is_finite() { x0 + 1.0 } else { 1.0 },
        );
    }
    if y0 >= y1 {
        (y0, y1) = (
            if y0.is_finite() { y0.min(0.0) } else { 0.0 },
            if y0.is_finite() {
                y0.max(0.0) + 1.0
            } else {
                1.0
            },
        );
    }
    let pad = 0.04 * (y1 - y0);
    (x0, x1, y0 - pad, y1 + pad)
}

/// Draw one line panel on `area`.
pub fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let (x0, x1, y0, y1) = range_of(&panel.series);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    let mut labelled = false;
    for s in &panel.series {
        let colour = s.colour;
        let drawn = chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                colour.stroke_width(s.width.max(1)),
            ))
            .map_err(|x| e(&x))?;
        if let Some(label) = &s.label {
            labelled = true;
            drawn.label(label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
            });
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|x| e(&x))?;
    }
    Ok(())
}

impl Figure for Panels {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        for (panel, area) in self.panels.iter().zip(&areas) {
            draw_panel(area, panel)?;
        }
        Ok(())
    }
}

/// Write `figure` as `<stem>.png` and `<stem>.svg`, atomically.
pub fn save<F: Figure>(figure: &F, stem: &Path) -> Result<(), PlotError> {
    save_png(figure, &stem.with_extension("png"))?;
    let svg_path = stem.with_extension("svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, figure.size()).into_drawing_area();
        figure.draw(&root).map_err(|m| draw_error(&svg_path, m))?;
        root.present()
            .map_err(|e| draw_error(&svg_path, e.to_string()))?;
    }
    crate::outputs::write_atomic(&svg_path, |out| out.write_all(svg.as_bytes()))?;
    Ok(())
}

fn draw_error(path: &Path, message: String) -> PlotError {
    PlotError::Draw {
        path: path.display().to_string(),
        message,
    }
}

/// Write `figure` as a PNG at `path`, atomically.
pub fn save_png<F: Figure>(figure: &F, path: &Path) -> Result<(), PlotError> {
    register_font();
    let (w, h) = figure.size();
    let mut buffer = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        figure.draw(&root).map_err(|m| draw_error(path, m))?;
        root.present()
            .map_err(|e| draw_error(path, e.to_string()))?;
    }
    let img = image::RgbImage::from_raw(w, h, buffer)
        .ok_or_else(|| draw_error(path, "buffer size".into()))?;
    write_png_image(path, &image::DynamicImage::ImageRgb8(img))
}

/// Draw panels side by side into a PNG of `size` (px).
pub fn panels(path: &Path, size: (u32, u32), panels: Vec<Panel>) -> Result<(), PlotError> {
    save_png(&Panels { size, panels }, path)
}

/// Write any image as PNG, atomically.
pub fn write_png_image(path: &Path, img: &image::DynamicImage) -> Result<(), PlotError> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| PlotError::Draw {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
    crate::outputs::write_atomic(path, |w| w.write_all(bytes.get_ref()))?;
    Ok(())
}
