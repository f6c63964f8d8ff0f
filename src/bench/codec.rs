//! What each video codec costs a sub-pixel measurement: synthetic campaigns
//! (their truth known) re-encoded by ffmpeg as FFV1 (lossless), H.264 at
//! several CRFs (yuv420p) and MJPEG at two qualities, each run through the
//! pipeline and scored against the truth; bytes per frame and ffmpeg's
//! decoding time beside the errors. `spaghetti bench codec` (needs ffmpeg).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use super::pareto::{self, ParetoFigure, Point};
use super::robustness::score_campaign;
use super::table::{self, Column, Shown, Table};
use crate::config::PipelineConfig;
use crate::pipeline;
use crate::progress::Silent;
use crate::recording::format::layout;
use crate::synth::{self, truth::Truth, SynthConfig};

/// A codec and its settings, as ffmpeg's arguments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Codec {
    /// Its name in the table (`h264-crf18`).
    pub name: &'static str,
    /// The container's extension.
    pub ext: &'static str,
    /// ffmpeg's output arguments.
    pub args: &'static [&'static str],
}

/// The codecs measured: lossless first, then lossy from the best.
pub const CODECS: &[Codec] = &[
    Codec {
        name: "ffv1",
        ext: "mkv",
        args: &["-c:v", "ffv1"],
    },
    Codec {
        name: "h264-crf0",
        ext: "mkv",
        args: &[
            "-c:v", "libx264", "-preset", "medium", "-crf", "0", "-pix_fmt", "yuv420p",
        ],
    },
    Codec {
        name: "h264-crf12",
        ext: "mkv",
        args: &[
            "-c:v", "libx264", "-preset", "medium", "-crf", "12", "-pix_fmt", "yuv420p",
        ],
    },
    Codec {
        name: "h264-crf18",
        ext: "mkv",
        args: &[
            "-c:v", "libx264", "-preset", "medium", "-crf", "18", "-pix_fmt", "yuv420p",
        ],
    },
    Codec {
        name: "h264-crf23",
        ext: "mkv",
        args: &[
            "-c:v", "libx264", "-preset", "medium", "-crf", "23", "-pix_fmt", "yuv420p",
        ],
    },
    Codec {
        name: "h264-crf28",
        ext: "mkv",
        args: &[
            "-c:v", "libx264", "-preset", "medium", "-crf", "28", "-pix_fmt", "yuv420p",
        ],
    },
    Codec {
        name: "mjpeg-q2",
        ext: "avi",
        args: &["-c:v", "mjpeg", "-q:v", "2", "-pix_fmt", "yuvj420p"],
    },
    Codec {
        name: "mjpeg-q5",
        ext: "avi",
        args: &["-c:v", "mjpeg", "-q:v", "5", "-pix_fmt", "yuvj420p"],
    },
];

