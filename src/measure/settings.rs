//! The measurement's settings: `[measure]` of `pipeline.toml`
//! ([`MeasureSettings`]), and what tests and benchmarks vary beyond them
//! ([`Probes`]), which must not change what is measured.

use crate::vision::{BackgroundMethod, TraceSettings};

/// Settings of the measurement (`[measure]` of `pipeline.toml`).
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
    /// (the LED needs them); the others get no row.
    pub trace_every: usize,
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
        }
    }
}

/// How a run's frames are taken beyond the configuration, for tests and
/// benchmarks: `spaghetti run` uses the default. The first two change how
/// the frames are decoded, never what is measured (the tests compare the
/// results field by field).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Probes {
    /// Decode every frame whole, where the frames past the motor's stop
    /// are otherwise decoded only down to the LED's ROI, and the others
    /// down to the last row a view or the LED needs.
    pub whole_frames: bool,
    /// Frames traced past the last one at or before the stop placed while
    /// streaming: 0; negative to leave some out, which must then be traced
    /// after the stream.
    pub stop_margin_frames: i64,
    /// Trace no frame: every frame is still read, hashed and decoded as
    /// usual, the LED placed, the background made and the log read (the
    /// floor of `bench vision`).
    pub untraced: bool,
}

impl Probes {
    /// Whether frame `k` is traced under `settings`.
    pub fn traces(&self, settings: &MeasureSettings, k: usize) -> bool {
        !self.untraced && k.is_multiple_of(settings.trace_every.max(1))
    }
}
