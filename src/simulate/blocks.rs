//! LU factorisation of the simulator's almost-block-diagonal Newton systems.
//!
//! The discrete boundary-value problem has, in equation order, 3 conditions
//! on the first node, then 6 equations per interval coupling node `i` and
//! `i + 1` (`A_i u_i + B_i u_{i+1}`), then 3 conditions on the last node.
//! This is a banded matrix (8 sub- and super-diagonals); Gaussian elimination
//! with partial pivoting on it only ever mixes the 9 rows of one stage (the 3
//! left over from the previous stage and the 6 of the interval), so it is
//! done stage by stage on fixed 9 x 12 blocks: the same pivots as a banded
//! LU (hence the same stability), on fixed-size arrays instead of a band 25
//! wide. Factorising costs under 600 multiply-adds per node (whole 12-wide
//! rows, which vectorise) and solving about 110: linear in the number of
//! nodes.

// Index loops read as the textbook elimination they implement.
#![allow(clippy::needless_range_loop)]

/// Unknowns per node.
const N: usize = 6;
/// Boundary conditions at each end.
const HALF: usize = 3;
/// Rows of one elimination stage: the carried rows and one interval's.
const ROWS: usize = HALF + N;

/// A 6 x 6 block, rows of columns.
pub type Block = [[f64; N]; N];

/// The Newton matrix of a problem with `nodes` nodes: the end conditions and
/// one `(A_i, B_i)` pair per interval.
#[derive(Debug, Clone, Default)]
pub struct BlockSystem {
    /// Conditions on the first node (3 x 6).
    pub first: [[f64; N]; HALF],
    /// Per interval, the derivatives of its 6 equations with respect to its
    /// first node (`A_i`) and its second node (`B_i`).
    pub intervals: Vec<(Block, Block)>,
    /// Conditions on the last node (3 x 6).
    pub last: [[f64; N]; HALF],
}

/// Why the factorisation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the Newton matrix is singular at unknown {column}")]
pub struct Singular {
    /// Global index of the unknown without a usable pivot.
    pub column: usize,
}

/// One eliminated stage: the 9 x 12 working block after elimination (its
/// first 6 rows hold `U_i | G_i`, the entries below the diagonal of its first
/// 6 columns the multipliers) and the row interchange made for each column.
#[derive(Debug, Clone)]
struct Stage {
    w: [[f64; 2 * N]; ROWS],
    swaps: [u8; N],
}

/// The factors of a [`BlockSystem`].
#[derive(Debug, Clone, Default)]
pub struct BlockLu {
    stages: Vec<Stage>,
    /// The final 6 x 6 system on the last node, factorised.
    tail: [[f64; N]; N],
    tail_swaps: [u8; N],
}

/// Gaussian elimination with partial pivoting of the first 6 columns of the
/// block `w`, recording the row interchanges in `swaps`. `first_column` is
/// the global index of the block's first unknown, for the error.
#[inline(always)]
fn eliminate<const C: usize>(
    w: &mut [[f64; C]],
    swaps: &mut [u8; N],
    first_column: usize,
) -> Result<(), Singular> {
    for k in 0..N {
        let mut p = k;
        let mut best = w[k][k].abs();
        for (i, row) in w.iter().enumerate().skip(k + 1) {
            if row[k].abs() > best {
                best = row[k].abs();
                p = i;
            }
        }
        // An exactly zero (or non-finite) pivot column: a nearly singular
        // matrix shows instead as a huge update, which Newton's method
        // rejects.
        if best == 0.0 || !best.is_finite() {
            return Err(Singular {
                column: first_column + k,
            });
        }
        swaps[k] = p as u8;
        if p != k {
            // Only the columns from k on: the multipliers already stored to
            // the left stay with their elimination step, as the solve
            // applies interchange and elimination step by step.
            let (upper, lower) = w.split_at_mut(p);
            upper[k][k..].swap_with_slice(&mut lower[0][k..]);
        }
        // The pivot row with its first k + 1 entries zeroed, so the update
        // below runs over whole rows (a fixed trip count the compiler
        // vectorises) without touching the stored multipliers.
        let mut pivot_row = w[k];
        let inverse = 1.0 / pivot_row[k];
        pivot_row[..=k].fill(0.0);
        for row in w.iter_mut().skip(k + 1) {
            let l = row[k] * inverse;
            for (x, p) in row.iter_mut().zip(&pivot_row) {
                *x -= l * p;
            }
            row[k] = l;
        }
    }
    Ok(())
}

crate::simd::dispatch! {
    fn factorize(system: &BlockSystem, lu: &mut BlockLu) -> Result<(), Singular> {
        system.factorize_portable(lu)
    }
}

