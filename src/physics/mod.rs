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
    /// Each view's mode fit (setup order), on the nozzle's axis (the view's
    /// points turned by its tilt); `None` where the view was not fitted.
    pub fits: Vec<Option<ModeFit>>,
    /// Some view's fit used every mode allowed and still left residuals
    /// beyond [`BASIS_LIMIT`] times the run's typical one (`basis_limited`).
    pub basis_limited: bool,
}

impl FrameResult {
    /// The frame's flags, the measurement's and then `too_short`.
    pub fn flags(&self) -> impl Iterator<Item = Flag> + '_ {
        let short = self.too_short.then_some(Flag::TooShort);
        let limited = self.basis_limited.then_some(Flag::BasisLimited);
        self.measurement
            .flags
            .iter()
            .copied()
            .chain(short)
            .chain(limited)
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
    /// The angle (rad) at which the wire leaves the nozzle in each view
    /// ([`nozzle_tilt`]), undone before the mode fit.
    pub nozzle_tilt_rad: Vec<f64>,
}

/// Fit and energy of one measured frame.
///
/// `rho_floor` is the least lag-one correlation of neighbouring rows'
/// errors ([`fit::smoothing_correlation`] of the tracer's smoothing).
///
/// `tilt_rad[v]` is the angle (rad) at which the wire leaves the nozzle in
/// view `v`, measured by [`nozzle_tilt`]: the view's points are turned by
/// it onto the clamped modes' axis before the fit.
pub fn frame_physics(
    f: FrameMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    tilt_rad: &[f64],
) -> FrameResult {
    let caps = vec![modes.max_modes; f.traces.len()];
    frame_physics_capped(f, setup, modes, rho_floor, &caps, tilt_rad)
}

/// Points `[x, y]` (mm from the nozzle) turned by `-angle` (rad): a wire
/// leaving the nozzle at `angle` to x comes to leave it along x.
/// [`tilt`] undoes it.
pub fn untilt(points: &mut [[f64; 2]], angle: f64) {
    if angle == 0.0 {
        return;
    }
    let (s, c) = angle.sin_cos();
    for p in points {
        *p = [p[0] * c + p[1] * s, -p[0] * s + p[1] * c];
    }
}

/// Points on the nozzle's axis turned back into the view's (mm): the
/// inverse of [`untilt`].
pub fn tilt(points: &mut [[f64; 2]], angle: f64) {
    untilt(points, -angle);
}

/// A nozzle tilt beyond this (degrees) is named in the run's message.
pub const TILT_WARN_DEG: f64 = 1.0;

/// The fewest rows of wire a frame needs to take part in [`nozzle_tilt`].
const TILT_MIN_ROWS: usize = 24;
/// The rows nearest the nozzle that [`nozzle_tilt`] fits in each frame.
const TILT_ROWS: usize = 80;
/// Frames up to this fraction of the extrusion length take part in
/// [`nozzle_tilt`]: the wire before any drag has bent it (a run buckles
/// past about 7 bending lengths, beyond 30 % of any extrusion shorter than
/// 23 of them).
const TILT_MAX_FRACTION: f64 = 0.3;
/// Frames taken, the shortest first, when none is that short.
const TILT_FALLBACK_FRAMES: usize = 5;

/// The angle (rad) at which the wire leaves the nozzle in each view: the
/// median, over the run's frames shorter than `TILT_MAX_FRACTION` of the
/// extrusion (at least `TILT_MIN_ROWS` rows), of the slope at the nozzle
/// of `y = a x + b x^2 + c x^3` fitted through it on the `TILT_ROWS` rows
/// nearest it. There the wire is its natural shape, an arc tangent to the
/// nozzle's axis, whose curvature the `b` and `c` terms take up; a nozzle
/// (or camera) tilted against the view's columns would otherwise read as
/// curvature at the clamp. Zero where no frame qualifies.
pub fn nozzle_tilt(frames: &[FrameMeasurement], setup: &Setup) -> Vec<f64> {
    let views = &setup.camera.view;
    let short_mm = TILT_MAX_FRACTION * setup.wire.extrusion_length_mm;
    (0..views.len())
        .map(|v| {
            let mut usable: Vec<(f64, Vec<[f64; 2]>)> = frames
                .iter()
                .filter(|f| !f.flags.iter().any(|x| x.spoils_shape()))
                .filter_map(|f| {
                    let t = f.traces.get(v)?;
                    t.tip_px?;
                    let length = f.length_mm?;
                    let near = &t.raw_points[..t.raw_points.len().min(TILT_ROWS)];
                    (t.raw_points.len() >= TILT_MIN_ROWS)
                        .then(|| (length, geometry::to_mm(&views[v], near)))
                })
                .collect();
            usable.sort_by(|a, b| a.0.total_cmp(&b.0));
            let short = usable.iter().filter(|u| u.0 <= short_mm).count();
            let slopes: Vec<f64> = usable
                .iter()
                .take(short.max(TILT_FALLBACK_FRAMES))
                .filter_map(|(_, pts)| slope_at_nozzle(pts))
                .collect();
            let median = crate::stats::median(&slopes);
            if median.is_finite() {
                median.atan()
            } else {
                0.0
            }
        })
        .collect()
}

