//! The spatial discretisation: the elastica's boundary-value problem on one
//! mesh, its residual and its block-banded Jacobian.
//!
//! Dimensionless unknowns at every node (B = 1):
//! `u = (theta, kappa, kappa', C, x, y)`, and the first-order system in the
//! arc length s
//!
//! ```text
//! theta' = kappa
//! kappa' = kappa'
//! kappa'' = F_n - C kappa            (normal balance,     B kappa'' + C kappa = F_n)
//! C'      = kappa kappa' + F_s        (tangential balance, C' - B kappa kappa' = F_s)
//! x'      = cos theta
//! y'      = sin theta
//! ```
//!
//! with `theta = x = y = 0` at the nozzle (s = 0) and `kappa = kappa_n`,
//! `kappa' = C = 0` at the free tip (s = L), `kappa_n` the wire's uniform
//! natural curvature (0 for a straight wire): the moment `B (kappa -
//! kappa_n)` vanishes there, and its derivative is `B kappa'` all along.
//! `F_s`, `F_n` are the tangential and normal components of the load per
//! unit length ([`NodeLoad`]): resistive-force
//! drag `F = -v_s e_s - r v_n e_n` for the simulator, or a dead axial load
//! `F = -q e_x` for the static (heavy-column) reference.
//!
//! Each interval between neighbouring nodes gets either Hermite-Simpson
//! ([`Space::HermiteSimpson`], fourth order in the node spacing: Simpson's
//! rule with the cubic's midpoint, the load evaluated there too) or the
//! trapezoidal rule, `u_{i+1} - u_i - (s_{i+1} - s_i)/2 (f(u_i) +
//! f(u_{i+1})) = 0` (second order). Both stay well-conditioned for an
//! interval of any length down to zero, and both evaluate the load at
//! material points, whose velocities are known exactly (see the parent
//! module).
//!
//! Nodes are ordered from the tip (index 0) to the nozzle (last); the
//! equations are the three tip conditions, six per interval, then the three
//! nozzle conditions. Row `3 + 6 i + c` touches only the columns of nodes `i`
//! and `i + 1`: the Jacobian is almost block diagonal ([`super::blocks`]).

use super::blocks::BlockSystem;

/// Unknowns per node.
pub const NVAR: usize = 6;
/// Index of the tangent angle theta (rad) in a node's state.
pub const THETA: usize = 0;
/// Index of the curvature kappa (1/l).
pub const KAPPA: usize = 1;
/// Index of the curvature's arc-length derivative kappa' (1/l^2).
pub const DKAPPA: usize = 2;
/// Index of the axial compressive force C (B/l^2).
pub const FORCE: usize = 3;
/// Index of the axial position x (l), down from the nozzle.
pub const X: usize = 4;
/// Index of the lateral position y (l).
pub const Y: usize = 5;

/// A node's dimensionless state `(theta, kappa, kappa', C, x, y)`.
pub type NodeState = [f64; NVAR];

/// The load per unit length acting at one node.
#[derive(Debug, Clone, Copy)]
pub enum NodeLoad {
    /// Resistive-force drag on a node whose velocity is
    /// `v = a (x, y) + (bx, by)`: the time scheme's discrete material
    /// derivative, linear in the node's new position. `drag_ratio` is
    /// zeta_perp / zeta_par; zeta_par = 1.
    Drag {
        /// zeta_perp / zeta_par.
        drag_ratio: f64,
        /// Coefficient of the new position in the velocity (U/l per l).
        a: f64,
        /// x part of the velocity from older states (U).
        bx: f64,
        /// y part of the velocity from older states (U).
        by: f64,
    },
    /// A dead load `-q e_x` per unit length (fixed direction), no drag.
    Dead {
        /// Load per unit length (B/l^3).
        q: f64,
    },
}

/// `F_s`, `F_n` and their derivatives with respect to `(theta, x, y)`.
#[inline]
fn load_components(u: &NodeState, load: NodeLoad) -> ([f64; 2], [[f64; 3]; 2]) {
    let (sin, cos) = u[THETA].sin_cos();
    match load {
        NodeLoad::Drag {
            drag_ratio: r,
            a,
            bx,
            by,
        } => {
            let vx = a * u[X] + bx;
            let vy = a * u[Y] + by;
            let vs = vx * cos + vy * sin;
            let vn = -vx * sin + vy * cos;
            (
                [-vs, -r * vn],
                [
                    [-vn, -a * cos, -a * sin],
                    [r * vs, r * a * sin, -r * a * cos],
                ],
            )
        }
        NodeLoad::Dead { q } => (
            [-q * cos, q * sin],
            [[q * sin, 0.0, 0.0], [q * cos, 0.0, 0.0]],
        ),
    }
}

