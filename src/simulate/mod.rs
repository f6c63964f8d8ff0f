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
//! At `t = 1` the beam of length 1 is the circular arc
//! `theta = (kappa_n + kappa0) s`, the wire's natural arc (`kappa_n`, 0 for
//! the paper's straight wire) bent by the perturbation `kappa0`. It does
//! not satisfy the free tip's `kappa(L) = kappa_n` unless `kappa0 = 0`; the
//! first step relaxes it.

pub mod blocks;
pub mod elastica;
mod state;
mod step;

pub use state::{hermite_position, initial_arc, material_mesh, BeamState, StepRecord};
use step::interpolate_records;
pub use step::Integrator;

use std::collections::VecDeque;

use blocks::{BlockLu, BlockSystem};
pub use elastica::Space;
use elastica::{NodeLoad, NodeState};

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
    /// Initial uniform curvature at `t = 1` (1/l), beyond the natural one:
    /// the paper's perturbation of the straight beam.
    pub kappa0: f64,
    /// The wire's uniform natural (intrinsic) curvature (1/l); 0 for a
    /// straight wire, the paper's. Its bending moment is
    /// `B (kappa - natural_curvature)`, so the free tip keeps
    /// `kappa = natural_curvature` and the balance is otherwise unchanged
    /// (a uniform natural curvature drops out of the moment's derivative).
    pub natural_curvature: f64,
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
            natural_curvature: 0.0,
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
            "natural_curvature",
            self.natural_curvature,
            true,
            "must be finite",
        )?;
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
    elastica::assemble(&s, &u, &loads, mid, 0.0, &mut residual, Some(&mut system));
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
