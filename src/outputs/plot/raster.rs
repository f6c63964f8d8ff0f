//! The figures' raster backend: plotters' bitmap with its text and thick
//! lines drawn faster, in the same places.
//!
//! Text: plotters rasterises every glyph of every label from its outline
//! each time it is drawn (ab_glyph), which was most of the time spent
//! drawing a figure: a campaign draws the same digits and letters
//! thousands of times. [`Raster`] draws text as plotters' default
//! `draw_text` does, pixel for pixel, but takes each glyph's coverage from
//! a per-thread cache keyed by character and size. Any other font family
//! goes through the wrapped backend unchanged.
//!
//! Thick lines: plotters strokes a path wider than a pixel as one polygon
//! around the whole path, filled by scanning it row by row against all its
//! edges (a visible part of `spaghetti run`'s cost). A curve is drawn here
//! by scanning each segment on its own instead: pixel by pixel along it, a
//! run of pixels across it, and a disc on each vertex.
//!
//! A raster made white ([`Raster::on_white`]) skips the white fill of the
//! whole of it that every figure starts with, until anything is drawn.

use std::cell::RefCell;
use std::collections::HashMap;
use std::rc::Rc;
use std::sync::LazyLock;

use ab_glyph::{Font, FontRef, ScaleFont};
use plotters::prelude::*;
use plotters_backend::{
    text_anchor::{HPos, VPos},
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

/// The family the figures use, registered with plotters under this name.
pub(super) const FAMILY: &str = "sans-serif";

/// The built-in font's file (DejaVu Sans).
pub(crate) const FONT_BYTES: &[u8] = include_bytes!("DejaVuSans.ttf");

static FONT_REF: LazyLock<FontRef<'static>> =
    LazyLock::new(|| FontRef::try_from_slice(FONT_BYTES).expect("the built-in font parses"));

/// One glyph at one size, as plotters' ab_glyph font draws it at the
/// origin: its coverage per pixel, and the row offset of its box.
struct Glyph {
    y_shift: i32,
    coverage: Vec<(i32, i32, f32)>,
}

/// Glyphs keyed by their size's bits (px) and character; `None` for a
/// character without an outline (a space).
type GlyphCache = HashMap<(u32, char), Option<Rc<Glyph>>>;

thread_local! {
    static GLYPHS: RefCell<GlyphCache> = RefCell::new(HashMap::new());
}

/// Character `c` at `size` (px), rasterised on first use by this thread.
fn glyph(size: f32, c: char) -> Option<Rc<Glyph>> {
    GLYPHS.with_borrow_mut(|cache| {
        cache
            .entry((size.to_bits(), c))
            .or_insert_with(|| {
                let font = FONT_REF.as_scaled(size);
                let outline = font.outline_glyph(font.scaled_glyph(c))?;
                let rect = outline.px_bounds();
                let mut coverage = Vec::new();
                outline.draw(|x, y, v| coverage.push((x as i32, y as i32, v)));
                Some(Rc::new(Glyph {
                    y_shift: (size / 2.0 + rect.min.y) as i32,
                    coverage,
                }))
            })
            .clone()
    })
}

/// A bitmap whose text goes through the glyph cache and whose opaque thick
/// lines are drawn with a brush.
pub struct Raster<'a> {
    bitmap: BitMapBackend<'a>,
    /// Every pixel is still white: a white fill of the whole bitmap (every
    /// figure's first step) has nothing to do.
    white: bool,
}

impl<'a> Raster<'a> {
    /// Drawing on `bitmap`, whatever it holds.
    #[cfg(test)]
    pub fn new(bitmap: BitMapBackend<'a>) -> Self {
        Self {
            bitmap,
            white: false,
        }
    }

    /// Drawing on `bitmap`, whose every pixel the caller made white (a
    /// buffer allocated white is one pass over it; allocated black and
    /// filled white, two).
    pub fn on_white(bitmap: BitMapBackend<'a>) -> Self {
        Self {
            bitmap,
            white: true,
        }
    }
}

