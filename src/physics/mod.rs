//! From a run's measured centrelines to its physics: the 3-D geometry
//! ([`geometry`]), cantilever modes ([`modes`]) fitted to each view
//! ([`fit`]), the bending energy of the 3-D centreline ([`energy`]), and the
//! rule that says whether a force history buckled ([`buckling`]).

pub mod buckling;
pub mod energy;
pub mod fit;
pub mod geometry;
pub mod modes;

use rayon::prelude::*;

use crate::config::ModesConfig;
use crate::measure::{Flag, FrameMeasurement, RunError, RunMeasurement};
use crate::recording::format::Setup;
use energy::Energies;
use fit::ModeFit;

/// One frame's physics: its measurement, the modes fitted to each view and
/// the energy of the 3-D centreline they give.
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// What the frame's images and the DAQ gave.
    pub measurement: FrameMeasurement,
    /// Modes used per view (setup order); `None` where the view was not fitted.
    pub modes_used: Vec<Option<usize>>,
    /// Bending energy (N mm) and curvature at the nozzle (1/mm), when both
    /// views were fitted.
    pub energies: Option<Energies>,
    /// A view was measurable but had too few rows for one mode (`too_short`).
    pub too_short: bool,
}

impl FrameResult {
    /// The frame's flags, the measurement's and then `too_short`.
    pub fn flags(&self) -> impl Iterator<Item = Flag> + '_ {
        let extra = self.too_short.then_some(Flag::TooShort);
        self.measurement.flags.iter().copied().chain(extra)
    }

    /// The `flag` column of `timeseries.csv`.
    pub fn flag_text(&self) -> String {
        crate::measure::flag_text(self.flags())
    }
}

/// One run's results before scaling: its measurement, and each frame's physics.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The run as measured (its `frames` moved into `frames` below).
    pub measurement: RunMeasurement,
    /// Every frame from time zero to the motor's stop.
    pub frames: Vec<FrameResult>,
}

/// Fit and energy of one measured frame.
///
/// `rho_floor` is the least lag-one correlation of neighbouring rows'
/// errors ([`fit::smoothing_correlation`] of the tracer's smoothing).
pub fn frame_physics(
    f: FrameMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
) -> FrameResult {
    let caps = vec![modes.max_modes; f.traces.len()];
    frame_physics_capped(f, setup, modes, rho_floor, &caps)
}

/// [`frame_physics`] with at most `caps[v]` modes in view `v`.
fn frame_physics_capped(
    f: FrameMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    caps: &[usize],
) -> FrameResult {
    let blocked = f.flags.iter().any(|x| x.spoils_shape());
    let fits: Vec<Option<ModeFit>> = if blocked {
        vec![None; f.centreline_mm.len()]
    } else {
        // The fit takes the rows as traced, before smoothing along the wire:
        // the modes do that smoothing, and their number is chosen on
        // independent errors.
        f.traces
            .iter()
            .zip(&setup.camera.view)
            .zip(caps)
            .map(|((t, v), &cap)| {
                let tip_x = v.x_mm(t.tip_px?[1]);
                let points = geometry::to_mm(v, &t.raw_points);
                let most = cap.min(modes.max_modes).max(1);
                fit::fit_modes_correlated(&points, tip_x, most, modes.choice, rho_floor)
            })
            .collect()
    };
    let front = setup.camera.front_view();
    let energies = match (fits.get(front), fits.get(1 - front)) {
        (Some(Some(a)), Some(Some(b))) => {
            Some(energy::energies(a, b, setup.wire.bending_rigidity_n_mm2))
        }
        _ => None,
    };
    let too_short = !blocked && energies.is_none();
    FrameResult {
        modes_used: fits
            .iter()
            .map(|x| x.as_ref().map(ModeFit::modes))
            .collect(),
        measurement: f,
        energies,
        too_short,
    }
}

/// A view's mode count may exceed the larger of its neighbouring frames'
/// by at most this many: the shape changes little in a frame period, and a
/// count that jumps up for one frame and back has followed noise.
const MODE_JUMP: usize = 2;

/// Refit, capped, every frame whose mode count in a view exceeds both
/// neighbours' (the frames before and after it with a fit in that view)
/// by more than [`MODE_JUMP`]. The caps come from the first fits, so the
/// result does not depend on the order frames are visited in.
fn keep_modes_consistent(
    results: &mut [FrameResult],
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
) {
    if modes.choice == crate::physics::fit::ModeChoice::Fixed {
        return;
    }
    let views = setup.camera.view.len();
    let first: Vec<Vec<Option<usize>>> = results.iter().map(|r| r.modes_used.clone()).collect();
    let neighbour = |i: usize, v: usize, step: isize| -> Option<usize> {
        let mut j = i as isize + step;
        while j >= 0 && (j as usize) < first.len() {
            if let Some(n) = first[j as usize].get(v).copied().flatten() {
                return Some(n);
            }
            j += step;
        }
        None
    };
    for i in 0..results.len() {
        let caps: Vec<usize> = (0..views)
            .map(|v| match (neighbour(i, v, -1), neighbour(i, v, 1)) {
                (Some(a), Some(b)) => a.max(b) + MODE_JUMP,
                _ => modes.max_modes,
            })
            .collect();
        let over = first[i]
            .iter()
            .zip(&caps)
            .any(|(n, cap)| n.is_some_and(|n| n > *cap));
        if over {
            let f = results[i].measurement.clone();
            results[i] = frame_physics_capped(f, setup, modes, rho_floor, &caps);
        }
    }
}

/// Fit every frame of a measured run (in parallel), its rows' errors
/// correlated by at least `rho_floor`. Fails when no frame holds enough
/// rows of wire for one mode: such a run says nothing.
pub fn fit_run(
    mut m: RunMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    run_dir: &std::path::Path,
) -> Result<RunResult, RunError> {
    let frames: Vec<FrameMeasurement> = std::mem::take(&mut m.frames);
    let mut results: Vec<FrameResult> = frames
        .into_par_iter()
        .map(|f| frame_physics(f, setup, modes, rho_floor))
        .collect();
    keep_modes_consistent(&mut results, setup, modes, rho_floor);
    if results.iter().all(|r| r.energies.is_none()) {
        return Err(RunError::Unusable(format!(
            "{}: no frame holds enough rows of wire for one mode ({} rows per mode)",
            run_dir.display(),
            fit::ROWS_PER_MODE
        )));
    }
    Ok(RunResult {
        measurement: m,
        frames: results,
    })
}
