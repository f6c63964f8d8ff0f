//! Frames per second for decoding alone, and for decoding plus the whole
//! vision stage (the run's measurement: LED, background, tracing, force),
//! on a given number of threads.

use std::time::Instant;

use rayon::prelude::*;

use crate::measure::{self, MeasureSettings};
use crate::recording::{self, Dataset};

/// One thread count's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionRow {
    pub threads: usize,
    pub frames: usize,
    /// Read and decode every frame (frames/s).
    pub decode_fps: f64,
    /// The whole measurement of every run (frames/s).
    pub vision_fps: f64,
}

impl VisionRow {
    /// The vision stage's rate over the decode-only rate.
    pub fn ratio(&self) -> f64 {
        self.vision_fps / self.decode_fps
    }
}

/// Measure on `threads` threads; the best of `repeats` timings of each.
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
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        pool.install(|| {
            runs.iter().try_for_each(|r| {
                (0..r.frame_count)
                    .into_par_iter()
                    .try_for_each(|k| recording::read_frame(&r.dir, k).map(|_| ()))
            })
        })
        .map_err(|e| e.to_string())?;
        decode = decode.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        pool.install(|| {
            runs.iter().try_for_each(|r| {
                measure::measure_run(dataset, &r.id, &MeasureSettings::default(), &|_| {})
                    .map(|_| ())
            })
        })
        .map_err(|e| e.to_string())?;
        vision = vision.min(t.elapsed().as_secs_f64());
    }
    Ok(VisionRow {
        threads,
        frames,
        decode_fps: frames as f64 / decode,
        vision_fps: frames as f64 / vision,
    })
}
