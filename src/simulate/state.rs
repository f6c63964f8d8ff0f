//! The beam's state at one time on the material mesh, and what a step
//! records of it: the mesh's nodes are material points, node `k` at `s = L
//! - k h`, so a node keeps its index as the beam grows.

use super::elastica::{self, NodeState, FORCE, KAPPA, THETA, X, Y};
use super::Space;

/// The beam at one instant.
#[derive(Debug, Clone)]
pub struct BeamState {
    /// Time (l/U), equal to the extruded length L (l).
    pub time: f64,
    /// Arc length of every node (l), from the tip (first) to the nozzle (last).
    pub s: Vec<f64>,
    /// State of every node, same order.
    pub nodes: Vec<NodeState>,
    /// How many leading nodes are material nodes (`s = L - k h`); the one
    /// after them, if any, is the nozzle node.
    pub n_material: usize,
    /// Hermite-Simpson only: the state at each interval's midpoint, same
    /// order (empty for the trapezoidal rule).
    pub mid: Vec<NodeState>,
}

impl BeamState {
    /// Extrusion force C(0) (B/l^2).
    pub fn force(&self) -> f64 {
        self.nodes.last().map_or(0.0, |u| u[FORCE])
    }
    /// Curvature at the nozzle kappa(0) (1/l).
    pub fn base_curvature(&self) -> f64 {
        self.nodes.last().map_or(0.0, |u| u[KAPPA])
    }
    /// Bending energy `1/2 * integral of kappa^2 ds` (B/l).
    pub fn energy(&self) -> f64 {
        elastica::bending_energy(&self.s, &self.nodes, &self.mid)
    }
    /// Tip position (x, y) (l).
    pub fn tip(&self) -> [f64; 2] {
        [self.nodes[0][X], self.nodes[0][Y]]
    }
    /// The state at arc length `s` (l), linear between nodes.
    pub fn interpolate(&self, s: f64) -> NodeState {
        // Nodes run from the tip down: find the first at or below s.
        let j = self.s.partition_point(|&sj| sj > s);
        if j == 0 {
            return self.nodes[0];
        }
        if j >= self.s.len() {
            return self.nodes[self.s.len() - 1];
        }
        let (s0, s1) = (self.s[j - 1], self.s[j]);
        let w = if s0 > s1 { (s0 - s) / (s0 - s1) } else { 0.0 };
        let (u0, u1) = (self.nodes[j - 1], self.nodes[j]);
        std::array::from_fn(|v| u0[v] + w * (u1[v] - u0[v]))
    }

    /// Position (x, y) (l) at arc length `sigma` (l): the cubic Hermite
    /// interpolant between the nodes, with the tangent (cos theta, sin
    /// theta) as its derivative (fourth order, like Hermite-Simpson); for
    /// `sigma <= 0`, material still straight inside the nozzle.
    fn position_at(&self, sigma: f64) -> [f64; 2] {
        if sigma <= 0.0 {
            return [sigma, 0.0];
        }
        let j = self
            .s
            .partition_point(|&sj| sj > sigma)
            .clamp(1, self.s.len() - 1);
        let (s0, s1) = (self.s[j - 1], self.s[j]);
        let (a, b) = (&self.nodes[j - 1], &self.nodes[j]);
        let d = s0 - s1;
        let tau = if d > 0.0 { (s0 - sigma) / d } else { 0.0 };
        hermite_position(a, b, s1 - s0, tau)
    }

    /// Position at this instant of the material now at the midpoint of
    /// interval `i` of a mesh at time `t_new` whose node `i` is at `s_i`
    /// (`material`: the interval joins two material nodes, so its midpoint
    /// is a material point, `(i + 1/2) h` from the tip; else it is the
    /// interval ending at the nozzle, whose midpoint is at `s_i / 2`).
    pub(super) fn mid_position(
        &self,
        i: usize,
        s_i: f64,
        material: bool,
        t_new: f64,
        h: f64,
    ) -> [f64; 2] {
        let sigma = if material {
            self.time - (i as f64 + 0.5) * h
        } else {
            0.5 * s_i - (t_new - self.time)
        };
        if material && sigma > 0.0 && i + 1 < self.n_material && !self.mid.is_empty() {
            // The same material interval then: its stored midpoint.
            return [self.mid[i][X], self.mid[i][Y]];
        }
        self.position_at(sigma)
    }

