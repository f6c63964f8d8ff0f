//! A synthetic twin of a user's campaign: the synthesiser's parameters
//! ([`SynthConfig`]) for the same rig and campaign, from its setup.toml and
//! run.tomls (camera, views, scales, fps, exposure, DAQ, speeds and
//! repeats), what its frames and logs show (the look, the DAQ's noise, hum,
//! tare and LED levels, the video's and the log's lengths) and what a
//! first run of the pipeline found (zeta, kappa0, the nozzle's tilt).

use crate::config::PipelineConfig;
use crate::measure::RunMeasurement;
use crate::recording::{self, format::layout, Dataset};
use crate::results::Campaign;
use crate::synth::SynthConfig;

use super::look::Look;

/// The twin's kappa0 is drawn log-uniformly within this factor either side
/// of the campaign's (its runs' critical lengths scatter as a lab's do).
const KAPPA0_SPREAD: f64 = 2.0;

/// The smallest or largest of `values` (NaN-free), or `fallback` when empty.
fn range(values: impl IntoIterator<Item = f64>, fallback: [f64; 2]) -> [f64; 2] {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return fallback;
    }
    [
        v.iter().copied().fold(f64::INFINITY, f64::min),
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ]
}

/// The twin's parameters, and notes on what was taken from where (and
/// what could not be measured).
pub fn twin_config(
    campaign: &Campaign,
    cfg: &PipelineConfig,
    look: &Look,
) -> Result<(SynthConfig, Vec<String>), String> {
    let dataset = &campaign.dataset;
    let setup = &dataset.setup;
    let runs: Vec<&RunMeasurement> = campaign
        .outcomes
        .iter()
        .filter_map(|o| match o {
            crate::results::RunOutcome::Ok { run, .. } => Some(&run.measurement),
            _ => None,
        })
        .collect();
    let mut notes = Vec::new();
    let mut twin = SynthConfig::default();
    // The wire, the syrup and the extrusion.
    let zeta = match &campaign.friction {
        Some(Ok(f)) => f.zeta_pa_s,
        _ => {
            let z = cfg.friction.zeta_pa_s.ok_or(
                "zeta could not be fitted on the campaign and pipeline.toml gives none ([friction] zeta_pa_s)",
            )?;
            notes.push(format!("zeta {z} Pa s from pipeline.toml"));
            z
        }
    };
    twin.rig.zeta_pa_s = zeta;
    twin.rig.bending_rigidity_n_mm2 = setup.wire.bending_rigidity_n_mm2;
    twin.rig.extrusion_length_mm = setup.wire.extrusion_length_mm;
    twin.rig.viscosity_pa_s = setup.fluid.viscosity_pa_s;
    twin.rig.density_kg_m3 = setup.fluid.density_kg_m3;
    twin.rig.drag_ratio = cfg.simulation.drag_ratio;
    // The renderer draws the wire as a line of weight d: its measured
    // shadow is that weight, whatever the wire's true diameter.
    twin.rig.diameter_mm = match &look.shadow_px {
        Some(px) => {
            let d: Vec<f64> = px
                .iter()
                .zip(&setup.camera.view)
                .map(|(p, v)| p * v.mm_per_px)
                .collect();
            d.iter().sum::<f64>() / d.len() as f64
        }
        None => setup.wire.diameter_mm,
    };
    let front = setup.camera.front_view();
    let tilt_deg = |v: usize| {
        let t: Vec<f64> = campaign
            .scaled_runs()
            .iter()
            .filter_map(|r| r.run.nozzle_tilt_rad.get(v).copied())
            .collect();
        if t.is_empty() {
            0.0
        } else {
            crate::stats::median(&t).to_degrees()
        }
    };
    twin.rig.nozzle_tilt_deg = [tilt_deg(front), tilt_deg(1 - front)];
    // The campaign: its speeds and repeats, kappa0 about the fitted one.
    let mut speeds: Vec<f64> = runs.iter().map(|m| m.nominal_speed_mm_s).collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    twin.campaign.repeats = speeds
        .iter()
        .map(|s| runs.iter().filter(|m| m.nominal_speed_mm_s == *s).count() as u32)
        .max()
        .unwrap_or(1);
    twin.campaign.speeds_mm_s = speeds;
    let kappa0 = campaign
        .model
        .as_ref()
        .and_then(|m| m.comparison.fitted_kappa0)
        .unwrap_or_else(|| {
            notes.push(format!(
                "kappa0 {} /l from pipeline.toml (the campaign's critical lengths could not fit it)",
                cfg.simulation.kappa0
            ));
            cfg.simulation.kappa0
        });
    twin.campaign.kappa0_range = [kappa0 / KAPPA0_SPREAD, kappa0 * KAPPA0_SPREAD];
    let ratios: Vec<f64> = runs
        .iter()
        .filter_map(|m| Some(m.measured_speed_mm_s? / m.nominal_speed_mm_s - 1.0))
        .collect();
    if let (_, Some(sd)) = crate::stats::mean_std(&ratios) {
        twin.campaign.speed_error = sd.clamp(0.001, 0.05);
    }
    camera(&mut twin, dataset, &runs, look);
    daq(&mut twin, dataset, &runs, &mut notes)?;
    twin.validate("the twin").map_err(|e| {
        format!("the twin's parameters are not a campaign the synthesiser can make: {e}")
    })?;
    Ok((twin, notes))
}

