//! The frames streamed in chunks, each decoded once (in parallel, no
//! further than the [`DecodePlan`] says): the frames before the LED lights
//! build the background; from the first lit frame on, every frame is
//! traced as soon as it is decoded. Memory holds one chunk.

use rayon::prelude::*;

use crate::recording::format::{layout, Roi, Setup};
use crate::recording::source::FrameSource;
use crate::recording::{self, Dataset, Frame, FrameNote, RecordingError, RunFiles};
use crate::vision::{self, BackgroundSum, ViewSpec, ViewTrace};

use super::led::{led_mean, led_pixels, DarkLed};
use super::plan::{DecodePlan, Extent};
use super::{MeasureSettings, Probes, RunError};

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
    /// Its file's size and hash (frames in files; a stack or a video is
    /// hashed whole).
    hash: Option<recording::FileHash>,
    /// All white or all black.
    blank: bool,
    /// Mean brightness of the LED's ROI (grey levels); NaN if blank.
    led: f64,
    /// Its traces, if the background was known when it was decoded.
    traced: Option<Vec<ViewTrace>>,
}

/// Trace the frames at `times` (frame, run time s) up to the stop
/// (`stop_s`, run time) that were decoded only for their LED, because the
/// stop placed while streaming fell short of it. A frame that cannot be
/// decoded joins the corrupt ones, as it would have when streamed.
pub(super) fn trace_late_frames(
    files: &RunFiles,
    streamed: &mut Streamed,
    times: &[(usize, f64)],
    stop_s: f64,
    settings: &MeasureSettings,
) {
    let (Some(last), Some((specs, bg))) = (streamed.last_traced, &streamed.background) else {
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

/// What streaming a run's frames gives.
pub(super) struct Streamed {
    /// Per frame, the LED ROI's mean brightness (grey levels); NaN if blank.
    pub led_means: Vec<f64>,
    /// Per frame, its traces (`None`: before the LED, or not traced).
    pub traces: Vec<Option<Vec<ViewTrace>>>,
    /// Frames that could not be read or decoded, with why.
    pub corrupt: Vec<(usize, String)>,
    /// The frame files decoded, with their sizes and hashes.
    pub hashes: Vec<(std::path::PathBuf, recording::FileHash)>,
    /// The views and their background, once the LED lit.
    pub background: Option<(Vec<ViewSpec>, Vec<vision::Background>)>,
    /// The last frame traced when the stop was known while streaming:
    /// those after it were decoded only down to the LED.
    pub last_traced: Option<usize>,
    /// How many were.
    pub led_only: usize,
    /// Frames decoded only down to the rows the views and the LED need.
    pub cropped: usize,
}

/// The streaming's state between chunks.
struct Stream<'a> {
    specs: Vec<ViewSpec>,
    /// Where the LED shows.
    led_roi: Roi,
    settings: &'a MeasureSettings,
    probes: &'a Probes,
    /// Which rows of which frames are decoded.
    plan: DecodePlan,
    background: BackgroundSum,
    /// The background, once the LED has lit.
    ready: Option<Vec<vision::Background>>,
    led_means: Vec<f64>,
    /// The LED in the frames before it lit.
    dark: DarkLed,
    traces: Vec<Option<Vec<ViewTrace>>>,
    /// Frame 0's size (px), which every frame must have.
    size: Option<(u32, u32)>,
    colour_warned: bool,
    blank_frames: Vec<usize>,
    /// Frames whose file could not be read or decoded, with why.
    corrupt: Vec<(usize, String)>,
    hashes: Vec<(std::path::PathBuf, recording::FileHash)>,
    /// Frames decoded only down to the LED's ROI.
    led_only: usize,
    /// Frames decoded only down to the rows the views and the LED need.
    cropped: usize,
}

/// Decode every frame once, in chunks of `settings.chunk_frames`, as far
/// as `plan` says: the frames before the LED lights make the background,
/// every later frame is traced.
pub(super) fn stream_frames(
    dataset: &Dataset,
    files: &RunFiles,
    (settings, probes): (&MeasureSettings, &Probes),
    plan: DecodePlan,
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
        led_roi: setup.camera.led.roi,
        background: BackgroundSum::with_method(&specs, settings.background),
        specs,
        settings,
        probes,
        plan,
        ready: None,
        led_means: Vec::with_capacity(files.frame_count),
        dark: DarkLed::default(),
        traces: vec![None; files.frame_count],
        size: None,
        colour_warned: false,
        blank_frames: Vec::new(),
        corrupt: Vec::new(),
        hashes: Vec::with_capacity(files.frame_count),
        led_only: 0,
        cropped: 0,
    };
    let mut pictures = match &files.source {
        FrameSource::Video(v) => Some(v.stream()?),
        _ => None,
    };
    let chunk = settings.chunk_frames.max(1);
    // A stack or a video is hashed whole beside the streaming, its file
    // read once more by the hash alone.
    let container = match &files.source {
        FrameSource::Files { .. } => None,
        FrameSource::Stack(_) | FrameSource::Video(_) => Some(files.frame_path(0)),
    };
    let hash = std::thread::scope(|scope| -> Result<_, RunError> {
        let hashing = container
            .as_ref()
            .map(|path| scope.spawn(move || recording::provenance::hash_file(path)));
        for start in (0..files.frame_count).step_by(chunk) {
            let end = (start + chunk).min(files.frame_count);
            if st.ready.is_some() {
                st.plan
                    .place_stop(&fill_blank_led_means(st.led_means.clone()), setup);
            }
            let decoded = decode_chunk(&st, files, setup, start..end, pictures.as_mut());
            let untraced = st.sort_chunk(dataset, files, start, decoded, warnings)?;
            st.trace_after_background(files, untraced)?;
            progress(end - start);
        }
        Ok(hashing.and_then(|h| h.join().ok()))
    })?;
    warnings.extend(pictures.and_then(recording::video::VideoStream::finish));
    if let (Some(path), Some(Ok((bytes, blake3)))) = (container, hash) {
        st.hashes
            .push((path, recording::FileHash { bytes, blake3 }));
    }
    if !st.blank_frames.is_empty() {
        warnings.push(format!(
            "{} all-white or all-black frame(s) flagged unusable: {:?}",
            st.blank_frames.len(),
            &st.blank_frames[..st.blank_frames.len().min(10)]
        ));
    }
    Ok(Streamed {
        led_means: st.led_means,
        traces: st.traces,
        corrupt: st.corrupt,
        hashes: st.hashes,
        background: st.ready.map(|bg| (st.specs, bg)),
        last_traced: st.plan.last_traced(),
        led_only: st.led_only,
        cropped: st.cropped,
    })
}

