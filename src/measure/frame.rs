//! Each frame's measurement from its traces: its flags, its centreline in
//! mm and its extruded length from the two views paired on x.

use crate::physics::geometry;
use crate::recording::format::Setup;
use crate::vision::ViewTrace;

use super::{Flag, FrameMeasurement, MeasureSettings};

/// Every frame at `times` (frame index, run time s), with its force
/// averaged over its exposure (`forces`, N) and its centreline.
pub(super) fn frames_from_zero(
    mut traces: Vec<Option<Vec<ViewTrace>>>,
    times: &[(usize, f64)],
    forces: Vec<Option<f64>>,
    setup: &Setup,
    settings: &MeasureSettings,
) -> Vec<FrameMeasurement> {
    times
        .iter()
        .zip(forces)
        .map(|(&(k, time_s), force_n)| {
            let trace = traces[k].take().unwrap_or_default();
            frame_measurement(k, time_s, force_n, trace, setup, settings)
        })
        .collect()
}

fn frame_measurement(
    index: usize,
    time_s: f64,
    force_n: Option<f64>,
    traces: Vec<ViewTrace>,
    setup: &Setup,
    settings: &MeasureSettings,
) -> FrameMeasurement {
    let mut flags = Vec::new();
    if force_n.is_none() {
        flags.push(Flag::NoForce);
    }
    for t in &traces {
        for (on, flag) in [
            (t.overhang, Flag::Overhang),
            (t.too_oblique, Flag::TooOblique),
            (t.leaves_roi, Flag::LeavesRoi),
            (t.no_wire, Flag::NoWire),
            (t.unusable, Flag::Unusable),
        ] {
            if on && !flags.contains(&flag) {
                flags.push(flag);
            }
        }
    }
    flags.sort();
    let centreline_mm: Vec<Vec<[f64; 2]>> = traces
        .iter()
        .zip(&setup.camera.view)
        .map(|(t, v)| {
            let mut pts = t.points.clone();
            if let Some(tip) = t.tip_px {
                pts.push(tip);
            }
            geometry::to_mm(v, &pts)
        })
        .collect();
    let measurable = traces.len() == 2
        && !flags.iter().any(|f| f.spoils_shape())
        && traces.iter().all(|t| t.tip_px.is_some());
    let front = setup.camera.front_view();
    let length_mm = measurable.then(|| {
        geometry::extruded_length(
            &centreline_mm[front],
            &centreline_mm[1 - front],
            settings.pairing_step_mm,
        )
    });
    FrameMeasurement {
        index,
        time_s,
        force_n,
        traces,
        centreline_mm,
        length_mm,
        flags,
    }
}
