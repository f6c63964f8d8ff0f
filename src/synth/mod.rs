//! Synthetic lab campaigns with ground truth (`spaghetti synth`).
//!
//! A campaign is written exactly as `docs/recording-format.md` lays out
//! a real one: `setup.toml`, `runs/<id>/{run.toml,daq.csv,frames/}`, plus
//! `truth.json` and a `preview/` folder at the dataset's root. Each run's
//! wire moves as the simulator says ([`wire`]: the dimensionless solution for
//! that run's own initial curvature, scaled by its bending length and time
//! scale, with the motor's ramp), in a plane at a random angle to the front
//! view, and is filmed as the rig films it ([`render`]) and logged as the
//! DAQ logs it ([`daq`]).
//!
//! Every random draw comes from a ChaCha stream chosen by the seed, the run
//! and the frame, so a campaign depends on its seed alone, not on the number
//! of threads that render it. The campaign is written into a temporary
//! folder beside the destination and renamed into place at the end: an
//! interrupted run leaves no half-written campaign.

mod config;
pub mod daq;
mod plan;
pub mod preview;
pub mod render;
pub mod rig;
pub mod truth;
pub mod wire;

use std::path::{Path, PathBuf};

use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::Serialize;

use crate::physics::buckling::critical_length;
use crate::progress::Progress;
use crate::recording::format::{self, layout, RunSettings};
use crate::simulate::SimError;
use render::{LedLook, Scene, ViewLook};
use truth::{FrameTruth, RunTruth, Truth, ViewTruth};
use wire::{SimSettings, WireMotion};

pub use config::{
    CameraConfig, CampaignConfig, DaqConfig, RenderConfig, RigConfig, SimulationConfig, SynthConfig,
};
use plan::{lateral_axis, plan_runs, stream, DAQ, FRAME};
pub use plan::{RunPlan, ViewPlan};

/// Why a campaign could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{path}: {message}")]
    /// synth.toml is wrong.
    Config {
        /// The file.
        path: String,
        /// What is wrong, naming the key.
        message: String,
    },
    #[error("{path} exists and is not an empty folder: choose a new one (a campaign is never written over)")]
    /// The output folder exists and is not empty.
    OutputExists {
        /// The folder.
        path: PathBuf,
    },
    /// A file cannot be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A frame cannot be encoded.
    #[error("cannot encode {path}: {source}")]
    Image {
        /// The file.
        path: PathBuf,
        /// The encoder's error.
        #[source]
        source: image::ImageError,
    },
    /// A run's simulation failed.
    #[error("run {run_id}: simulation failed: {source}")]
    Simulation {
        /// The run.
        run_id: String,
        /// The simulator's error.
        #[source]
        source: SimError,
    },
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] crate::outputs::OutputError),
    /// A preview figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::outputs::plot::PlotError),
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> SynthError + '_ {
    move |source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn scene(cfg: &SynthConfig, plan: &RunPlan) -> Scene {
    let views = cfg
        .camera
        .view
        .iter()
        .zip(&plan.views)
        .map(|(v, p)| ViewLook {
            view: v.clone(),
            lateral_axis: lateral_axis(v),
            sigma_px: p.sigma_px,
            wire_width_px: cfg.rig.diameter_mm / v.mm_per_px,
            brightness: cfg.render.brightness,
            illumination: p.illumination,
            nozzle_width_px: cfg.render.nozzle_diameter_mm / v.mm_per_px,
            tank_edge: p.tank_edge,
            dust: p.dust.clone(),
        })
        .collect();
    Scene::new(
        (cfg.camera.width, cfg.camera.height),
        views,
        LedLook {
            roi: cfg.camera.led_roi,
            peak: cfg.render.led_peak,
        },
        plan.noise_sigma,
        cfg.render.outside,
    )
}

