//! The built-in simulator: a lengthening elastica in a viscous fluid,
//! coupled with resistive-force theory (the paper's Theoretical Model).
//!
//! # Model
//! Everything here is dimensionless: lengths by the bending length
//! `l = (B / (zeta_par U))^(1/3)`, times by `l / U`, forces by `B / l^2`,
//! energies by `B / l`. Then `B = U = zeta_par = 1`, `zeta_perp = r` (the
//! drag ratio, 2 for a slender cylinder) and the extruded length is
//! `L(t) = t`. The balance
//! `d/ds (kappa' e_n + C e_s) = F`, `F = -v_s e_s - r v_n e_n`, is solved in
//! space as a boundary-value problem at every implicit time step
//! ([`elastica`] has the equations and their discretisation).
//!
//! # The velocity, on a mesh fixed in the material
//! Material moves along the centreline at the extrusion speed, so the
//! velocity in the drag is that of a material point, `Dr/Dt`. The mesh's
//! nodes are material points: node `k` sits at `s = L - k h` (`h` = 1 /
//! resolution), so it keeps its index for ever as the beam grows out of the
//! nozzle, and its positions at earlier steps are exactly those of node `k`
//! in earlier states. Material that was still inside the nozzle at an
//! earlier time was straight there: at `(s_old, 0)` with `s_old < 0`. The
//! nozzle itself (s = 0) is one more node whenever it does not coincide with
//! a material node. The discrete material derivative therefore needs no
//! interpolation of old states, and no old shape beyond the old tip: the
//! Eulerian form `v_s = x_t cos theta + y_t sin theta + U` with `x_t, y_t` at
//! fixed s would need both, and at `dt = 0.1` it moves the force peak by
//! about 2 % (as reported for an independent implementation). The two agree
//! in the continuum.
//!
//! With Hermite-Simpson ([`Space`]) the load is also needed at each
//! interval's midpoint. Between two material nodes that midpoint is a
//! material point as well, and its positions at earlier steps are kept in
//! the states ([`BeamState::mid`]); only the interval ending at the nozzle
//! has a midpoint that is not, and its material's old position is read from
//! the old state's cubic Hermite interpolant (fourth order, like the rule).
//!
//! The number of nodes grows with `L` at a fixed resolution per bending
//! length, so a step costs `O(L)`.
//!
//! # Time stepping
//! Backward Euler (the paper's scheme) or variable-step BDF2, which is
//! started by one backward-Euler step. A step's nonlinear system is solved by
//! Newton's method, warm-started by the polynomial (of the scheme's order)
//! through the last states along the material; its Jacobian is almost block
//! diagonal ([`blocks`]), so an iteration costs `O(nodes)`. A step whose
//! Newton iteration fails is retried at half the length, down to
//! [`MAX_SPLITS`] halvings, and the steps after it lengthen again by at most
//! a factor 2 each; BDF2 falls back to backward Euler for a step more than
//! twice as long as its predecessor, where variable-step BDF2 loses
//! zero-stability.
//!
//! With a tolerance ([`SimParams::tol`], the default) the steps adapt
//! instead: each BDF2 step's local error is estimated by Milne's device
//! (corrector against the quadratic predictor) on the shape, and the step
//! is accepted, lengthened or retried to keep it at the tolerance
//! ([`Integrator::advance_adaptive`]); the output rows stay `dt` apart,
//! interpolated between steps.
//!
//! # Initial condition
//! At `t = 1` the beam of length 1 is the circular arc `theta = kappa0 s`.
//! It does not satisfy `kappa(L) = 0`; the first step relaxes it.

pub mod blocks;
pub mod elastica;

use std::collections::VecDeque;

use blocks::{BlockLu, BlockSystem};
pub use elastica::Space;
use elastica::{NodeLoad, NodeState, FORCE, KAPPA, NVAR, THETA, X, Y};

/// A step is shortened down to `dt / 2^MAX_SPLITS` before the simulation
/// gives up.
pub const MAX_SPLITS: u32 = 12;

/// Implicit time-stepping scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// Backward Euler: first order, the paper's scheme.
    Euler,
    /// Variable-step BDF2: second order.
    Bdf2,
}

impl Scheme {
    /// The name used on the command line and in tables.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Euler => "euler",
            Scheme::Bdf2 => "bdf2",
        }
    }
}

