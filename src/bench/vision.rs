//! Frames per second for decoding alone, for decoding plus the whole
//! vision stage (the run's measurement: LED, background, tracing, force),
//! and for that stage with no frame traced (its floor: what the tracer's
//! cost is added to), on a given number of threads, with the runs in
//! parallel as the pipeline measures them.

use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;

use super::table::{self, Column, Shown, Table};
use crate::measure::{self, MeasureSettings, Probes};
use crate::recording::{self, Dataset};

/// One thread count's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionRow {
    /// Rayon threads.
    pub threads: usize,
    /// Frames decoded (all runs).
    pub frames: usize,
    /// Read and decode every frame (frames/s).
    pub decode_fps: f64,
    /// The whole measurement of every run (frames/s).
    pub vision_fps: f64,
    /// The same with no frame traced (frames/s): every frame still read,
    /// hashed and decoded, its LED read, the background made and the log
    /// read, as [`untraced`] leaves them.
    pub untraced_fps: f64,
    /// The vision stage's rate over the decode-only rate: the median over
    /// the repeats of the ratio of each repeat's decoding and measuring
    /// times, taken within the repeat (the machine's load changes less
    /// within a repeat than between the best of each).
    pub ratio: f64,
    /// The untraced stage's rate over the decode-only rate, as `ratio`:
    /// the most `ratio` could be with a tracer that cost nothing.
    pub untraced_ratio: f64,
}

impl Table for VisionRow {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "threads",
            head: "threads",
            width: 7,
            shown: Shown::Plain,
            value: |r| r.threads.into(),
        },
        Column {
            csv: "frames",
            head: "frames",
            width: 7,
            shown: Shown::Plain,
            value: |r| r.frames.into(),
        },
        Column {
            csv: "decode_frames_per_s",
            head: "decode f/s",
            width: 12,
            shown: Shown::Fixed(0),
            value: |r| r.decode_fps.into(),
        },
        Column {
            csv: "vision_frames_per_s",
            head: "vision f/s",
            width: 12,
            shown: Shown::Fixed(0),
            value: |r| r.vision_fps.into(),
        },
        Column {
            csv: "ratio",
            head: "ratio",
            width: 7,
            shown: Shown::Fixed(2),
            value: |r| r.ratio.into(),
        },
        Column {
            csv: "untraced_frames_per_s",
            head: "untraced f/s",
            width: 14,
            shown: Shown::Fixed(0),
            value: |r| r.untraced_fps.into(),
        },
        Column {
            csv: "untraced_ratio",
            head: "untraced ratio",
            width: 15,
            shown: Shown::Fixed(2),
            value: |r| r.untraced_ratio.into(),
        },
    ];
}

/// `spaghetti bench vision`: the table on 1 and 2 threads, and
/// `out/bench_vision.csv`.
pub fn command(data: &Path, out: &Path) -> anyhow::Result<()> {
    let dataset = Dataset::open(data)?;
    println!("{}", table::header::<VisionRow>());
    let mut rows = Vec::new();
    for threads in [1, 2] {
        let r = bench_vision(&dataset, threads, 5).map_err(anyhow::Error::msg)?;
        println!("{}", table::line(&r));
        rows.push(r);
    }
    let path = out.join("bench_vision.csv");
    table::write_csv(&path, &rows)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Read and decode every frame of `runs` with the pipeline's decoder, the
/// runs in parallel as the pipeline measures them, and each run's frames
/// in parallel within it: the floor a run's cost is held against.
/// A video's pictures come from one ffmpeg process, in order.
pub fn decode_all(runs: &[recording::RunFiles]) -> Result<(), String> {
    runs.par_iter()
        .try_for_each(|r| match &r.source {
            recording::source::FrameSource::Video(v) => {
                let mut pictures = v.stream()?;
                (0..r.frame_count).try_for_each(|_| pictures.next_frame().map(|_| ()))
            }
            _ => (0..r.frame_count)
                .into_par_iter()
                .try_for_each(|k| recording::read_frame(r, k).map(|_| ())),
        })
        .map_err(|e| e.to_string())
}

/// The vision stage with no frame traced: every frame is still read,
/// hashed and decoded (the frames past the stop down to the LED, as
/// usual), the LED placed, the background made and the log read.
pub fn untraced() -> Probes {
    Probes {
        untraced: true,
        ..Probes::default()
    }
}

/// Every run measured, the frames taken as `probes` say.
fn measure_all(dataset: &Dataset, probes: &Probes) -> Result<(), String> {
    let settings = MeasureSettings::default();
    dataset
        .run_ids
        .par_iter()
        .try_for_each(|id| {
            measure::measure_run_with(dataset, id, &settings, probes, &|_| {}).map(|_| ())
        })
        .map_err(|e| e.to_string())
}

/// Measure on `threads` threads; the best of `repeats` timings of each,
/// and the median of the repeats' ratios.
pub fn bench_vision(
    dataset: &Dataset,
    threads: usize,
    repeats: usize,
) -> Result<VisionRow, String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| e.to_string())?;
    let runs: Vec<recording::RunFiles> = dataset
        .run_ids
        .iter()
        .map(|id| recording::open_run(dataset, id).map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let frames: usize = runs.iter().map(|r| r.frame_count).sum();
    let untraced = untraced();
    let time = |work: &(dyn Fn() -> Result<(), String> + Sync)| -> Result<f64, String> {
        let t = Instant::now();
        pool.install(work)?;
        Ok(t.elapsed().as_secs_f64())
    };
    let (mut decode, mut vision, mut floor) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let (mut ratios, mut floor_ratios) = (Vec::new(), Vec::new());
    for repeat in 0..repeats.max(1) {
        let this_decode = time(&|| decode_all(&runs))?;
        // The two measurements in turn second and third after the decoding
        // (the machine's load drifts within a repeat too).
        let vision_first = repeat % 2 == 0;
        let (first, second) = if vision_first {
            (Probes::default(), untraced)
        } else {
            (untraced, Probes::default())
        };
        let a = time(&|| measure_all(dataset, &first))?;
        let b = time(&|| measure_all(dataset, &second))?;
        let (this_vision, this_floor) = if vision_first { (a, b) } else { (b, a) };
        decode = decode.min(this_decode);
        vision = vision.min(this_vision);
        floor = floor.min(this_floor);
        ratios.push(this_decode / this_vision);
        floor_ratios.push(this_decode / this_floor);
    }
    Ok(VisionRow {
        threads,
        frames,
        decode_fps: frames as f64 / decode,
        vision_fps: frames as f64 / vision,
        untraced_fps: frames as f64 / floor,
        ratio: crate::stats::median(&ratios),
        untraced_ratio: crate::stats::median(&floor_ratios),
    })
}