crate::simd::dispatch! {
    fn solve(lu: &BlockLu, rhs: &mut [f64]) {
        lu.solve_portable(rhs)
    }
}

impl BlockSystem {
    /// Number of nodes (intervals + 1).
    pub fn nodes(&self) -> usize {
        self.intervals.len() + 1
    }

    /// Factorise by stage-wise Gaussian elimination with partial pivoting,
    /// reusing `lu`'s storage (on AVX2 when the CPU has it: the same
    /// arithmetic, twice as wide).
    pub fn factorize_into(&self, lu: &mut BlockLu) -> Result<(), Singular> {
        factorize(true, self, lu)
    }

    #[inline(always)]
    fn factorize_portable(&self, lu: &mut BlockLu) -> Result<(), Singular> {
        lu.stages.resize(
            self.intervals.len(),
            Stage {
                w: [[0.0; 2 * N]; ROWS],
                swaps: [0; N],
            },
        );
        let mut carry: [[f64; N]; HALF] = self.first;
        for (i, ((a, b), stage)) in self.intervals.iter().zip(&mut lu.stages).enumerate() {
            let w = &mut stage.w;
            // The carried rows act on this stage's first node only.
            for (r, row) in carry.iter().enumerate() {
                w[r][..N].copy_from_slice(row);
                w[r][N..].fill(0.0);
            }
            for r in 0..N {
                w[HALF + r][..N].copy_from_slice(&a[r]);
                w[HALF + r][N..].copy_from_slice(&b[r]);
            }
            eliminate(w, &mut stage.swaps, N * i)?;
            for r in 0..HALF {
                carry[r].copy_from_slice(&w[N + r][N..]);
            }
        }
        let mut tail = [[0.0; N]; N];
        tail[..HALF].copy_from_slice(&carry);
        tail[HALF..].copy_from_slice(&self.last);
        let mut tail_swaps = [0u8; N];
        eliminate(&mut tail, &mut tail_swaps, N * self.intervals.len())?;
        lu.tail = tail;
        lu.tail_swaps = tail_swaps;
        Ok(())
    }
}

impl BlockLu {
    /// Solve in place: `rhs` holds the right-hand side in equation order (3
    /// first conditions, 6 per interval, 3 last conditions) and receives the
    /// solution in unknown order (6 per node).
    pub fn solve(&self, rhs: &mut [f64]) {
        solve(true, self, rhs)
    }

    #[inline(always)]
    fn solve_portable(&self, rhs: &mut [f64]) {
        let m = self.stages.len();
        assert_eq!(
            rhs.len(),
            N * (m + 1),
            "right-hand side of the wrong length"
        );
        let mut carry = [0.0; HALF];
        carry.copy_from_slice(&rhs[..HALF]);
        for (i, stage) in self.stages.iter().enumerate() {
            let mut v = [0.0; ROWS];
            v[..HALF].copy_from_slice(&carry);
            v[HALF..].copy_from_slice(&rhs[HALF + N * i..HALF + N * (i + 1)]);
            for k in 0..N {
                let p = stage.swaps[k] as usize;
                v.swap(k, p);
                let vk = v[k];
                for (r, row) in stage.w.iter().enumerate().skip(k + 1) {
                    v[r] -= row[k] * vk;
                }
            }
            rhs[N * i..N * (i + 1)].copy_from_slice(&v[..N]);
            carry.copy_from_slice(&v[N..]);
        }
        // The last node.
        let mut v = [0.0; N];
        v[..HALF].copy_from_slice(&carry);
        v[HALF..].copy_from_slice(&rhs[HALF + N * m..]);
        for k in 0..N {
            v.swap(k, self.tail_swaps[k] as usize);
            let vk = v[k];
            for r in k + 1..N {
                v[r] -= self.tail[r][k] * vk;
            }
        }
        for k in (0..N).rev() {
            let mut s = v[k];
            for j in k + 1..N {
                s -= self.tail[k][j] * v[j];
            }
            v[k] = s / self.tail[k][k];
        }
        rhs[N * m..].copy_from_slice(&v);
        // Back substitution, last stage first: U_i u_i = g_i - G_i u_{i+1}.
        for (i, stage) in self.stages.iter().enumerate().rev() {
            let (head, tail) = rhs.split_at_mut(N * (i + 1));
            let next = &tail[..N];
            let g = &mut head[N * i..];
            for k in (0..N).rev() {
                let row = &stage.w[k];
                let mut s = g[k];
                for j in 0..N {
                    s -= row[N + j] * next[j];
                }
                for j in k + 1..N {
                    s -= row[j] * g[j];
                }
                g[k] = s / row[k];
            }
        }
    }

