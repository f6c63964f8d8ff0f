//! Aligning the DAQ log and the video on the sync LED.
//!
//! Run time zero is the LED's switch-on. In the DAQ log it is the edge of
//! `led_count`; in the video, the LED's ROI brightens from the frame whose
//! exposure holds the switch-on, and that frame is lit for the fraction of
//! its exposure after the switch, which places the switch-on inside it.

use std::ops::ControlFlow;

use crate::recording::{DaqLog, DaqSamples, RecordingError};

/// Why the LED cannot be found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SyncError {
    #[error("daq.csv: the LED never switches on (led_count spans only {span} counts, {sigmas:.1} of its noise sigmas before the switch, where a switch-on spans {DAQ_LED_SIGMAS} or more and {DAQ_LED_MIN_COUNTS} counts)")]
    /// The LED channel never rises.
    DaqNeverOn {
        /// Its span (counts).
        span: f64,
        /// Its span over the noise of its first samples.
        sigmas: f64,
    },
    /// The LED is on at the first sample.
    #[error("daq.csv: the LED is already on at the first sample (line 2): no baseline before the switch-on")]
    DaqOnAtStart,
    #[error(
        "daq.csv: the LED switches on {count} times (lines {lines:?}); a run has one switch-on"
    )]
    /// The LED channel rises more than once.
    DaqSwitchesAgain {
        /// How many rises.
        count: usize,
        /// At which lines of daq.csv.
        lines: Vec<usize>,
    },
    #[error(
        "frames: no frame shows the LED on: its ROI brightens by {sigmas:.1} noise sigmas at most ({span:.3} grey levels, its noise {noise:.3}), where a switch-on shows {VIDEO_LED_SIGMAS} or more"
    )]
    /// No frame shows the LED on.
    VideoNeverOn {
        /// The LED ROI's brightening at most (grey levels).
        span: f64,
        /// The ROI mean's noise from frame to frame (grey levels).
        noise: f64,
        /// `span` over `noise`.
        sigmas: f64,
    },
    /// The LED is on in frame 0.
    #[error("frames: the LED is already on in frame 0: the video must start before the switch-on")]
    VideoOnAtStart,
    #[error("frames: the LED switches on {count} times (frames {frames:?})")]
    /// The LED brightens more than once in the video.
    VideoSwitchesAgain {
        /// How many switch-ons.
        count: usize,
        /// At which frames.
        frames: Vec<usize>,
    },
}

/// Levels of a signal that starts low and switches high: the low level is
/// the median of its first `head` values (a recording starts before the
/// switch; how long before is unknown, so no percentile of the whole record
/// is safe: a long run has far less than 5 % of it dark), the high level the
/// 95th percentile (the LED stays on to the end).
fn levels(values: &[f64], head: usize) -> (f64, f64) {
    let mut first: Vec<f64> = values.iter().take(head.max(1)).copied().collect();
    let lo = crate::stats::median_by(&mut first, f64::total_cmp).unwrap_or(f64::NAN);
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let hi = sorted
        .get(((sorted.len().max(1) - 1) as f64 * 0.95).round() as usize)
        .copied()
        .unwrap_or(f64::NAN);
    (lo, hi)
}

/// Indices where `values` rises through `mid`, with hysteresis: a rise
/// counts after the signal has been below `low_band`.
fn rises(values: &[f64], mid: f64, band: f64) -> Vec<usize> {
    let mut out = Vec::new();
    let mut armed = false;
    for (i, &v) in values.iter().enumerate() {
        if v < mid - band {
            armed = true;
        } else if armed && v > mid {
            out.push(i);
            armed = false;
        }
    }
    out
}

/// The LED's switch-on in the DAQ log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DaqEdge {
    /// DAQ time of the switch-on (s): the middle of the two samples around the edge.
    pub time_s: f64,
    /// Index of the first sample above half way.
    pub sample: usize,
}

/// Find the switch-on in `led_count` sampled at `time_s` (a log in memory).
pub fn daq_edge(time_s: &[f64], led_count: &[f64]) -> Result<DaqEdge, SyncError> {
    let log = DaqLog {
        time_s: time_s.to_vec(),
        load_count: vec![0.0; time_s.len()],
        led_count: led_count.to_vec(),
    };
    let (dark, lit) = levels(led_count, DAQ_HEAD);
    let levels = Levels {
        dark,
        lit,
        noise: head_noise(led_count),
    };
    // A log in memory reads without I/O errors.
    daq_edge_in(&log, levels).unwrap_or(Err(SyncError::DaqNeverOn {
        span: f64::NAN,
        sigmas: f64::NAN,
    }))
}