/// Simulate a run's wire.
pub fn run_motion(cfg: &SynthConfig, plan: &RunPlan) -> Result<WireMotion, SynthError> {
    WireMotion::simulate(
        plan.speed_mm_s,
        cfg.rig.bending_rigidity_n_mm2,
        cfg.zeta_n_s_mm2(),
        cfg.campaign.motor_tau_s,
        cfg.rig.extrusion_length_mm,
        plan.curvature,
        plan.plane_angle_rad,
        SimSettings {
            dt: cfg.simulation.dt,
            resolution: cfg.simulation.resolution,
            drag_ratio: cfg.rig.drag_ratio,
        },
    )
    .map_err(|source| SynthError::Simulation {
        run_id: plan.run_id.clone(),
        source,
    })
}

/// Number of frames of a run: from video time 0 to the stop plus the post-roll.
fn frame_count(cfg: &SynthConfig, plan: &RunPlan, motion: &WireMotion) -> usize {
    let end = plan.led_video_time_s + motion.stop_time_s + plan.post_roll_s;
    (end * cfg.camera.fps).ceil() as usize + 1
}

/// Sample spacing along the wire (mm): a quarter of the finer view's pixel.
fn sample_spacing_mm(cfg: &SynthConfig) -> f64 {
    0.25 * cfg
        .camera
        .view
        .iter()
        .map(|v| v.mm_per_px)
        .fold(f64::INFINITY, f64::min)
}

