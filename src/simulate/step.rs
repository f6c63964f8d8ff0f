//! The time integrator: one implicit step's nonlinear boundary-value
//! problem solved by Newton's method ([`newton`]), the steps of a fixed
//! length or adapted to a tolerance ([`Integrator`]), and the records
//! between steps interpolated.

use std::collections::VecDeque;

use super::blocks::{BlockLu, BlockSystem};
use super::elastica::{self, NodeLoad, NodeState, KAPPA, NVAR, THETA, X, Y};
use super::*;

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
    natural_curvature: f64,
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
            natural_curvature,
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
    /// Start at `t = 1` from the circular arc of the natural curvature
    /// plus kappa0.
    pub fn new(params: SimParams) -> Result<Self, SimError> {
        params.validate()?;
        let h = 1.0 / params.resolution;
        let arc = params.natural_curvature + params.kappa0;
        Ok(Self {
            history: VecDeque::from([initial_arc(arc, h, params.space)]),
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

    /// The predictor of a step to `t_new`: the polynomial through the
    /// recent states along the material, of the scheme's order (2 for
    /// `bdf2`) where they all hold the node; near the nozzle, where they do
    /// not, the last state at the same arc length. Newton starts from it.
    /// Returns how many states it goes through, their weights at `t_new`,
    /// and how many material nodes all of them hold.
    fn predictor(&self, t_new: f64, bdf2: bool) -> (usize, [f64; 3], usize) {
        let order = if bdf2 { 2 } else { 1 };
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
        (levels, weights, with_history)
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
        let (levels, weights, with_history) = self.predictor(t_new, bdf2.is_some());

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
        // The local error by Milne's device, with BDF2 and three states.
        let estimate = match (self.params.tol, bdf2) {
            (Some(tol), Some((_, w))) if levels == 3 => {
                let (t1, t2) = (self.history[1].time, self.history[2].time);
                let factor = milne_factor(dt, w, t_new - t1, t_new - t2);
                Some((tol, factor, guess[..with_history].to_vec()))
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
            self.params.natural_curvature,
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
        let error =
            estimate.map(|(tol, factor, predicted)| factor * shape_error(&guess, &predicted) / tol);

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
pub(super) fn interpolate_records(window: &VecDeque<StepRecord>, t: f64) -> StepRecord {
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

/// The error of a step's shape, corrector `new` against predictor
/// `predicted` (which covers the nodes it followed in the material): the
/// angle, the curvature and the position, each an RMS over those nodes
/// (the few nearest the nozzle, new since two steps, have no history to
/// extrapolate), relative to the variable's largest size on the new mesh;
/// the worst of the four counts. The axial position is of order L (at
/// least 1). The lateral ones are purely relative: before buckling they are
/// the imperfection growing from kappa0 (as small as 1e-6), which decides
/// when the beam buckles. The contact forces (C and kappa') are left out:
/// they answer at once to the velocities the scheme differences, like a
/// DAE's multipliers, so no polynomial through their past predicts them
/// (with them in, the first steps after the initial arc's relaxation
/// shrink to nothing).
fn shape_error(new: &[NodeState], predicted: &[NodeState]) -> f64 {
    const SHAPE: [usize; 4] = [THETA, KAPPA, X, Y];
    let mut scale = SHAPE.map(|v| if v == X { 1.0 } else { LATERAL_FLOOR });
    let mut sum = [0.0f64; 4];
    for node in new {
        for (sc, &v) in scale.iter_mut().zip(&SHAPE) {
            *sc = sc.max(node[v].abs());
        }
    }
    for (now, old) in new.iter().zip(predicted) {
        for (sq, &v) in sum.iter_mut().zip(&SHAPE) {
            *sq += (now[v] - old[v]).powi(2);
        }
    }
    let n = predicted.len().max(1) as f64;
    sum.iter()
        .zip(&scale)
        .map(|(sq, sc)| (sq / n).sqrt() / sc)
        .fold(0.0, f64::max)
}

/// Milne's device: with the predictor a quadratic through three states,
/// corrector minus predictor is (P + C) y''' where C is variable-step
/// BDF2's error constant (step `dt`, ratio `w` to the step before) and P
/// the extrapolation's (`d1`, `d2`: the new time less the two earlier
/// ones), so the corrector's own error is C / (C + P) of the difference.
fn milne_factor(dt: f64, w: f64, d1: f64, d2: f64) -> f64 {
    let c = dt.powi(3) * (1.0 + w).powi(2) / (6.0 * w * (1.0 + 2.0 * w));
    let p = dt * d1 * d2 / 6.0;
    c / (c + p)
}
