//! One run, from its files to typed time series: for every frame from time
//! zero until the motor stops, its time on the common clock, the load-cell
//! force, each view's centreline in mm, and the extruded length.
//!
//! The frames are streamed in chunks (decoded in parallel, each decoded
//! once): the frames before the LED lights build the background; from the
//! first lit frame on, every frame is traced. Memory holds one chunk.

use rayon::prelude::*;

use crate::physics::geometry;
use crate::recording::force;
use crate::recording::format::{layout, Roi};
use crate::recording::sync::{self, DaqEdge, SyncError, VideoEdge};
use crate::recording::{self, Dataset, Frame, FrameNote, Grey, RecordingError, Samples};
use crate::vision::{self, BackgroundMethod, BackgroundSum, TraceSettings, ViewSpec, ViewTrace};

/// Why a run cannot be measured.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A file of the run cannot be read.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The LED switch-on cannot be placed.
    #[error("{path}: {source}")]
    Sync {
        /// The file it was looked for in.
        path: std::path::PathBuf,
        /// Why not.
        #[source]
        source: SyncError,
    },
    /// The run holds nothing to measure: why, naming the file.
    #[error("{0}")]
    Unusable(String),
}

/// Settings of the measurement.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasureSettings {
    /// `[measure.trace]`: the centreline tracer.
    pub trace: TraceSettings,
    /// How the frames before the LED make the background.
    pub background: BackgroundMethod,
    /// Frames decoded together (bounded memory).
    pub chunk_frames: usize,
    /// Grid spacing for pairing the views (mm).
    pub pairing_step_mm: f64,
    /// Shortest extruded length the speed fit uses, as a fraction of the
    /// extrusion length (the motor's ramp makes the first lengths lag).
    pub speed_fit_min_fraction: f64,
    /// Trace every n-th frame only (1: all). Every frame is still decoded
    /// (the LED needs them); the others get no row. For benchmarks.
    pub trace_every: usize,
    /// Decode every frame whole and trace it, where the frames past the
    /// motor's stop are otherwise decoded only down to the LED's ROI, and
    /// the others down to the last row a view or the LED needs (the same
    /// results; not a configuration key: for tests and benchmarks).
    #[serde(skip)]
    pub whole_frames: bool,
    /// Frames traced past the last one at or before the stop placed while
    /// streaming, 0 (the frames it leaves out that are at or before the
    /// stop placed from all frames are traced afterwards; not a
    /// configuration key: negative in tests, to leave some out).
    #[serde(skip)]
    pub stop_margin_frames: i64,
}

impl Default for MeasureSettings {
    fn default() -> Self {
        Self {
            trace: TraceSettings::default(),
            background: BackgroundMethod::Mean,
            chunk_frames: 16,
            pairing_step_mm: 2.0,
            speed_fit_min_fraction: 0.2,
            trace_every: 1,
            whole_frames: false,
            stop_margin_frames: 0,
        }
    }
}

/// Why a frame's measurement is incomplete (the `flag` column). The order
/// of the variants is the order the column lists them in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Flag {
    /// A row crosses the wire twice: the row-wise trace is not the centreline.
    Overhang,
    /// Some rows cross the wire too obliquely to trace: the centreline has holes.
    Flat,
    /// The wire touches a view's side: part of it is out of sight.
    LeavesRoi,
    /// No wire connected to the nozzle in some view.
    NoWire,
    /// An all-white or all-black view.
    Unusable,
    /// The frame's file cannot be read or decoded (a truncated PNG, a FIFO).
    Corrupt,
    /// No DAQ sample near the frame's time.
    NoForce,
    /// A view was measured but has too few rows for one mode (set by the fit).
    TooShort,
    /// A view's fit at the most modes allowed leaves residuals well above
    /// the run's typical ones: the shape is beyond the mode basis, and its
    /// energy may be off (set by the fit; the energy is kept).
    BasisLimited,
}

impl Flag {
    /// The flag's name in the `flag` column.
    pub fn name(self) -> &'static str {
        match self {
            Flag::Overhang => "overhang",
            Flag::Flat => "flat_wire",
            Flag::LeavesRoi => "leaves_roi",
            Flag::NoWire => "no_wire",
            Flag::Unusable => "unusable_frame",
            Flag::NoForce => "no_force",
            Flag::TooShort => "too_short",
            Flag::BasisLimited => "basis_limited",
            Flag::Corrupt => "corrupt_frame",
        }
    }

    /// Whether the flag leaves the frame without a trustworthy shape: no
    /// length, no mode fit, no energy.
    pub fn spoils_shape(self) -> bool {
        matches!(
            self,
            Flag::Overhang
                | Flag::Flat
                | Flag::LeavesRoi
                | Flag::Unusable
                | Flag::NoWire
                | Flag::Corrupt
        )
    }
}