/// Copy campaign `src` to `dst` with every run's frames encoded by `codec`
/// as `video.<ext>` at the campaign's fps. Returns the videos' bytes.
pub fn encode_campaign(src: &Path, dst: &Path, codec: &Codec, fps: f64) -> Result<u64, String> {
    std::fs::create_dir_all(layout::runs(dst)).map_err(|e| e.to_string())?;
    for name in ["setup.toml", "truth.json", "synth.toml"] {
        if src.join(name).is_file() {
            std::fs::copy(src.join(name), dst.join(name)).map_err(|e| e.to_string())?;
        }
    }
    let mut bytes = 0;
    let mut runs: Vec<PathBuf> = std::fs::read_dir(layout::runs(src))
        .map_err(|e| e.to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    runs.sort();
    for run in runs {
        let to = layout::runs(dst).join(run.file_name().ok_or("a run without a name")?);
        std::fs::create_dir_all(&to).map_err(|e| e.to_string())?;
        for name in ["run.toml", "daq.csv"] {
            std::fs::copy(run.join(name), to.join(name)).map_err(|e| e.to_string())?;
        }
        let video = to.join(format!("video.{}", codec.ext));
        let out = Command::new("ffmpeg")
            .args([
                "-v",
                "error",
                "-nostdin",
                "-framerate",
                &fps.to_string(),
                "-i",
            ])
            .arg(layout::frames(&run).join("frame_%06d.png"))
            .args(codec.args)
            .arg(&video)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| format!("cannot run ffmpeg (apt-get install -y ffmpeg): {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "ffmpeg could not encode {} as {}: {}",
                run.display(),
                codec.name,
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        bytes += std::fs::metadata(&video).map_err(|e| e.to_string())?.len();
    }
    Ok(bytes)
}

/// ffmpeg decoding every run's video of `data` to raw grey alone (s).
fn decode_seconds(data: &Path) -> Result<f64, String> {
    let dataset = crate::recording::Dataset::open(data).map_err(|e| e.to_string())?;
    let runs: Vec<crate::recording::RunFiles> = dataset
        .run_ids
        .iter()
        .map(|id| crate::recording::open_run(&dataset, id).map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let t = Instant::now();
    super::vision::decode_all(&runs)?;
    Ok(t.elapsed().as_secs_f64())
}

/// One codec on one campaign.
#[derive(Debug, Clone)]
pub struct CodecRow {
    /// The campaign (`data-samples`, `rig 1`).
    pub campaign: String,
    /// The codec (`png`: the frames as written).
    pub codec: String,
    /// Mean bytes per frame.
    pub bytes_per_frame: f64,
    /// Decoding every frame alone (s).
    pub decode_s: f64,
    /// Runs measured, of the runs.
    pub runs_ok: usize,
    /// Runs.
    pub runs: usize,
    /// |zeta error| (%).
    pub zeta_err_pct: f64,
    /// The worst run's RMS length error (%).
    pub length_err_pct: f64,
    /// RMS energy error after buckling at the fastest speed (%).
    pub energy_after_pct: f64,
    /// Worst critical-length error (l).
    pub critical_err_l: f64,
}

impl Table for CodecRow {
    const COLUMNS: &'static [Column<Self>] = &[
        Column {
            csv: "campaign",
            head: "campaign",
            width: -13,
            shown: Shown::Plain,
            value: |r| r.campaign.clone().into(),
        },
        Column {
            csv: "codec",
            head: "codec",
            width: -11,
            shown: Shown::Plain,
            value: |r| r.codec.clone().into(),
        },
        Column {
            csv: "bytes_per_frame",
            head: "bytes/frame",
            width: 12,
            shown: Shown::Fixed(0),
            value: |r| r.bytes_per_frame.into(),
        },
        Column {
            csv: "decode_s",
            head: "decode s",
            width: 9,
            shown: Shown::Fixed(3),
            value: |r| r.decode_s.into(),
        },
        Column {
            csv: "runs_ok",
            head: "ok",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.runs_ok.into(),
        },
        Column {
            csv: "runs",
            head: "of",
            width: 4,
            shown: Shown::Plain,
            value: |r| r.runs.into(),
        },
        Column {
            csv: "zeta_err_pct",
            head: "zeta %",
            width: 8,
            shown: Shown::Fixed(3),
            value: |r| r.zeta_err_pct.into(),
        },
        Column {
            csv: "length_err_pct",
            head: "length %",
            width: 9,
            shown: Shown::Fixed(3),
            value: |r| r.length_err_pct.into(),
        },
        Column {
            csv: "energy_after_pct",
            head: "energy %",
            width: 9,
            shown: Shown::Fixed(2),
            value: |r| r.energy_after_pct.into(),
        },
        Column {
            csv: "critical_err_l",
            head: "L_cr l",
            width: 8,
            shown: Shown::Fixed(3),
            value: |r| r.critical_err_l.into(),
        },
    ];
}

/// Run the pipeline on `data` (frames as in `cfg`) and score it.
fn score(
    campaign: &str,
    codec: &str,
    data: &Path,
    cfg: &SynthConfig,
    truth: &Truth,
    bytes: u64,
) -> Result<CodecRow, String> {
    let decode_s = decode_seconds(data)?;
    let pc = PipelineConfig {
        data: data.to_path_buf(),
        ..PipelineConfig::default()
    };
    let result = pipeline::run(&pc, &Silent).map_err(|e| e.to_string())?;
    let s = score_campaign(0, cfg, truth, &result)?;
    let frames: usize = truth.runs.iter().map(|r| r.frames.len()).sum();
    Ok(CodecRow {
        campaign: campaign.into(),
        codec: codec.into(),
        bytes_per_frame: bytes as f64 / frames.max(1) as f64,
        decode_s,
        runs_ok: s.runs_ok,
        runs: s.runs,
        zeta_err_pct: 100.0 * s.zeta_rel_err.abs(),
        // NaN when no run was scored (none measured, or no zeta to scale).
        length_err_pct: 100.0 * s.length_err_rel,
        energy_after_pct: 100.0 * s.energy_after_rms,
        critical_err_l: s.critical_err,
    })
}

/// Bytes of every frame file of `data`'s runs.
fn frame_bytes(data: &Path) -> u64 {
    let Ok(runs) = std::fs::read_dir(layout::runs(data)) else {
        return 0;
    };
    runs.filter_map(Result::ok)
        .filter_map(|r| std::fs::read_dir(layout::frames(&r.path())).ok())
        .flatten()
        .filter_map(|f| f.ok()?.metadata().ok())
        .map(|m| m.len())
        .sum()
}

/// `spaghetti bench codec`: `data` (with its truth.json and synth.toml)
/// and random rigs 1 and 2, as written and under every codec;
/// `out/bench_codec.csv` and the figures of error against size.
pub fn command(data: &Path, out: &Path) -> anyhow::Result<()> {
    let scratch = tempfile::tempdir()?;
    let mut campaigns: Vec<(String, PathBuf)> = vec![(
        data.file_name()
            .map_or("data".into(), |n| n.to_string_lossy().into_owned()),
        data.to_path_buf(),
    )];
    for seed in [1u64, 2] {
        let dir = scratch.path().join(format!("rig{seed}"));
        synth::write_campaign(
            &synth::rig::random_rig(seed),
            seed,
            "bench codec",
            &dir,
            &Silent,
        )?;
        campaigns.push((format!("rig {seed}"), dir));
    }
    println!("{}", table::header::<CodecRow>());
    let mut rows = Vec::new();
    for (name, dir) in &campaigns {
        let cfg = SynthConfig::load(&dir.join("synth.toml"))?;
        let truth: Truth = serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json"))?)?;
        let mut one = |codec: &str, data: &Path, bytes: u64| match score(
            name, codec, data, &cfg, &truth, bytes,
        ) {
            Ok(r) => {
                println!("{}", table::line(&r));
                rows.push(r);
            }
            Err(e) => println!("{name:<13} {codec:<11} failed: {e}"),
        };
        one("png", dir, frame_bytes(dir));
        for codec in CODECS {
            let encoded = scratch
                .path()
                .join(format!("{}-{}", name.replace(' ', ""), codec.name));
            match encode_campaign(dir, &encoded, codec, cfg.camera.fps) {
                Ok(bytes) => one(codec.name, &encoded, bytes),
                Err(e) => println!("{name:<13} {:<11} failed: {e}", codec.name),
            }
            let _ = std::fs::remove_dir_all(&encoded);
        }
    }
    std::fs::create_dir_all(out)?;
    let path = out.join("bench_codec.csv");
    table::write_csv(&path, &rows)?;
    for (stem, label, error) in [
        (
            "bench_codec_critical",
            "worst critical-length error (l)",
            (|r: &CodecRow| r.critical_err_l) as fn(&CodecRow) -> f64,
        ),
        (
            "bench_codec_energy",
            "energy error after buckling (% RMS)",
            |r: &CodecRow| r.energy_after_pct,
        ),
    ] {
        // One campaign's codecs: a front across rigs would compare one
        // rig's frames with another's.
        let points: Vec<Point> = rows
            .iter()
            .filter(|r| r.campaign == campaigns[0].0)
            .map(|r| Point {
                name: r.codec.clone(),
                cost: r.bytes_per_frame,
                error: error(r),
                default: r.codec == "png",
            })
            .collect();
        pareto::save(
            &out.join(stem),
            &ParetoFigure {
                title: format!("{}: {label} against the frames' size", campaigns[0].0),
                cost_label: "bytes per frame".into(),
                error_label: label.into(),
                points: &points,
            },
        )?;
    }
    eprintln!("wrote {}", path.display());
    Ok(())
}