/// The LED channel's levels in a DAQ log (counts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Levels {
    /// Its dark level: the median of the first [`DAQ_HEAD`] samples.
    pub dark: f64,
    /// Its lit level: the 95th percentile of every sample.
    pub lit: f64,
    /// Its noise before the switch: 1.4826 median absolute deviations of
    /// the first samples, at least half a count (the counts are whole).
    pub noise: f64,
}

/// A switch-on in the DAQ log spans at least this many of the LED
/// channel's noise sigmas...
pub const DAQ_LED_SIGMAS: f64 = 10.0;
/// ...and this many counts (a quiet channel's whole counts).
pub const DAQ_LED_MIN_COUNTS: f64 = 10.0;

/// The noise of the first [`DAQ_HEAD`] values (counts), at least half a count.
fn head_noise(values: &[f64]) -> f64 {
    let head = &values[..values.len().min(DAQ_HEAD)];
    crate::stats::robust_sigma(head).max(0.5)
}

/// Samples at the start of a log whose median is the LED's dark level.
pub const DAQ_HEAD: usize = 10;

/// The LED's levels in a DAQ log read as a stream, exactly as `levels`
/// gives them for the whole log in memory: the median of the first
/// [`DAQ_HEAD`] samples, and the 95th percentile, from a histogram of whole
/// counts (at most 65536 bins) and, unless every count is whole and has its
/// own bin, a second read for the values of the one bin that holds it.
#[derive(Debug, Clone)]
pub struct LedLevels {
    head: Vec<f64>,
    bins: Vec<u64>,
    shift: u32,
    whole: bool,
    n: usize,
}

impl LedLevels {
    /// For counts of a `bits`-bit ADC.
    pub fn new(bits: u32) -> Self {
        let shift = bits.saturating_sub(16);
        Self {
            head: Vec::with_capacity(DAQ_HEAD),
            bins: vec![0; 1usize << (bits - shift)],
            shift,
            whole: true,
            n: 0,
        }
    }

    fn bin(&self, v: f64) -> usize {
        (((v.max(0.0).floor() as u64) >> self.shift) as usize).min(self.bins.len() - 1)
    }

    /// One more LED count, in order.
    pub fn push(&mut self, v: f64) {
        if self.head.len() < DAQ_HEAD {
            self.head.push(v);
        }
        let b = self.bin(v);
        self.bins[b] += 1;
        self.whole &= v.fract() == 0.0;
        self.n += 1;
    }

    /// The dark and the lit level (counts) and the noise before the
    /// switch; `src` is read again only when the 95th percentile's bin
    /// holds more than one possible value.
    pub fn levels(&self, src: &dyn DaqSamples) -> Result<Levels, RecordingError> {
        let (lo, hi) = self.dark_and_lit(src)?;
        Ok(Levels {
            dark: lo,
            lit: hi,
            noise: head_noise(&self.head),
        })
    }

    fn dark_and_lit(&self, src: &dyn DaqSamples) -> Result<(f64, f64), RecordingError> {
        let (lo, _) = levels(&self.head, DAQ_HEAD);
        if self.n == 0 {
            return Ok((lo, f64::NAN));
        }
        let rank = ((self.n - 1) as f64 * 0.95).round() as usize;
        let (mut below, mut bin) = (0usize, 0usize);
        for (b, &count) in self.bins.iter().enumerate() {
            if below + count as usize > rank {
                bin = b;
                break;
            }
            below += count as usize;
        }
        if self.whole && self.shift == 0 {
            return Ok((lo, bin as f64));
        }
        let mut values = Vec::new();
        src.for_each_sample(&mut |s| {
            if self.bin(s.led) == bin {
                values.push(s.led);
            }
            ControlFlow::Continue(())
        })?;
        values.sort_by(f64::total_cmp);
        Ok((lo, values.get(rank - below).copied().unwrap_or(f64::NAN)))
    }
}