impl DrawingBackend for Raster<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.bitmap.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.present()
    }
    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.white = false;
        self.bitmap.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.white = false;
        self.bitmap.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let (w, h) = self.bitmap.get_size();
        let covers = upper_left.0 <= 0
            && upper_left.1 <= 0
            && bottom_right.0 >= w as i32 - 1
            && bottom_right.1 >= h as i32 - 1;
        let c = style.color();
        if self.white && fill && covers && c.rgb == (255, 255, 255) && c.alpha >= 1.0 {
            return Ok(());
        }
        self.white = false;
        self.bitmap.draw_rect(upper_left, bottom_right, style, fill)
    }
    /// A path of width `w` > 1 in an opaque colour: the pixels within half
    /// of `w + 1` of it (plotters' polygon is as wide across a line mostly
    /// across the figure, a pixel less across a steep one), scanned
    /// segment by segment where plotters strokes the whole path as one
    /// polygon: pixel by pixel along the segment's major axis, the run of
    /// pixels along the minor one whose centres lie within `(w + 1) / 2 /
    /// cos` of it (its angle to the major axis), one edge included and not
    /// the other, and on each vertex the disc of pixels as near, to round
    /// the joints. Translucent paths go through plotters (the overlaps
    /// would blend twice).
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.white = false;
        let w = style.stroke_width();
        let c = style.color();
        if w <= 1 || c.alpha < 1.0 {
            return self.bitmap.draw_path(path, style);
        }
        // plotters' polygon reaches w / 2 either side of the centre pixel
        // and fills both of its edges: the figures' lines are w + 1 pixels
        // across, and keep their weight.
        let half = f64::from(w + 1) / 2.0;
        // The disc's pixels about a vertex, found once for the path.
        let r = half as i32;
        let disc: Vec<(i32, i32)> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| f64::from(dx * dx + dy * dy) < half * half)
            .collect();
        let mut previous: Option<BackendCoord> = None;
        for p in path {
            for &(dx, dy) in &disc {
                self.bitmap.draw_pixel((p.0 + dx, p.1 + dy), c)?;
            }
            let Some(a) = previous.replace(p) else {
                continue;
            };
            let (ix, iy) = (p.0 - a.0, p.1 - a.1);
            let steps = ix.abs().max(iy.abs());
            if steps == 0 {
                continue;
            }
            let x_major = ix.abs() >= iy.abs();
            let (from, d) = if x_major { (a.1, iy) } else { (a.0, ix) };
            // The run's half length along the minor axis (px).
            let reach = half * f64::from(ix).hypot(f64::from(iy)) / f64::from(steps);
            for t in 0..=steps {
                let at = f64::from(from) + f64::from(t * d) / f64::from(steps);
                let major = if x_major {
                    a.0 + t * ix.signum()
                } else {
                    a.1 + t * iy.signum()
                };
                // Half open: a run of `2 reach` pixels on average, not one
                // more where `at +- reach` falls on a pixel.
                for j in (at - reach).ceil() as i32..(at + reach).ceil() as i32 {
                    let q = if x_major { (major, j) } else { (j, major) };
                    self.bitmap.draw_pixel(q, c)?;
                }
            }
        }
        Ok(())
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.white = false;
        self.bitmap.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.white = false;
        self.bitmap.fill_polygon(vert, style)
    }
    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.estimate_text_size(text, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.white = false;
        self.bitmap.blit_bitmap(pos, size, src)
    }

    /// plotters-backend's default `draw_text` with plotters' ab_glyph
    /// font's `draw` inlined, the glyphs' coverage from the cache.
    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.white = false;
        if style.family().as_str() != FAMILY {
            return self.bitmap.draw_text(text, style, pos);
        }
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let layout = style
            .layout_box(text)
            .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let ((min_x, min_y), (max_x, max_y)) = layout;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let trans = style.transform();
        let (w, h) = self.get_size();
        let size = style.size() as f32;
        let font = FONT_REF.as_scaled(size);
        let mut x_shift = 0f32;
        let mut prev = None;
        for c in text.chars() {
            if let Some(pc) = prev {
                x_shift += font.kern(font.glyph_id(pc), font.glyph_id(c));
            }
            prev = Some(c);
            if let Some(g) = glyph(size, c) {
                let x_shift = x_shift as i32;
                for &(x, y, v) in &g.coverage {
                    let (x, y) =
                        trans.transform(x + x_shift + dx - min_x, y + g.y_shift + dy - min_y);
                    let (x, y) = (pos.0 + x, pos.1 + y);
                    if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                        self.bitmap.draw_pixel((x, y), color.mix(f64::from(v)))?;
                    }
                }
            }
            x_shift += font.h_advance(font.glyph_id(c));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::style::text_anchor::Pos;

    /// Draw labels of several sizes, anchors, rotations and colours (some
    /// running off the raster) into a raster through `backend`.
    fn labels<DB: DrawingBackend>(backend: DB) {
        super::super::register_font();
        let root = backend.into_drawing_area();
        root.fill(&WHITE).unwrap();
        let texts = [
            "force (N)",
            "0.25",
            "-1e-3",
            "u360_r01: extrusion force",
            "L/l = 7.84",
        ];
        let anchors = [
            Pos::new(HPos::Left, VPos::Top),
            Pos::new(HPos::Center, VPos::Center),
            Pos::new(HPos::Right, VPos::Bottom),
        ];
        let turns = [
            FontTransform::None,
            FontTransform::Rotate90,
            FontTransform::Rotate270,
        ];
        for (i, text) in texts.iter().enumerate() {
            for (j, anchor) in anchors.iter().enumerate() {
                let size = [13.0, 14.0, 20.0][j];
                let style = (FAMILY, size)
                    .into_font()
                    .transform(turns[(i + j) % 3].clone())
                    .color(&RGBColor(200, 30 * i as u8, 0).mix(0.4 + 0.3 * j as f64))
                    .pos(*anchor);
                let at = (-20 + 70 * i as i32, 10 + 45 * j as i32);
                root.draw_text(text, &style, at).unwrap();
            }
        }
        root.present().unwrap();
    }

    #[test]
    fn cached_glyphs_draw_the_pixels_plotters_draws() {
        let (w, h) = (300u32, 160u32);
        let mut plain = vec![0u8; (w * h * 3) as usize];
        let mut cached = plain.clone();
        labels(BitMapBackend::with_buffer(&mut plain, (w, h)));
        // Twice: the second draws every glyph from the cache.
        for _ in 0..2 {
            labels(Raster::new(BitMapBackend::with_buffer(&mut cached, (w, h))));
            assert!(plain == cached, "the rasters differ");
        }
        let inked = plain.chunks(3).filter(|p| p != &[255, 255, 255]).count();
        assert!(inked > 2000, "{inked} pixels of text");
    }

    #[test]
    fn a_raster_made_white_skips_only_the_white_fill_it_does_not_need() {
        // The same drawing on a black buffer and on one made white: the
        // same pixels, so the whole white fill was skipped only where it
        // had nothing to do. Then fills that must happen (a partial one, a
        // coloured one, one after something was drawn) do.
        type Then<'a> = &'a dyn Fn(&DrawingArea<Raster, plotters::coord::Shift>);
        let (w, h) = (120u32, 80u32);
        let draw = |raster: Raster, then: Then| {
            let root = raster.into_drawing_area();
            root.fill(&WHITE).unwrap();
            root.draw(&Rectangle::new([(10, 10), (40, 30)], RED.filled()))
                .unwrap();
            then(&root);
            root.present().unwrap();
        };
        let cases: [Then; 3] = [&|_| {}, &|root| root.fill(&WHITE).unwrap(), &|root| {
            root.draw(&Rectangle::new([(0, 0), (60, 79)], WHITE.filled()))
                .unwrap()
        }];
        for then in cases {
            let mut black = vec![0u8; (w * h * 3) as usize];
            let mut white = vec![255u8; (w * h * 3) as usize];
            draw(
                Raster::new(BitMapBackend::with_buffer(&mut black, (w, h))),
                then,
            );
            draw(
                Raster::on_white(BitMapBackend::with_buffer(&mut white, (w, h))),
                then,
            );
            assert!(black == white, "the rasters differ");
        }
        // A coloured fill of a white raster is drawn.
        let mut white = vec![255u8; (w * h * 3) as usize];
        Raster::on_white(BitMapBackend::with_buffer(&mut white, (w, h)))
            .into_drawing_area()
            .fill(&BLUE)
            .unwrap();
        assert!(white.chunks(3).all(|p| p == [0, 0, 255]));
    }

    #[test]
    fn a_thick_line_paints_the_pixels_within_its_half_width() {
        // Random smooth curves of widths 2 to 4, drawn w + 1 pixels across
        // as plotters does: every pixel whose centre is nearer the path
        // than (w + 1) / 2 is painted, none farther by more than half a
        // pixel of rounding, and as many as the band's area within 15 %
        // (short paths, whose joints and ends count).
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (w, h) = (240u32, 180u32);
        let mut worst: f64 = 0.0;
        for trial in 0..30 {
            let width = 2 + trial % 3;
            // Inside the raster, away from its edges (where the backend
            // clips lines onto them).
            let inside =
                |p: &(i32, i32)| p.0 >= 6 && p.1 >= 6 && p.0 < w as i32 - 6 && p.1 < h as i32 - 6;
            let path = loop {
                // Any direction: mostly across, mostly down, and between.
                let mut angle = std::f64::consts::TAU * rng.random::<f64>();
                let (mut x, mut y) = (120.0f64, 90.0f64);
                let mut path = vec![(x as i32, y as i32)];
                for _ in 0..16 {
                    angle += 0.5 * (rng.random::<f64>() - 0.5);
                    let step = 3.0 + 6.0 * rng.random::<f64>();
                    x += step * angle.cos();
                    y += step * angle.sin();
                    path.push((x.round() as i32, y.round() as i32));
                }
                if path.iter().all(inside) {
                    break path;
                }
            };
            let mut raster = vec![255u8; (w * h * 3) as usize];
            Raster::new(BitMapBackend::with_buffer(&mut raster, (w, h)))
                .draw_path(path.iter().copied(), &Color::stroke_width(&BLUE, width))
                .unwrap();
            let ours: Vec<bool> = raster.chunks(3).map(|p| p != [255, 255, 255]).collect();
            // Distance (px) from a pixel's centre to the path.
            let distance = |k: usize| {
                let (px, py) = ((k % w as usize) as f64, (k / w as usize) as f64);
                path.windows(2)
                    .map(|s| {
                        let (ax, ay) = (f64::from(s[0].0), f64::from(s[0].1));
                        let (bx, by) = (f64::from(s[1].0), f64::from(s[1].1));
                        let (dx, dy) = (bx - ax, by - ay);
                        let t = (((px - ax) * dx + (py - ay) * dy)
                            / (dx * dx + dy * dy).max(1e-12))
                        .clamp(0.0, 1.0);
                        (px - ax - t * dx).hypot(py - ay - t * dy)
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            let across = f64::from(width + 1);
            let reach = across / 2.0 + 0.5;
            for (k, &inked) in ours.iter().enumerate() {
                let d = distance(k);
                assert!(
                    !inked || d <= reach,
                    "trial {trial}: pixel {k} painted {d:.2} px from the path"
                );
                assert!(
                    inked || d >= across / 2.0 - 1e-9,
                    "trial {trial}: pixel {k} unpainted {d:.2} px from the path"
                );
            }
            // The band's area: its width times the path's length, and the
            // round ends (px^2).
            let length: f64 = path
                .windows(2)
                .map(|s| f64::from(s[1].0 - s[0].0).hypot(f64::from(s[1].1 - s[0].1)))
                .sum();
            let area = across * length + std::f64::consts::PI * across * across / 4.0;
            let inked = ours.iter().filter(|&&p| p).count() as f64;
            worst = worst.max((inked / area - 1.0).abs());
        }
        eprintln!(
            "pixels painted against the band's area: within {:.1} %",
            100.0 * worst
        );
        assert!(worst < 0.15, "{worst}");
    }
}
