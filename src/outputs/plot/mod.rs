//! Figures, drawn with `plotters` into memory and written as PNG atomically.
//!
//! The font (DejaVu Sans, Bitstream Vera licence, beside this file) is built
//! into the binary, so a figure looks the same on a machine without fonts.

use std::path::Path;
use std::sync::Once;

use crate::outputs::Dest;

use plotters::prelude::*;

mod raster;
pub(crate) use raster::FONT_BYTES;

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
        plotters::style::register_font(raster::FAMILY, FontStyle::Normal, raster::FONT_BYTES)
            .map_err(|_| "invalid font")
            .expect("the built-in font parses");
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum Style {
    /// A line through the points.
    #[default]
    Line,
    /// A dot (circle of `width` px) at each point.
    Dots,
    /// A dot at each point with a vertical bar from `lo` to `hi` (the
    /// axes' units, one pair per point).
    ErrorBars(Vec<(f64, f64)>),
}

/// One curve of a panel.
#[derive(Default)]
pub struct Series {
    /// Legend entry; `None`: not in the legend.
    pub label: Option<String>,
    /// Line colour.
    pub colour: RGBColor,
    /// Line width or dot radius (px).
    pub width: u32,
    /// `(x, y)` in the axes' units.
    pub points: Vec<(f64, f64)>,
    /// Line, dots or dots with error bars.
    pub style: Style,
}

/// A vertical line across a panel at `x` (the x-axis' units), labelled.
pub struct Marker {
    /// Where (x-axis units).
    pub x: f64,
    /// Label written beside the line's top.
    pub label: String,
    /// Colour.
    pub colour: RGBColor,
}

/// One panel: axes and curves.
#[derive(Default)]
pub struct Panel {
    /// Caption.
    pub title: String,
    /// x-axis label, with its unit.
    pub x_label: String,
    /// y-axis label, with its unit.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
    /// Vertical markers (a peak, a stop, a window's ends).
    pub markers: Vec<Marker>,
    /// The axes at one scale (a mm across is a mm down): shapes at their
    /// true aspect, the shorter axis widened about its data's centre.
    pub equal_aspect: bool,
    /// Room left and right of the data, a fraction of its x span (points
    /// at the ends drawn whole, not on the frame).
    pub x_margin: f64,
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
    let bars = series.iter().flat_map(|s| match &s.style {
        Style::ErrorBars(b) => s
            .points
            .iter()
            .zip(b)
            .flat_map(|(p, b)| [(p.0, b.0), (p.0, b.1)])
            .collect::<Vec<_>>(),
        _ => Vec::new(),
    });
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .chain(bars)
        .collect();
    for &(x, y) in all.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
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

/// The ranges of `panel` widened so one unit has the same length in px
/// on both axes, for a plotting area of `w` x `h` px.
fn equal_ranges(r: (f64, f64, f64, f64), w: f64, h: f64) -> (f64, f64, f64, f64) {
    let (x0, x1, y0, y1) = r;
    let per_px = ((x1 - x0) / w).max((y1 - y0) / h);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    (
        cx - per_px * w / 2.0,
        cx + per_px * w / 2.0,
        cy - per_px * h / 2.0,
        cy + per_px * h / 2.0,
    )
}

/// The legend's corner: the one whose quarter of the axes holds the fewest
/// data points, so the legend covers as little data as it can.
fn emptiest_corner(series: &[Series], r: (f64, f64, f64, f64)) -> SeriesLabelPosition {
    let (x0, x1, y0, y1) = r;
    let (xm, ym) = (x0 + 0.45 * (x1 - x0), y0 + 0.45 * (y1 - y0));
    let (xn, yn) = (x0 + 0.55 * (x1 - x0), y0 + 0.55 * (y1 - y0));
    let mut counts = [0usize; 4];
    for &(x, y) in series.iter().flat_map(|s| s.points.iter()) {
        counts[0] += usize::from(x <= xm && y >= yn);
        counts[1] += usize::from(x >= xn && y >= yn);
        counts[2] += usize::from(x >= xn && y <= ym);
        counts[3] += usize::from(x <= xm && y <= ym);
    }
    let best = (0..4).min_by_key(|&i| counts[i]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

/// The panel's vertical markers on `chart`, whose axes span `range`: the
/// labels one below the other, so that close markers stay readable, and
/// written left of their line in the axes' right third.
fn draw_markers<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    panel: &Panel,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> Result<(), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let mut row = 0;
    for m in &panel.markers {
        let c = m.colour;
        chart
            .draw_series(LineSeries::new([(m.x, y0), (m.x, y1)], c.stroke_width(1)))
            .map_err(|x| e(&x))?;
        if m.label.is_empty() {
            continue;
        }
        use plotters::style::text_anchor::{HPos, Pos, VPos};
        let anchor = if m.x > x0 + 0.66 * (x1 - x0) {
            Pos::new(HPos::Right, VPos::Top)
        } else {
            Pos::new(HPos::Left, VPos::Top)
        };
        let y = y1 - (0.02 + 0.06 * row as f64) * (y1 - y0);
        row += 1;
        chart
            .draw_series([Text::new(
                format!(" {} ", m.label),
                (m.x, y),
                ("sans-serif", 13).into_font().color(&c).pos(anchor),
            )])
            .map_err(|x| e(&x))?;
    }
    Ok(())
}

/// Draw one panel on `area`.
pub fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let mut range = range_of(&panel.series);
    if panel.equal_aspect {
        // The plotting area: the panel less its margins, caption and labels.
        let (w, h) = area.dim_in_pixel();
        let (pw, ph) = (w as f64 - 24.0 - 64.0, h as f64 - 24.0 - 40.0 - 30.0);
        range = equal_ranges(range, pw.max(10.0), ph.max(10.0));
    }
    let (x0, x1, y0, y1) = range;
    let pad = panel.x_margin * (x1 - x0);
    let (x0, x1) = (x0 - pad, x1 + pad);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(&x))?;
    // The grid in the opaque greys that plotters' default translucent
    // black (0.2 and 0.1) makes on white: an opaque line is a fill, a
    // translucent one a blend of every pixel. One light line between bold
    // ones, not plotters' up to ten: the grid was clutter, and most of
    // what the PNG encoder had to pack (docs/benchmarks.md, session 12).
    chart
        .configure_mesh()
        .bold_line_style(RGBColor(204, 204, 204))
        .light_line_style(RGBColor(230, 230, 230))
        .max_light_lines(1)
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    draw_markers(&mut chart, panel, range)?;
    let mut labelled = false;
    for s in &panel.series {
        let colour = s.colour;
        let width = s.width.max(1);
        let drawn = match &s.style {
            Style::Line => chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    colour.stroke_width(width),
                ))
                .map_err(|x| e(&x))?,
            Style::Dots => chart
                .draw_series(
                    s.points
                        .iter()
                        .map(|&p| Circle::new(p, width, colour.filled())),
                )
                .map_err(|x| e(&x))?,
            Style::ErrorBars(bars) => {
                chart
                    .draw_series(s.points.iter().zip(bars).map(|(&(x, _), &(lo, hi))| {
                        PathElement::new(vec![(x, lo), (x, hi)], colour.stroke_width(2))
                    }))
                    .map_err(|x| e(&x))?;
                chart
                    .draw_series(
                        s.points
                            .iter()
                            .map(|&p| Circle::new(p, width, colour.filled())),
                    )
                    .map_err(|x| e(&x))?
            }
        };
        if let Some(label) = &s.label {
            labelled = true;
            let dots = s.style != Style::Line;
            drawn.label(label.as_str()).legend(
                move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                    if dots {
                        Circle::new((x + 9, y), 4, colour.filled()).into_dyn()
                    } else {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
                            .into_dyn()
                    }
                },
            );
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(emptiest_corner(&panel.series, range))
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
    save_to(Dest::Now, figure, stem)
}

