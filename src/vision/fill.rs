//! The wire is what is connected to the nozzle's outlet: the pixels above
//! the threshold 8-connected to seeds just below the outlet, found as runs
//! of each row ([`flood_fill`], tested against a pixel-by-pixel fill). Only
//! the wire and its border are looked at; dust, the tank edge and anything
//! else dark but apart from the wire is never reached.

use super::smooth::{self, Smoothed, LANES};

/// A maximal run of wire pixels in one row: `(row, first col, last col)`.
pub(super) type Run = (usize, usize, usize);

/// Which pixels of a [`Smoothed`] are above a threshold, one bit per pixel
/// (a piece's `LANES` pixels in one word, computed when first asked), and
/// which of them the flood fill has reached.
struct AboveMask<'s, F> {
    values: &'s mut Smoothed<F>,
    threshold: f32,
    w: usize,
    pieces: usize,
    /// Per piece (row-major): its bits, or [`NO_BITS`] when not computed.
    bits: Vec<u64>,
    /// Per piece: the pixels already in the wire.
    reached: Vec<u32>,
}

/// Marks a piece's bits not computed yet (a real mask fits in 32 bits).
const NO_BITS: u64 = u64::MAX;

// A piece's pixels are the bits of one u32.
const _: () = assert!(LANES == 32);

impl<'s, F: smooth::Rows> AboveMask<'s, F> {
    fn new(values: &'s mut Smoothed<F>, threshold: f32) -> Self {
        let ((w, h), pieces) = (values.size(), values.pieces());
        Self {
            values,
            threshold,
            w,
            pieces,
            bits: vec![NO_BITS; pieces * h],
            reached: vec![0; pieces * h],
        }
    }

    /// The above-threshold bits of piece `p` of row `r` (bit `l` is column
    /// `LANES * p + l`; none past the width).
    #[inline]
    fn piece(&mut self, r: usize, p: usize) -> u32 {
        let slot = r * self.pieces + p;
        if self.bits[slot] == NO_BITS {
            let values = self.values.piece(r, p);
            let mut m = 0u32;
            for (l, &v) in values.iter().enumerate() {
                m |= u32::from(v > self.threshold) << l;
            }
            let valid = (self.w - p * LANES).min(LANES);
            if valid < LANES {
                m &= (1u32 << valid) - 1;
            }
            self.bits[slot] = u64::from(m);
        }
        self.bits[slot] as u32
    }

    /// The maximal run of above-threshold pixels of row `r` through column
    /// `c` (which is above it).
    fn run_through(&mut self, r: usize, c: usize) -> (usize, usize) {
        // Down from c: the ones at and below c's bit, piece by piece.
        let mut a = c;
        loop {
            let (p, l) = (a / LANES, a % LANES);
            // (The shift fills with zeros, counted as ones: hence the cap.)
            let ones = ((!self.piece(r, p) << (LANES - 1 - l)).leading_zeros() as usize).min(l + 1);
            a -= ones - 1;
            if ones <= l || p == 0 {
                break;
            }
            // The run reaches the piece's first pixel: is the one before it above?
            if self.piece(r, p - 1) >> (LANES - 1) & 1 == 0 {
                break;
            }
            a -= 1;
        }
        let mut b = c;
        loop {
            let (p, l) = (b / LANES, b % LANES);
            let ones = ((!self.piece(r, p) >> l).trailing_zeros() as usize).min(LANES - l);
            b += ones - 1;
            if l + ones < LANES || p + 1 == self.pieces {
                break;
            }
            if self.piece(r, p + 1) & 1 == 0 {
                break;
            }
            b += 1;
        }
        (a, b)
    }

    /// Mark columns `a..=b` of row `r` reached.
    fn reach(&mut self, r: usize, a: usize, b: usize) {
        for p in a / LANES..=b / LANES {
            self.reached[r * self.pieces + p] |= piece_span(p, a, b);
        }
    }

    /// The first column of `from..=to` in row `r` above the threshold and
    /// not reached yet.
    fn first_new(&mut self, r: usize, from: usize, to: usize) -> Option<usize> {
        for p in from / LANES..=to / LANES {
            let span = piece_span(p, from, to);
            let new = self.piece(r, p) & !self.reached[r * self.pieces + p] & span;
            if new != 0 {
                return Some(p * LANES + new.trailing_zeros() as usize);
            }
        }
        None
    }
}

/// The bits of piece `p` that are columns `a..=b` (which overlap it).
fn piece_span(p: usize, a: usize, b: usize) -> u32 {
    let lo = a.max(p * LANES) - p * LANES;
    let hi = b.min(p * LANES + LANES - 1) - p * LANES;
    (u32::MAX >> (LANES - 1 - (hi - lo))) << lo
}