/// Flags as the `flag` column writes them: names joined by `;`.
pub fn flag_text(flags: impl IntoIterator<Item = Flag>) -> String {
    flags
        .into_iter()
        .map(Flag::name)
        .collect::<Vec<_>>()
        .join(";")
}

/// One frame's measurement.
#[derive(Debug, Clone)]
pub struct FrameMeasurement {
    /// Frame number (from 0, as in its file name).
    pub index: usize,
    /// Run time of the exposure's centre (s).
    pub time_s: f64,
    /// Load-cell force averaged over the exposure (N).
    pub force_n: Option<f64>,
    /// Per view (setup order): the trace in pixels.
    pub traces: Vec<ViewTrace>,
    /// Per view: `[x, lateral]` (mm) from the nozzle `[0, 0]` down.
    pub centreline_mm: Vec<Vec<[f64; 2]>>,
    /// Extruded length from the 3-D centreline (mm).
    pub length_mm: Option<f64>,
    /// What is missing or doubtful, sorted.
    pub flags: Vec<Flag>,
}

impl FrameMeasurement {
    /// The flags as the `flag` column writes them: names joined by `;`.
    pub fn flag_text(&self) -> String {
        flag_text(self.flags.iter().copied())
    }
}

/// Where the stop came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopSource {
    /// Where the tared force drops fastest.
    Force,
    /// Where the wire stops growing in the video.
    Video,
    /// Extrusion length / nominal speed: neither showed it.
    Nominal,
}

/// One run's measurement.
#[derive(Debug, Clone)]
pub struct RunMeasurement {
    /// The run's folder name.
    pub run_id: String,
    /// run.toml's nominal speed (mm/s).
    pub nominal_speed_mm_s: f64,
    /// run.toml's repeat number.
    pub repeat: u32,
    /// What is odd but usable, for the summary's message.
    pub warnings: Vec<String>,
    /// The LED's switch-on in the DAQ log.
    pub daq_edge: DaqEdge,
    /// The LED's switch-on in the video.
    pub video_edge: VideoEdge,
    /// DAQ time minus video time of the switch-on (s).
    pub sync_offset_s: f64,
    /// Mean load count before the switch-on (counts).
    pub tare_count: f64,
    /// Run time of the motor's stop (s).
    pub stop_time_s: f64,
    /// Where the stop came from.
    pub stop_source: StopSource,
    /// Extrusion speed fitted to the measured lengths (mm/s), if enough frames.
    pub measured_speed_mm_s: Option<f64>,
    /// Its standard error from the residuals (mm/s).
    pub speed_se_mm_s: Option<f64>,
    /// Frames from time zero to the stop.
    pub frames: Vec<FrameMeasurement>,
    /// Frames decoded.
    pub frames_decoded: usize,
    /// Of them, those past the motor's stop decoded only down to the LED's
    /// ROI.
    pub frames_led_only: usize,
    /// And those decoded only down to the last row a view or the LED
    /// needs (the frames are taller than their ROIs reach).
    pub frames_cropped: usize,
    /// Each file read, the frames and `daq.csv`, with its size and hash
    /// from the bytes decoded or parsed (provenance reads none again).
    pub file_hashes: Vec<(std::path::PathBuf, recording::FileHash)>,
    /// The load-cell force `(run time (s), force (N))` from time zero to
    /// the stop: every sample, or for a log of more than
    /// [`FORCE_SERIES_POINTS`] samples the means of consecutive bins of
    /// equal count (so a 10-million-sample log keeps a few thousand points,
    /// finer than the buckling rule's smoothing over 1 % of the run).
    pub force_series: Vec<(f64, f64)>,
    /// Run time of the DAQ log's last sample (s): a log that ends before
    /// the stop cannot say whether the run buckled.
    pub daq_end_s: f64,
    /// What a plausibility check caught (also in `warnings`): such a run
    /// is kept out of the friction fit.
    pub implausible: Vec<String>,
}

/// One frame after the parallel step of the streaming.
struct Decoded {
    /// The frame, or only its first rows: down to the LED's ROI past the
    /// stop, else down to the last row a view or the LED needs.
    frame: Frame,
    /// The frame's width and height (px).
    size: (u32, u32),
    /// Whether only its rows down to the LED's ROI were decoded.
    led_only: bool,
    /// Whether only its rows down to those the views need were.
    cropped: bool,
    note: FrameNote,
    hash: recording::FileHash,
    /// All white or all black.
    flat: bool,
    /// Mean brightness of the LED's ROI (grey levels); NaN if flat.
    led: f64,
    /// Its traces, if the background was known when it was decoded.
    traced: Option<Vec<ViewTrace>>,
}

