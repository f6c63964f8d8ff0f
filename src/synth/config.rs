//! `synth.toml`: a campaign's parameters, the paper's rig by default, and
//! their checks.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{io_error, SynthError};
use crate::recording::format::{self, Roi, Setup, View};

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
    /// Initial curvature at t* = 1 beyond the natural one (1/l), drawn
    /// log-uniformly in this range, either sign.
    pub kappa0_range: [f64; 2],
    /// The wire's natural (intrinsic) curvature (1/l), drawn log-uniformly
    /// in this range, either sign; `[0, 0]` (the default): a straight wire.
    /// A naturally curved wire keeps its free end's curvature for ever,
    /// where the initial arc of a straight one relaxes within its first
    /// step.
    pub natural_curvature_range: [f64; 2],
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
            natural_curvature_range: [0.0, 0.0],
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
    /// Bits per pixel of the frames written: 8, or 16.
    pub bit_depth: u32,
    /// Significant bits of the sensor (8 to `bit_depth`; absent: all of
    /// them): the light, on the 8-bit scale, times (2^bits - 1) / 255,
    /// rounded (a 12-bit sensor written as 16-bit frames: 0 to 4095).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub significant_bits: Option<u32>,
    /// Grey level of the frame outside every view (8-bit scale).
    pub outside: f64,
}

impl RenderConfig {
    /// The sensor's significant bits.
    pub fn sensor_bits(&self) -> u32 {
        self.significant_bits.unwrap_or(self.bit_depth)
    }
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
            significant_bits: None,
            outside: 20.0,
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
    /// Mains hum on the load channel: its amplitude (counts; 0: none), at
    /// `hum_hz`, its phase drawn per run.
    pub hum_counts: f64,
    /// The hum's frequency (Hz): 50 or 60 where mains are.
    pub hum_hz: f64,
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
            hum_counts: 0.0,
            hum_hz: 50.0,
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
        let config: Self = crate::toml_file::parse(&text).map_err(|e| SynthError::Config {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        config.validate(&path.display().to_string())?;
        Ok(config)
    }

    /// Check every parameter; `source` names where they came from.
    pub fn validate(&self, source: &str) -> Result<(), SynthError> {
        self.check_numbers()
            .and_then(|()| self.check_frame())
            .map_err(|message| SynthError::Config {
                path: source.to_string(),
                message,
            })
    }

    /// The numbers: positive, in their ranges.
    fn check_numbers(&self) -> Result<(), String> {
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
                return Err(format!("{name} = {value}: must be a positive number"));
            }
        }
        if !self
            .rig
            .nozzle_tilt_deg
            .iter()
            .all(|a| a.is_finite() && a.abs() <= 10.0)
        {
            return Err(format!(
                "rig.nozzle_tilt_deg = {:?}: each must be within +/-10 degrees",
                self.rig.nozzle_tilt_deg
            ));
        }
        if ![8, 16].contains(&self.render.bit_depth) {
            return Err(format!(
                "render.bit_depth = {}: must be 8 or 16",
                self.render.bit_depth
            ));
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
                return Err(format!("{name} = [{lo}, {hi}]: must be 0 < low <= high"));
            }
        }
        let [n_lo, n_hi] = self.campaign.natural_curvature_range;
        let straight = n_lo == 0.0 && n_hi == 0.0;
        let ranged = n_lo.is_finite() && n_hi.is_finite() && 0.0 < n_lo && n_lo <= n_hi;
        if !(straight || ranged) {
            return Err(format!(
                "campaign.natural_curvature_range = [{n_lo}, {n_hi}]: must be [0, 0] (a straight wire) or 0 < low <= high"
            ));
        }
        if self.camera.exposure_s > 1.0 / self.camera.fps {
            return Err(format!(
                "camera.exposure_s = {}: longer than a frame period (1 / fps = {})",
                self.camera.exposure_s,
                1.0 / self.camera.fps
            ));
        }
        if self.campaign.speeds_mm_s.is_empty() || self.campaign.repeats == 0 {
            return Err("campaign: needs at least one speed and one repeat".into());
        }
        if let Some(u) = self
            .campaign
            .speeds_mm_s
            .iter()
            .find(|u| !(u.is_finite() && **u > 0.0))
        {
            return Err(format!("campaign.speeds_mm_s: {u} is not a positive speed"));
        }
        Ok(())
    }

    /// The frame's geometry: two views and the LED inside it, each nozzle
    /// inside its view; and the DAQ's depth.
    fn check_frame(&self) -> Result<(), String> {
        if self.camera.view.len() != 2 {
            return Err(format!(
                "camera.view: a campaign has a front and a mirror view, found {}",
                self.camera.view.len()
            ));
        }
        let inside = |roi: Roi| roi.fits_in(self.camera.width, self.camera.height);
        for v in &self.camera.view {
            if !inside(v.roi) {
                return Err(format!(
                    "camera.view {}: roi {} is not inside the frame",
                    v.name, v.roi
                ));
            }
            let [c, r] = v.nozzle_px;
            let [c0, r0, w, h] = v.roi.to_f64();
            let inside_roi = c0 <= c && c < c0 + w && r0 <= r && r < r0 + h;
            if !inside_roi || v.mm_per_px.is_nan() || v.mm_per_px <= 0.0 {
                return Err(format!(
                    "camera.view {}: the nozzle {:?} must lie inside the roi, and mm_per_px be positive",
                    v.name, v.nozzle_px
                ));
            }
        }
        if !inside(self.camera.led_roi) {
            return Err(format!(
                "camera.led_roi {} is not inside the frame",
                self.camera.led_roi
            ));
        }
        if !(1..=24).contains(&self.daq.bits) {
            return Err(format!("daq.bits = {}: must be 1 to 24", self.daq.bits));
        }
        let sensor = self.render.sensor_bits();
        if !(8..=self.render.bit_depth).contains(&sensor) {
            return Err(format!(
                "render.significant_bits = {sensor}: must be 8 to render.bit_depth = {}",
                self.render.bit_depth
            ));
        }
        let hum_ok = self.daq.hum_counts.is_finite()
            && self.daq.hum_counts >= 0.0
            && self.daq.hum_hz.is_finite()
            && self.daq.hum_hz > 0.0;
        if !hum_ok {
            return Err(format!(
                "daq.hum_counts = {} and daq.hum_hz = {}: an amplitude of 0 or more, a positive frequency",
                self.daq.hum_counts, self.daq.hum_hz
            ));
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
