//! Which rows of which frames are decoded: no frame further than it is
//! used. The frames past the motor's stop are decoded only down to the
//! LED's ROI (their brightness still places the switch-on), and the others
//! down to the last row a view or the LED needs, once frame 0 has told the
//! frames' height. The stop is known before the frames when `daq.csv` is
//! held in memory (a read of it is then little next to a frame's
//! decoding): [`StopBeforeFrames`]. It is placed in the video as soon as the
//! LED has lit, from the switch-on the frames so far give; the switch-on
//! placed from all frames afterwards is a small part of a frame away, and a
//! frame this left out is traced after the stream.

use crate::recording::format::Setup;
use crate::recording::sync;

use super::Probes;

/// The motor's stop as known before the frames are read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopBeforeFrames {
    /// Not looked for: the log is read as a stream (a long log), or every
    /// frame is decoded whole.
    NotLooked,
    /// Looked for in the force, which shows no drop.
    NotFound,
    /// Where the force drops: DAQ time (s).
    At(f64),
}

impl StopBeforeFrames {
    /// The stop's DAQ time (s), when found.
    pub fn daq_time_s(self) -> Option<f64> {
        match self {
            StopBeforeFrames::At(t) => Some(t),
            _ => None,
        }
    }
}

/// How much of a frame to decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extent {
    /// All of it.
    Whole,
    /// Its first rows, this many (what they hold is all the frame is used
    /// for); decoded whole when they cannot be, or are blank.
    Rows(u32),
}

/// The plan of a run's decoding.
#[derive(Debug, Clone)]
pub struct DecodePlan {
    /// Every frame whole ([`Probes::whole_frames`]).
    whole: bool,
    /// The rows the views and the LED need: down to the last of their ROIs.
    rows_needed: u32,
    /// The rows the LED needs: down to its ROI's last.
    led_rows: u32,
    /// The motor's stop (run time, s), when known before the frames.
    stop_s: Option<f64>,
    /// Frames traced past the last at or before the stop (0; see [`Probes`]).
    margin: i64,
    /// The last frame to trace, once the stop is placed in the video.
    last_traced: Option<usize>,
}

impl DecodePlan {
    /// The plan for frames of `setup`'s ROIs, the stop known before the
    /// frames (DAQ time) and the LED's switch-on in the log at
    /// `daq_edge_s` (DAQ time, s).
    pub fn new(setup: &Setup, stop: StopBeforeFrames, daq_edge_s: f64, probes: &Probes) -> Self {
        let bottom = |roi: crate::recording::format::Roi| roi.row + roi.height;
        let led = setup.camera.led.roi;
        Self {
            whole: probes.whole_frames,
            rows_needed: setup
                .camera
                .view
                .iter()
                .map(|v| bottom(v.roi))
                .chain([bottom(led)])
                .max()
                .unwrap_or(0),
            led_rows: bottom(led),
            stop_s: stop.daq_time_s().map(|t| t - daq_edge_s),
            margin: probes.stop_margin_frames,
            last_traced: None,
        }
    }

    /// Once the LED has lit, place the stop known before the frames in the
    /// video, from the LED's brightness per frame so far (`led_means`,
    /// blank frames filled): the last frame to trace is the last one at or
    /// before the stop (and the probes' margin). Nothing once placed, or
    /// without a stop or a switch-on.
    pub fn place_stop(&mut self, led_means: &[f64], setup: &Setup) {
        let Some(stop_s) = self.stop_s else {
            return;
        };
        if self.last_traced.is_some() {
            return;
        }
        let fps = setup.camera.fps;
        if let Ok(edge) = sync::video_edge(led_means, fps, setup.camera.exposure()) {
            let last = ((stop_s + edge.time_s) * fps).floor() + self.margin as f64;
            self.last_traced = Some(last.max(0.0) as usize);
        }
    }

    /// The last frame traced while streaming, once the stop is placed.
    pub fn last_traced(&self) -> Option<usize> {
        self.last_traced
    }

    /// Whether frame `k` is past the stop placed in the video: decoded for
    /// its LED alone, not traced while streaming.
    pub fn past_stop(&self, k: usize) -> bool {
        self.last_traced.is_some_and(|last| k > last)
    }

    /// How much of frame `k` to decode, the frames `height` (px) tall
    /// when frame 0 has said.
    pub fn extent(&self, k: usize, height: Option<u32>) -> Extent {
        if self.whole {
            return Extent::Whole;
        }
        if self.past_stop(k) {
            return Extent::Rows(self.led_rows);
        }
        match height {
            Some(h) if self.rows_needed < h => Extent::Rows(self.rows_needed),
            _ => Extent::Whole,
        }
    }
}
