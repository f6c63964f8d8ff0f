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

pub mod daq;
pub mod preview;
pub mod render;
pub mod rig;
pub mod truth;
pub mod wire;

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::physics::buckling::critical_length;
use crate::progress::Progress;
use crate::recording::format::{self, layout, Roi, RunSettings, Setup, View};
use crate::simulate::SimError;
use render::{Dust, LedLook, Scene, TankEdge, ViewLook};
use truth::{FrameTruth, RunTruth, Truth, ViewTruth};
use wire::{SimSettings, WireMotion};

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

/// A campaign's parameters (`synth.toml`); the defaults are the paper's rig,
/// filmed small enough for `data-samples/`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// `[rig]`: wire, fluid, extrusion.
    pub rig: RigConfig,
    /// `[campaign]`: speeds and repeats.
    pub campaign: CampaignConfig,
    /// `[camera]`: views, LED, frame rate, exposure.
    pub camera: CameraConfig,
    /// `[render]`: illumination, noise, dust.
    pub render: RenderConfig,
    /// `[daq]`: rate, bits, load cell.
    pub daq: DaqConfig,
    /// `[simulation]`: the simulator behind the truth.
    pub simulation: SimulationConfig,
}

/// The wire and the fluid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigConfig {
    /// B (N mm^2).
    pub bending_rigidity_n_mm2: f64,
    /// Wire diameter (mm).
    pub diameter_mm: f64,
    /// Longitudinal friction coefficient zeta_par (Pa s = 1e-6 N s/mm^2).
    pub zeta_pa_s: f64,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
    /// Length fed before the motor stops (mm).
    pub extrusion_length_mm: f64,
    /// Written to setup.toml (Pa s).
    pub viscosity_pa_s: f64,
    /// Written to setup.toml (kg/m^3).
    pub density_kg_m3: f64,
    /// The nozzle's tilt from the vertical (degrees): toward the front
    /// view's +col (y), and toward the mirror view's (z). The wire leaves
    /// along the tilted axis; setup.toml does not know it.
    pub nozzle_tilt_deg: [f64; 2],
}

impl Default for RigConfig {
    fn default() -> Self {
        Self {
            bending_rigidity_n_mm2: 22.0,
            diameter_mm: 0.22,
            zeta_pa_s: 6.12,
            drag_ratio: 2.0,
            extrusion_length_mm: 225.0,
            viscosity_pa_s: 4.5,
            density_kg_m3: 1380.0,
            nozzle_tilt_deg: [0.0, 0.0],
        }
    }
}

/// The runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CampaignConfig {
    /// Nominal speeds (mm/s).
    pub speeds_mm_s: Vec<f64>,
    /// Repeats at each speed.
    pub repeats: u32,
    /// Initial curvature at t* = 1 (1/l), drawn log-uniformly in this range.
    pub kappa0_range: [f64; 2],
    /// Relative standard deviation of the true speed around the nominal one.
    pub speed_error: f64,
    /// Motor ramp time constant (s).
    pub motor_tau_s: f64,
    /// Angle of the deformation plane away from either view's plane
    /// (degrees), drawn uniformly, in a random quadrant.
    pub plane_angle_deg_range: [f64; 2],
}

impl Default for CampaignConfig {
    fn default() -> Self {
        Self {
            speeds_mm_s: (0..7).map(|i| 90.0 + 45.0 * i as f64).collect(),
            repeats: 2,
            kappa0_range: [1e-3, 1e-1],
            speed_error: 0.01,
            motor_tau_s: 0.03,
            plane_angle_deg_range: [15.0, 75.0],
        }
    }
}

/// The camera and where each view lies in its frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Frames per second (1/s).
    pub fps: f64,
    /// Exposure (s).
    pub exposure_s: f64,
    /// Frame size (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// The views, as setup.toml gives them: the first is the front (x-y), the second the mirror (x-z).
    pub view: Vec<View>,
    /// `[col, row, width, height]` of the LED (px).
    pub led_roi: Roi,
    /// Video time before the LED switches on (s), drawn uniformly.
    pub pre_roll_s_range: [f64; 2],
    /// Video after the motor stops (s), drawn uniformly.
    pub post_roll_s_range: [f64; 2],
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            fps: 30.0,
            exposure_s: 0.024,
            width: 192,
            height: 322,
            view: vec![
                View {
                    name: "front".into(),
                    roi: [0, 0, 96, 322].into(),
                    nozzle_px: [47.6, 7.3],
                    mm_per_px: 0.73,
                    mirrored: false,
                },
                View {
                    name: "mirror".into(),
                    roi: [96, 0, 96, 322].into(),
                    nozzle_px: [143.3, 9.8],
                    mm_per_px: 0.76,
                    mirrored: true,
                },
            ],
            led_roi: [178, 2, 12, 12].into(),
            pre_roll_s_range: [0.2, 0.35],
            post_roll_s_range: [0.08, 0.15],
        }
    }
}