/// The right-hand side `f(u)` of the first-order system at one node and its
/// Jacobian `df/du` (row = equation, column = unknown).
#[inline]
pub fn node_rhs(u: &NodeState, load: NodeLoad) -> (NodeState, [[f64; NVAR]; NVAR]) {
    let ([fs, fn_], [dfs, dfn]) = load_components(u, load);
    let (sin, cos) = u[THETA].sin_cos();
    let kappa = u[KAPPA];
    let dkappa = u[DKAPPA];
    let c = u[FORCE];
    let f = [
        kappa,
        dkappa,
        fn_ - c * kappa,
        kappa * dkappa + fs,
        cos,
        sin,
    ];
    let mut j = [[0.0; NVAR]; NVAR];
    j[THETA][KAPPA] = 1.0;
    j[KAPPA][DKAPPA] = 1.0;
    j[DKAPPA][THETA] = dfn[0];
    j[DKAPPA][KAPPA] = -c;
    j[DKAPPA][FORCE] = -kappa;
    j[DKAPPA][X] = dfn[1];
    j[DKAPPA][Y] = dfn[2];
    j[FORCE][THETA] = dfs[0];
    j[FORCE][KAPPA] = dkappa;
    j[FORCE][DKAPPA] = kappa;
    j[FORCE][X] = dfs[1];
    j[FORCE][Y] = dfs[2];
    j[X][THETA] = -sin;
    j[Y][THETA] = cos;
    (f, j)
}

/// The rule on each interval between neighbouring nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Space {
    /// The trapezoidal rule: second order in the node spacing.
    Trapezoid,
    /// Hermite-Simpson (the 3-stage Lobatto IIIA collocation in its
    /// compressed form): fourth order. Each interval's midpoint state is
    /// the cubic through its ends, `u_m = (u_i + u_{i+1}) / 2 + d (f_i -
    /// f_{i+1}) / 8`, and the interval's equation is Simpson's rule
    /// `u_{i+1} - u_i = d (f_i + 4 f_m + f_{i+1}) / 6` (`d = s_{i+1} -
    /// s_i`), with the load at the midpoint: the unknowns stay the nodes',
    /// so the Jacobian keeps its block structure.
    HermiteSimpson,
}

impl Space {
    /// The name used on the command line and in tables.
    pub fn name(self) -> &'static str {
        match self {
            Space::Trapezoid => "trapezoid",
            Space::HermiteSimpson => "hermite-simpson",
        }
    }
}

/// The Hermite-Simpson midpoint state of the interval from `a` to `b`
/// (arc lengths `sa`, `sb`), from the ends' states and right-hand sides.
#[inline]
pub fn midpoint(
    sa: f64,
    sb: f64,
    a: &NodeState,
    b: &NodeState,
    fa: &NodeState,
    fb: &NodeState,
) -> NodeState {
    let eighth = 0.125 * (sb - sa);
    std::array::from_fn(|v| 0.5 * (a[v] + b[v]) + eighth * (fa[v] - fb[v]))
}

/// Every interval's Hermite-Simpson midpoint state, for the converged `u`.
pub fn midpoints(s: &[f64], u: &[NodeState], loads: &[NodeLoad]) -> Vec<NodeState> {
    let f: Vec<NodeState> = u
        .iter()
        .zip(loads)
        .map(|(u, &l)| node_rhs(u, l).0)
        .collect();
    (0..u.len().saturating_sub(1))
        .map(|i| midpoint(s[i], s[i + 1], &u[i], &u[i + 1], &f[i], &f[i + 1]))
        .collect()
}