/// Mean brightness of the LED's ROI.
fn led_mean(frame: &Frame, roi: Roi) -> f64 {
    let Roi {
        col: c,
        row: r,
        width: w,
        height: h,
    } = roi;
    let mut row = Vec::with_capacity(w as usize);
    let mut sum = 0.0;
    for y in r..r + h {
        row.clear();
        frame.extend_grey((y * frame.width + c) as usize, w as usize, &mut row);
        sum += row.iter().map(|&p| f64::from(p)).sum::<f64>();
    }
    sum / f64::from(w * h)
}

/// Whether the grey levels of a frame span less than [`vision::FLAT_SPAN`]. A
/// usable frame shows it within its first few hundred pixels, so the scan
/// stops there instead of visiting the whole frame.
fn is_flat(frame: &Frame) -> bool {
    // On the samples: the grey level grows with the sample, so the span's
    // ends are the extreme samples' grey levels.
    fn flat<T: Grey + PartialOrd>(samples: &[T]) -> bool {
        let Some(&first) = samples.first() else {
            return true;
        };
        let (mut lo, mut hi) = (first, first);
        for block in samples.chunks(256) {
            for &p in block {
                lo = if p < lo { p } else { lo };
                hi = if p > hi { p } else { hi };
            }
            if hi.grey() - lo.grey() >= vision::FLAT_SPAN {
                return false;
            }
        }
        true
    }
    match &frame.samples {
        Samples::Eight(s) => flat(s),
        Samples::Sixteen(s) => flat(s),
    }
}

/// How much brighter than the dark LED a frame must be to count as lit
/// while streaming (grey levels); the exact switch-on comes afterwards
/// from all frames.
const LIT_STEP: f64 = 3.0;

