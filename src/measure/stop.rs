//! The motor's stop: where the force drops fastest ([`super::log`]), else
//! where the wire stops growing in the video, else extrusion length over
//! nominal speed; checked against the last.

use crate::recording::format::Setup;
use crate::recording::RunFiles;

use super::log::Daq;
use super::{FrameMeasurement, StopSource};

/// A stop further than this fraction from extrusion length / nominal speed
/// is warned about.
const STOP_TOLERANCE: f64 = 0.2;

/// The motor's stop (run time, s): from the force's drop, else from the
/// video, else extrusion length / nominal speed; checked against the latter.
pub(super) fn find_stop(
    force_stop_s: Option<f64>,
    daq: &Daq,
    frames: &[FrameMeasurement],
    files: &RunFiles,
    setup: &Setup,
    warnings: &mut Vec<String>,
) -> (f64, StopSource) {
    let nominal_stop = setup.wire.extrusion_length_mm / files.settings.nominal_speed_mm_s;
    let (stop_time_s, stop_source) = match force_stop_s {
        Some(t) => (t - daq.edge.time_s, StopSource::Force),
        None => match stop_from_video(frames, setup.camera.fps) {
            Some(t) => {
                warnings.push("no force drop at the motor's stop in daq.csv: stop taken where the wire stops growing".into());
                (t, StopSource::Video)
            }
            None => {
                warnings.push(format!(
                    "no stop found in daq.csv or the video: taken as extrusion length / nominal speed = {nominal_stop:.3} s"
                ));
                (nominal_stop, StopSource::Nominal)
            }
        },
    };
    if (stop_time_s / nominal_stop - 1.0).abs() > STOP_TOLERANCE {
        warnings.push(format!(
            "the motor stops at {stop_time_s:.3} s, not near extrusion length / nominal speed = {nominal_stop:.3} s"
        ));
    }
    (stop_time_s, stop_source)
}

/// The stop from the video: the first frame after which the wire stopped
/// growing (by less than a tenth of the mean growth per frame).
fn stop_from_video(frames: &[FrameMeasurement], fps: f64) -> Option<f64> {
    let lengths: Vec<(f64, f64)> = frames
        .iter()
        .filter_map(|f| Some((f.time_s, f.length_mm?)))
        .collect();
    if lengths.len() < 4 {
        return None;
    }
    let (t_max, l_max) = *lengths.iter().max_by(|a, b| a.1.total_cmp(&b.1))?;
    let growth = l_max / t_max.max(1.0 / fps) / fps;
    let first_flat = lengths
        .windows(2)
        .find(|w| w[1].1 - w[0].1 < 0.1 * growth && w[0].1 > 0.5 * l_max)?;
    (first_flat[1].0 < lengths.last()?.0 + 1e-9).then_some(first_flat[0].0)
}