/// Residual and (if `jacobian` is given) Jacobian of the discrete
/// boundary-value problem.
///
/// `s[i]` is node i's arc length (decreasing from the tip to the nozzle),
/// `u[i]` its state and `loads[i]` its load; `mid_loads[i]`, the load at
/// interval i's midpoint, selects Hermite-Simpson (the trapezoidal rule
/// without it). `natural_curvature` (1/l) is the tip's curvature. Writes
/// `residual` (length `6 n`, in equation order) and
/// the blocks of `jacobian`.
pub fn assemble(
    s: &[f64],
    u: &[NodeState],
    loads: &[NodeLoad],
    mid_loads: Option<&[NodeLoad]>,
    natural_curvature: f64,
    residual: &mut Vec<f64>,
    mut jacobian: Option<&mut BlockSystem>,
) {
    let n = u.len();
    debug_assert!(n >= 2 && s.len() == n && loads.len() == n);
    residual.clear();
    residual.resize(NVAR * n, 0.0);

    // Tip: moment-free (kappa = natural_curvature), kappa' = C = 0.
    let tip = [KAPPA, DKAPPA, FORCE];
    for (row, &var) in tip.iter().enumerate() {
        residual[row] = u[0][var];
    }
    residual[0] -= natural_curvature;
    // Nozzle: clamped at the origin.
    let nozzle = [THETA, X, Y];
    for (c, &var) in nozzle.iter().enumerate() {
        residual[3 + NVAR * (n - 1) + c] = u[n - 1][var];
    }
    if let Some(jac) = jacobian.as_deref_mut() {
        jac.first = [[0.0; NVAR]; 3];
        jac.last = [[0.0; NVAR]; 3];
        for (row, (&t, &z)) in tip.iter().zip(&nozzle).enumerate() {
            jac.first[row][t] = 1.0;
            jac.last[row][z] = 1.0;
        }
        jac.intervals.clear();
    }

    let (mut f_prev, mut j_prev) = node_rhs(&u[0], loads[0]);
    for i in 0..n - 1 {
        let (f_next, j_next) = node_rhs(&u[i + 1], loads[i + 1]);
        let row0 = 3 + NVAR * i;
        if let Some(mid_loads) = mid_loads {
            let d = s[i + 1] - s[i];
            let um = midpoint(s[i], s[i + 1], &u[i], &u[i + 1], &f_prev, &f_next);
            let (fm, jm) = node_rhs(&um, mid_loads[i]);
            let sixth = d / 6.0;
            for c in 0..NVAR {
                residual[row0 + c] =
                    u[i + 1][c] - u[i][c] - sixth * (f_prev[c] + 4.0 * fm[c] + f_next[c]);
            }
            if let Some(jac) = jacobian.as_deref_mut() {
                // d u_m / d u_i = I/2 + d/8 J_i and d u_m / d u_{i+1} = I/2 - d/8 J_{i+1}.
                let eighth = 0.125 * d;
                let mut a = [[0.0; NVAR]; NVAR];
                let mut b = [[0.0; NVAR]; NVAR];
                for c in 0..NVAR {
                    for v in 0..NVAR {
                        let (mut jm_a, mut jm_b) = (0.5 * jm[c][v], 0.5 * jm[c][v]);
                        for w in 0..NVAR {
                            jm_a += eighth * jm[c][w] * j_prev[w][v];
                            jm_b -= eighth * jm[c][w] * j_next[w][v];
                        }
                        a[c][v] = -sixth * (j_prev[c][v] + 4.0 * jm_a);
                        b[c][v] = -sixth * (j_next[c][v] + 4.0 * jm_b);
                    }
                    a[c][c] -= 1.0;
                    b[c][c] += 1.0;
                }
                jac.intervals.push((a, b));
            }
            f_prev = f_next;
            j_prev = j_next;
            continue;
        }
        let half = 0.5 * (s[i + 1] - s[i]);
        for c in 0..NVAR {
            residual[row0 + c] = u[i + 1][c] - u[i][c] - half * (f_prev[c] + f_next[c]);
        }
        if let Some(jac) = jacobian.as_deref_mut() {
            let mut a = [[0.0; NVAR]; NVAR];
            let mut b = [[0.0; NVAR]; NVAR];
            for c in 0..NVAR {
                for v in 0..NVAR {
                    a[c][v] = -half * j_prev[c][v];
                    b[c][v] = -half * j_next[c][v];
                }
                a[c][c] -= 1.0;
                b[c][c] += 1.0;
            }
            jac.intervals.push((a, b));
        }
        f_prev = f_next;
        j_prev = j_next;
    }
}

