//! The DAQ log of a synthetic run: load-cell and LED counts on the DAQ's own
//! clock, noisy and quantised to whole counts.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::wire::WireMotion;

/// How the DAQ and its sensors behave in one run.
#[derive(Debug, Clone, Copy)]
pub struct DaqLook {
    /// Sample rate (1/s).
    pub rate_hz: f64,
    /// ADC resolution (bits).
    pub bits: u32,
    /// Load-cell scale (N per count).
    pub load_n_per_count: f64,
    /// Count at zero force.
    pub tare_count: f64,
    /// Electrical noise on the load cell (counts, standard deviation).
    pub load_noise_counts: f64,
    /// LED drive counts when off and on.
    pub led_counts: [f64; 2],
    /// Rise time of the LED drive voltage (s).
    pub led_rise_s: f64,
    /// DAQ time of the LED's switch-on (s).
    pub led_daq_time_s: f64,
    /// Length of the log (s), from DAQ time 0.
    pub duration_s: f64,
    /// Mains hum on the load channel: amplitude (counts), frequency (Hz)
    /// and phase at DAQ time 0 (rad).
    pub hum_counts: f64,
    /// The hum's frequency (Hz).
    pub hum_hz: f64,
    /// The hum's phase at DAQ time 0 (rad).
    pub hum_phase_rad: f64,
}

/// One DAQ sample: time on the DAQ clock (s), load count, LED count.
pub type DaqRow = (f64, i64, i64);

/// The whole log of a run.
pub fn daq_log(motion: &WireMotion, look: &DaqLook, rng: &mut impl Rng) -> Vec<DaqRow> {
    let max = f64::from((1u32 << look.bits) - 1);
    let noise = Normal::new(0.0, look.load_noise_counts).expect("finite noise");
    // The LED drive's noise: half a count of a 10-bit DAQ, the same
    // fraction of the range on a deeper one.
    let led_sigma = 0.5 * (f64::from(1u32 << look.bits) / 1024.0).max(1.0);
    let led_noise = Normal::new(0.0, led_sigma).expect("finite noise");
    let omega = std::f64::consts::TAU * look.hum_hz;
    let n = (look.duration_s * look.rate_hz).floor() as usize;
    (0..=n)
        .map(|i| {
            let time = i as f64 / look.rate_hz;
            let t = time - look.led_daq_time_s;
            let hum = look.hum_counts * (omega * time + look.hum_phase_rad).sin();
            let load = look.tare_count
                + motion.force_n(t) / look.load_n_per_count
                + hum
                + noise.sample(rng);
            let [off, on] = look.led_counts;
            let lit = if t <= 0.0 {
                0.0
            } else {
                -(-t / look.led_rise_s).exp_m1()
            };
            let led = off + (on - off) * lit + led_noise.sample(rng);
            (
                time,
                load.round().clamp(0.0, max) as i64,
                led.round().clamp(0.0, max) as i64,
            )
        })
        .collect()
}