/// How the frames look.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Background brightness at a view's centre (grey levels).
    pub brightness: f64,
    /// Illumination slope across and down a view (fraction), drawn
    /// uniformly in magnitude with a random sign; a vignetting of 0.15 comes on top.
    pub illumination_slope_range: [f64; 2],
    /// Optical blur (px), drawn per view.
    pub blur_sigma_px_range: [f64; 2],
    /// Sensor noise (grey levels), drawn per run.
    pub noise_sigma_range: [f64; 2],
    /// Illumination flicker from frame to frame (relative standard deviation).
    pub flicker: f64,
    /// Dust specks per view, and how many of them lie 2 to 5 px beside the straight wire's path.
    pub dust_per_view: usize,
    /// How many of the dust specks lie beside the wire's path.
    pub dust_near_wire: usize,
    /// Outer diameter of the nozzle's tube (mm).
    pub nozzle_diameter_mm: f64,
    /// Grey levels the lit LED adds at its centre.
    pub led_peak: f64,
    /// Bits per pixel of the frames written: 8, or 16 (the same light on
    /// the 8-bit scale times 257, rounded to 16 bits).
    pub bit_depth: u32,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            brightness: 215.0,
            illumination_slope_range: [0.08, 0.16],
            blur_sigma_px_range: [0.8, 1.1],
            noise_sigma_range: [2.0, 3.0],
            flicker: 0.003,
            dust_per_view: 14,
            dust_near_wire: 5,
            nozzle_diameter_mm: 1.6,
            led_peak: 180.0,
            bit_depth: 8,
        }
    }
}

/// The DAQ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaqConfig {
    /// Sample rate (1/s).
    pub rate_hz: f64,
    /// ADC bits.
    pub bits: u32,
    /// Load-cell scale (N per count).
    pub load_n_per_count: f64,
    /// Count at zero force, drawn uniformly per run.
    pub tare_count_range: [f64; 2],
    /// Load-cell noise (counts).
    pub load_noise_counts: f64,
    /// LED drive counts off and on.
    pub led_counts: [f64; 2],
    /// LED drive rise time (s).
    pub led_rise_s: f64,
    /// DAQ time of the LED's switch-on (s): the baseline before it, drawn uniformly.
    pub baseline_s_range: [f64; 2],
    /// Log after the motor stops (s).
    pub post_s: f64,
}

impl Default for DaqConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            bits: 10,
            load_n_per_count: 0.002,
            tare_count_range: [120.0, 220.0],
            load_noise_counts: 0.7,
            led_counts: [35.0, 880.0],
            led_rise_s: 0.0002,
            baseline_s_range: [0.4, 0.8],
            post_s: 0.3,
        }
    }
}

/// The simulator behind the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulationConfig {
    /// Time step (l/U).
    pub dt: f64,
    /// Nodes per bending length.
    pub resolution: f64,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            dt: 0.05,
            resolution: 20.0,
        }
    }
}

