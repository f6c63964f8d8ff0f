//! Frames per second for decoding alone, and for decoding plus the whole
//! vision stage (the run's measurement: LED, background, tracing, force),
//! on a given number of threads, with the runs in parallel as the pipeline
//! measures them.

use std::time::Instant;

use rayon::prelude::*;

use crate::measure::{self, MeasureSettings};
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
    /// The vision stage's rate over the decode-only rate: the median over
    /// the repeats of the ratio of each repeat's two timings, taken one
    /// after the other (the machine's load changes less within a pair
    /// than between the best of each).
    pub ratio: f64,
}

impl VisionRow {
    /// The vision stage's rate over the decode-only rate.
    pub fn ratio(&self) -> f64 {
        self.ratio
    }
}

/// Read and decode every frame of `runs` with the pipeline's decoder, the
/// runs in parallel as the pipeline measures them, and each run's frames
/// in parallel within it: the floor a run's cost is held against.
pub fn decode_all(runs: &[recording::RunFiles]) -> Result<(), String> {
    runs.par_iter()
        .try_for_each(|r| {
            (0..r.frame_count)
                .into_par_iter()
                .try_for_each(|k| recording::read_frame(r, k).map(|_| ()))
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
    let (mut decode, mut vision) = (f64::INFINITY, f64::INFINITY);
    let mut ratios = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        pool.install(|| decode_all(&runs))?;
        let this_decode = t.elapsed().as_secs_f64();
        decode = decode.min(this_decode);
        let t = Instant::now();
        pool.install(|| {
            runs.par_iter().try_for_each(|r| {
                measure::measure_run(dataset, &r.id, &MeasureSettings::default(), &|_| {})
                    .map(|_| ())
            })
        })
        .map_err(|e| e.to_string())?;
        let this_vision = t.elapsed().as_secs_f64();
        vision = vision.min(this_vision);
        ratios.push(this_decode / this_vision);
    }
    Ok(VisionRow {
        threads,
        frames,
        decode_fps: frames as f64 / decode,
        vision_fps: frames as f64 / vision,
        ratio: crate::stats::median(&ratios),
    })
}
