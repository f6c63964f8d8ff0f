//! Text on the figures' rasters, each glyph rasterised once per thread.
//!
//! plotters rasterises every glyph of every label from its outline each
//! time it is drawn (ab_glyph), which was most of the time spent drawing a
//! figure: a campaign draws the same digits and letters thousands of
//! times. [`CachedText`] wraps a backend and draws text as plotters'
//! default `draw_text` does, pixel for pixel, but takes each glyph's
//! coverage from a per-thread cache keyed by character and size. Any other
//! font family goes through the wrapped backend unchanged.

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
pub(super) const FONT_BYTES: &[u8] = include_bytes!("DejaVuSans.ttf");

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

/// A backend whose text goes through the glyph cache.
pub struct CachedText<B>(pub B);

impl<B: DrawingBackend> DrawingBackend for CachedText<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.present()
    }
    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_path(path, style)
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }
    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.0.estimate_text_size(text, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.blit_bitmap(pos, size, src)
    }

    /// plotters-backend's default `draw_text` with plotters' ab_glyph
    /// font's `draw` inlined, the glyphs' coverage from the cache.
    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        if style.family().as_str() != FAMILY {
            return self.0.draw_text(text, style, pos);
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
                        self.0.draw_pixel((x, y), color.mix(f64::from(v)))?;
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
            labels(CachedText(BitMapBackend::with_buffer(&mut cached, (w, h))));
            assert!(plain == cached, "the rasters differ");
        }
        let inked = plain.chunks(3).filter(|p| p != &[255, 255, 255]).count();
        assert!(inked > 2000, "{inked} pixels of text");
    }
}
