//! The whole `spaghetti run` against decoding the same frames alone with
//! the pipeline's own decoder, on a given number of threads, in one
//! process: how near the run is to the floor its input sets.

use std::path::Path;
use std::time::Instant;

use crate::config::PipelineConfig;
use crate::pipeline::{self, Silent, StageTimes};
use crate::recording::{self, Dataset};

/// One thread count's figures.
#[derive(Debug, Clone)]
pub struct RunRow {
    /// Rayon threads.
    pub threads: usize,
    /// Frames in the campaign.
    pub frames: usize,
    /// Reading and decoding every frame, alone (s; best of the repeats).
    pub decode_s: f64,
    /// The whole run: every stage and every output written (s; best).
    pub run_s: f64,
    /// decode_s / run_s: the median over the repeats of each repeat's
    /// ratio (its two timings taken one after the other).
    pub ratio: f64,
    /// The best run's stage times (s), outputs included.
    pub stages: StageTimes,
}

/// Time decoding alone and the whole run on `threads` threads, `repeats`
/// times each, writing the run's outputs under `scratch` (emptied each time).
pub fn bench_run(
    data: &Path,
    scratch: &Path,
    threads: usize,
    repeats: usize,
) -> Result<RunRow, String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| e.to_string())?;
    let dataset = Dataset::open(data).map_err(|e| e.to_string())?;
    let runs: Vec<recording::RunFiles> = dataset
        .run_ids
        .iter()
        .map(|id| recording::open_run(&dataset, id).map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let frames = runs.iter().map(|r| r.frame_count).sum();
    let cfg = PipelineConfig {
        data: data.to_path_buf(),
        out: scratch.join("out"),
        ..PipelineConfig::default()
    };
    let (mut decode_s, mut run_s, mut ratios) = (f64::INFINITY, f64::INFINITY, Vec::new());
    let mut stages = StageTimes::default();
    for _ in 0..repeats.max(1) {
        let _ = std::fs::remove_dir_all(&cfg.out);
        let t = Instant::now();
        pool.install(|| super::vision::decode_all(&runs))?;
        let this_decode = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let times = pool.install(|| -> Result<StageTimes, String> {
            let folder = crate::outputs::OutFolder::lock(&cfg.out).map_err(|e| e.to_string())?;
            let (campaign, outputs_s) =
                pipeline::run_and_write(&cfg, &Silent, &folder).map_err(|e| e.to_string())?;
            Ok(StageTimes {
                outputs_s,
                ..campaign.times.clone()
            })
        })?;
        let this_run = t.elapsed().as_secs_f64();
        decode_s = decode_s.min(this_decode);
        if this_run < run_s {
            run_s = this_run;
            stages = times;
        }
        ratios.push(this_decode / this_run);
    }
    Ok(RunRow {
        threads,
        frames,
        decode_s,
        run_s,
        ratio: crate::stats::median(&ratios),
        stages,
    })
}