/// A frame decoded whole: its size, note, blankness, not cropped, its hash.
type Whole = (
    Frame,
    (u32, u32),
    FrameNote,
    bool,
    bool,
    Option<recording::FileHash>,
);

fn whole(frame: Frame, note: FrameNote, hash: Option<recording::FileHash>) -> Whole {
    let blank = frame.is_blank();
    let size = (frame.width, frame.height);
    (frame, size, note, blank, false, hash)
}

/// Frame `k`'s file read and decoded as far as the plan says.
fn decode_file(st: &Stream, files: &RunFiles, k: usize) -> Result<Whole, RecordingError> {
    let (path, bytes, hash) = recording::read_frame_file(files, k)?;
    // Rows that are blank leave whether the frame is blank to all of
    // it, and a frame whose first rows cannot be decoded is decoded
    // whole, which says why (the same message either way).
    let top = match st.plan.extent(k, st.size.map(|(_, h)| h)) {
        Extent::Rows(rows) => recording::decode_frame_top(&bytes, &path, k, rows)
            .ok()
            .flatten()
            .filter(|(top, _)| !top.is_blank()),
        Extent::Whole => None,
    };
    Ok(match top {
        Some((top, height)) => {
            let size = (top.width, height);
            (top, size, FrameNote::Grey, false, true, Some(hash))
        }
        None => {
            let (frame, note) = recording::decode_frame(&bytes, &path, k)?;
            whole(frame, note, Some(hash))
        }
    })
}

