//! What a run must pass to be trusted: no more corrupt frames than a run
//! can live with and none where the LED is placed ([`judge_corrupt`]), two
//! views that agree on the wire ([`check_views_agree`]), and a measured
//! speed near the nominal one ([`implausible_speed`]).

use crate::recording::sync::VideoEdge;
use crate::recording::{RecordingError, RunFiles};

use super::{FrameMeasurement, RunError};

/// Corrupt frames beyond this fraction of a run's frames fail the run.
pub const MAX_CORRUPT_FRACTION: f64 = 0.05;

/// The corrupt frames' numbers, sorted, when the run can live with them:
/// no more than [`MAX_CORRUPT_FRACTION`] of its frames, and none of the
/// frames that place the LED's switch-on (the first lit frame and the one
/// on either side of it, whose brightness the edge is read from).
pub(super) fn judge_corrupt(
    corrupt: &[(usize, String)],
    frame_count: usize,
    edge: &VideoEdge,
    files: &RunFiles,
) -> Result<Vec<usize>, RunError> {
    let mut frames: Vec<usize> = corrupt.iter().map(|c| c.0).collect();
    frames.sort_unstable();
    let Some((first, why)) = corrupt.iter().min_by_key(|c| c.0) else {
        return Ok(frames);
    };
    let fail = |message: String| {
        Err(RecordingError::Frame {
            path: files.frame_path(*first),
            frame: *first,
            message,
        }
        .into())
    };
    if frames.len() as f64 > MAX_CORRUPT_FRACTION * frame_count as f64 {
        return fail(format!(
            "{} of {frame_count} frames cannot be decoded (more than {:.0} %), the first: {why}; frames {:?}",
            frames.len(),
            100.0 * MAX_CORRUPT_FRACTION,
            &frames[..frames.len().min(10)]
        ));
    }
    let lit = edge.first_lit_frame;
    if let Some(k) = frames.iter().find(|&&k| k + 1 >= lit && k <= lit + 1) {
        return fail(format!(
            "frame {k} cannot be decoded, and it is one of the frames that place the LED's switch-on (frames {} to {}): {why}",
            lit.saturating_sub(1),
            lit + 1
        ));
    }
    Ok(frames)
}

/// A measured speed further than this fraction from the nominal one is
/// implausible (a wrong run.toml or scale).
pub(super) const SPEED_TOLERANCE: f64 = 0.1;

/// The two views see one wire: the x of its tip in each agree to this
/// fraction (median over the frames), or a scale (mm_per_px) is wrong.
const VIEW_TIP_TOLERANCE: f64 = 0.1;

/// Fail a run whose two views disagree on how far down the tip is (the
/// median ratio of each view's tip x, over frames at least `min_length_mm`
/// long): a typo in one view's `mm_per_px` or `nozzle_px`.
pub(super) fn check_views_agree(
    frames: &[FrameMeasurement],
    min_length_mm: f64,
    files: &RunFiles,
) -> Result<(), RunError> {
    let tip_x = |f: &FrameMeasurement, v: usize| Some(f.centreline_mm.get(v)?.last()?[0]);
    let ratios: Vec<f64> = frames
        .iter()
        .filter(|f| f.length_mm.is_some_and(|l| l >= min_length_mm))
        .filter_map(|f| Some(tip_x(f, 0)? / tip_x(f, 1)?))
        .filter(|r| r.is_finite())
        .collect();
    if ratios.is_empty() {
        return Ok(());
    }
    let ratio = crate::stats::median(&ratios);
    if (ratio - 1.0).abs() > VIEW_TIP_TOLERANCE {
        return Err(RunError::Unusable(format!(
            "{}: the two views disagree on the wire: the tip is {ratio:.3} times as far from the nozzle in the first view as in the second (median over {} frames; more than {:.0} % off): check each view's mm_per_px and nozzle_px in setup.toml",
            files.dir.display(),
            ratios.len(),
            100.0 * VIEW_TIP_TOLERANCE
        )));
    }
    Ok(())
}

/// Least-squares slope of length against time and its standard error
/// (mm/s) over frames longer
/// than `min_length_mm`, before the stop.
pub(super) fn fit_speed(frames: &[FrameMeasurement], min_length_mm: f64) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = frames
        .iter()
        .filter_map(|f| Some((f.time_s, f.length_mm?)))
        .filter(|p| p.1 >= min_length_mm)
        .collect();
    if pts.len() < 3 {
        return None;
    }
    crate::stats::line_fit(&pts).map(|line| (line.slope, line.slope_se))
}

/// Why a measured speed (mm/s) is implausible against run.toml's nominal
/// one, if it is: more than [`SPEED_TOLERANCE`] off.
pub(super) fn implausible_speed(measured_mm_s: f64, nominal_mm_s: f64) -> Option<String> {
    ((measured_mm_s / nominal_mm_s - 1.0).abs() > SPEED_TOLERANCE).then(|| {
        format!(
            "the measured speed {measured_mm_s:.1} mm/s is more than {:.0} % off the nominal {nominal_mm_s} mm/s: check run.toml and mm_per_px; left out of the friction fit",
            100.0 * SPEED_TOLERANCE
        )
    })
}
