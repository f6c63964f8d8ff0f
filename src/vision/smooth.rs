//! The darkness smoothed by a separable Gaussian, computed lazily: only
//! the pieces of rows that the tracer reads (the wire and its border, and
//! a few bands of rows for the noise), where filtering the whole view
//! spent most of the tracer's time on pixels nobody looked at.
//!
//! A piece is `LANES` consecutive outputs of one row, summed tap by tap in
//! registers (on AVX2 when the CPU has it: each kernel is called through a
//! function compiled for it, see [`crate::simd`]), and stored only once computed:
//! nothing the size of the view is cleared or filled. A piece smoothed
//! along its row is computed from the source's pixels it spans and the
//! kernel's radius on either side, written for it alone: no row of the
//! image is kept (the rows kept, padded, were the largest part of the
//! tracer's memory, which had outgrown a core's L2 cache and evicted the
//! decoder's buffers between frames). Borders are clamped with copies of
//! the end pixels, so that every output is the same sum of products in the
//! same order as a whole-image filter with clamped borders computes: the
//! results do not depend on which pieces were asked for, in which order,
//! or on the instruction set.

/// Outputs computed together: four AVX2 vectors (eight SSE ones), four
/// independent chains of additions, enough to hide their latency.
pub const LANES: usize = 32;

/// Marks a piece not computed yet.
const NONE: u32 = u32::MAX;

/// `LANES` consecutive values of one row.
pub type Piece = [f32; LANES];

/// Where a [`Smoothed`]'s image comes from, a piece of a row at a time.
pub trait Rows {
    /// Write columns `c..c + out.len()` of row `r` of the image (within
    /// its width). Called for each piece of a row the first time it is
    /// needed, with the kernel's radius of its neighbours. Implementations
    /// should be `#[inline(always)]`, so that they are compiled into the
    /// AVX2 path too.
    fn fill(&mut self, r: usize, c: usize, out: &mut [f32]);
}

/// A whole image, row-major.
pub struct ImageRows<'a> {
    image: &'a [f32],
    w: usize,
}

impl Rows for ImageRows<'_> {
    #[inline(always)]
    fn fill(&mut self, r: usize, c: usize, out: &mut [f32]) {
        let start = r * self.w + c;
        out.copy_from_slice(&self.image[start..start + out.len()]);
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
    /// Scratch: the source's pixels a piece smoothed along its row reads,
    /// `across.len() / 2` either side of it, clamped to the row.
    input: Vec<f32>,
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
        let avx2 = crate::simd::has_avx2();
        Self {
            source,
            w,
            h,
            across: across.to_vec(),
            along: along.to_vec(),
            pieces,
            input: vec![0.0; LANES + across.len() - 1],
            // Room for the whole image, reserved, not written (a wire
            // leaves most of a view alone): a store that grew moved all
            // it held.
            row_index: vec![NONE; pieces * h],
            row_store: Vec::with_capacity(pieces * h),
            both_index: vec![NONE; pieces * h],
            both_store: Vec::with_capacity(pieces * h),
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
        // Summed in place, in the store's next slot (a piece summed on the
        // stack and pushed was copied twice).
        self.both_store.push([0.0; LANES]);
        let i = self.both_store.len() - 1;
        down_piece(
            self.avx2,
            &self.row_store,
            &sources,
            &self.along,
            &mut self.both_store[i],
        );
        self.sources = sources;
        let i = i as u32;
        self.both_index[r * self.pieces + p] = i;
        i
    }

    fn compute_row(&mut self, r: usize, p: usize) -> u32 {
        // Columns p * LANES - ra .. p * LANES + LANES + ra of the row, those
        // outside it clamped to its ends (past the end of the last piece,
        // the outputs are past the width: meaningless, whatever they read).
        let ra = (self.across.len() / 2) as isize;
        let first = (p * LANES) as isize - ra;
        let end = first + self.input.len() as isize;
        // The columns inside the row, a..b, are input[lo..hi] (never empty:
        // the piece starts inside the row).
        let (a, b) = (first.max(0), end.min(self.w as isize));
        let (lo, hi) = ((a - first) as usize, (b - first) as usize);
        let input = &mut self.input;
        fill(
            self.avx2,
            &mut self.source,
            r,
            a as usize,
            &mut input[lo..hi],
        );
        let (left, right) = (input[lo], input[hi - 1]);
        input[..lo].fill(left);
        input[hi..].fill(right);
        self.row_store.push([0.0; LANES]);
        let i = self.row_store.len() - 1;
        along_piece(self.avx2, input, &self.across, &mut self.row_store[i]);
        let i = i as u32;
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
    /// Columns `c..c + out.len()` of row `r` of `source`'s image into `out`.
    fn fill<S: Rows>(source: &mut S, r: usize, c: usize, out: &mut [f32]) {
        source.fill(r, c, out)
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
