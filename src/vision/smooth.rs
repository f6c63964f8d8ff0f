//! The darkness smoothed by a separable Gaussian, computed lazily: only
//! the pieces of rows that the tracer reads (the wire and its border, and
//! a few bands of rows for the noise), where filtering the whole view
//! spent most of the tracer's time on pixels nobody looked at.
//!
//! A piece is `LANES` consecutive outputs of one row, summed tap by tap in
//! registers (on AVX2 when the CPU has it: each kernel is called through a
//! function compiled for it, see [`crate::simd`]), and stored only once computed:
//! nothing the size of the view is cleared or filled. Borders are clamped
//! by padding each row with copies of its end pixels, so that every output
//! is the same sum of products in the same order as a whole-image filter
//! with clamped borders computes: the results do not depend on which
//! pieces were asked for, in which order, or on the instruction set.

/// Outputs computed together: four AVX2 vectors (eight SSE ones), four
/// independent chains of additions, enough to hide their latency.
pub const LANES: usize = 32;

/// Marks a piece not computed yet.
const NONE: u32 = u32::MAX;

/// `LANES` consecutive values of one row.
pub type Piece = [f32; LANES];

/// Where a [`Smoothed`]'s image comes from, a row at a time.
pub trait Rows {
    /// Write row `r` of the image (`out.len()` pixels, the image's width).
    /// Called once per row, the first time it is needed. Implementations
    /// should be `#[inline(always)]`, so that they are compiled into the
    /// AVX2 path too.
    fn fill(&mut self, r: usize, out: &mut [f32]);
}

/// A whole image, row-major.
pub struct ImageRows<'a> {
    image: &'a [f32],
    w: usize,
}

impl Rows for ImageRows<'_> {
    #[inline(always)]
    fn fill(&mut self, r: usize, out: &mut [f32]) {
        out.copy_from_slice(&self.image[r * self.w..(r + 1) * self.w]);
    }
}

/// A row-major image, itself computed row by row on demand by `F`, and
/// smoothed on demand.
pub struct Smoothed<F> {
    /// Writes the image's rows.
    source: F,
    w: usize,
    h: usize,
    across: Vec<f32>,
    along: Vec<f32>,
    /// Pieces per row.
    pieces: usize,
    /// Row length of `padded`.
    padded_w: usize,
    /// The image's rows, once asked for, each padded with
    /// `across.len() / 2` copies of its first pixel before it and of its
    /// last pixel after it, then zeros up to whole pieces; and where each
    /// row starts in it, or NONE.
    padded: Vec<f32>,
    padded_index: Vec<u32>,
    /// Where each piece (row-major) smoothed along its row is in
    /// `row_store`, or NONE.
    row_index: Vec<u32>,
    row_store: Vec<Piece>,
    /// The same smoothed both ways.
    both_index: Vec<u32>,
    both_store: Vec<Piece>,
    /// Scratch: where each tap's row piece is.
    sources: Vec<u32>,
    avx2: bool,
}

impl<F: Rows> Smoothed<F> {
    /// A `w x h` image whose rows `source` writes, to be smoothed by
    /// `across` along its rows and by `along` down its columns (odd,
    /// centred kernels). Rows are written when first needed.
    pub fn new(w: usize, h: usize, across: &[f32], along: &[f32], source: F) -> Self {
        assert!(across.len() % 2 == 1 && along.len() % 2 == 1, "odd kernels");
        assert!(w > 0 && h > 0, "an empty image");
        // The stores' indices are u32.
        assert!(
            (w + across.len()) * h < u32::MAX as usize / 2,
            "an image too large"
        );
        let pieces = w.div_ceil(LANES);
        let ra = across.len() / 2;
        let padded_w = pieces * LANES + 2 * ra;
        let avx2 = crate::simd::has_avx2();
        Self {
            source,
            w,
            h,
            across: across.to_vec(),
            along: along.to_vec(),
            pieces,
            padded_w,
            // Room for half the image without moving it (reserved, not
            // written: a wire leaves most of a view alone).
            padded: Vec::with_capacity(padded_w * h / 2),
            padded_index: vec![NONE; h],
            row_index: vec![NONE; pieces * h],
            row_store: Vec::with_capacity(pieces * h / 2),
            both_index: vec![NONE; pieces * h],
            both_store: Vec::with_capacity(pieces * h / 2),
            sources: vec![0; along.len()],
            avx2,
        }
    }

    /// Width and height (px).
    pub fn size(&self) -> (usize, usize) {
        (self.w, self.h)
    }

    /// The smoothed value at row `r`, column `c`.
    #[inline]
    pub fn get(&mut self, r: usize, c: usize) -> f32 {
        self.piece(r, c / LANES)[c % LANES]
    }

    /// Pieces per row: a row's pixels `LANES * p .. LANES * (p + 1)` are
    /// its piece `p` (the last one padded past the width).
    pub fn pieces(&self) -> usize {
        self.pieces
    }