/// The pixels above `threshold` 8-connected to `seeds` (indices into the
/// row-major image), as maximal runs of each row, sorted by row and column.
/// The fill moves by runs: a run reaches, in the rows above and below it,
/// every run that overlaps it or touches its corners. Only the wire and its
/// border are looked at, where labelling every component of the view would
/// look at every pixel; and a piece's comparisons with the threshold are
/// made at once, into a word of bits, where a pixel-by-pixel fill spent a
/// third of the tracer's time on its eight neighbours' branches.
pub(super) fn flood_fill(
    values: &mut Smoothed<impl smooth::Rows>,
    threshold: f32,
    seeds: &[usize],
) -> Vec<Run> {
    let (w, h) = values.size();
    let mut mask = AboveMask::new(values, threshold);
    let mut stack: Vec<Run> = Vec::with_capacity(64);
    let mut runs: Vec<Run> = Vec::with_capacity(2 * h);
    for &s in seeds {
        let (r, c) = (s / w, s % w);
        if mask.first_new(r, c, c).is_some() {
            let (a, b) = mask.run_through(r, c);
            mask.reach(r, a, b);
            stack.push((r, a, b));
        }
    }
    while let Some((r, a, b)) = stack.pop() {
        runs.push((r, a, b));
        let (lo, hi) = (a.saturating_sub(1), (b + 1).min(w - 1));
        for rr in [r.wrapping_sub(1), r + 1] {
            if rr >= h {
                continue;
            }
            let mut from = lo;
            while from <= hi {
                let Some(c) = mask.first_new(rr, from, hi) else {
                    break;
                };
                let (ra, rb) = mask.run_through(rr, c);
                mask.reach(rr, ra, rb);
                stack.push((rr, ra, rb));
                from = rb + 2;
            }
        }
    }
    // By row (a counting sort over the rows the runs span: few and
    // known), then by column within each row (most rows hold one run).
    let Some(top) = runs.iter().map(|run| run.0).min() else {
        return runs;
    };
    let rows = runs.iter().map(|run| run.0).max().unwrap_or(top) - top + 1;
    let mut starts = vec![0usize; rows + 1];
    for run in &runs {
        starts[run.0 - top + 1] += 1;
    }
    for r in 0..rows {
        starts[r + 1] += starts[r];
    }
    let mut sorted = vec![(0, 0, 0); runs.len()];
    let mut next = starts.clone();
    for run in runs {
        sorted[next[run.0 - top]] = run;
        next[run.0 - top] += 1;
    }
    for r in 0..rows {
        if starts[r + 1] - starts[r] > 1 {
            sorted[starts[r]..starts[r + 1]].sort_unstable();
        }
    }
    sorted
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::testing::xorshift;

    #[test]
    fn flood_fill_keeps_only_what_touches_the_seeds() {
        // Two blobs; the seed is in the first.
        let (w, h) = (8usize, 5usize);
        let mut v = vec![0.0f32; w * h];
        for i in [9, 10, 17, 18, 26, 14, 15, 23] {
            v[i] = 1.0;
        }
        // Unsmoothed (one-tap kernels): the values as they are.
        let mut values = smooth::from_image(&v, w, h, &[1.0], &[1.0]);
        let runs = flood_fill(&mut values, 0.5, &[9]);
        assert_eq!(runs, vec![(1, 1, 2), (2, 1, 2), (3, 2, 2)]);
    }

    /// The pixel-by-pixel 8-connected fill the run fill replaced: the
    /// pixels it reaches, per row.
    fn pixel_fill(v: &[f32], w: usize, h: usize, t: f32, seeds: &[usize]) -> Vec<Vec<bool>> {
        let mut inside = vec![vec![false; w]; h];
        let mut stack: Vec<(usize, usize)> = seeds.iter().map(|&s| (s / w, s % w)).collect();
        while let Some((r, c)) = stack.pop() {
            if inside[r][c] || v[r * w + c] <= t {
                continue;
            }
            inside[r][c] = true;
            for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                    stack.push((rr, cc));
                }
            }
        }
        inside
    }

    #[test]
    fn the_run_fill_reaches_the_pixels_an_eight_connected_fill_does() {
        // Random fields over several pieces' widths (runs across pieces'
        // borders, a last piece cut short), thresholds leaving from sparse
        // specks to one big component, seeds anywhere.
        let mut next = xorshift(0x9e37_79b9);
        for (w, h) in [
            (8usize, 5usize),
            (LANES, 9),
            (LANES + 1, 7),
            (3 * LANES - 5, 20),
            (70, 40),
        ] {
            for t in [0.3f32, 0.5, 0.7] {
                let v: Vec<f32> = (0..w * h)
                    .map(|_| (next() % 1000) as f32 / 1000.0)
                    .collect();
                let seeds: Vec<usize> = (0..4)
                    .map(|_| next() as usize % (w * h))
                    .filter(|&s| v[s] > t)
                    .collect();
                let truth = pixel_fill(&v, w, h, t, &seeds);
                let mut values = smooth::from_image(&v, w, h, &[1.0], &[1.0]);
                let runs = flood_fill(&mut values, t, &seeds);
                let mut ours = vec![vec![false; w]; h];
                for &(r, a, b) in &runs {
                    for (c, pixel) in ours[r].iter_mut().enumerate().take(b + 1).skip(a) {
                        assert!(!*pixel, "{w}x{h}: pixel ({r}, {c}) in two runs");
                        *pixel = true;
                    }
                    // Maximal: the pixels either side are below.
                    assert!(a == 0 || v[r * w + a - 1] <= t);
                    assert!(b == w - 1 || v[r * w + b + 1] <= t);
                }
                assert_eq!(ours, truth, "{w}x{h} at {t}");
                let mut sorted = runs.clone();
                sorted.sort_unstable();
                assert_eq!(runs, sorted);
            }
        }
    }
}