impl SynthConfig {
    /// Read `synth.toml`; errors name the file, line and key.
    pub fn load(path: &Path) -> Result<Self, SynthError> {
        let text = std::fs::read_to_string(path).map_err(io_error(path))?;
        let config: Self = toml::from_str(&text).map_err(|e| SynthError::Config {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        config.validate(&path.display().to_string())?;
        Ok(config)
    }

    /// Check every parameter; `source` names where they came from.
    pub fn validate(&self, source: &str) -> Result<(), SynthError> {
        let fail = |message: String| SynthError::Config {
            path: source.to_string(),
            message,
        };
        let positive = [
            (
                "rig.bending_rigidity_n_mm2",
                self.rig.bending_rigidity_n_mm2,
            ),
            ("rig.diameter_mm", self.rig.diameter_mm),
            ("rig.zeta_pa_s", self.rig.zeta_pa_s),
            ("rig.drag_ratio", self.rig.drag_ratio),
            ("rig.extrusion_length_mm", self.rig.extrusion_length_mm),
            ("campaign.motor_tau_s", self.campaign.motor_tau_s),
            ("camera.fps", self.camera.fps),
            ("camera.exposure_s", self.camera.exposure_s),
            ("render.brightness", self.render.brightness),
            ("render.nozzle_diameter_mm", self.render.nozzle_diameter_mm),
            ("daq.rate_hz", self.daq.rate_hz),
            ("daq.load_n_per_count", self.daq.load_n_per_count),
            ("daq.load_noise_counts", self.daq.load_noise_counts),
            ("daq.led_rise_s", self.daq.led_rise_s),
            ("simulation.dt", self.simulation.dt),
            ("simulation.resolution", self.simulation.resolution),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(fail(format!("{name} = {value}: must be a positive number")));
            }
        }
        if !self
            .rig
            .nozzle_tilt_deg
            .iter()
            .all(|a| a.is_finite() && a.abs() <= 10.0)
        {
            return Err(fail(format!(
                "rig.nozzle_tilt_deg = {:?}: each must be within +/-10 degrees",
                self.rig.nozzle_tilt_deg
            )));
        }
        if ![8, 16].contains(&self.render.bit_depth) {
            return Err(fail(format!(
                "render.bit_depth = {}: must be 8 or 16",
                self.render.bit_depth
            )));
        }
        let ranges = [
            ("campaign.kappa0_range", self.campaign.kappa0_range),
            (
                "campaign.plane_angle_deg_range",
                self.campaign.plane_angle_deg_range,
            ),
            ("camera.pre_roll_s_range", self.camera.pre_roll_s_range),
            ("camera.post_roll_s_range", self.camera.post_roll_s_range),
            (
                "render.illumination_slope_range",
                self.render.illumination_slope_range,
            ),
            (
                "render.blur_sigma_px_range",
                self.render.blur_sigma_px_range,
            ),
            ("render.noise_sigma_range", self.render.noise_sigma_range),
            ("daq.tare_count_range", self.daq.tare_count_range),
            ("daq.baseline_s_range", self.daq.baseline_s_range),
        ];
        for (name, [lo, hi]) in ranges {
            if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi) {
                return Err(fail(format!(
                    "{name} = [{lo}, {hi}]: must be 0 < low <= high"
                )));
            }
        }
        if self.camera.exposure_s > 1.0 / self.camera.fps {
            return Err(fail(format!(
                "camera.exposure_s = {}: longer than a frame period (1 / fps = {})",
                self.camera.exposure_s,
                1.0 / self.camera.fps
            )));
        }
        if self.campaign.speeds_mm_s.is_empty() || self.campaign.repeats == 0 {
            return Err(fail(
                "campaign: needs at least one speed and one repeat".into(),
            ));
        }
        if let Some(u) = self
            .campaign
            .speeds_mm_s
            .iter()
            .find(|u| !(u.is_finite() && **u > 0.0))
        {
            return Err(fail(format!(
                "campaign.speeds_mm_s: {u} is not a positive speed"
            )));
        }
        if self.camera.view.len() != 2 {
            return Err(fail(format!(
                "camera.view: a campaign has a front and a mirror view, found {}",
                self.camera.view.len()
            )));
        }
        let inside = |roi: Roi| roi.fits_in(self.camera.width, self.camera.height);
        for v in &self.camera.view {
            if !inside(v.roi) {
                return Err(fail(format!(
                    "camera.view {}: roi {} is not inside the frame",
                    v.name, v.roi
                )));
            }
            let [c, r] = v.nozzle_px;
            let [c0, r0, w, h] = v.roi.to_f64();
            let inside_roi = c0 <= c && c < c0 + w && r0 <= r && r < r0 + h;
            if !inside_roi || v.mm_per_px.is_nan() || v.mm_per_px <= 0.0 {
                return Err(fail(format!(
                    "camera.view {}: the nozzle {:?} must lie inside the roi, and mm_per_px be positive",
                    v.name, v.nozzle_px
                )));
            }
        }
        if !inside(self.camera.led_roi) {
            return Err(fail(format!(
                "camera.led_roi {} is not inside the frame",
                self.camera.led_roi
            )));
        }
        if !(1..=16).contains(&self.daq.bits) {
            return Err(fail(format!(
                "daq.bits = {}: must be 1 to 16",
                self.daq.bits
            )));
        }
        Ok(())
    }

