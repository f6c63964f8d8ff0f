//! The run's DAQ log as the measurement reads it: checked once, with its
//! LED edge and tare ([`read_daq`]); then each frame's force and the
//! motor's stop ([`read_forces`]), and the force series for the buckling
//! rule ([`force_series`]), each in one more read of the log.

use crate::recording::force;
use crate::recording::format::{layout, Setup};
use crate::recording::sync::{self, DaqEdge};
use crate::recording::{self, Dataset};

use super::plan::StopBeforeFrames;
use super::RunError;

/// A run's DAQ log, checked, with its LED edge and tare.
pub(super) struct Daq {
    /// The log, read again by each stage after the first.
    pub file: recording::DaqFile,
    pub edge: DaqEdge,
    /// Mean load count before the switch-on (counts).
    pub tare: f64,
}

/// Read `daq.csv`, checking every line, find the LED's edge in it and the
/// tare before it: a read to check it and histogram the LED, one to find
/// the edge (and, for a non-integer or over-16-bit LED, one for its lit
/// level), one of the baseline.
pub(super) fn read_daq(
    dataset: &Dataset,
    files: &recording::RunFiles,
    warnings: &mut Vec<String>,
) -> Result<Daq, RunError> {
    let setup = &dataset.setup;
    let daq_path = layout::daq(&files.dir);
    let mut led = sync::LedLevels::new(setup.daq.bits);
    let (file, daq_warnings) = recording::scan_daq(
        &daq_path,
        setup.daq.bits,
        setup.daq.rate_hz,
        1.0 / setup.camera.fps,
        |s| led.push(s.led),
    )?;
    warnings.extend(daq_warnings);
    let levels = led.levels(&file)?;
    let edge = sync::daq_edge_in(&file, levels)?.map_err(|source| RunError::Sync {
        path: daq_path.clone(),
        source,
    })?;
    let tare = force::tare_in(&file, edge.time_s)?.ok_or_else(|| {
        RunError::Unusable(format!(
            "{}: fewer than 10 samples before the LED switches on: no baseline to tare from",
            daq_path.display()
        ))
    })?;
    Ok(Daq { file, edge, tare })
}

/// One read of the log for the frames at run times `times` (s): the mean
/// force (N) over each one's exposure, and the motor's stop from the
/// force's drop (DAQ time, s), unless it was looked for before the frames
/// (`known_stop`).
pub(super) fn read_forces(
    daq: &Daq,
    times: &[(usize, f64)],
    setup: &Setup,
    known_stop: StopBeforeFrames,
) -> Result<(Vec<Option<f64>>, Option<f64>), RunError> {
    let exposure = setup.camera.exposure();
    let n_per_count = setup.daq.load_n_per_count;
    let windows = times
        .iter()
        .map(|&(_, t)| {
            let daq_t = t + daq.edge.time_s;
            (daq_t - exposure / 2.0, daq_t + exposure / 2.0)
        })
        .collect();
    let mut means = force::WindowMeans::new(windows);
    let mut stop = (known_stop == StopBeforeFrames::NotLooked).then(|| stop_finder(daq, setup));
    recording::DaqSamples::for_each_sample(&daq.file, &mut |s| {
        means.push(s.time_s, s.load);
        if let Some(stop) = &mut stop {
            stop.push(s.index, s.time_s, s.load);
        }
        std::ops::ControlFlow::Continue(())
    })?;
    let stop_s = match stop {
        Some(stop) => stop.finish(),
        None => known_stop.daq_time_s(),
    };
    Ok((means.finish(daq.tare, n_per_count), stop_s))
}

/// The finder of the motor's stop in the log's forces.
fn stop_finder(daq: &Daq, setup: &Setup) -> force::StopFinder {
    let n_per_count = setup.daq.load_n_per_count;
    force::StopFinder::new(
        &daq.file.summary,
        daq.tare,
        n_per_count,
        daq.edge.time_s,
        STOP_MIN_DROP_COUNTS * n_per_count,
    )
}

/// The motor's stop from the force's drop, in a read of the log of its
/// own: the same as [`read_forces`] finds.
pub(super) fn stop_from_force(daq: &Daq, setup: &Setup) -> Result<StopBeforeFrames, RunError> {
    let mut stop = stop_finder(daq, setup);
    recording::DaqSamples::for_each_sample(&daq.file, &mut |s| {
        stop.push(s.index, s.time_s, s.load);
        std::ops::ControlFlow::Continue(())
    })?;
    Ok(match stop.finish() {
        Some(t) => StopBeforeFrames::At(t),
        None => StopBeforeFrames::NotFound,
    })
}

/// The run's force (N) against run time (s) from the switch-on to the
/// stop, in one more read of the log: the samples as they are when there
/// are at most [`FORCE_SERIES_POINTS`], else the means of bins of `n /
/// 4000` samples (time and force alike; `n` from the stop time and the
/// log's mean rate, so the log is not read twice to count them): the
/// buckling rule's moving mean over 1 % of the run and its standard error
/// come out the same from the bins.
pub(super) fn force_series(
    daq: &Daq,
    stop_time_s: f64,
    n_per_count: f64,
) -> Result<Vec<(f64, f64)>, RunError> {
    let n = (stop_time_s.max(0.0) * daq.file.summary.rate_hz()).round() as usize + 1;
    let per_bin = (n / FORCE_SERIES_POINTS).max(1);
    let mut out = Vec::with_capacity(n / per_bin + 2);
    let (mut st, mut sf, mut k) = (0.0, 0.0, 0usize);
    recording::DaqSamples::for_each_sample(&daq.file, &mut |s| {
        let t = s.time_s - daq.edge.time_s;
        if t > stop_time_s {
            return std::ops::ControlFlow::Break(());
        }
        if t >= 0.0 {
            let f = (s.load - daq.tare) * n_per_count;
            if per_bin == 1 {
                out.push((t, f));
            } else {
                st += t;
                sf += f;
                k += 1;
                if k == per_bin {
                    out.push((st / k as f64, sf / k as f64));
                    (st, sf, k) = (0.0, 0.0, 0);
                }
            }
        }
        std::ops::ControlFlow::Continue(())
    })?;
    if k > 0 {
        out.push((st / k as f64, sf / k as f64));
    }
    Ok(out)
}

/// A run's force series keeps at most about this many points.
pub const FORCE_SERIES_POINTS: usize = 4000;

/// The smallest fall of the tared force (load-cell counts) that can be the
/// motor's stop.
const STOP_MIN_DROP_COUNTS: f64 = 10.0;