    /// Position of material node `k` at this instant, or, for material that
    /// was still inside the nozzle, its straight position there.
    pub(super) fn material_position(&self, k: usize, h: f64) -> [f64; 2] {
        if k < self.n_material {
            [self.nodes[k][X], self.nodes[k][Y]]
        } else {
            [(self.time - k as f64 * h).min(0.0), 0.0]
        }
    }
}

/// Position (x, y) (l) a fraction `t` of the way from node state `a` to
/// node state `b`, `h` (l, signed) further along the arc: the cubic Hermite
/// interpolant of the positions with the unit tangents (cos theta, sin
/// theta) as their arc-length derivatives.
pub fn hermite_position(a: &NodeState, b: &NodeState, h: f64, t: f64) -> [f64; 2] {
    let (t2, t3) = (t * t, t * t * t);
    let (h00, h10, h01, h11) = (
        2.0 * t3 - 3.0 * t2 + 1.0,
        t3 - 2.0 * t2 + t,
        -2.0 * t3 + 3.0 * t2,
        t3 - t2,
    );
    let (sa, ca) = a[THETA].sin_cos();
    let (sb, cb) = b[THETA].sin_cos();
    [
        h00 * a[X] + h10 * h * ca + h01 * b[X] + h11 * h * cb,
        h00 * a[Y] + h10 * h * sa + h01 * b[Y] + h11 * h * sb,
    ]
}

/// Arc lengths of the material mesh at length `length`: nodes at
/// `L - k h`, `k = 0, 1, ...`, down to the nozzle, plus the nozzle itself
/// unless a node already lies on it. Returns the arc lengths and how many
/// are material nodes.
pub fn material_mesh(length: f64, h: f64) -> (Vec<f64>, usize) {
    // A node within this distance of the nozzle is the nozzle node:
    // rounding in L must not create an interval of length 1e-16.
    let snap = 1e-9 * h;
    let last = ((length + snap) / h).floor() as usize;
    let mut s: Vec<f64> = (0..=last).map(|k| length - k as f64 * h).collect();
    let n_material = s.len();
    if s[last] > snap {
        s.push(0.0);
    } else {
        s[last] = 0.0;
    }
    (s, n_material)
}

/// The initial condition at `t = 1`: a circular arc of curvature `kappa0`
/// (1/l), with the straight beam's force `C = L - s` as a first guess
/// (and, for Hermite-Simpson, the arc's midpoints).
pub fn initial_arc(kappa0: f64, h: f64, space: Space) -> BeamState {
    let length = 1.0;
    let (s, n_material) = material_mesh(length, h);
    let arc = |s: f64| -> NodeState {
        let theta = kappa0 * s;
        // sin(k s)/k and (1 - cos(k s))/k, accurate for small k s.
        let (x, y) = if (kappa0 * s).abs() < 1e-4 {
            (s - kappa0 * kappa0 * s.powi(3) / 6.0, 0.5 * kappa0 * s * s)
        } else {
            (theta.sin() / kappa0, (1.0 - theta.cos()) / kappa0)
        };
        [theta, kappa0, 0.0, length - s, x, y]
    };
    let nodes = s.iter().map(|&s| arc(s)).collect();
    let mid = match space {
        Space::Trapezoid => Vec::new(),
        Space::HermiteSimpson => s.windows(2).map(|w| arc(0.5 * (w[0] + w[1]))).collect(),
    };
    BeamState {
        time: length,
        s,
        nodes,
        n_material,
        mid,
    }
}

/// One output row of a simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Time (l/U), equal to the extruded length (l).
    pub time: f64,
    /// Extrusion force C(0) (B/l^2).
    pub force: f64,
    /// Bending energy (B/l).
    pub energy: f64,
    /// Curvature at the nozzle (1/l).
    pub base_curvature: f64,
    /// Tip position (l).
    pub tip_x: f64,
    /// Tip position (l).
    pub tip_y: f64,
    /// Newton iterations spent on this output step (all sub-steps).
    pub newton_iterations: u32,
    /// Implicit steps taken to reach this output time since the previous
    /// one (with fixed steps 1 unless retried; with a tolerance every
    /// attempt, 0 when the step reaching it also reached the previous row).
    pub substeps: u32,
}

impl StepRecord {
    pub(super) fn of(state: &BeamState, newton_iterations: u32, substeps: u32) -> Self {
        let [tip_x, tip_y] = state.tip();
        Self {
            time: state.time,
            force: state.force(),
            energy: state.energy(),
            base_curvature: state.base_curvature(),
            tip_x,
            tip_y,
            newton_iterations,
            substeps,
        }
    }
}