/// Settings of one simulation, all dimensionless.
#[derive(Debug, Clone, PartialEq)]
pub struct SimParams {
    /// Initial uniform curvature at `t = 1` (1/l).
    pub kappa0: f64,
    /// Last time (l/U); the first is 1.
    pub t_end: f64,
    /// Spacing of the output rows (l/U); without `tol`, also the fixed
    /// time step.
    pub dt: f64,
    /// Local error tolerance of an adaptive step (relative to each
    /// variable's scale, see [`Integrator`]); `None`: fixed steps of `dt`.
    pub tol: Option<f64>,
    /// Time-stepping scheme.
    pub scheme: Scheme,
    /// Mesh nodes per bending length (the node spacing is `1 / resolution` l).
    pub resolution: f64,
    /// The rule on each interval of the mesh.
    pub space: Space,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
}

impl Default for SimParams {
    /// Adaptive steps at [`DEFAULT_TOL`], rows every [`DEFAULT_DT`].
    fn default() -> Self {
        Self {
            kappa0: 0.001,
            t_end: 70.0,
            dt: DEFAULT_DT,
            tol: Some(DEFAULT_TOL),
            scheme: Scheme::Bdf2,
            resolution: DEFAULT_RESOLUTION,
            space: DEFAULT_SPACE,
            drag_ratio: 2.0,
        }
    }
}

/// Default spacing of the output rows (l/U), and the time step of a
/// fixed-step BDF2 run that reaches about 0.2 % in the peak force.
pub const DEFAULT_DT: f64 = 0.04;
/// Default local error tolerance of the adaptive steps (see
/// `spaghetti bench sim`).
pub const DEFAULT_TOL: f64 = 2e-5;
/// The longest adaptive step (l/U).
pub const MAX_ADAPTIVE_DT: f64 = 1.0;
/// The first adaptive step (l/U), backward Euler like every first step.
/// Short: the relaxation of the initial arc's free end is part of the
/// solution the tolerance is about (a first step of 0.04 put the peak
/// 0.26 % off at kappa0 = 1, 0.51 % at kappa0 = 1 and drag ratio 1, against
/// `spaghetti simulate --dt 0.0025 --resolution 8`; 1e-3 leaves +0.04 and
/// +0.02 %).
const FIRST_ADAPTIVE_DT: f64 = 1e-3;
/// The step after it (l/U), the arc forgotten, before the error estimate
/// has the three states it needs.
const RESTART_DT: f64 = 1e-3;
/// The smallest scale of a lateral variable in the error norm: a perfectly
/// straight beam's errors are rounding.
const LATERAL_FLOOR: f64 = 1e-12;
/// Default mesh nodes per bending length (for the default rule).
pub const DEFAULT_RESOLUTION: f64 = 3.0;
/// Default rule on the mesh's intervals.
pub const DEFAULT_SPACE: Space = Space::HermiteSimpson;

/// Why a simulation could not run or could not go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A setting out of its range.
    #[error("invalid simulator setting {name} = {value}: {why}")]
    InvalidParameter {
        /// The setting's name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The range it must lie in.
        why: &'static str,
    },
    /// Newton's method failed even at the smallest step allowed.
    #[error("the time step to t* = {time:.6} failed at a step of {smallest_dt:.3e}: {reason}")]
    StepFailed {
        /// Time (l/U) the failing step was to reach.
        time: f64,
        /// The smallest step tried (l/U).
        smallest_dt: f64,
        /// Why its Newton iteration stopped.
        reason: NewtonFailure,
    },
}

/// Why one Newton solve stopped without converging.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum NewtonFailure {
    #[error("no convergence in {iterations} Newton iterations (last update {last_update:.3e})")]
    /// The iteration did not converge.
    MaxIterations {
        /// Iterations done.
        iterations: u32,
        /// Size of the last update (scaled max norm).
        last_update: f64,
    },
    #[error("the Jacobian is singular at column {column}")]
    /// The Jacobian is singular.
    Singular {
        /// The pivot column where it was found.
        column: usize,
    },
    /// A value became NaN or infinite.
    #[error("the iterate became non-finite")]
    NonFinite,
    /// Converged, but the step's estimated error stayed above the tolerance.
    #[error("the local error stayed above the tolerance")]
    ErrorTooLarge,
}