/// Bending energy `1/2 * integral of kappa^2 ds` (B/l): by the
/// trapezoidal rule, or by Simpson's with the intervals' midpoint states
/// `mid` when there are any.
pub fn bending_energy(s: &[f64], u: &[NodeState], mid: &[NodeState]) -> f64 {
    if !mid.is_empty() {
        return s
            .windows(2)
            .zip(u.windows(2))
            .zip(mid)
            .map(|((s, u), m)| {
                (s[0] - s[1]).abs() / 12.0
                    * (u[0][KAPPA].powi(2) + 4.0 * m[KAPPA].powi(2) + u[1][KAPPA].powi(2))
            })
            .sum();
    }
    s.windows(2)
        .zip(u.windows(2))
        .map(|(s, u)| 0.25 * (s[0] - s[1]).abs() * (u[0][KAPPA].powi(2) + u[1][KAPPA].powi(2)))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hermite-Simpson's interval blocks against central differences of its
    /// residual, on a bent three-node mesh with drag at nodes and midpoints.
    #[test]
    fn hermite_simpson_jacobian_matches_finite_differences() {
        let s = [1.3, 0.8, 0.0];
        let base: Vec<NodeState> = vec![
            [0.4, 0.0, 0.0, 0.0, 1.1, 0.3],
            [0.25, -0.2, 0.5, 0.7, 0.6, 0.15],
            [0.0, 0.35, -0.4, 1.6, 0.0, 0.0],
        ];
        let drag = |a: f64, bx: f64, by: f64| NodeLoad::Drag {
            drag_ratio: 2.0,
            a,
            bx,
            by,
        };
        let loads = [
            drag(9.0, -8.0, -2.0),
            drag(9.0, -5.0, -1.0),
            drag(9.0, -1.0, 0.1),
        ];
        let mid = [drag(9.0, -6.5, -1.5), drag(9.0, -3.0, -0.4)];
        let mut residual = Vec::new();
        let mut jac = BlockSystem::default();
        assemble(
            &s,
            &base,
            &loads,
            Some(&mid),
            0.3,
            &mut residual,
            Some(&mut jac),
        );
        for node in 0..3 {
            for v in 0..NVAR {
                let eps = 1e-6;
                let (mut up, mut down) = (base.clone(), base.clone());
                up[node][v] += eps;
                down[node][v] -= eps;
                let (mut rp, mut rm) = (Vec::new(), Vec::new());
                assemble(&s, &up, &loads, Some(&mid), 0.3, &mut rp, None);
                assemble(&s, &down, &loads, Some(&mid), 0.3, &mut rm, None);
                for (i, (a, b)) in jac.intervals.iter().enumerate() {
                    let block = if node == i {
                        a
                    } else if node == i + 1 {
                        b
                    } else {
                        continue;
                    };
                    for (c, block_row) in block.iter().enumerate() {
                        let row = 3 + NVAR * i + c;
                        let fd = (rp[row] - rm[row]) / (2.0 * eps);
                        assert!(
                            (fd - block_row[v]).abs() < 1e-7,
                            "interval {i}, eq {c}, node {node} var {v}: {} vs {fd}",
                            block_row[v]
                        );
                    }
                }
            }
        }
    }

    /// The analytic Jacobian against central differences, for both loads, at
    /// a generic state.
    #[test]
    fn node_jacobian_matches_finite_differences() {
        let u: NodeState = [0.7, -0.3, 0.45, 2.1, 1.3, -0.4];
        let loads = [
            NodeLoad::Drag {
                drag_ratio: 2.3,
                a: 7.0,
                bx: -3.0,
                by: 0.8,
            },
            NodeLoad::Dead { q: 1.7 },
        ];
        for load in loads {
            let (_, j) = node_rhs(&u, load);
            for v in 0..NVAR {
                let eps = 1e-6;
                let mut up = u;
                let mut um = u;
                up[v] += eps;
                um[v] -= eps;
                let (fp, _) = node_rhs(&up, load);
                let (fm, _) = node_rhs(&um, load);
                for c in 0..NVAR {
                    let fd = (fp[c] - fm[c]) / (2.0 * eps);
                    assert!(
                        (fd - j[c][v]).abs() < 1e-8,
                        "d f{c} / d u{v}: analytic {} vs {fd} ({load:?})",
                        j[c][v]
                    );
                }
            }
        }
    }
}