    /// Sign of the determinant and the natural log of its magnitude: the
    /// product of the pivots, with a sign change per row interchange.
    pub fn log_det(&self) -> (f64, f64) {
        let mut sign = 1.0;
        let mut log = 0.0;
        let blocks = self
            .stages
            .iter()
            .map(|st| (&st.swaps, st.w.iter().map(|r| &r[..N]).collect::<Vec<_>>()))
            .chain(std::iter::once((
                &self.tail_swaps,
                self.tail.iter().map(|r| &r[..]).collect(),
            )));
        for (swaps, rows) in blocks {
            for k in 0..N {
                if swaps[k] as usize != k {
                    sign = -sign;
                }
                let pivot = rows[k][k];
                if pivot < 0.0 {
                    sign = -sign;
                }
                log += pivot.abs().ln();
            }
        }
        (sign, log)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pseudo-random system, checked against a dense solve: the product of
    /// the dense matrix with the block solution gives back the right-hand side.
    #[test]
    fn solves_against_the_dense_product() {
        let mut seed = 12345u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let intervals = 5;
        let mut sys = BlockSystem::default();
        for r in 0..HALF {
            for c in 0..N {
                // A zero leading entry forces row interchanges.
                sys.first[r][c] = if c == 0 { 0.0 } else { rnd() };
                sys.last[r][c] = rnd();
            }
        }
        for _ in 0..intervals {
            let a: Block = std::array::from_fn(|_| std::array::from_fn(|_| rnd()));
            let b: Block = std::array::from_fn(|_| std::array::from_fn(|_| rnd()));
            sys.intervals.push((a, b));
        }
        let n = N * (intervals + 1);
        let mut dense = vec![vec![0.0; n]; n];
        for r in 0..HALF {
            for c in 0..N {
                dense[r][c] = sys.first[r][c];
                dense[n - HALF + r][n - N + c] = sys.last[r][c];
            }
        }
        for (i, (a, b)) in sys.intervals.iter().enumerate() {
            for r in 0..N {
                for c in 0..N {
                    dense[HALF + N * i + r][N * i + c] = a[r][c];
                    dense[HALF + N * i + r][N * (i + 1) + c] = b[r][c];
                }
            }
        }
        let rhs: Vec<f64> = (0..n).map(|_| rnd()).collect();
        let mut lu = BlockLu::default();
        sys.factorize_into(&mut lu).unwrap();
        let mut x = rhs.clone();
        lu.solve(&mut x);
        for r in 0..n {
            let ax: f64 = (0..n).map(|c| dense[r][c] * x[c]).sum();
            assert!((ax - rhs[r]).abs() < 1e-11, "row {r}: {ax} vs {}", rhs[r]);
        }
        // The baseline build gives the same bits as the dispatched (AVX2) one.
        let mut portable = BlockLu::default();
        sys.factorize_portable(&mut portable).unwrap();
        let mut y = rhs.clone();
        portable.solve_portable(&mut y);
        assert!(x.iter().zip(&y).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn determinant_of_a_known_system() {
        // Identity-like coupling: u_{i+1} - 2 u_i = r, ends fixing the
        // first 3 and last 3 unknowns. det computed by hand below.
        let mut sys = BlockSystem::default();
        for r in 0..HALF {
            sys.first[r][r] = 1.0;
            sys.last[r][HALF + r] = 1.0;
        }
        let mut a = [[0.0; N]; N];
        let mut b = [[0.0; N]; N];
        for r in 0..N {
            a[r][r] = -2.0;
            b[r][r] = 1.0;
        }
        sys.intervals.push((a, b));
        let mut lu = BlockLu::default();
        sys.factorize_into(&mut lu).unwrap();
        // Unknowns u0 (6), u1 (6); rows: u0[0..3] = , -2 u0 + u1 = , u1[3..6] = .
        // Eliminating: u0[3..6] is fixed by -2 u0[3..6] + u1[3..6] with u1[3..6]
        // known, u1[0..3] by the first three interval rows: |det| = 2^3.
        let (_, log) = lu.log_det();
        assert!((log - 8f64.ln()).abs() < 1e-14);
    }

    #[test]
    fn singular_system_is_an_error() {
        let mut sys = BlockSystem::default();
        sys.intervals.push(([[0.0; N]; N], [[0.0; N]; N]));
        let mut lu = BlockLu::default();
        assert!(sys.factorize_into(&mut lu).is_err());
    }
}