/// Measure one run: its DAQ log and LED edge, its frames streamed and
/// traced, the switch-on in the video, each frame's force and centreline
/// from time zero, the motor's stop and the speed.
pub fn measure_run(
    dataset: &Dataset,
    run_id: &str,
    settings: &MeasureSettings,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<RunMeasurement, RunError> {
    let setup = &dataset.setup;
    let files = recording::open_run(dataset, run_id)?;
    let mut warnings = files.warnings.clone();
    let daq = read_daq(dataset, &files, &mut warnings)?;
    // The motor's stop, before the frames when the log is held in memory
    // (a read of it is then little next to a frame's decoding): the frames
    // past it are decoded only for their LED.
    let known_stop = (daq.file.is_held() && !settings.whole_frames)
        .then(|| stop_from_force(&daq, setup))
        .transpose()?;
    let early_stop_s = known_stop.flatten().map(|t| t - daq.edge.time_s);
    let mut streamed = stream_frames(
        dataset,
        &files,
        settings,
        early_stop_s,
        progress,
        &mut warnings,
    )?;
    let means = fill_flat_led_means(std::mem::take(&mut streamed.led_means));
    let video_edge =
        sync::video_edge(&means, setup.camera.fps, setup.camera.exposure()).map_err(|source| {
            RunError::Sync {
                path: layout::frames(&files.dir),
                source,
            }
        })?;
    let sync_offset_s = daq.edge.time_s - video_edge.time_s;
    // Frames from time zero on, every `trace_every`-th: their exposures'
    // mean forces in one more read of the log (and the motor's stop, if
    // not found before the frames).
    let fps = setup.camera.fps;
    let times: Vec<(usize, f64)> = (0..streamed.traces.len())
        .map(|k| (k, k as f64 / fps - video_edge.time_s))
        .filter(|&(k, t)| t >= 0.0 && k % settings.trace_every.max(1) == 0)
        .collect();
    let (forces, force_stop_s) = read_forces(&daq, &times, setup, known_stop)?;
    if let Some(stop_s) = force_stop_s {
        trace_late_frames(
            &files,
            &mut streamed,
            &times,
            stop_s - daq.edge.time_s,
            settings,
        );
    }
    let corrupt = judge_corrupt(&streamed.corrupt, files.frame_count, &video_edge, &files)?;
    if !corrupt.is_empty() {
        warnings.push(format!(
            "{} frame(s) cannot be decoded, flagged corrupt_frame: {:?}; frame {}: {}",
            corrupt.len(),
            &corrupt[..corrupt.len().min(10)],
            streamed.corrupt[0].0,
            streamed.corrupt[0].1
        ));
    }
    let mut all = frames_from_zero(streamed.traces, &times, forces, setup, settings);
    for f in all
        .iter_mut()
        .filter(|f| corrupt.binary_search(&f.index).is_ok())
    {
        f.flags.push(Flag::Corrupt);
        f.flags.sort();
    }
    let (stop_time_s, stop_source) =
        find_stop(force_stop_s, &daq, &all, &files, setup, &mut warnings);
    let frames: Vec<FrameMeasurement> = all
        .into_iter()
        .filter(|f| f.time_s <= stop_time_s)
        .collect();
    let min_length_mm = settings.speed_fit_min_fraction * setup.wire.extrusion_length_mm;
    let speed_fit = fit_speed(&frames, min_length_mm);
    let measured_speed_mm_s = speed_fit.map(|f| f.0);
    let mut implausible = Vec::new();
    check_views_agree(&frames, min_length_mm, &files)?;
    if let Some(u) = measured_speed_mm_s {
        let nominal = files.settings.nominal_speed_mm_s;
        if (u / nominal - 1.0).abs() > SPEED_TOLERANCE {
            implausible.push(format!(
                "the measured speed {u:.1} mm/s is more than {:.0} % off the nominal {nominal} mm/s: check run.toml and mm_per_px; left out of the friction fit",
                100.0 * SPEED_TOLERANCE
            ));
        }
    }
    warnings.extend(implausible.iter().cloned());
    let force_series = force_series(&daq, stop_time_s, setup.daq.load_n_per_count)?;
    Ok(RunMeasurement {
        run_id: run_id.to_string(),
        nominal_speed_mm_s: files.settings.nominal_speed_mm_s,
        repeat: files.settings.repeat,
        warnings,
        daq_edge: daq.edge,
        video_edge,
        sync_offset_s,
        tare_count: daq.tare,
        stop_time_s,
        stop_source,
        measured_speed_mm_s,
        speed_se_mm_s: speed_fit.map(|f| f.1),
        frames,
        frames_decoded: files.frame_count,
        frames_led_only: streamed.led_only,
        frames_cropped: streamed.cropped,
        file_hashes: streamed
            .hashes
            .into_iter()
            .chain([(layout::daq(&files.dir), daq.file.hash.clone())])
            .collect(),
        force_series,
        daq_end_s: daq.file.summary.last_s - daq.edge.time_s,
        implausible,
    })
}

/// A run's DAQ log, checked, with its LED edge and tare.
struct Daq {
    /// The log, read again by each stage after the first.
    file: recording::DaqFile,
    edge: DaqEdge,
    /// Mean load count before the switch-on (counts).
    tare: f64,
}

/// Read `daq.csv`, checking every line, find the LED's edge in it and the
/// tare before it: a read to check it and histogram the LED, one to find
/// the edge (and, for a non-integer or over-16-bit LED, one for its lit
/// level), one of the baseline.
fn read_daq(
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
/// force's drop (DAQ time, s), unless `known_stop` already holds it.
fn read_forces(
    daq: &Daq,
    times: &[(usize, f64)],
    setup: &crate::recording::format::Setup,
    known_stop: Option<Option<f64>>,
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
    let mut stop = known_stop.is_none().then(|| stop_finder(daq, setup));
    recording::DaqSamples::for_each_sample(&daq.file, &mut |s| {
        means.push(s.time_s, s.load);
        if let Some(stop) = &mut stop {
            stop.push(s.index, s.time_s, s.load);
        }
        std::ops::ControlFlow::Continue(())
    })?;
    let stop_s = match stop {
        Some(stop) => stop.finish(),
        None => known_stop.flatten(),
    };
    Ok((means.finish(daq.tare, n_per_count), stop_s))
}

/// The finder of the motor's stop in the log's forces.
fn stop_finder(daq: &Daq, setup: &crate::recording::format::Setup) -> force::StopFinder {
    let n_per_count = setup.daq.load_n_per_count;
    force::StopFinder::new(
        &daq.file.summary,
        daq.tare,
        n_per_count,
        daq.edge.time_s,
        STOP_MIN_DROP_COUNTS * n_per_count,
    )
}

/// The motor's stop from the force's drop (DAQ time, s), in a read of the
/// log of its own: the same as [`read_forces`] finds.
fn stop_from_force(
    daq: &Daq,
    setup: &crate::recording::format::Setup,
) -> Result<Option<f64>, RunError> {
    let mut stop = stop_finder(daq, setup);
    recording::DaqSamples::for_each_sample(&daq.file, &mut |s| {
        stop.push(s.index, s.time_s, s.load);
        std::ops::ControlFlow::Continue(())
    })?;
    Ok(stop.finish())
}

/// Trace the frames at `times` (frame, run time s) up to the stop
/// (`stop_s`, run time) that were decoded only for their LED, because the
/// stop placed while streaming fell short of it. A frame that cannot be
/// decoded joins the corrupt ones, as it would have when streamed.
fn trace_late_frames(
    files: &recording::RunFiles,
    streamed: &mut Streamed,
    times: &[(usize, f64)],
    stop_s: f64,
    settings: &MeasureSettings,
) {
    let (Some(last), Some((specs, bg))) = (streamed.trace_last, &streamed.background) else {
        return;
    };
    let late: Vec<usize> = times
        .iter()
        .filter(|&&(k, t)| k > last && t <= stop_s && streamed.traces[k].is_none())
        .filter(|&&(k, _)| !streamed.corrupt.iter().any(|c| c.0 == k))
        .map(|&(k, _)| k)
        .collect();
    let traced: Vec<(usize, Result<Vec<ViewTrace>, RecordingError>)> = late
        .par_iter()
        .map(|&k| {
            let traces = recording::read_frame(files, k)
                .map(|(frame, _)| trace_views(&frame, specs, bg, &settings.trace));
            (k, traces)
        })
        .collect();
    for (k, t) in traced {
        match t {
            Ok(t) => streamed.traces[k] = Some(t),
            Err(e) => streamed.corrupt.push((k, e.to_string())),
        }
    }
    streamed.corrupt.sort_by_key(|c| c.0);
}

/// Every view of a frame traced on its background.
fn trace_views(
    frame: &Frame,
    specs: &[ViewSpec],
    bg: &[vision::Background],
    settings: &vision::TraceSettings,
) -> Vec<ViewTrace> {
    specs
        .iter()
        .zip(bg)
        .map(|(spec, b)| vision::trace_view(frame, b, spec, settings))
        .collect()
}

/// The run's force (N) against run time (s) from the switch-on to the
/// stop, in one more read of the log: the samples as they are when there
/// are at most [`FORCE_SERIES_POINTS`], else the means of bins of `n /
/// 4000` samples (time and force alike; `n` from the stop time and the
/// log's mean rate, so the log is not read twice to count them): the
/// buckling rule's moving mean over 1 % of the run and its standard error
/// come out the same from the bins.
fn force_series(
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

/// What streaming a run's frames gives.
struct Streamed {
    /// Per frame, the LED ROI's mean brightness (grey levels); NaN if flat.
    led_means: Vec<f64>,
    /// Per frame, its traces (`None`: before the LED, or not traced).
    traces: Vec<Option<Vec<ViewTrace>>>,
    /// Frames that could not be read or decoded, with why.
    corrupt: Vec<(usize, String)>,
    /// The frame files decoded, with their sizes and hashes.
    hashes: Vec<(std::path::PathBuf, recording::FileHash)>,
    /// The views and their background, once the LED lit.
    background: Option<(Vec<ViewSpec>, Vec<vision::Background>)>,
    /// The last frame traced when the stop was known while streaming:
    /// those after it were decoded only down to the LED.
    trace_last: Option<usize>,
    /// How many were.
    led_only: usize,
    /// Frames decoded only down to the rows the views and the LED need.
    cropped: usize,
}

/// The streaming's state between chunks.
struct Stream<'a> {
    specs: Vec<ViewSpec>,
    settings: &'a MeasureSettings,
    background: BackgroundSum,
    /// The background, once the LED has lit.
    ready: Option<Vec<vision::Background>>,
    led_means: Vec<f64>,
    /// LED brightness of the frames before it lit (grey levels).
    dark_means: Vec<f64>,
    traces: Vec<Option<Vec<ViewTrace>>>,
    /// Frame 0's size (px), which every frame must have.
    size: Option<(u32, u32)>,
    colour_warned: bool,
    flat_frames: Vec<usize>,
    /// Frames whose file could not be read or decoded, with why.
    corrupt: Vec<(usize, String)>,
    hashes: Vec<(std::path::PathBuf, recording::FileHash)>,
    /// The motor's stop (run time, s), when known before the frames.
    stop_s: Option<f64>,
    /// The last frame to trace, once the stop is placed in the video.
    trace_last: Option<usize>,
    /// Frames decoded only down to the LED's ROI.
    led_only: usize,
    /// The rows the views and the LED need: down to the last of their ROIs.
    rows_needed: u32,
    /// Frames decoded only down to those.
    cropped: usize,
}

/// Decode every frame once, in chunks of `settings.chunk_frames`: the
/// frames before the LED lights make the background, every later frame is
/// traced.
fn stream_frames(
    dataset: &Dataset,
    files: &recording::RunFiles,
    settings: &MeasureSettings,
    stop_s: Option<f64>,
    progress: &(dyn Fn(usize) + Sync),
    warnings: &mut Vec<String>,
) -> Result<Streamed, RunError> {
    let setup = &dataset.setup;
    let specs: Vec<ViewSpec> = setup
        .camera
        .view
        .iter()
        .map(|v| ViewSpec::new(v, setup.camera.led.roi))
        .collect();
    let mut st = Stream {
        background: BackgroundSum::with_method(&specs, settings.background),
        specs,
        settings,
        ready: None,
        led_means: Vec::with_capacity(files.frame_count),
        dark_means: Vec::new(),
        traces: vec![None; files.frame_count],
        size: None,
        colour_warned: false,
        flat_frames: Vec::new(),
        corrupt: Vec::new(),
        hashes: Vec::with_capacity(files.frame_count),
        stop_s,
        trace_last: None,
        led_only: 0,
        rows_needed: setup
            .camera
            .view
            .iter()
            .map(|v| v.roi)
            .chain([setup.camera.led.roi])
            .map(|roi| roi.row + roi.height)
            .max()
            .unwrap_or(0),
        cropped: 0,
    };
    let chunk = settings.chunk_frames.max(1);
    for start in (0..files.frame_count).step_by(chunk) {
        let end = (start + chunk).min(files.frame_count);
        st.place_stop(setup);
        let decoded = decode_chunk(&st, files, setup, start..end);
        let untraced = st.sort_chunk(dataset, files, start, decoded, warnings)?;
        st.trace_after_background(files, untraced)?;
        progress(end - start);
    }
    if !st.flat_frames.is_empty() {
        warnings.push(format!(
            "{} all-white or all-black frame(s) flagged unusable: {:?}",
            st.flat_frames.len(),
            &st.flat_frames[..st.flat_frames.len().min(10)]
        ));
    }
    Ok(Streamed {
        led_means: st.led_means,
        traces: st.traces,
        corrupt: st.corrupt,
        hashes: st.hashes,
        background: st.ready.map(|bg| (st.specs, bg)),
        trace_last: st.trace_last,
        led_only: st.led_only,
        cropped: st.cropped,
    })
}

/// Per frame, in parallel: decode, judge whether it is flat and how bright
/// its LED is, and once the background is known trace it there and then
/// (one pass, no wait between decoding and tracing).
fn decode_chunk(
    st: &Stream,
    files: &recording::RunFiles,
    setup: &crate::recording::format::Setup,
    frames: std::ops::Range<usize>,
) -> Vec<Result<Decoded, RecordingError>> {
    frames
        .into_par_iter()
        .map(|k| {
            let (path, bytes, hash) = recording::read_frame_file(files, k)?;
            let led_roi = setup.camera.led.roi;
            // Past the stop, only the LED is read; before it, the rows
            // below every ROI are not (once frame 0 showed there are any).
            let past_stop = st.trace_last.is_some_and(|last| k > last);
            let rows = if past_stop {
                led_roi.row + led_roi.height
            } else {
                st.rows_needed
            };
            let crop =
                !st.settings.whole_frames && (past_stop || st.size.is_some_and(|(_, h)| rows < h));
            // Rows that are flat leave whether the frame is flat to all of
            // it, and a frame whose first rows cannot be decoded is decoded
            // whole, which says why (the same message either way).
            let top = if crop {
                recording::decode_frame_top(&bytes, &path, k, rows)
                    .ok()
                    .flatten()
                    .filter(|(top, _)| !is_flat(top))
            } else {
                None
            };
            let cropped = top.is_some();
            let (mut frame, size, note, flat) = match top {
                Some((top, height)) => {
                    let size = (top.width, height);
                    (top, size, FrameNote::Grey, false)
                }
                None => {
                    let (frame, note) = recording::decode_frame(&bytes, &path, k)?;
                    let flat = is_flat(&frame);
                    let size = (frame.width, frame.height);
                    (frame, size, note, flat)
                }
            };
            drop(bytes);
            let led = if flat {
                f64::NAN
            } else {
                led_mean(&frame, led_roi)
            };
            // A frame of the wrong size is refused later, not traced.
            let traced = match &st.ready {
                Some(bg)
                    if !flat
                        && !past_stop
                        && st.size == Some(size)
                        && k % st.settings.trace_every.max(1) == 0 =>
                {
                    Some(st.trace(&frame, bg))
                }
                _ => None,
            };
            if traced.is_some() || st.ready.is_some() {
                // Nothing needs its pixels any more (only the frames before
                // the background is known wait for it): freed here, on the
                // thread that decodes the next frame into the same memory.
                // A chunk of frames held until it was sorted had glibc
                // hand their pages back and fault them in again at every
                // chunk (three times the page faults, and 12 to 20 % of
                // the vision stage's CPU without tracing).
                frame.drop_samples();
            }
            Ok(Decoded {
                led_only: cropped && past_stop,
                cropped: cropped && !past_stop,
                size,
                frame,
                note,
                hash,
                flat,
                led,
                traced,
            })
        })
        .collect()
}

impl Stream<'_> {
    /// Once the LED has lit, place the stop known before the frames in the
    /// video, from the switch-on the frames so far give: the last frame to
    /// trace is the last one at or before the stop (and the settings'
    /// margin). The switch-on placed from all frames is a small part of a
    /// frame away; [`trace_late_frames`] traces a frame that this left out.
    fn place_stop(&mut self, setup: &crate::recording::format::Setup) {
        let Some(stop_s) = self.stop_s else {
            return;
        };
        if self.trace_last.is_some() || self.ready.is_none() {
            return;
        }
        let means = fill_flat_led_means(self.led_means.clone());
        let fps = setup.camera.fps;
        if let Ok(edge) = sync::video_edge(&means, fps, setup.camera.exposure()) {
            let margin = self.settings.stop_margin_frames as f64;
            let last = ((stop_s + edge.time_s) * fps).floor() + margin;
            self.trace_last = Some(last.max(0.0) as usize);
        }
    }

    /// Both views of a frame traced on the background.
    fn trace(&self, frame: &Frame, bg: &[vision::Background]) -> Vec<ViewTrace> {
        trace_views(frame, &self.specs, bg, &self.settings.trace)
    }

    /// Take a decoded chunk in frame order: check its size, keep its LED
    /// brightness and traces, flag flat frames. Returns the frames decoded
    /// before the background was known, still to be sorted and traced.
    fn sort_chunk(
        &mut self,
        dataset: &Dataset,
        files: &recording::RunFiles,
        start: usize,
        decoded: Vec<Result<Decoded, RecordingError>>,
        warnings: &mut Vec<String>,
    ) -> Result<Vec<(usize, Frame)>, RunError> {
        let mut frames = Vec::with_capacity(decoded.len());
        for (k, result) in (start..).zip(decoded) {
            // A frame that cannot be read or decoded says nothing either;
            // whether the run survives it is decided once the LED is placed.
            let Decoded {
                frame,
                led_only,
                cropped,
                size,
                note,
                hash,
                flat,
                led,
                traced,
            } = match result {
                Ok(d) => d,
                Err(e) => {
                    self.led_means.push(f64::NAN);
                    self.corrupt.push((k, e.to_string()));
                    continue;
                }
            };
            self.hashes.push((files.frame_path(k), hash));
            self.led_only += usize::from(led_only);
            self.cropped += usize::from(cropped);
            self.check_size(dataset, files, k, size)?;
            if note == FrameNote::Colour && !self.colour_warned {
                warnings.push(format!(
                    "frame {k} and maybe others: colour PNG, converted to grey"
                ));
                self.colour_warned = true;
            }
            // An all-white or all-black frame (a dropped or saturated
            // frame) says nothing: not about the LED, not about the
            // background, not about the wire.
            if flat {
                self.led_means.push(f64::NAN);
                self.traces[k] = Some(vec![
                    ViewTrace {
                        unusable: true,
                        ..Default::default()
                    };
                    self.specs.len()
                ]);
                self.flat_frames.push(k);
                continue;
            }
            self.led_means.push(led);
            match traced {
                Some(t) => self.traces[k] = Some(t),
                None if self.ready.is_none() => frames.push((k, frame)),
                // Not traced (decimation).
                None => {}
            }
        }
        Ok(frames)
    }

    /// Frame 0 sets the size (and the ROIs are checked against it); every
    /// later frame must have it.
    fn check_size(
        &mut self,
        dataset: &Dataset,
        files: &recording::RunFiles,
        k: usize,
        (width, height): (u32, u32),
    ) -> Result<(), RunError> {
        match self.size {
            None => {
                recording::check_rois(
                    &layout::setup(&dataset.root),
                    &dataset.setup,
                    width,
                    height,
                )?;
                self.size = Some((width, height));
            }
            Some((w, h)) if (w, h) != (width, height) => {
                return Err(RecordingError::Frame {
                    path: files.frame_path(k),
                    frame: k,
                    message: format!("{width}x{height} px, but frame 0 is {w}x{h}"),
                }
                .into())
            }
            _ => {}
        }
        Ok(())
    }

    /// Frames before the LED lights hold no wire: they are the background.
    /// In the chunk where the LED switches on, the lit frames wait for the
    /// background, then are traced in parallel.
    fn trace_after_background(
        &mut self,
        files: &recording::RunFiles,
        frames: Vec<(usize, Frame)>,
    ) -> Result<(), RunError> {
        let mut to_trace = Vec::new();
        for (k, frame) in frames {
            if self.ready.is_none() {
                let dark = crate::stats::median(&self.dark_means);
                let lit = !self.dark_means.is_empty() && self.led_means[k] > dark + LIT_STEP;
                if !lit {
                    self.dark_means.push(self.led_means[k]);
                    self.background.add(&frame, &self.specs);
                    continue;
                }
                if self.background.count() < 2 {
                    return Err(RunError::Unusable(format!(
                        "{}: the LED is lit from frame {k}: fewer than 2 frames before it to build the background from",
                        layout::frames(&files.dir).display()
                    )));
                }
                self.ready = Some(self.background.background());
            }
            if k % self.settings.trace_every.max(1) == 0 {
                to_trace.push((k, frame));
            }
        }
        if let Some(bg) = &self.ready {
            let traced: Vec<(usize, Vec<ViewTrace>)> = to_trace
                .par_iter()
                .map(|(k, frame)| (*k, self.trace(frame, bg)))
                .collect();
            for (k, t) in traced {
                self.traces[k] = Some(t);
            }
        }
        Ok(())
    }
}

/// A flat frame's LED brightness is its neighbour's (the one before; the
/// first usable one's for flat frames at the start).
fn fill_flat_led_means(mut means: Vec<f64>) -> Vec<f64> {
    let mut last = f64::NAN;
    for m in means.iter_mut() {
        if m.is_nan() {
            *m = last;
        } else {
            last = *m;
        }
    }
    if let Some(first) = means.iter().position(|m| !m.is_nan()) {
        let v = means[first];
        means[..first].iter_mut().for_each(|m| *m = v);
    }
    means
}

/// Corrupt frames beyond this fraction of a run's frames fail the run.
pub const MAX_CORRUPT_FRACTION: f64 = 0.05;

/// The corrupt frames' numbers, sorted, when the run can live with them:
/// no more than [`MAX_CORRUPT_FRACTION`] of its frames, and none of the
/// frames that place the LED's switch-on (the first lit frame and the one
/// on either side of it, whose brightness the edge is read from).
fn judge_corrupt(
    corrupt: &[(usize, String)],
    frame_count: usize,
    edge: &VideoEdge,
    files: &recording::RunFiles,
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

/// Every frame at `times` (frame index, run time s), with its force
/// averaged over its exposure (`forces`, N) and its centreline.
fn frames_from_zero(
    mut traces: Vec<Option<Vec<ViewTrace>>>,
    times: &[(usize, f64)],
    forces: Vec<Option<f64>>,
    setup: &crate::recording::format::Setup,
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

/// A run's force series keeps at most about this many points.
pub const FORCE_SERIES_POINTS: usize = 4000;

/// The smallest fall of the tared force (load-cell counts) that can be the
/// motor's stop.
const STOP_MIN_DROP_COUNTS: f64 = 10.0;

/// A stop further than this fraction from extrusion length / nominal speed
/// is warned about.
const STOP_TOLERANCE: f64 = 0.2;

/// The motor's stop (run time, s): from the force's drop, else from the
/// video, else extrusion length / nominal speed; checked against the latter.
fn find_stop(
    force_stop_s: Option<f64>,
    daq: &Daq,
    frames: &[FrameMeasurement],
    files: &recording::RunFiles,
    setup: &crate::recording::format::Setup,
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

fn frame_measurement(
    index: usize,
    time_s: f64,
    force_n: Option<f64>,
    traces: Vec<ViewTrace>,
    setup: &crate::recording::format::Setup,
    settings: &MeasureSettings,
) -> FrameMeasurement {
    let mut flags = Vec::new();
    if force_n.is_none() {
        flags.push(Flag::NoForce);
    }
    for t in &traces {
        for (on, flag) in [
            (t.overhang, Flag::Overhang),
            (t.flat, Flag::Flat),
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

/// A measured speed further than this fraction from the nominal one is
/// implausible (a wrong run.toml or scale).
const SPEED_TOLERANCE: f64 = 0.1;

/// The two views see one wire: the x of its tip in each agree to this
/// fraction (median over the frames), or a scale (mm_per_px) is wrong.
const VIEW_TIP_TOLERANCE: f64 = 0.1;

/// Fail a run whose two views disagree on how far down the tip is (the
/// median ratio of each view's tip x, over frames at least `min_length_mm`
/// long): a typo in one view's `mm_per_px` or `nozzle_px`.
fn check_views_agree(
    frames: &[FrameMeasurement],
    min_length_mm: f64,
    files: &recording::RunFiles,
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
fn fit_speed(frames: &[FrameMeasurement], min_length_mm: f64) -> Option<(f64, f64)> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_is_a_grey_span_under_two_levels_anywhere_in_the_frame() {
        let eight = |p: Vec<u8>| Frame::eight(p.len() as u32, 1, p);
        let mut pixels = vec![100u8; 5000];
        assert!(is_flat(&eight(pixels.clone())));
        pixels[4999] = 101;
        assert!(is_flat(&eight(pixels.clone())));
        // A single pixel two levels off, past the first blocks, is enough.
        pixels[4321] = 98;
        assert!(!is_flat(&eight(pixels)));
        assert!(is_flat(&eight(Vec::new())));
        // 16-bit: 257 a grey level. 1.9 levels are flat, 2.02 are not.
        let sixteen = |p: Vec<u16>| Frame {
            width: p.len() as u32,
            height: 1,
            samples: Samples::Sixteen(p),
        };
        let mut deep = vec![25_700u16; 5000];
        deep[4000] = 25_700 + 488;
        assert!(is_flat(&sixteen(deep.clone())));
        deep[4001] = 25_700 - 30;
        assert!(!is_flat(&sixteen(deep)));
    }
}