/// The camera and the look: setup.toml's, and the frames'.
fn camera(twin: &mut SynthConfig, dataset: &Dataset, runs: &[&RunMeasurement], look: &Look) {
    let setup = &dataset.setup;
    let c = &mut twin.camera;
    c.fps = setup.camera.fps;
    c.exposure_s = setup.camera.exposure();
    (c.width, c.height) = look.frame_size;
    c.view = setup.camera.view.clone();
    c.led_roi = setup.camera.led.roi;
    let period = 1.0 / c.fps;
    c.pre_roll_s_range = range(runs.iter().map(|m| m.video_edge.time_s), c.pre_roll_s_range);
    // The video after the stop: its frames past the switch-on and the stop.
    let post = runs.iter().filter_map(|m| {
        let files = recording::open_run(dataset, &m.run_id).ok()?;
        Some(files.frame_count as f64 * period - m.video_edge.time_s - m.stop_time_s)
    });
    let [lo, hi] = range(post, c.post_roll_s_range);
    c.post_roll_s_range = [lo.max(period), hi.max(period)];
    let r = &mut twin.render;
    r.bit_depth = look.bit_depth;
    r.significant_bits = (look.bit_depth == 16).then_some(look.sensor_bits);
    r.brightness = look.brightness;
    r.illumination_slope_range = look.slopes;
    r.noise_sigma_range = look.noise_sigma;
    if let Some(f) = look.flicker {
        r.flicker = f;
    }
    if let Some(b) = &look.blur_sigma_px {
        r.blur_sigma_px_range = range(b.iter().copied(), r.blur_sigma_px_range);
    }
    if let Some(p) = look.led_peak {
        r.led_peak = p;
    }
    if let Some(o) = look.outside {
        r.outside = o;
    }
}

/// The DAQ: setup.toml's rate, bits and scale; each log's tare, noise,
/// hum, LED levels and lengths before the switch-on and after the stop.
fn daq(
    twin: &mut SynthConfig,
    dataset: &Dataset,
    runs: &[&RunMeasurement],
    notes: &mut Vec<String>,
) -> Result<(), String> {
    let setup = &dataset.setup;
    let d = &mut twin.daq;
    d.rate_hz = setup.daq.rate_hz;
    d.bits = setup.daq.bits;
    d.load_n_per_count = setup.daq.load_n_per_count;
    d.tare_count_range = range(runs.iter().map(|m| m.tare_count), d.tare_count_range);
    let hums: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|m| m.hum.as_ref())
        .map(|h| (h.amplitude_n / d.load_n_per_count, h.frequency_hz))
        .collect();
    // Hum too weak for some runs' search is still there in the others'.
    if !hums.is_empty() {
        d.hum_counts = crate::stats::median(&hums.iter().map(|h| h.0).collect::<Vec<_>>());
        d.hum_hz = if crate::stats::median(&hums.iter().map(|h| h.1).collect::<Vec<_>>()) > 55.0 {
            60.0
        } else {
            50.0
        };
    } else {
        d.hum_counts = 0.0;
    }
    d.baseline_s_range = range(runs.iter().map(|m| m.daq_edge.time_s), d.baseline_s_range);
    let post: Vec<f64> = runs.iter().map(|m| m.daq_end_s - m.stop_time_s).collect();
    d.post_s = crate::stats::median(&post).max(0.05);
    // The LED's levels from the slowest run's log.
    let m = runs
        .iter()
        .min_by(|a, b| a.nominal_speed_mm_s.total_cmp(&b.nominal_speed_mm_s))
        .ok_or("no run was measured")?;
    let path = layout::daq(&dataset.run_dir(&m.run_id));
    let file = std::fs::File::open(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (log, _) = recording::parse_daq(
        std::io::BufReader::new(file),
        &path,
        setup.daq.bits,
        setup.daq.rate_hz,
        1.0 / setup.camera.fps,
    )
    .map_err(|e| e.to_string())?;
    let edge = m.daq_edge.sample.min(log.led_count.len());
    let (before, after) = log.led_count.split_at(edge);
    if before.is_empty() || after.len() < 10 {
        notes.push(format!(
            "{}: the LED's levels not measured: the synthesiser's",
            path.display()
        ));
    } else {
        d.led_counts = [
            crate::stats::median(before),
            crate::stats::median(&after[5..]),
        ];
    }
    // The load cell's noise from the baseline's successive differences
    // (their plain variance: a robust spread of whole counts is itself
    // quantised), less the hum's share and the rounding's 1/12 count^2,
    // which the twin's DAQ adds again.
    let baseline = &log.load_count[..edge];
    if baseline.len() < 10 {
        return Err(format!(
            "{}: fewer than 10 samples before the LED: no baseline to measure the load cell's noise on",
            path.display()
        ));
    }
    let diff_var = baseline
        .windows(2)
        .map(|w| (w[1] - w[0]).powi(2))
        .sum::<f64>()
        / (2.0 * (baseline.len() - 1) as f64);
    let hum_var = (d.hum_counts * (std::f64::consts::PI * d.hum_hz / d.rate_hz).sin()).powi(2);
    d.load_noise_counts = (diff_var - hum_var - 1.0 / 12.0).max(0.01).sqrt();
    Ok(())
}