/// Per frame, in parallel: decode, judge whether it is blank and how bright
/// its LED is, and once the background is known trace it there and then
/// (one pass, no wait between decoding and tracing).
fn decode_chunk(
    st: &Stream,
    files: &RunFiles,
    setup: &Setup,
    frames: std::ops::Range<usize>,
    pictures: Option<&mut recording::video::VideoStream>,
) -> Vec<Result<Decoded, RecordingError>> {
    // A video's pictures come in order from its pipe; files and a stack's
    // pages are read where they are decoded, in parallel.
    let streamed: Vec<Option<Result<Frame, RecordingError>>> = match pictures {
        Some(p) => frames.clone().map(|_| Some(p.next_frame())).collect(),
        None => frames.clone().map(|_| None).collect(),
    };
    frames
        .into_par_iter()
        .zip(streamed)
        .map(|(k, streamed)| {
            let led_roi = setup.camera.led.roi;
            // A stack's page or a video's picture comes whole: traced
            // past the stop too, where a file's first rows alone would be
            // read (a late trace would read a video's picture again, all
            // the pictures before it decoded once more).
            let past_stop =
                st.plan.past_stop(k) && matches!(files.source, FrameSource::Files { .. });
            let (mut frame, size, note, blank, cropped, hash) = match (&files.source, streamed) {
                (_, Some(picture)) => whole(picture?, FrameNote::Grey, None),
                (FrameSource::Stack(stack), None) => {
                    let (frame, note) = stack.read_page(k)?;
                    whole(frame, note, None)
                }
                (_, None) => decode_file(st, files, k)?,
            };
            let led = if blank {
                f64::NAN
            } else {
                led_mean(&frame, led_roi)
            };
            // A frame of the wrong size is refused later, not traced.
            let traced = match &st.ready {
                Some(bg)
                    if !blank
                        && !past_stop
                        && st.size == Some(size)
                        && st.probes.traces(st.settings, k) =>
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
                // chunk (docs/benchmarks.md, session 12).
                frame.drop_samples();
            }
            Ok(Decoded {
                led_only: cropped && past_stop,
                cropped: cropped && !past_stop,
                size,
                frame,
                note,
                hash,
                blank,
                led,
                traced,
            })
        })
        .collect()
}

impl Stream<'_> {
    /// Both views of a frame traced on the background.
    fn trace(&self, frame: &Frame, bg: &[vision::Background]) -> Vec<ViewTrace> {
        trace_views(frame, &self.specs, bg, &self.settings.trace)
    }

    /// Take a decoded chunk in frame order: check its size, keep its LED
    /// brightness and traces, flag blank frames. Returns the frames decoded
    /// before the background was known, still to be sorted and traced.
    fn sort_chunk(
        &mut self,
        dataset: &Dataset,
        files: &RunFiles,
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
                blank,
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
            if let Some(hash) = hash {
                self.hashes.push((files.frame_path(k), hash));
            }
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
            if blank {
                self.led_means.push(f64::NAN);
                self.traces[k] = Some(vec![
                    ViewTrace {
                        unusable: true,
                        ..Default::default()
                    };
                    self.specs.len()
                ]);
                self.blank_frames.push(k);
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
        files: &RunFiles,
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
        files: &RunFiles,
        frames: Vec<(usize, Frame)>,
    ) -> Result<(), RunError> {
        let mut to_trace = Vec::new();
        for (k, frame) in frames {
            if self.ready.is_none() {
                if !self.dark.is_lit(self.led_means[k]) {
                    let pixels = led_pixels(&frame, self.led_roi);
                    self.dark.add(self.led_means[k], pixels);
                    self.background.add(&frame, &self.specs);
                    continue;
                }
                if self.background.count() < 2 {
                    return Err(RunError::Unusable(format!(
                        "{}: the LED is lit from frame {k}: fewer than 2 frames before it to build the background from",
                        files.frames_location().display()
                    )));
                }
                self.ready = Some(self.background.background());
            }
            if self.probes.traces(self.settings, k) {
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

/// A blank frame's LED brightness is its neighbour's (the one before; the
/// first usable one's for blank frames at the start).
pub(super) fn fill_blank_led_means(mut means: Vec<f64>) -> Vec<f64> {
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
