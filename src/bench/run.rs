//! The whole `spaghetti run` against decoding the same frames alone with
//! the pipeline's own decoder, on a given number of threads, in one
//! process: how near the run is to the floor its input sets.

use std::path::Path;
use std::time::Instant;

use super::table::{self, Column, Shown, Table};
use crate::config::PipelineConfig;
use crate::outputs::Output;
use crate::pipeline::{self, StageTimes};
use crate::progress::Silent;
use crate::recording::{self, Dataset};

/// One thread count's figures.
#[derive(Debug, Clone)]
pub struct RunRow {
    /// How the frames are held: `png` files, or an `ffv1` video.
    pub frames_as: String,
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

impl Table for RunRow {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "frames_as",
            head: "frames",
            width: -6,
            shown: Shown::Plain,
            value: |r| r.frames_as.clone().into(),
        },
        Column {
            csv: "threads",
            head: "threads",
            width: 7,
            shown: Shown::Plain,
            value: |r| r.threads.into(),
        },
        Column {
            csv: "frames",
            head: "count",
            width: 7,
            shown: Shown::Plain,
            value: |r| r.frames.into(),
        },
        Column {
            csv: "decode_s",
            head: "decode s",
            width: 9,
            shown: Shown::Fixed(3),
            value: |r| r.decode_s.into(),
        },
        Column {
            csv: "run_s",
            head: "run s",
            width: 9,
            shown: Shown::Fixed(3),
            value: |r| r.run_s.into(),
        },
        Column {
            csv: "ratio",
            head: "ratio",
            width: 7,
            shown: Shown::Fixed(3),
            value: |r| r.ratio.into(),
        },
        Column {
            csv: "measure_and_fit_s",
            head: "measure s",
            width: 9,
            shown: Shown::Fixed(3),
            value: |r| r.stages.measure_and_fit_s.into(),
        },
        Column {
            csv: "friction_s",
            head: "friction s",
            width: 10,
            shown: Shown::Fixed(3),
            value: |r| r.stages.friction_s.into(),
        },
        Column {
            csv: "scaling_s",
            head: "scaling s",
            width: 9,
            shown: Shown::Fixed(3),
            value: |r| r.stages.scaling_s.into(),
        },
        Column {
            csv: "simulation_s",
            head: "model s",
            width: 8,
            shown: Shown::Fixed(3),
            value: |r| r.stages.simulation_s.into(),
        },
        Column {
            csv: "outputs_s",
            head: "outputs s",
            width: 9,
            shown: Shown::Fixed(3),
            value: |r| r.stages.outputs_s.into(),
        },
    ];
}

/// `spaghetti bench run`: the table on 1 and 2 threads, and
/// `out/bench_run.csv`.
pub fn command(data: &Path, out: &Path) -> anyhow::Result<()> {
    let scratch = tempfile::tempdir()?;
    println!("{}", table::header::<RunRow>());
    let mut rows = Vec::new();
    for threads in [1, 2] {
        let r = bench_run(data, scratch.path(), threads, 5).map_err(anyhow::Error::msg)?;
        println!("{}", table::line(&r));
        rows.push(r);
    }
    // The same frames as a lossless video: ffmpeg's decoding alone against
    // the whole run (where ffmpeg is installed).
    let video = scratch.path().join("ffv1");
    let fps = Dataset::open(data)?.setup.camera.fps;
    match super::codec::encode_campaign(data, &video, &super::codec::CODECS[0], fps) {
        Ok(_) => {
            for threads in [1, 2] {
                let mut r =
                    bench_run(&video, scratch.path(), threads, 5).map_err(anyhow::Error::msg)?;
                r.frames_as = "ffv1".into();
                println!("{}", table::line(&r));
                rows.push(r);
            }
        }
        Err(e) => eprintln!("no FFV1 rows: {e}"),
    }
    let path = out.join("bench_run.csv");
    table::write_csv(&path, &rows)?;
    eprintln!("wrote {}", path.display());
    Ok(())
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
            let campaign =
                pipeline::run_into(&cfg, &Silent, &mut Output::new()).map_err(|e| e.to_string())?;
            Ok(campaign.times)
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
        frames_as: "png".into(),
        threads,
        frames,
        decode_s,
        run_s,
        ratio: crate::stats::median(&ratios),
        stages,
    })
}