    /// Longitudinal friction (N s/mm^2): Pa s = N s/m^2 = 1e-6 N s/mm^2.
    pub fn zeta_n_s_mm2(&self) -> f64 {
        self.rig.zeta_pa_s * 1e-6
    }

    /// The campaign's `setup.toml`.
    pub fn setup(&self) -> Setup {
        Setup {
            wire: format::Wire {
                diameter_mm: self.rig.diameter_mm,
                bending_rigidity_n_mm2: self.rig.bending_rigidity_n_mm2,
                extrusion_length_mm: self.rig.extrusion_length_mm,
            },
            fluid: format::Fluid {
                viscosity_pa_s: self.rig.viscosity_pa_s,
                density_kg_m3: self.rig.density_kg_m3,
            },
            camera: format::Camera {
                fps: self.camera.fps,
                exposure_s: Some(self.camera.exposure_s),
                view: self.camera.view.clone(),
                led: format::Led {
                    roi: self.camera.led_roi,
                },
            },
            daq: format::Daq {
                rate_hz: self.daq.rate_hz,
                bits: self.daq.bits,
                load_n_per_count: self.daq.load_n_per_count,
            },
        }
    }
}

/// Everything drawn at random for one run.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// Position in the campaign (0-based).
    pub index: usize,
    /// The run's folder name.
    pub run_id: String,
    /// Nominal speed (mm/s).
    pub nominal_speed_mm_s: f64,
    /// Repeat number at this speed (1-based).
    pub repeat: u32,
    /// True steady speed (mm/s).
    pub speed_mm_s: f64,
    /// Initial curvature (1/l).
    pub kappa0_star: f64,
    /// Deformation plane's angle to the front view's plane (rad).
    pub plane_angle_rad: f64,
    /// Video time of the LED's switch-on (s).
    pub led_video_time_s: f64,
    /// Video after the stop (s).
    pub post_roll_s: f64,
    /// DAQ time of the LED's switch-on (s).
    pub led_daq_time_s: f64,
    /// Load count at zero force.
    pub tare_count: f64,
    /// Sensor noise (grey levels).
    pub noise_sigma: f64,
    /// Per view: blur (px), illumination, tank edge, dust.
    pub views: Vec<ViewPlan>,
}

/// One view's random look in one run.
#[derive(Debug, Clone)]
pub struct ViewPlan {
    /// Optical blur (px).
    pub sigma_px: f64,
    /// Illumination `[slope across, slope down, vignetting]`.
    pub illumination: [f64; 3],
    /// The tank's edge in this view.
    pub tank_edge: TankEdge,
    /// Dust specks in this view.
    pub dust: Vec<Dust>,
}

/// The random stream for `(run, purpose)`: independent of every other.
fn stream(seed: u64, run: usize, purpose: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((run as u64 + 1) << 32) | purpose);
    rng
}

/// Stream purposes: the plan, the DAQ log, and frame k at `FRAME + k`.
const PLAN: u64 = 0;
const DAQ: u64 = 1;
const FRAME: u64 = 2;