/// [`save`] to `dest`.
pub fn save_to<F: Figure>(dest: Dest, figure: &F, stem: &Path) -> Result<(), PlotError> {
    save_png_to(dest, figure, &stem.with_extension("png"))?;
    let svg_path = stem.with_extension("svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, figure.size()).into_drawing_area();
        figure.draw(&root).map_err(|m| draw_error(&svg_path, m))?;
        root.present()
            .map_err(|e| draw_error(&svg_path, e.to_string()))?;
    }
    dest.write_bytes(&svg_path, svg.into_bytes())?;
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
    save_png_to(Dest::Now, figure, path)
}

/// [`save_png`] to `dest`.
pub fn save_png_to<F: Figure>(dest: Dest, figure: &F, path: &Path) -> Result<(), PlotError> {
    register_font();
    let (w, h) = figure.size();
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    {
        let backend = raster::Raster::on_white(BitMapBackend::with_buffer(&mut buffer, (w, h)));
        let root = backend.into_drawing_area();
        figure.draw(&root).map_err(|m| draw_error(path, m))?;
        root.present()
            .map_err(|e| draw_error(path, e.to_string()))?;
    }
    let img = image::RgbImage::from_raw(w, h, buffer)
        .ok_or_else(|| draw_error(path, "buffer size".into()))?;
    write_png_image_to(dest, path, &image::DynamicImage::ImageRgb8(img))
}

/// Draw panels side by side into a PNG of `size` (px).
pub fn panels(path: &Path, size: (u32, u32), panels: Vec<Panel>) -> Result<(), PlotError> {
    save_png(&Panels { size, panels }, path)
}

/// Write an image of palette indices (one byte a pixel) with its palette
/// (RGB triples) as an indexed PNG, atomically; the same filter and level
/// as [`write_png_image`] (the palette ordered so that neighbouring indices
/// are neighbouring colours, as Paeth's prediction assumes).
pub fn write_indexed_png_to(
    dest: Dest,
    path: &Path,
    indices: &image::GrayImage,
    palette: &[u8],
) -> Result<(), PlotError> {
    let failed = |e: png::EncodingError| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, indices.width(), indices.height());
    encoder.set_color(png::ColorType::Indexed);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_palette(palette);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::Filter::Paeth);
    let mut writer = encoder.write_header().map_err(failed)?;
    writer.write_image_data(indices.as_raw()).map_err(failed)?;
    writer.finish().map_err(failed)?;
    dest.write_bytes(path, bytes)?;
    Ok(())
}

/// Write any image as PNG, atomically.
///
/// Fast deflate: a figure is mostly flat colour, which any level packs
/// well, and the default level cost a third of the outputs' time. Paeth's
/// filter on every row: choosing each row's filter (adaptive) tries all
/// five, 1.4 to 2.6 times the time for files 1 to 4 % smaller (this run's
/// figures); Up and Sub alone made them 1.4 to 3 times larger.
pub fn write_png_image(path: &Path, img: &image::DynamicImage) -> Result<(), PlotError> {
    write_png_image_to(Dest::Now, path, img)
}

/// [`write_png_image`] to `dest`.
pub fn write_png_image_to(
    dest: Dest,
    path: &Path,
    img: &image::DynamicImage,
) -> Result<(), PlotError> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut bytes = Vec::new();
    img.write_with_encoder(PngEncoder::new_with_quality(
        &mut bytes,
        CompressionType::Fast,
        FilterType::Paeth,
    ))
    .map_err(|e| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    dest.write_bytes(path, bytes)?;
    Ok(())
}