/// Render frame `k` of a run and state its truth.
fn frame(
    cfg: &SynthConfig,
    plan: &RunPlan,
    motion: &WireMotion,
    scene: &Scene,
    seed: u64,
    k: usize,
) -> (Pixels, FrameTruth) {
    let mut rng = stream(seed, plan.index, FRAME + k as u64);
    let t = k as f64 / cfg.camera.fps - plan.led_video_time_s;
    let exposure = cfg.camera.exposure_s;
    let (t_open, t_close) = (t - 0.5 * exposure, t + 0.5 * exposure);
    let ds = sample_spacing_mm(cfg);
    // Enough sub-exposure shapes that nothing moves more than 0.3 px between two.
    let (a, b) = (
        tilted(motion.centreline(t_open, ds), cfg.rig.nozzle_tilt_deg),
        tilted(motion.centreline(t_close, ds), cfg.rig.nozzle_tilt_deg),
    );
    let lateral = a
        .iter()
        .zip(&b)
        .map(|(p, q)| {
            ((p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2) + (p[0] - q[0]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    let moved_mm = lateral + (motion.length_mm(t_close) - motion.length_mm(t_open));
    let n_sub = ((moved_mm / (1.2 * ds)).ceil() as usize).clamp(1, 96);
    let shapes: Vec<Vec<[f64; 3]>> = if b.is_empty() {
        Vec::new()
    } else {
        (0..n_sub)
            .map(|j| {
                let tj = t_open + (j as f64 + 0.5) * exposure / n_sub as f64;
                tilted(motion.centreline(tj, ds), cfg.rig.nozzle_tilt_deg)
            })
            .filter(|s| !s.is_empty())
            .collect()
    };
    let led_fraction = ((t_close.max(0.0) - t_open.max(0.0)) / exposure).clamp(0.0, 1.0);
    let gain =
        1.0 + cfg.render.flicker * Normal::new(0.0, 1.0).expect("unit normal").sample(&mut rng);
    let light = scene.render_light(&shapes, led_fraction, gain, &mut rng);
    let pixels = Pixels::quantise(&light, cfg.render.bit_depth, cfg.render.sensor_bits());

    let centre = tilted(motion.centreline(t, ds), cfg.rig.nozzle_tilt_deg);
    let views = cfg
        .camera
        .view
        .iter()
        .map(|v| {
            let pts: Vec<[f64; 2]> = centre
                .iter()
                .map(|p| [v.col(p[lateral_axis(v)]), v.row(p[0])])
                .collect();
            let mut truth = ViewTruth::from_projection(&pts, v.nozzle_px[1]);
            for c in truth.cols.iter_mut().flatten() {
                *c = round_to(*c, 1e-3);
            }
            truth.tip_px = truth.tip_px.map(|p| p.map(|x| round_to(x, 1e-4)));
            truth
        })
        .collect();
    let n_avg = 33;
    let force_exposure_n = (0..n_avg)
        .map(|j| motion.force_n(t_open + exposure * (j as f64 + 0.5) / n_avg as f64))
        .sum::<f64>()
        / n_avg as f64;
    let truth = FrameTruth {
        frame: k,
        time_s: t,
        length_mm: motion.length_mm(t),
        force_n: motion.force_n(t),
        force_exposure_n,
        energy_n_mm: motion.energy_n_mm(t),
        tip_mm: centre.last().copied().unwrap_or([0.0; 3]),
        views,
    };
    (pixels, truth)
}

/// A centreline (mm, nozzle at the origin, x down) leaving a nozzle tilted
/// by `[toward y, toward z]` degrees: rotated in the x-y plane, then x-z.
/// A rigid rotation: lengths and curvatures, hence the energy, unchanged.
fn tilted(mut pts: Vec<[f64; 3]>, tilt_deg: [f64; 2]) -> Vec<[f64; 3]> {
    if tilt_deg == [0.0, 0.0] {
        return pts;
    }
    let (sy, cy) = tilt_deg[0].to_radians().sin_cos();
    let (sz, cz) = tilt_deg[1].to_radians().sin_cos();
    for p in &mut pts {
        let [x, y, z] = *p;
        let (x, y) = (x * cy - y * sy, x * sy + y * cy);
        let (x, z) = (x * cz - z * sz, x * sz + z * cz);
        *p = [x, y, z];
    }
    pts
}

fn round_to(x: f64, step: f64) -> f64 {
    (x / step).round() * step
}

/// Write a whole campaign into `out` (which must not exist, or be an empty
/// folder), calling `progress` after every frame. Returns its truth.
pub fn write_campaign(
    cfg: &SynthConfig,
    seed: u64,
    command: &str,
    out: &Path,
    progress: &dyn Progress,
) -> Result<Truth, SynthError> {
    cfg.validate("synth config")?;
    if out.exists() {
        let empty = out.is_dir()
            && std::fs::read_dir(out)
                .map_err(io_error(out))?
                .next()
                .is_none();
        if !empty {
            return Err(SynthError::OutputExists {
                path: out.to_path_buf(),
            });
        }
    }
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(io_error(&parent))?;
    let staging = tempfile::Builder::new()
        .prefix(".synth-")
        .tempdir_in(&parent)
        .map_err(io_error(&parent))?;
    let root = staging.path();

    let plans = plan_runs(cfg, seed);
    let motions: Vec<WireMotion> = plans
        .par_iter()
        .map(|p| run_motion(cfg, p))
        .collect::<Result<_, _>>()?;
    let total: usize = plans
        .iter()
        .zip(&motions)
        .map(|(p, m)| frame_count(cfg, p, m))
        .sum();
    progress.start("rendering", total as u64);

    write_toml(&layout::setup(root), &cfg.setup())?;
    let mut runs = Vec::with_capacity(plans.len());
    for (plan, motion) in plans.iter().zip(&motions) {
        progress.message(&plan.run_id);
        runs.push(write_run(cfg, plan, motion, seed, root, progress)?);
    }
    let truth = Truth {
        generator: format!("spaghetti {}", env!("CARGO_PKG_VERSION")),
        command: command.to_string(),
        seed,
        zeta_pa_s: cfg.rig.zeta_pa_s,
        drag_ratio: cfg.rig.drag_ratio,
        bending_rigidity_n_mm2: cfg.rig.bending_rigidity_n_mm2,
        runs,
    };
    let truth_path = root.join("truth.json");
    crate::outputs::write_atomic(&truth_path, |w| {
        serde_json::to_writer(&mut *w, &truth).map_err(std::io::Error::other)?;
        writeln!(w)
    })?;
    write_toml(&root.join("synth.toml"), cfg)?;
    preview::truth_curves(&truth, &root.join("preview").join("truth_curves.png"))?;
    write_frame_preview(cfg, &truth, root)?;

    if out.exists() {
        std::fs::remove_dir(out).map_err(io_error(out))?;
    }
    let kept = staging.keep();
    std::fs::rename(&kept, out).map_err(io_error(out))?;
    Ok(truth)
}

fn write_toml<T: Serialize>(path: &Path, value: &T) -> Result<(), SynthError> {
    let text = toml::to_string(value).map_err(|e| SynthError::Config {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    crate::outputs::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    Ok(())
}

fn write_run(
    cfg: &SynthConfig,
    plan: &RunPlan,
    motion: &WireMotion,
    seed: u64,
    root: &Path,
    progress: &dyn Progress,
) -> Result<RunTruth, SynthError> {
    let dir = layout::run_dir(root, &plan.run_id);
    let frames_dir = layout::frames(&dir);
    std::fs::create_dir_all(&frames_dir).map_err(io_error(&frames_dir))?;
    write_toml(
        &layout::run_settings(&dir),
        &RunSettings {
            nominal_speed_mm_s: plan.nominal_speed_mm_s,
            repeat: plan.repeat,
            notes: Some("synthetic: spaghetti synth".into()),
        },
    )?;

    let look = daq::DaqLook {
        rate_hz: cfg.daq.rate_hz,
        bits: cfg.daq.bits,
        load_n_per_count: cfg.daq.load_n_per_count,
        tare_count: plan.tare_count,
        load_noise_counts: cfg.daq.load_noise_counts,
        led_counts: cfg.daq.led_counts,
        led_rise_s: cfg.daq.led_rise_s,
        led_daq_time_s: plan.led_daq_time_s,
        duration_s: plan.led_daq_time_s + motion.stop_time_s + cfg.daq.post_s,
        hum_counts: cfg.daq.hum_counts,
        hum_hz: cfg.daq.hum_hz,
        hum_phase_rad: plan.hum_phase_rad,
    };
    let rows = daq::daq_log(motion, &look, &mut stream(seed, plan.index, DAQ));
    // Microseconds, or finer for a DAQ faster than 100 kHz, so that every
    // sample's time is distinct as written.
    let digits = (cfg.daq.rate_hz.log10().ceil() as usize + 2).max(6);
    crate::outputs::write_csv_fields(
        &layout::daq(&dir),
        &format::DAQ_HEADER,
        rows.iter()
            .map(|(t, load, led)| [format!("{t:.digits$}"), load.to_string(), led.to_string()]),
    )?;

    let scene = scene(cfg, plan);
    let n = frame_count(cfg, plan, motion);
    let frames: Vec<FrameTruth> = (0..n)
        .into_par_iter()
        .map(|k| {
            let (pixels, truth) = frame(cfg, plan, motion, &scene, seed, k);
            let path = layout::frame(&dir, k, "png");
            pixels.write_png(&path, cfg.camera.width, cfg.camera.height)?;
            progress.advance(1);
            Ok(truth)
        })
        .collect::<Result<_, SynthError>>()?;

    let (critical, peak) = critical_length(&motion.force_records_to_stop());
    Ok(RunTruth {
        run_id: plan.run_id.clone(),
        nominal_speed_mm_s: plan.nominal_speed_mm_s,
        speed_mm_s: plan.speed_mm_s,
        bending_length_mm: motion.bending_length_mm,
        kappa0_star: plan.curvature.kappa0_star,
        natural_curvature_star: plan.curvature.natural_star,
        sync_offset_s: plan.led_daq_time_s - plan.led_video_time_s,
        led_video_time_s: plan.led_video_time_s,
        led_daq_time_s: plan.led_daq_time_s,
        plane_angle_deg: plan.plane_angle_rad.to_degrees(),
        motor_tau_s: motion.tau_s,
        stop_time_s: motion.stop_time_s,
        tare_count: plan.tare_count,
        critical_length_star: critical,
        peak_force_star: peak,
        blur_sigma_px: plan.views.iter().map(|v| v.sigma_px).collect(),
        noise_sigma: plan.noise_sigma,
        frames,
    })
}

/// A frame's pixels at the bit depth it is written with.
enum Pixels {
    Eight(Vec<u8>),
    Sixteen(Vec<u16>),
}

impl Pixels {
    /// Light on the 8-bit scale (grey levels, noise included) as a
    /// `sensor`-bit sensor records it, written in `bits`-bit samples: 8, or
    /// 16 with the scale times (2^sensor - 1) / 255 (257 for a 16-bit
    /// sensor), rounded and clipped to the sensor's range.
    fn quantise(light: &[f64], bits: u32, sensor: u32) -> Self {
        if bits == 16 {
            let full = f64::from((1u32 << sensor) - 1);
            let scale = full / 255.0;
            Pixels::Sixteen(
                light
                    .iter()
                    .map(|&l| (l * scale).round().clamp(0.0, full) as u16)
                    .collect(),
            )
        } else {
            Pixels::Eight(render::quantise_8bit(light))
        }
    }

    fn write_png(&self, path: &Path, width: u32, height: u32) -> Result<(), SynthError> {
        match self {
            Pixels::Eight(p) => write_png(path, p, width, height),
            Pixels::Sixteen(p) => {
                let bytes: Vec<u8> = p.iter().flat_map(|v| v.to_ne_bytes()).collect();
                encode_png(path, &bytes, width, height, image::ExtendedColorType::L16)
            }
        }
    }
}

/// Write an 8-bit greyscale PNG.
pub fn write_png(path: &Path, pixels: &[u8], width: u32, height: u32) -> Result<(), SynthError> {
    encode_png(path, pixels, width, height, image::ExtendedColorType::L8)
}

/// Encode `pixels` (native-endian samples of `colour`) as a PNG at `path`.
fn encode_png(
    path: &Path,
    pixels: &[u8],
    width: u32,
    height: u32,
    colour: image::ExtendedColorType,
) -> Result<(), SynthError> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::ImageEncoder;
    let mut bytes = Vec::with_capacity(pixels.len() / 2);
    PngEncoder::new_with_quality(&mut bytes, CompressionType::Best, FilterType::Adaptive)
        .write_image(pixels, width, height, colour)
        .map_err(|source| SynthError::Image {
            path: path.to_path_buf(),
            source,
        })?;
    std::fs::write(path, bytes).map_err(io_error(path))
}

/// `preview/frames.png`: each view of the fastest run's most bent frame
/// before the stop, cropped, as recorded and contrast-stretched, 3x.
fn write_frame_preview(cfg: &SynthConfig, truth: &Truth, root: &Path) -> Result<(), SynthError> {
    let Some(run) = truth
        .runs
        .iter()
        .max_by(|a, b| a.nominal_speed_mm_s.total_cmp(&b.nominal_speed_mm_s))
    else {
        return Ok(());
    };
    let Some(best) = run
        .frames
        .iter()
        .filter(|f| f.time_s <= run.stop_time_s)
        .max_by(|a, b| a.energy_n_mm.total_cmp(&b.energy_n_mm))
    else {
        return Ok(());
    };
    let path = layout::frame(&layout::run_dir(root, &run.run_id), best.frame, "png");
    let img = image::open(&path)
        .map_err(|source| SynthError::Image {
            path: path.clone(),
            source,
        })?
        .into_luma8();
    let out = root.join("preview").join("frames.png");
    preview::view_strip(&img, &cfg.camera.view, 3, &out)?;
    Ok(())
}
