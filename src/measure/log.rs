//! The run's DAQ log as the measurement reads it: checked once, with its
//! LED edge and tare ([`read_daq`]); then each frame's force and the
//! motor's stop ([`read_forces`]), and the force series for the buckling
//! rule ([`force_series`]), each in one more read of the log.

use crate::physics::buckling::ForcePoint;
use crate::recording::force;
use crate::recording::force_fit::{Binner, ForceFit};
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
    /// The load counts' standard deviation before it (counts).
    pub baseline_sd: f64,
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
    let baseline = force::baseline_in(&file, edge.time_s)?.ok_or_else(|| {
        RunError::Unusable(format!(
            "{}: fewer than 10 samples before the LED switches on: no baseline to tare from",
            daq_path.display()
        ))
    })?;
    Ok(Daq {
        file,
        edge,
        tare: baseline.tare_count,
        baseline_sd: baseline.sd_count,
    })
}

/// What one read of the log gives for the frames.
pub(super) struct Forces {
    /// The force (N) at each frame's time, `None` outside the log.
    pub at_frames: Vec<Option<f64>>,
    /// The motor's stop from the force's drop (DAQ time, s).
    pub stop_s: Option<f64>,
    /// The estimator, for the force at any other time.
    pub fit: ForceFit,
}

/// One read of the log for the frames at run times `times` (s): the force
/// (N) at each one's time from the [`ForceFit`] of the whole log, and the
/// motor's stop from the force's drop (DAQ time, s), unless it was looked
/// for before the frames (`known_stop`).
pub(super) fn read_forces(
    daq: &Daq,
    times: &[(usize, f64)],
    setup: &Setup,
    known_stop: StopBeforeFrames,
) -> Result<Forces, RunError> {
    let n_per_count = setup.daq.load_n_per_count;
    let edge = daq.edge.time_s;
    let mut bins = Binner::new(Binner::width_for(1.0 / setup.camera.fps));
    let mut stop = (known_stop == StopBeforeFrames::NotLooked).then(|| stop_finder(daq, setup));
    recording::DaqSamples::for_each_sample(&daq.file, &mut |s| {
        bins.push(s.time_s - edge, (s.load - daq.tare) * n_per_count);
        if let Some(stop) = &mut stop {
            stop.push(s.index, s.time_s, s.load);
        }
        std::ops::ControlFlow::Continue(())
    })?;
    let stop_s = match stop {
        Some(stop) => stop.finish(),
        None => known_stop.daq_time_s(),
    };
    // Windows up to two frame periods either side: the frames' forces
    // stay nearly independent of one another (the friction fit's
    // bootstrap resamples blocks of frames), and their noise falls with
    // the samples of four frame periods.
    let max_half_s = MAX_HALF_WINDOW_PERIODS / setup.camera.fps;
    // The force after the stop is not the extrusion's: no window reaches
    // past it, nor into the last two samples before it, which the stop's
    // fall may have begun in (the stop is where it has covered a
    // twentieth of its height).
    let end_s = stop_s.map_or(f64::INFINITY, |t| {
        t - edge - 2.0 / daq.file.summary.rate_hz()
    });
    let fit = ForceFit::until(bins.finish(), max_half_s, end_s);
    let at_frames = times
        .iter()
        .map(|&(_, t)| fit.at(t).map(|f| f.force_n))
        .collect();
    Ok(Forces {
        at_frames,
        stop_s,
        fit,
    })
}

/// The force curve the buckling rule reads, from time zero to the stop
/// (run time, s): the estimator at every frame period, then, about the
/// largest, at 32 points between its neighbours (where the peak lies).
pub(super) fn force_curve(fit: &ForceFit, stop_time_s: f64, period_s: f64) -> Vec<ForcePoint> {
    let point = |t: f64| {
        fit.at(t).map(|f| ForcePoint {
            time_s: t,
            force_n: f.force_n,
            se_n: f.se_n,
        })
    };
    let n = (stop_time_s.max(0.0) / period_s).floor() as usize;
    // The frame periods, and the stop itself: the fall after a late peak
    // goes on to it.
    let mut curve: Vec<ForcePoint> = (0..=n)
        .map(|k| k as f64 * period_s)
        .chain([stop_time_s])
        .filter_map(point)
        .collect();
    if let Some(i) = (0..curve.len()).max_by(|&a, &b| curve[a].force_n.total_cmp(&curve[b].force_n))
    {
        let a = curve[i.saturating_sub(1)].time_s;
        let b = curve[(i + 1).min(curve.len() - 1)].time_s.min(stop_time_s);
        curve.extend((1..32).filter_map(|j| point(a + (b - a) * j as f64 / 32.0)));
        curve.sort_by(|p, q| p.time_s.total_cmp(&q.time_s));
    }
    curve
}

/// The finder of the motor's stop in the log's forces.
fn stop_finder(daq: &Daq, setup: &Setup) -> force::StopFinder {
    let n_per_count = setup.daq.load_n_per_count;
    force::StopFinder::new(
        &daq.file.summary,
        daq.tare,
        n_per_count,
        daq.edge.time_s,
        STOP_MIN_DROP_COUNTS.max(STOP_MIN_DROP_SIGMAS * daq.baseline_sd) * n_per_count,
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

/// The force at a frame's time is fitted over at most this many frame
/// periods either side of it.
pub(super) const MAX_HALF_WINDOW_PERIODS: f64 = 2.0;

/// The smallest fall of the tared force that can be the motor's stop: at
/// least this many counts...
const STOP_MIN_DROP_COUNTS: f64 = 10.0;
/// ...and this many of the baseline's noise sigmas (a deep DAQ's counts
/// are many, and noisy).
const STOP_MIN_DROP_SIGMAS: f64 = 10.0;