/// Find the switch-on in a DAQ log read as a stream, its LED's levels
/// known. The outer error is the log's reading, the inner one what is
/// wrong with its LED.
pub fn daq_edge_in(
    src: &dyn DaqSamples,
    levels: Levels,
) -> Result<Result<DaqEdge, SyncError>, RecordingError> {
    let (lo, hi) = (levels.dark, levels.lit);
    let span = hi - lo;
    let sigmas = span / levels.noise;
    let never_on = SyncError::DaqNeverOn { span, sigmas };
    // The switch against the channel's own noise, whatever the DAQ's depth.
    if span.is_nan() || span < DAQ_LED_MIN_COUNTS || sigmas < DAQ_LED_SIGMAS {
        return Ok(Err(never_on));
    }
    let mid = 0.5 * (lo + hi);
    let band = 0.25 * span;
    // Rises through `mid`, with hysteresis: a rise counts after the signal
    // has been below `mid - band`.
    let (mut armed, mut on_at_start) = (false, false);
    let mut rise_lines = Vec::new();
    let mut first: Option<DaqEdge> = None;
    let mut previous_s = f64::NAN;
    src.for_each_sample(&mut |s| {
        if s.index == 0 && s.led > mid {
            on_at_start = true;
            return ControlFlow::Break(());
        }
        if s.led < mid - band {
            armed = true;
        } else if armed && s.led > mid {
            // File lines: the header is line 1.
            rise_lines.push(s.index + 2);
            armed = false;
            // The switch happened between this sample and the one before;
            // without a model of the drive's rise the best estimate is their
            // middle.
            if first.is_none() && s.index > 0 {
                first = Some(DaqEdge {
                    time_s: 0.5 * (previous_s + s.time_s),
                    sample: s.index,
                });
            }
        }
        previous_s = s.time_s;
        ControlFlow::Continue(())
    })?;
    if on_at_start {
        return Ok(Err(SyncError::DaqOnAtStart));
    }
    if rise_lines.len() > 1 {
        return Ok(Err(SyncError::DaqSwitchesAgain {
            count: rise_lines.len(),
            lines: rise_lines,
        }));
    }
    // A signal that is low at the start and never rises through half way
    // after being clearly low (noise around one level) never switches on.
    Ok(first.ok_or(never_on))
}

/// The LED's switch-on in the video.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoEdge {
    /// Video time of the switch-on (s).
    pub time_s: f64,
    /// The first frame whose exposure saw the LED lit.
    pub first_lit_frame: usize,
    /// Fraction of that frame's exposure the LED was lit (1 when the switch
    /// fell in the dark gap before it).
    pub lit_fraction: f64,
    /// Whether the switch fell between two exposures (placed at the gap's middle).
    pub in_gap: bool,
    /// LED ROI brightness off and on (grey levels).
    pub levels: (f64, f64),
    /// How far off `time_s` may be (s, about 95 %): half the gap when the
    /// switch fell in one; inside an exposure, two of the lit fraction's
    /// standard errors (the LED's noise over its step) of the exposure.
    pub uncertainty_s: f64,
}

/// A frame counts as dark (or fully lit) when its lit fraction is within
/// this many noise sigmas of 0 (or 1): the noise is measured on the frames
/// clear of the switch, so a large, steady LED ROI resolves a switch-on a
/// fraction of a percent into an exposure, a small noisy one less.
const DARK_SIGMAS: f64 = 4.0;
/// Bounds of that threshold (lit fraction): never below what rounding the
/// ROI's mean can resolve, and never above 2 %: a noisier LED than that
/// cannot tell a frame 2 % lit from a dark one either way, and on random
/// rigs a wider threshold put more switch-ons that fell just inside an
/// exposure into the gap than it saved from noise (`bench robustness`:
/// the worst sync error beyond its limit 0.039 frame, against 0.010).
const DARK_FRACTION_RANGE: [f64; 2] = [0.002, 0.02];

/// A switch-on in the video brightens the LED's ROI by at least this many
/// of its frame-to-frame noise sigmas.
pub const VIDEO_LED_SIGMAS: f64 = 10.0;

/// The frame-to-frame noise of a series of means (same unit): 1.4826
/// median absolute successive differences over the square root of 2, which
/// the one step of a switch-on (an outlier among the differences) leaves
/// alone.
fn frame_to_frame_noise(means: &[f64]) -> f64 {
    let diffs: Vec<f64> = means.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    1.4826 * crate::stats::median(&diffs) / std::f64::consts::SQRT_2
}

