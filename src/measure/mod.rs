//! One run, from its files to typed time series: for every frame from time
//! zero until the motor stops, its time on the common clock, the load-cell
//! force, each view's centreline in mm, and the extruded length.
//!
//! The frames are streamed in chunks (decoded in parallel, each decoded
//! once): the frames before the LED lights build the background; from the
//! first lit frame on, every frame is traced. Memory holds one chunk.

mod checks;
mod flags;
mod frame;
mod led;
mod log;
mod plan;
mod resync;
mod settings;
mod stop;
mod stream;

pub use checks::MAX_CORRUPT_FRACTION;
pub use flags::{flag_text, Flag};
pub use log::FORCE_SERIES_POINTS;
pub use settings::{MeasureSettings, Probes};

use crate::physics::buckling::ForcePoint;
use crate::recording::force_fit::Hum;
use crate::recording::format::layout;
use crate::recording::sync::{self, DaqEdge, SyncError, VideoEdge};
use crate::recording::{self, Dataset, RecordingError};
use crate::vision::ViewTrace;
use plan::{DecodePlan, StopBeforeFrames};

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
    /// How far off `sync_offset_s` may be (s, about 95 %): the video
    /// edge's uncertainty and half a DAQ sample.
    pub sync_uncertainty_s: f64,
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
    /// The force the estimator gives ([`crate::recording::force_fit`]),
    /// from time zero to the stop: at every frame period, and finely about
    /// its largest; the buckling rule reads it.
    pub force_curve: Vec<ForcePoint>,
    /// The load cell's noise (N per sample), mains hum removed.
    pub force_noise_n: f64,
    /// The mains hum removed from the load channel, if any was found.
    pub hum: Option<Hum>,
    /// Run time of the DAQ log's last sample (s): a log that ends before
    /// the stop cannot say whether the run buckled.
    pub daq_end_s: f64,
    /// What a plausibility check caught (also in `warnings`): such a run
    /// is kept out of the friction fit.
    pub implausible: Vec<String>,
}

/// Measure one run: its DAQ log and LED edge, its frames streamed and
/// traced, the switch-on in the video, each frame's force and centreline
/// from time zero, the motor's stop and the speed.
pub fn measure_run(
    dataset: &Dataset,
    run_id: &str,
    settings: &MeasureSettings,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<RunMeasurement, RunError> {
    measure_run_with(dataset, run_id, settings, &Probes::default(), progress)
}

/// Flag the frames numbered in `corrupt` (sorted) and say so in
/// `warnings`, with the first one's cause (`why`: each frame's).
fn flag_corrupt(
    frames: &mut [FrameMeasurement],
    corrupt: &[usize],
    why: &[(usize, String)],
    warnings: &mut Vec<String>,
) {
    if let Some((first, why)) = why.first() {
        warnings.push(format!(
            "{} frame(s) cannot be decoded, flagged corrupt_frame: {:?}; frame {first}: {why}",
            corrupt.len(),
            &corrupt[..corrupt.len().min(10)],
        ));
    }
    for f in frames
        .iter_mut()
        .filter(|f| corrupt.binary_search(&f.index).is_ok())
    {
        f.flags.push(Flag::Corrupt);
        f.flags.sort();
    }
}

/// [`measure_run`], the frames taken as `probes` say (tests, benchmarks).
pub fn measure_run_with(
    dataset: &Dataset,
    run_id: &str,
    settings: &MeasureSettings,
    probes: &Probes,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<RunMeasurement, RunError> {
    let setup = &dataset.setup;
    let files = recording::open_run(dataset, run_id)?;
    let mut warnings = files.warnings.clone();
    let daq = log::read_daq(dataset, &files, &mut warnings)?;
    let known_stop = if daq.file.is_held() && !probes.whole_frames {
        log::stop_from_force(&daq, setup)?
    } else {
        StopBeforeFrames::NotLooked
    };
    let plan = DecodePlan::new(setup, known_stop, daq.edge.time_s, probes);
    let mut streamed = stream::stream_frames(
        dataset,
        &files,
        (settings, probes),
        plan,
        progress,
        &mut warnings,
    )?;
    let means = stream::fill_blank_led_means(std::mem::take(&mut streamed.led_means));
    let video_edge =
        sync::video_edge(&means, setup.camera.fps, setup.camera.exposure()).map_err(|source| {
            RunError::Sync {
                path: files.frames_location(),
                source,
            }
        })?;
    if video_edge.first_lit_frame < 2 {
        return Err(RunError::Unusable(format!(
            "{}: the LED is lit from frame {}: fewer than 2 frames before it to build the background from",
            files.frames_location().display(),
            video_edge.first_lit_frame
        )));
    }
    // Frames from time zero on, those traced: their exposures' mean forces
    // in one more read of the log (and the motor's stop, if not looked for
    // before the frames).
    let fps = setup.camera.fps;
    let times: Vec<(usize, f64)> = (0..streamed.traces.len())
        .map(|k| (k, k as f64 / fps - video_edge.time_s))
        .filter(|&(k, t)| t >= 0.0 && probes.traces(settings, k))
        .collect();
    let forces = log::read_forces(&daq, &times, setup, known_stop)?;
    let force_stop_s = forces.stop_s;
    if let Some(stop_s) = force_stop_s {
        let stop_s = stop_s - daq.edge.time_s;
        stream::trace_late_frames(&files, &mut streamed, &times, stop_s, settings);
    }
    let corrupt = checks::judge_corrupt(&streamed.corrupt, files.frame_count, &video_edge, &files)?;
    let mut all =
        frame::frames_from_zero(streamed.traces, &times, forces.at_frames, setup, settings);
    flag_corrupt(&mut all, &corrupt, &streamed.corrupt, &mut warnings);
    let mut video_edge = video_edge;
    if video_edge.in_gap {
        resync::place_in_gap(&mut video_edge, &mut all, &forces.fit, setup);
    }
    let (stop_time_s, stop_source) =
        stop::find_stop(force_stop_s, &daq, &all, &files, setup, &mut warnings);
    let frames: Vec<FrameMeasurement> = all
        .into_iter()
        .filter(|f| f.time_s <= stop_time_s)
        .collect();
    let min_length_mm = settings.speed_fit_min_fraction * setup.wire.extrusion_length_mm;
    let speed_fit = checks::fit_speed(&frames, min_length_mm);
    checks::check_views_agree(&frames, min_length_mm, &files)?;
    let implausible: Vec<String> = speed_fit
        .and_then(|(u, _)| checks::implausible_speed(u, files.settings.nominal_speed_mm_s))
        .into_iter()
        .collect();
    warnings.extend(implausible.iter().cloned());
    let force_series = log::force_series(&daq, stop_time_s, setup.daq.load_n_per_count)?;
    let force_curve = log::force_curve(&forces.fit, stop_time_s, 1.0 / fps);
    Ok(RunMeasurement {
        run_id: run_id.to_string(),
        nominal_speed_mm_s: files.settings.nominal_speed_mm_s,
        repeat: files.settings.repeat,
        warnings,
        daq_edge: daq.edge,
        sync_offset_s: daq.edge.time_s - video_edge.time_s,
        sync_uncertainty_s: video_edge.uncertainty_s + 0.5 / daq.file.summary.rate_hz(),
        video_edge,
        tare_count: daq.tare,
        stop_time_s,
        stop_source,
        measured_speed_mm_s: speed_fit.map(|f| f.0),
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
        force_curve,
        force_noise_n: forces.fit.noise_n(),
        hum: forces.fit.hum(),
        daq_end_s: daq.file.summary.last_s - daq.edge.time_s,
        implausible,
    })
}