impl SimParams {
    /// Check every setting's range.
    pub fn validate(&self) -> Result<(), SimError> {
        let check = |name, value: f64, ok: bool, why| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(SimError::InvalidParameter { name, value, why })
            }
        };
        check("kappa0", self.kappa0, true, "must be finite")?;
        check(
            "t_end",
            self.t_end,
            self.t_end > 1.0,
            "must be later than the start, t* = 1",
        )?;
        check(
            "dt",
            self.dt,
            self.dt > 0.0 && self.dt <= 1.0,
            "must lie in (0, 1]",
        )?;
        if let Some(tol) = self.tol {
            check("tol", tol, tol > 0.0 && tol <= 0.1, "must lie in (0, 0.1]")?;
            check(
                "tol",
                tol,
                self.scheme == Scheme::Bdf2,
                "adaptive steps estimate BDF2's error: use the bdf2 scheme or a fixed dt",
            )?;
        }
        check(
            "resolution",
            self.resolution,
            self.resolution >= 2.0 && self.resolution <= 1000.0,
            "must lie in [2, 1000] nodes per bending length",
        )?;
        check(
            "drag_ratio",
            self.drag_ratio,
            self.drag_ratio > 0.0,
            "must be positive",
        )
    }
}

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
    fn mid_position(&self, i: usize, s_i: f64, material: bool, t_new: f64, h: f64) -> [f64; 2] {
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
    fn material_position(&self, k: usize, h: f64) -> [f64; 2] {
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

/// The initial condition at `t = 1`: a circular arc of curvature `kappa0`,
/// with the straight beam's force `C = L - s` as a first guess (and, for
/// Hermite-Simpson, the arc's midpoints).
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
    fn of(state: &BeamState, newton_iterations: u32, substeps: u32) -> Self {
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

/// Reusable buffers of the Newton solver.
#[derive(Default)]
struct Workspace {
    loads: Vec<NodeLoad>,
    mid_loads: Vec<NodeLoad>,
    residual: Vec<f64>,
    system: BlockSystem,
    lu: BlockLu,
}

/// Newton's method on the discrete boundary-value problem, in place.
/// Returns the number of iterations.
///
/// The Jacobian is factorised on the first iteration and reused while the
/// updates shrink by at least a factor 5 (a chord iteration costs a third
/// of a full one), refreshed otherwise.
fn newton(
    s: &[f64],
    u: &mut [NodeState],
    loads: &[NodeLoad],
    mid_loads: Option<&[NodeLoad]>,
    ws: &mut Workspace,
) -> Result<u32, NewtonFailure> {
    const MAX_ITERATIONS: u32 = 25;
    // The unknowns C and x grow like L: the tolerance is relative to it.
    let scale = 1.0 + s[0].abs();
    let tolerance = 1e-8 * scale;
    let mut last_update = f64::INFINITY;
    let mut refresh = true;
    for iteration in 1..=MAX_ITERATIONS {
        elastica::assemble(
            s,
            u,
            loads,
            mid_loads,
            &mut ws.residual,
            refresh.then_some(&mut ws.system),
        );
        if refresh {
            ws.system
                .factorize_into(&mut ws.lu)
                .map_err(|e| NewtonFailure::Singular { column: e.column })?;
        }
        ws.lu.solve(&mut ws.residual);
        let mut update = 0.0f64;
        for (node, du) in u.iter_mut().zip(ws.residual.chunks_exact(NVAR)) {
            for (v, d) in node.iter_mut().zip(du) {
                *v -= d;
                update = update.max(d.abs());
            }
        }
        if !update.is_finite() {
            return Err(NewtonFailure::NonFinite);
        }
        // Stop when the error left after this update, estimated from the
        // contraction rate theta of the last two (Hairer & Wanner's test
        // theta / (1 - theta) |du| <= tol), is below the tolerance.
        let theta = if iteration == 1 {
            1.0
        } else {
            update / last_update
        };
        if update <= tolerance || (theta < 0.5 && theta / (1.0 - theta) * update <= tolerance) {
            return Ok(iteration);
        }
        last_update = update;
        // A diverging iteration will not come back: give up early so the
        // step can be retried shorter.
        if update > 1e3 * scale {
            break;
        }
        refresh = iteration > 1 && theta > 0.2;
    }
    Err(NewtonFailure::MaxIterations {
        iterations: MAX_ITERATIONS,
        last_update,
    })
}

/// The time integrator: the recent states and the length of the next step.
pub struct Integrator {
    params: SimParams,
    /// Material node spacing (l).
    h: f64,
    /// The current state first, then up to two earlier ones.
    history: VecDeque<BeamState>,
    /// The step to try next (l/U): dt, or shorter after a failed step.
    next_dt: f64,
    ws: Workspace,
}

/// Lagrange weights of the polynomial through `times` evaluated at `t`.
fn extrapolation_weights(times: &[f64], t: f64) -> [f64; 3] {
    let mut w = [0.0; 3];
    for (i, &ti) in times.iter().enumerate() {
        w[i] = times
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(_, &tj)| (t - tj) / (ti - tj))
            .product();
    }
    w
}

impl Integrator {
    /// Start at `t = 1` from the circular arc.
    pub fn new(params: SimParams) -> Result<Self, SimError> {
        params.validate()?;
        let h = 1.0 / params.resolution;
        Ok(Self {
            history: VecDeque::from([initial_arc(params.kappa0, h, params.space)]),
            h,
            // The first step: dt when fixed; with a tolerance a short one.
            next_dt: match params.tol {
                Some(_) => FIRST_ADAPTIVE_DT,
                None => params.dt,
            },
            params,
            ws: Workspace::default(),
        })
    }

    /// The current state.
    pub fn state(&self) -> &BeamState {
        &self.history[0]
    }

    /// One implicit step to `t_new`, not yet committed: the new state, the
    /// Newton iterations it took, and, with a tolerance, the step's
    /// estimated local error relative to it (`None` before BDF2 has the
    /// three states its estimate needs).
    fn attempt(&mut self, t_new: f64) -> Result<(BeamState, u32, Option<f64>), NewtonFailure> {
        let h = self.h;
        let cur = &self.history[0];
        let dt = t_new - cur.time;
        let (s, n_material) = material_mesh(t_new, h);

        // Discrete material derivative v = a r_new + b. BDF2 needs a previous
        // state and a step ratio in its zero-stable range.
        let bdf2 = match (self.history.get(1), self.params.scheme) {
            (Some(prev), Scheme::Bdf2) => {
                let omega = dt / (cur.time - prev.time);
                (omega <= 2.0).then_some((prev, omega))
            }
            _ => None,
        };
        let a = match bdf2 {
            Some((_, w)) => (1.0 + 2.0 * w) / ((1.0 + w) * dt),
            None => 1.0 / dt,
        };
        // Predictor: the polynomial through the recent states along the
        // material, of the scheme's order where they all hold the node; near
        // the nozzle, where they do not, the last state at the same arc
        // length. Newton starts from it.
        let order = if bdf2.is_some() { 2 } else { 1 };
        let levels = (order + 1).min(self.history.len());
        let times: Vec<f64> = self.history.iter().take(levels).map(|st| st.time).collect();
        let weights = extrapolation_weights(&times, t_new);
        let with_history = self
            .history
            .iter()
            .take(levels)
            .map(|st| st.n_material)
            .min()
            .unwrap_or(0);

        let r = self.params.drag_ratio;
        let ws = &mut self.ws;
        // The drag on a material point whose position in a past state
        // `old` gives: v = a r_new + b, b from the scheme's past positions.
        let drag = |old: &dyn Fn(&BeamState) -> [f64; 2]| -> NodeLoad {
            let r1 = old(cur);
            let b = match bdf2 {
                Some((prev, w)) => {
                    let r2 = old(prev);
                    let c1 = -(1.0 + w) / dt;
                    let c2 = w * w / ((1.0 + w) * dt);
                    [c1 * r1[0] + c2 * r2[0], c1 * r1[1] + c2 * r2[1]]
                }
                None => [-r1[0] / dt, -r1[1] / dt],
            };
            NodeLoad::Drag {
                drag_ratio: r,
                a,
                bx: b[0],
                by: b[1],
            }
        };
        ws.loads.clear();
        let mut guess: Vec<NodeState> = Vec::with_capacity(s.len());
        for (i, &si) in s.iter().enumerate() {
            let material = (i < n_material).then_some(i);
            let old_position = |state: &BeamState| match material {
                Some(k) => state.material_position(k, h),
                // The nozzle node: this material was at s - (L - L_old) < 0.
                None => [si - (t_new - state.time), 0.0],
            };
            ws.loads.push(drag(&old_position));
            let g = match material {
                Some(k) if k < with_history => {
                    let mut g = [0.0; NVAR];
                    for (st, w) in self.history.iter().zip(&weights).take(levels) {
                        for (gv, uv) in g.iter_mut().zip(&st.nodes[k]) {
                            *gv += w * uv;
                        }
                    }
                    g
                }
                _ => cur.interpolate(si),
            };
            guess.push(g);
        }
        // Milne's device: with the predictor a quadratic through three
        // states, corrector minus predictor is (P + C) y''' where C is
        // variable-step BDF2's error constant and P the extrapolation's, so
        // the corrector's own error is C / (C + P) of the difference.
        let estimate = match (self.params.tol, bdf2) {
            (Some(tol), Some((_, w))) if levels == 3 => {
                let (t1, t2) = (self.history[1].time, self.history[2].time);
                let c = dt.powi(3) * (1.0 + w).powi(2) / (6.0 * w * (1.0 + 2.0 * w));
                let p = dt * (t_new - t1) * (t_new - t2) / 6.0;
                Some((tol, c / (c + p), guess[..with_history].to_vec()))
            }
            _ => None,
        };
        // Hermite-Simpson: the loads at the intervals' midpoints, from the
        // old positions of the material there.
        ws.mid_loads.clear();
        if self.params.space == Space::HermiteSimpson {
            for (i, &si) in s.iter().enumerate().take(s.len() - 1) {
                let material = i + 1 < n_material;
                let old = |st: &BeamState| st.mid_position(i, si, material, t_new, h);
                ws.mid_loads.push(drag(&old));
            }
        }
        let loads = std::mem::take(&mut ws.loads);
        let mid_loads = std::mem::take(&mut ws.mid_loads);
        let hermite = self.params.space == Space::HermiteSimpson;
        let result = newton(
            &s,
            &mut guess,
            &loads,
            hermite.then_some(&mid_loads[..]),
            ws,
        );
        let mid = if hermite && result.is_ok() {
            elastica::midpoints(&s, &guess, &loads)
        } else {
            Vec::new()
        };
        ws.loads = loads;
        ws.mid_loads = mid_loads;
        let iterations = result?;
        // The error of the shape: the angle, the curvature and the
        // position, each an RMS over the nodes the predictor followed in the
        // material (the few nearest the nozzle, new since two steps, have no
        // history to extrapolate), relative to the variable's largest size on
        // the new mesh; the worst of the four counts. The axial position is
        // of order L (at least 1). The lateral ones are purely relative:
        // before buckling they are the imperfection growing from kappa0 (as
        // small as 1e-6), which decides when the beam buckles. The contact
        // forces (C and kappa') are left out: they answer at once to the
        // velocities the scheme differences, like a DAE's multipliers, so no
        // polynomial through their past predicts them (with them in, the
        // first steps after the initial arc's relaxation shrink to nothing).
        let error = estimate.map(|(tol, factor, predicted)| {
            const SHAPE: [usize; 4] = [THETA, KAPPA, X, Y];
            let mut scale = SHAPE.map(|v| if v == X { 1.0 } else { LATERAL_FLOOR });
            let mut sum = [0.0f64; 4];
            for node in &guess {
                for (sc, &v) in scale.iter_mut().zip(&SHAPE) {
                    *sc = sc.max(node[v].abs());
                }
            }
            for (new, old) in guess.iter().zip(&predicted) {
                for (sq, &v) in sum.iter_mut().zip(&SHAPE) {
                    *sq += (new[v] - old[v]).powi(2);
                }
            }
            let n = predicted.len().max(1) as f64;
            let worst = sum
                .iter()
                .zip(&scale)
                .map(|(sq, sc)| (sq / n).sqrt() / sc)
                .fold(0.0, f64::max);
            factor * worst / tol
        });

        Ok((
            BeamState {
                time: t_new,
                s,
                nodes: guess,
                n_material,
                mid,
            },
            iterations,
            error,
        ))
    }

    /// Advance to `t_target` in one step, or, where Newton's method fails,
    /// in shorter ones (halved on each failure, lengthened again by at most
    /// a factor 2 per step after a success, so BDF2 keeps its step ratio).
    /// Returns the Newton iterations and the number of steps taken.
    pub fn advance_to(&mut self, t_target: f64) -> Result<(u32, u32), SimError> {
        let smallest = self.params.dt / f64::from(1u32 << MAX_SPLITS);
        let (mut iterations, mut steps) = (0, 0);
        while self.state().time < t_target {
            let remaining = t_target - self.state().time;
            // Equal steps to the output time, none longer than planned.
            let pieces = (remaining / self.next_dt - 1e-9).ceil().max(1.0);
            let dt = remaining / pieces;
            let t_new = if pieces == 1.0 {
                t_target
            } else {
                self.state().time + dt
            };
            match self.attempt(t_new) {
                Ok((state, it, _)) => {
                    iterations += it;
                    steps += 1;
                    self.history.push_front(state);
                    self.history.truncate(3);
                    self.next_dt = (2.0 * dt).min(self.params.dt);
                }
                Err(reason) => {
                    self.next_dt = 0.5 * dt;
                    if self.next_dt < smallest {
                        return Err(SimError::StepFailed {
                            time: t_new,
                            smallest_dt: dt,
                            reason,
                        });
                    }
                }
            }
        }
        Ok((iterations, steps))
    }
}

impl Integrator {
    /// One adaptive step towards `t_limit` (never past it), retried shorter
    /// until its estimated local error is within the tolerance: the step
    /// after an accepted one is `0.9 (1 / error)^(1/3)` times as long, at
    /// most twice (BDF2's zero-stable step ratio) and at least a fifth; a
    /// rejected one is retried at that factor, a failed Newton solve at
    /// half. Returns the Newton iterations of every attempt and the
    /// number of attempts.
    pub fn advance_adaptive(&mut self, t_limit: f64) -> Result<(u32, u32), SimError> {
        let smallest = RESTART_DT / f64::from(1u32 << MAX_SPLITS);
        let (mut iterations, mut attempts) = (0, 0);
        loop {
            let t = self.state().time;
            let remaining = t_limit - t;
            // Equal steps to the limit, none longer than planned, so the
            // last one is no sliver.
            let pieces = (remaining / self.next_dt - 1e-9).ceil().max(1.0);
            let dt = remaining / pieces;
            let t_new = if pieces == 1.0 { t_limit } else { t + dt };
            attempts += 1;
            let shorter = match self.attempt(t_new) {
                Ok((state, it, error)) => {
                    iterations += it;
                    let error = error.unwrap_or(0.0);
                    let factor = if error > 0.0 {
                        (0.9 * error.powf(-1.0 / 3.0)).clamp(0.2, 2.0)
                    } else {
                        2.0
                    };
                    if error <= 1.0 {
                        // The initial arc breaks the free end's condition
                        // (kappa(L) = 0), which the first step (backward
                        // Euler, L-stable) restores at once: no polynomial
                        // through the arc extrapolates the solution, so the
                        // steps after it forget it and start again, short.
                        let first = self.history[0].time == 1.0;
                        if first {
                            self.history.clear();
                        }
                        self.history.push_front(state);
                        self.history.truncate(3);
                        self.next_dt = if first {
                            RESTART_DT
                        } else {
                            (factor * dt).min(MAX_ADAPTIVE_DT)
                        };
                        return Ok((iterations, attempts));
                    }
                    self.next_dt = factor * dt;
                    None
                }
                Err(reason) => {
                    self.next_dt = 0.5 * dt;
                    Some(reason)
                }
            };
            if self.next_dt < smallest {
                return Err(SimError::StepFailed {
                    time: t_new,
                    smallest_dt: dt,
                    reason: shorter.unwrap_or(NewtonFailure::ErrorTooLarge),
                });
            }
        }
    }
}

/// The quadratic through up to three records (times distinct), at `t`.
fn interpolate_records(window: &VecDeque<StepRecord>, t: f64) -> StepRecord {
    let times: Vec<f64> = window.iter().map(|r| r.time).collect();
    let weights = extrapolation_weights(&times, t);
    let mut out = StepRecord {
        time: t,
        force: 0.0,
        energy: 0.0,
        base_curvature: 0.0,
        tip_x: 0.0,
        tip_y: 0.0,
        newton_iterations: 0,
        substeps: 0,
    };
    for (r, w) in window.iter().zip(weights) {
        out.force += w * r.force;
        out.energy += w * r.energy;
        out.base_curvature += w * r.base_curvature;
        out.tip_x += w * r.tip_x;
        out.tip_y += w * r.tip_y;
    }
    out
}

/// The nominal output times: `1, 1 + dt, ...`, ending exactly at `t_end`.
pub fn output_times(dt: f64, t_end: f64) -> Vec<f64> {
    let steps = ((t_end - 1.0) / dt - 1e-9).ceil().max(0.0) as usize;
    (0..=steps)
        .map(|n| (1.0 + n as f64 * dt).min(t_end))
        .collect()
}

/// Run a whole simulation from `t = 1` to `t_end`, calling `observe` with
/// every state it reaches (the first is the initial arc): with fixed steps
/// the state at each output time, with a tolerance each accepted step's.
/// Returns one record per output time, `dt` apart; between adaptive steps
/// a record is the quadratic through the three nearest steps' (third
/// order, like BDF2's local error).
pub fn simulate(
    params: &SimParams,
    mut observe: impl FnMut(&StepRecord, &BeamState),
) -> Result<Vec<StepRecord>, SimError> {
    let mut integrator = Integrator::new(params.clone())?;
    let times = output_times(params.dt, params.t_end);
    let mut records = Vec::with_capacity(times.len());
    let first = StepRecord::of(integrator.state(), 0, 0);
    observe(&first, integrator.state());
    records.push(first);
    if params.tol.is_some() {
        let mut window = VecDeque::from([first]);
        let (mut iterations, mut steps) = (0, 0);
        let mut next = 1;
        while next < times.len() {
            let (it, attempts) = integrator.advance_adaptive(params.t_end)?;
            let step = StepRecord::of(integrator.state(), it, attempts);
            observe(&step, integrator.state());
            iterations += it;
            steps += attempts;
            window.push_back(step);
            if window.len() > 3 {
                window.pop_front();
            }
            while next < times.len() && times[next] <= step.time {
                let mut row = interpolate_records(&window, times[next]);
                row.newton_iterations = std::mem::take(&mut iterations);
                row.substeps = std::mem::take(&mut steps);
                records.push(row);
                next += 1;
            }
        }
        return Ok(records);
    }
    for &t in &times[1..] {
        let (iterations, substeps) = integrator.advance_to(t)?;
        let record = StepRecord::of(integrator.state(), iterations, substeps);
        observe(&record, integrator.state());
        records.push(record);
    }
    Ok(records)
}

/// Sign of the determinant of the static problem's Jacobian, linearised
/// about the straight beam of length `length` (l) under a dead axial load
/// `q` (B/l^3) per unit length, on the simulator's own mesh and scheme at
/// `resolution` nodes per length. It changes sign where the straight beam
/// loses stability (the heavy column: `q L^3 / B = 7.837`).
pub fn dead_load_determinant_sign(length: f64, q: f64, resolution: f64, space: Space) -> f64 {
    let h = 1.0 / resolution;
    let (s, _) = material_mesh(length, h);
    let u: Vec<NodeState> = s
        .iter()
        .map(|&s| [0.0, 0.0, 0.0, q * (length - s), s, 0.0])
        .collect();
    let loads = vec![NodeLoad::Dead { q }; s.len()];
    let mid_loads = vec![NodeLoad::Dead { q }; s.len() - 1];
    let mid = (space == Space::HermiteSimpson).then_some(&mid_loads[..]);
    let mut residual = Vec::new();
    let mut system = BlockSystem::default();
    elastica::assemble(&s, &u, &loads, mid, &mut residual, Some(&mut system));
    let mut lu = BlockLu::default();
    match system.factorize_into(&mut lu) {
        Ok(()) => lu.log_det().0,
        Err(_) => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn material_mesh_snaps_to_the_nozzle() {
        let (s, n) = material_mesh(1.0 + 3.0 * 0.05, 0.05);
        assert_eq!(n, s.len());
        assert_eq!(*s.last().unwrap(), 0.0);
        assert_eq!(s.len(), 24);
        let (s, n) = material_mesh(1.02, 0.05);
        assert_eq!(n + 1, s.len());
        assert!((s[n - 1] - 0.02).abs() < 1e-12);
    }

    #[test]
    fn output_times_end_exactly() {
        let t = output_times(0.3, 2.0);
        assert_eq!(t.len(), 5);
        assert_eq!(*t.last().unwrap(), 2.0);
        assert!((t[3] - 1.9).abs() < 1e-12);
    }
}