fn uniform(rng: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

fn signed(rng: &mut impl Rng, range: [f64; 2]) -> f64 {
    let magnitude = uniform(rng, range);
    if rng.random::<bool>() {
        magnitude
    } else {
        -magnitude
    }
}

/// Draw every run's parameters.
pub fn plan_runs(cfg: &SynthConfig, seed: u64) -> Vec<RunPlan> {
    let mut plans = Vec::new();
    for &nominal in &cfg.campaign.speeds_mm_s {
        for repeat in 1..=cfg.campaign.repeats {
            let index = plans.len();
            let mut rng = stream(seed, index, PLAN);
            let speed = nominal
                * (1.0
                    + cfg.campaign.speed_error
                        * Normal::new(0.0, 1.0).expect("unit normal").sample(&mut rng));
            let [k_lo, k_hi] = cfg.campaign.kappa0_range;
            let kappa0 = (k_lo.ln() + (k_hi.ln() - k_lo.ln()) * rng.random::<f64>()).exp();
            let kappa0 = if rng.random::<bool>() {
                kappa0
            } else {
                -kappa0
            };
            // A random quadrant: both views always see part of the deflection.
            let quadrant = f64::from(rng.random_range(0..4u8)) * std::f64::consts::FRAC_PI_2;
            let plane =
                quadrant + uniform(&mut rng, cfg.campaign.plane_angle_deg_range).to_radians();
            let views = cfg
                .camera
                .view
                .iter()
                .map(|v| plan_view(cfg, v, &mut rng))
                .collect();
            plans.push(RunPlan {
                index,
                run_id: format!("u{:03.0}_r{repeat:02}", nominal),
                nominal_speed_mm_s: nominal,
                repeat,
                speed_mm_s: speed,
                kappa0_star: kappa0,
                plane_angle_rad: plane,
                led_video_time_s: uniform(&mut rng, cfg.camera.pre_roll_s_range),
                post_roll_s: uniform(&mut rng, cfg.camera.post_roll_s_range),
                led_daq_time_s: uniform(&mut rng, cfg.daq.baseline_s_range),
                tare_count: uniform(&mut rng, cfg.daq.tare_count_range),
                noise_sigma: uniform(&mut rng, cfg.render.noise_sigma_range),
                views,
            });
        }
    }
    plans
}

fn plan_view(cfg: &SynthConfig, view: &View, rng: &mut impl Rng) -> ViewPlan {
    let r = &cfg.render;
    let [c0, r0, w, h] = view.roi.to_f64();
    let [nc, nr] = view.nozzle_px;
    let illumination = [
        signed(rng, r.illumination_slope_range),
        signed(rng, r.illumination_slope_range),
        0.15,
    ];
    // The tank edge near a side of the view, nearly vertical.
    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let room = if side > 0.0 { c0 + w - nc } else { nc - c0 };
    let tank_edge = TankEdge {
        col_px: nc + side * room * uniform(rng, [0.75, 0.9]),
        slope: uniform(rng, [-0.01, 0.01]),
        side,
    };
    let dust = (0..r.dust_per_view)
        .map(|i| {
            let row = uniform(rng, [nr + 8.0, r0 + h - 2.0]);
            let col = if i < r.dust_near_wire {
                nc + signed(rng, [2.0, 5.0])
            } else {
                uniform(rng, [c0 + 1.0, c0 + w - 1.0])
            };
            Dust {
                centre_px: [col, row],
                radius_px: uniform(rng, [0.4, 1.3]),
                opacity: uniform(rng, [0.15, 0.5]),
            }
        })
        .collect();
    ViewPlan {
        sigma_px: uniform(rng, r.blur_sigma_px_range),
        illumination,
        tank_edge,
        dust,
    }
}

/// Which centreline component a view shows: y for the front, z for the mirror.
fn lateral_axis(view_index: usize) -> usize {
    1 + view_index.min(1)
}

fn scene(cfg: &SynthConfig, plan: &RunPlan) -> Scene {
    let views = cfg
        .camera
        .view
        .iter()
        .zip(&plan.views)
        .enumerate()
        .map(|(i, (v, p))| ViewLook {
            view: v.clone(),
            lateral_axis: lateral_axis(i),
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
        cfg.camera.width,
        cfg.camera.height,
        views,
        LedLook {
            roi: cfg.camera.led_roi,
            peak: cfg.render.led_peak,
        },
        plan.noise_sigma,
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
        plan.kappa0_star,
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
    let pixels = Pixels::quantise(&light, cfg.render.bit_depth);

    let centre = tilted(motion.centreline(t, ds), cfg.rig.nozzle_tilt_deg);
    let views = cfg
        .camera
        .view
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let pts: Vec<[f64; 2]> = centre
                .iter()
                .map(|p| [v.col(p[lateral_axis(i)]), v.row(p[0])])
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
        kappa0_star: plan.kappa0_star,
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
    /// Light on the 8-bit scale (grey levels, noise included) rounded to
    /// `bits` bits: 8, or 16 with the scale times 257 (so that the
    /// pipeline's division by 257 gives the same light, less rounded).
    fn quantise(light: &[f64], bits: u32) -> Self {
        if bits == 16 {
            Pixels::Sixteen(
                light
                    .iter()
                    .map(|&l| (l * 257.0).round().clamp(0.0, 65535.0) as u16)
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
