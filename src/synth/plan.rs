//! What is drawn at random for each run of a campaign: its speed, initial
//! curvature, plane, sync offset, roll-in and roll-out, and each view's
//! look. Every draw comes from a ChaCha stream chosen by the seed, the run
//! and the purpose ([`stream`]), so a campaign depends on its seed alone.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::render::{Dust, TankEdge};
use super::wire::WireCurvature;
use super::SynthConfig;
use crate::recording::format::View;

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
    /// The wire's curvatures (1/l).
    pub curvature: WireCurvature,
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
    /// Phase of the mains hum on the load channel at DAQ time 0 (rad).
    pub hum_phase_rad: f64,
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
pub(super) fn stream(seed: u64, run: usize, purpose: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((run as u64 + 1) << 32) | purpose);
    rng
}

/// Stream purposes: the plan, the DAQ log, and frame k at `FRAME + k`.
pub(super) const PLAN: u64 = 0;

pub(super) const DAQ: u64 = 1;

pub(super) const FRAME: u64 = 2;

/// The natural curvature's stream: past every frame's.
const NATURAL: u64 = 0xFFFF_FFFF;

pub(super) fn uniform(rng: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

pub(super) fn signed(rng: &mut impl Rng, range: [f64; 2]) -> f64 {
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
                curvature: WireCurvature {
                    kappa0_star: kappa0,
                    natural_star: natural_curvature(cfg, seed, index),
                },
                plane_angle_rad: plane,
                led_video_time_s: uniform(&mut rng, cfg.camera.pre_roll_s_range),
                post_roll_s: uniform(&mut rng, cfg.camera.post_roll_s_range),
                led_daq_time_s: uniform(&mut rng, cfg.daq.baseline_s_range),
                tare_count: uniform(&mut rng, cfg.daq.tare_count_range),
                noise_sigma: uniform(&mut rng, cfg.render.noise_sigma_range),
                views,
                // Drawn last: the draws before it are those of campaigns
                // made before the hum was.
                hum_phase_rad: uniform(&mut rng, [0.0, std::f64::consts::TAU]),
            });
        }
    }
    plans
}

/// A run's natural curvature (1/l): log-uniform in its range, either
/// sign, from a stream of its own (a straight wire draws nothing, so every
/// other draw is the same as before natural curvatures were).
fn natural_curvature(cfg: &SynthConfig, seed: u64, run: usize) -> f64 {
    let [lo, hi] = cfg.campaign.natural_curvature_range;
    if hi == 0.0 {
        return 0.0;
    }
    let mut rng = stream(seed, run, NATURAL);
    let k = (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp();
    if rng.random::<bool>() {
        k
    } else {
        -k
    }
}

pub(super) fn plan_view(cfg: &SynthConfig, view: &View, rng: &mut impl Rng) -> ViewPlan {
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
pub(super) fn lateral_axis(view: &View) -> usize {
    if view.name == "mirror" {
        2
    } else {
        1
    }
}