    /// Piece `p` of row `r`, smoothed: the values of columns
    /// `LANES * p ..`, those past the width meaningless.
    #[inline]
    pub fn piece(&mut self, r: usize, p: usize) -> &Piece {
        let slot = r * self.pieces + p;
        let mut i = self.both_index[slot];
        if i == NONE {
            i = self.compute_both(r, p);
        }
        &self.both_store[i as usize]
    }

    /// The whole smoothed image, row-major.
    pub fn into_image(mut self) -> Vec<f32> {
        let (w, h) = (self.w, self.h);
        let mut out = Vec::with_capacity(w * h);
        for r in 0..h {
            for c in 0..w {
                out.push(self.get(r, c));
            }
        }
        out
    }

    #[inline(never)]
    fn compute_both(&mut self, r: usize, p: usize) -> u32 {
        let rb = self.along.len() / 2;
        let h = self.h;
        let mut sources = std::mem::take(&mut self.sources);
        for (k, source) in sources.iter_mut().enumerate() {
            let rr = (r + k).saturating_sub(rb).min(h - 1);
            let mut i = self.row_index[rr * self.pieces + p];
            if i == NONE {
                i = self.compute_row(rr, p);
            }
            *source = i;
        }
        let mut out = [0.0f32; LANES];
        down_piece(self.avx2, &self.row_store, &sources, &self.along, &mut out);
        self.sources = sources;
        self.both_store.push(out);
        let i = (self.both_store.len() - 1) as u32;
        self.both_index[r * self.pieces + p] = i;
        i
    }

    /// Row `r` of the image, padded: where it starts in `padded`.
    fn padded_row(&mut self, r: usize) -> usize {
        if self.padded_index[r] == NONE {
            let (ra, w) = (self.across.len() / 2, self.w);
            let start = self.padded.len();
            self.padded.resize(start + self.padded_w, 0.0);
            let row = &mut self.padded[start..];
            fill(self.avx2, &mut self.source, r, &mut row[ra..ra + w]);
            let (first, last) = (row[ra], row[ra + w - 1]);
            row[..ra].fill(first);
            row[ra + w..ra + w + ra].fill(last);
            self.padded_index[r] = start as u32;
        }
        self.padded_index[r] as usize
    }

    fn compute_row(&mut self, r: usize, p: usize) -> u32 {
        let start = self.padded_row(r) + p * LANES;
        let input = &self.padded[start..start + LANES + self.across.len() - 1];
        let mut out = [0.0f32; LANES];
        along_piece(self.avx2, input, &self.across, &mut out);
        self.row_store.push(out);
        let i = (self.row_store.len() - 1) as u32;
        self.row_index[r * self.pieces + p] = i;
        i
    }
}

crate::simd::dispatch! {
    /// `out[l] = sum over k of across[k] * input[l + k]`, in the order of k.
    fn along_piece(input: &[f32], across: &[f32], out: &mut Piece) {
        let mut acc = [0.0f32; LANES];
        for (k, &wk) in across.iter().enumerate() {
            let x = &input[k..k + LANES];
            for l in 0..LANES {
                acc[l] += wk * x[l];
            }
        }
        *out = acc;
    }
}

crate::simd::dispatch! {
    /// `out[l] = sum over k of along[k] * store[sources[k]][l]`, taps in
    /// pairs (`acc += wa * a + wb * b`).
    fn down_piece(store: &[Piece], sources: &[u32], along: &[f32], out: &mut Piece) {
        let mut acc = [0.0f32; LANES];
        let mut k = 0;
        while k + 1 < along.len() {
            let (wa, wb) = (along[k], along[k + 1]);
            let (a, b) = (&store[sources[k] as usize], &store[sources[k + 1] as usize]);
            for l in 0..LANES {
                acc[l] += wa * a[l] + wb * b[l];
            }
            k += 2;
        }
        if k < along.len() {
            let (wk, a) = (along[k], &store[sources[k] as usize]);
            for l in 0..LANES {
                acc[l] += wk * a[l];
            }
        }
        *out = acc;
    }
}

crate::simd::dispatch! {
    /// Row `r` of `source`'s image into `out`.
    fn fill<S: Rows>(source: &mut S, r: usize, out: &mut [f32]) {
        source.fill(r, out)
    }
}

/// A whole row-major `w x h` image as a [`Smoothed`].
pub fn from_image<'a>(
    image: &'a [f32],
    w: usize,
    h: usize,
    across: &[f32],
    along: &[f32],
) -> Smoothed<ImageRows<'a>> {
    Smoothed::new(w, h, across, along, ImageRows { image, w })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_bits_with_and_without_avx2() {
        let (w, h) = (70usize, 30usize);
        let image: Vec<f32> = (0..w * h).map(|i| ((i * 53) % 17) as f32 * 0.3).collect();
        let k = [0.1f32, 0.2, 0.4, 0.2, 0.1];
        let mut fast = from_image(&image, w, h, &k, &k);
        let mut plain = from_image(&image, w, h, &k, &k);
        plain.avx2 = false;
        for r in 0..h {
            for c in 0..w {
                assert_eq!(fast.get(r, c).to_bits(), plain.get(r, c).to_bits());
            }
        }
    }
}