/// Find the switch-on from the LED ROI's mean brightness per frame, frame
/// k's exposure being centred on k / fps and lasting `exposure_s`.
pub fn video_edge(means: &[f64], fps: f64, exposure_s: f64) -> Result<VideoEdge, SyncError> {
    let (lo, hi) = levels(means, 2);
    let span = hi - lo;
    let noise = frame_to_frame_noise(means);
    let never_on = SyncError::VideoNeverOn {
        span,
        noise,
        sigmas: span / noise,
    };
    // The LED's step against its own noise, at any depth and exposure (a
    // noiseless ROI resolves any step).
    if span.is_nan() || noise.is_nan() || span <= VIDEO_LED_SIGMAS * noise || means.len() < 2 {
        return Err(never_on);
    }
    let mid = 0.5 * (lo + hi);
    let up = rises(means, mid, 0.25 * span);
    if means[0] > mid {
        return Err(SyncError::VideoOnAtStart);
    }
    if up.len() > 1 {
        return Err(SyncError::VideoSwitchesAgain {
            count: up.len(),
            frames: up,
        });
    }
    let Some(&k) = up.first().filter(|&&k| k > 0) else {
        return Err(never_on);
    };
    // Dark and lit levels from the frames clear of the switch.
    let median = crate::stats::median;
    let dark = if k >= 2 {
        median(&means[..k - 1])
    } else {
        means[0].min(lo)
    };
    let lit = if k + 1 < means.len() {
        median(&means[k + 1..])
    } else {
        hi
    };
    let fraction = |m: f64| ((m - dark) / (lit - dark)).clamp(0.0, 1.0);
    let dark_sigma = if k >= 2 {
        crate::stats::robust_sigma(&means[..k - 1])
    } else {
        0.0
    };
    let lit_sigma = if k + 1 < means.len() {
        crate::stats::robust_sigma(&means[k + 1..])
    } else {
        0.0
    };
    let dark_fraction = (DARK_SIGMAS * dark_sigma.max(lit_sigma) / (lit - dark))
        .clamp(DARK_FRACTION_RANGE[0], DARK_FRACTION_RANGE[1]);
    let half = 0.5 * exposure_s;
    let period = 1.0 / fps;
    let centre = |j: usize| j as f64 * period;
    // The frame before the first one past half way may hold the switch-on
    // in its last part; otherwise the first frame past half way does, or
    // the switch fell in the gap before it.
    let before = fraction(means[k - 1]);
    let (frame, f, in_gap) = if before > dark_fraction {
        (k - 1, before, false)
    } else {
        let f = fraction(means[k]);
        (k, f, f > 1.0 - dark_fraction && exposure_s < period)
    };
    let time_s = if in_gap {
        0.5 * ((centre(frame) - half) + (centre(frame - 1) + half))
    } else {
        centre(frame) + half - f * exposure_s
    };
    let uncertainty_s = if in_gap {
        0.5 * (period - exposure_s)
    } else {
        2.0 * dark_sigma.max(lit_sigma) / (lit - dark) * exposure_s
    };
    Ok(VideoEdge {
        time_s,
        first_lit_frame: frame,
        lit_fraction: if in_gap { 1.0 } else { f },
        in_gap,
        levels: (dark, lit),
        uncertainty_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// LED ROI means of an ideal camera: dark 40, lit 100.
    fn ideal(on: f64, fps: f64, exposure: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let (a, b) = (
                    k as f64 / fps - exposure / 2.0,
                    k as f64 / fps + exposure / 2.0,
                );
                let lit = (b - a.max(on)).clamp(0.0, exposure) / exposure;
                40.0 + 60.0 * lit
            })
            .collect()
    }

    #[test]
    fn switch_inside_an_exposure_is_placed_exactly() {
        for on in [0.2917, 0.3001, 0.3101, 0.3330] {
            let means = ideal(on, 30.0, 0.03, 30);
            let e = video_edge(&means, 30.0, 0.03).unwrap();
            assert!((e.time_s - on).abs() < 1e-9, "{on}: {e:?}");
            assert!(!e.in_gap);
        }
    }

    #[test]
    fn switch_in_the_gap_is_placed_at_its_middle() {
        // Exposures of 20 ms at 30 fps leave 13.3 ms gaps: frame 9 ends at
        // 0.31 s, frame 10 opens at 0.32333 s.
        let means = ideal(0.315, 30.0, 0.02, 30);
        let e = video_edge(&means, 30.0, 0.02).unwrap();
        assert!(e.in_gap);
        assert_eq!(e.first_lit_frame, 10);
        assert!((e.time_s - 0.5 * (0.31 + 10.0 / 30.0 - 0.01)).abs() < 1e-12);
    }

    #[test]
    fn a_switch_just_inside_an_exposure_is_resolved_by_a_quiet_led() {
        // 1.3 % into frame 10's exposure (72 % of the period at 30 fps):
        // with the LED ROI's mean steady to 0.1 grey level over a 60-level
        // switch, that frame is measurably less than fully lit, so the
        // switch is placed inside it (it was put in the gap before it, 0.11
        // frame off, when a fixed 2 % said "fully lit"). The noise is a
        // fixed pattern of +/-0.1, 0.
        let (fps, exposure) = (30.0, 0.024);
        let open = 10.0 / fps - exposure / 2.0;
        let on = open + 0.013 * exposure;
        let noise = [0.1, -0.1, 0.0, 0.05, -0.05];
        let means: Vec<f64> = ideal(on, fps, exposure, 40)
            .iter()
            .enumerate()
            .map(|(i, m)| m + noise[i % noise.len()])
            .collect();
        let e = video_edge(&means, fps, exposure).unwrap();
        assert!(!e.in_gap, "{e:?}");
        assert!(
            (e.time_s - on).abs() * fps < 0.05,
            "{:.4} frame off",
            (e.time_s - on) * fps
        );
        // A noisy LED (+/-2 grey levels) cannot tell 98.7 % from 100 %: the
        // switch goes to the gap's middle, within half the gap.
        let noisy: Vec<f64> = ideal(on, fps, exposure, 40)
            .iter()
            .enumerate()
            .map(|(i, m)| m + 20.0 * noise[i % noise.len()])
            .collect();
        let e = video_edge(&noisy, fps, exposure).unwrap();
        let half_gap = 0.5 * (1.0 - exposure * fps);
        assert!((e.time_s - on).abs() * fps <= half_gap + 0.02, "{e:?}");
    }

    #[test]
    fn daq_edge_and_its_failures() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 1e-3).collect();
        let led: Vec<f64> = (0..100)
            .map(|i| if i < 40 { 30.0 } else { 800.0 })
            .collect();
        let e = daq_edge(&t, &led).unwrap();
        assert_eq!(e.sample, 40);
        assert!((e.time_s - 0.0395).abs() < 1e-12);
        let flat = vec![30.0; 100];
        assert!(matches!(
            daq_edge(&t, &flat),
            Err(SyncError::DaqNeverOn { .. })
        ));
        let twice: Vec<f64> = (0..100)
            .map(|i| {
                if (20..40).contains(&i) || i >= 70 {
                    800.0
                } else {
                    30.0
                }
            })
            .collect();
        let err = daq_edge(&t, &twice).unwrap_err();
        assert_eq!(
            err,
            SyncError::DaqSwitchesAgain {
                count: 2,
                lines: vec![22, 72]
            }
        );
    }

    #[test]
    fn streamed_led_levels_are_the_in_memory_ones() {
        // Against the sort of the whole log: whole counts of a 10-bit ADC
        // (one bin per count, no second read), fractional counts (a DAQ
        // that averages) and a 24-bit ADC (bins of 256 counts): the second
        // read must find the same order statistic.
        use rand::{Rng, SeedableRng};
        for (bits, whole) in [(10u32, true), (10, false), (24, true), (16, false)] {
            for seed in 0..20u64 {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                let max = ((1u64 << bits) - 1) as f64;
                let n = 50 + (rng.random::<f64>() * 2000.0) as usize;
                let on = (n as f64 * (0.05 + 0.9 * rng.random::<f64>())) as usize;
                let (dark, lit) = (0.05 * max, (0.5 + 0.4 * rng.random::<f64>()) * max);
                let led: Vec<f64> = (0..n)
                    .map(|i| {
                        let v = if i < on { dark } else { lit } + 0.01 * max * rng.random::<f64>();
                        if whole {
                            v.round()
                        } else {
                            v
                        }
                    })
                    .collect();
                let log = DaqLog {
                    time_s: (0..n).map(|i| i as f64 * 1e-3).collect(),
                    load_count: vec![0.0; n],
                    led_count: led.clone(),
                };
                let mut streamed = LedLevels::new(bits);
                for &v in &led {
                    streamed.push(v);
                }
                let got = streamed.levels(&log).unwrap();
                let want = levels(&led, DAQ_HEAD);
                assert_eq!(
                    (got.dark.to_bits(), got.lit.to_bits()),
                    (want.0.to_bits(), want.1.to_bits()),
                    "{bits} bits, whole {whole}, seed {seed}: {got:?} against {want:?}"
                );
            }
        }
    }
}
