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
//! with `theta = x = y = 0` at the nozzle (s = 0) and `kappa = kappa' = C = 0`
//! at the free tip (s = L). `F_s`, `F_n` are the tangential and normal
//! components of the load per unit length ([`NodeLoad`]): resistive-force
//! drag `F = -v_s e_s - r v_n e_n` for the simulator, or a dead axial load
//! `F = -q e_x` for the static (heavy-column) reference.
//!
//! Each interval between neighbouring nodes gets the trapezoidal rule,
//! `u_{i+1} - u_i - (s_{i+1} - s_i)/2 (f(u_i) + f(u_{i+1})) = 0`, which is
//! second order in the node spacing, stays well-conditioned for an interval
//! of any length down to zero, and evaluates the load at the nodes, where the
//! material velocities are known exactly (see the parent module).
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
        drag_ratio: f64,
        a: f64,
        bx: f64,
        by: f64,
    },
    /// A dead load `-q e_x` per unit length (fixed direction), no drag.
    Dead { q: f64 },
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

/// Residual and (if `jacobian` is given) Jacobian of the discrete
/// boundary-value problem.
///
/// `s[i]` is node i's arc length (decreasing from the tip to the nozzle),
/// `u[i]` its state and `loads[i]` its load. Writes `residual` (length
/// `6 n`, in equation order) and the blocks of `jacobian`.
pub fn assemble(
    s: &[f64],
    u: &[NodeState],
    loads: &[NodeLoad],
    residual: &mut Vec<f64>,
    mut jacobian: Option<&mut BlockSystem>,
) {
    let n = u.len();
    debug_assert!(n >= 2 && s.len() == n && loads.len() == n);
    residual.clear();
    residual.resize(NVAR * n, 0.0);

    // Tip: kappa = kappa' = C = 0.
    let tip = [KAPPA, DKAPPA, FORCE];
    for (row, &var) in tip.iter().enumerate() {
        residual[row] = u[0][var];
    }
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
        let half = 0.5 * (s[i + 1] - s[i]);
        let row0 = 3 + NVAR * i;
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

/// Bending energy `1/2 * integral of kappa^2 ds` by the trapezoidal rule (B/l).
pub fn bending_energy(s: &[f64], u: &[NodeState]) -> f64 {
    s.windows(2)
        .zip(u.windows(2))
        .map(|(s, u)| 0.25 * (s[0] - s[1]).abs() * (u[0][KAPPA].powi(2) + u[1][KAPPA].powi(2)))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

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