/// `a` of the least-squares `y = a x + b x^2 + c x^3` through the origin.
fn slope_at_nozzle(pts: &[[f64; 2]]) -> Option<f64> {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut r = nalgebra::Vector3::<f64>::zeros();
    for &[x, y] in pts {
        let row = nalgebra::Vector3::new(x, x * x, x * x * x);
        m += row * row.transpose();
        r += row * y;
    }
    let a = m.lu().solve(&r)?[0];
    a.is_finite().then_some(a)
}

/// [`frame_physics`] with at most `caps[v]` modes in view `v`.
fn frame_physics_capped(
    f: FrameMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    caps: &[usize],
    tilt_rad: &[f64],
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
            .zip(tilt_rad.iter().chain(std::iter::repeat(&0.0)))
            .map(|(((t, v), &cap), &tilt)| {
                let [col, row] = t.tip_px?;
                let mut tip = [[v.x_mm(row), v.lateral_mm(col)]];
                untilt(&mut tip, tilt);
                let tip_x = tip[0][0];
                let mut points = geometry::to_mm(v, &t.raw_points);
                untilt(&mut points, tilt);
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
        fits,
        measurement: f,
        energies,
        too_short,
        basis_limited: false,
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
    tilt_rad: &[f64],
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
            results[i] = frame_physics_capped(f, setup, modes, rho_floor, &caps, tilt_rad);
        }
    }
}

/// A fit at the most modes allowed whose RMS residual exceeds this many
/// times the run's median residual in that view has not followed the shape:
/// most of a run's frames are fitted down to the tracing noise, so the
/// median is that noise, measured on the run itself.
pub const BASIS_LIMIT: f64 = 3.0;

/// Mark the frames whose shape the mode basis could not follow
/// ([`BASIS_LIMIT`]); their energies are kept, flagged.
fn mark_basis_limited(results: &mut [FrameResult], max_modes: usize) {
    let views = results.iter().map(|r| r.fits.len()).max().unwrap_or(0);
    let rms_of = |r: &FrameResult, v: usize| Some(r.fits.get(v)?.as_ref()?.rms_mm);
    let cap = max_modes.min(modes::MAX_MODES);
    for v in 0..views {
        let rms: Vec<f64> = results.iter().filter_map(|r| rms_of(r, v)).collect();
        let typical = crate::stats::median(&rms);
        if !typical.is_finite() {
            continue;
        }
        for r in results.iter_mut() {
            let at_cap = r
                .modes_used
                .get(v)
                .copied()
                .flatten()
                .is_some_and(|n| n >= cap);
            if at_cap && rms_of(r, v).is_some_and(|x| x > BASIS_LIMIT * typical) {
                r.basis_limited = true;
            }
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
    let tilt_rad = nozzle_tilt(&frames, setup);
    for (v, t) in setup.camera.view.iter().zip(&tilt_rad) {
        if t.abs().to_degrees() > TILT_WARN_DEG {
            m.warnings.push(format!(
                "the wire leaves the nozzle at {:.2} degrees to the columns of view `{}`: turned back before the mode fit (check the camera's alignment)",
                t.to_degrees(),
                v.name
            ));
        }
    }
    let mut results: Vec<FrameResult> = frames
        .into_par_iter()
        .map(|f| frame_physics(f, setup, modes, rho_floor, &tilt_rad))
        .collect();
    keep_modes_consistent(&mut results, setup, modes, rho_floor, &tilt_rad);
    mark_basis_limited(&mut results, modes.max_modes);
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
        nozzle_tilt_rad: tilt_rad,
    })
}
