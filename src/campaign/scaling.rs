//! Each run on dimensionless axes, with its own bending length
//! `l = (B / (zeta U))^(1/3)`: times by `l / U`, forces by `B / l^2`,
//! energies by `B / l`; its force peak and, when it buckles, its critical
//! length `L_cr / l`.

use crate::campaign::master::{self, Curve};
use crate::physics::{buckling, RunResult};

/// Which speed scales a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedSource {
    /// Fitted to the video's extruded lengths.
    Measured,
    /// run.toml's nominal speed: the video gave none.
    Nominal,
}

impl SpeedSource {
    /// The `speed_source` column of `summary.csv`.
    pub fn name(self) -> &'static str {
        match self {
            SpeedSource::Measured => "measured",
            SpeedSource::Nominal => "nominal",
        }
    }
}

/// A run's scales, force peak and buckling.
#[derive(Debug, Clone)]
pub struct Scaled {
    /// The speed used (mm/s): measured, or nominal when it could not be measured.
    pub speed_mm_s: f64,
    /// Which of the two.
    pub speed_source: SpeedSource,
    /// `l = (B / (zeta U))^(1/3)` (mm).
    pub bending_length_mm: f64,
    /// Time scale l/U (s).
    pub time_scale_s: f64,
    /// Force scale B/l^2 (N).
    pub force_scale_n: f64,
    /// Energy scale B/l (N mm).
    pub energy_scale_n_mm: f64,
    /// Run time of the force peak (s), from the DAQ at its rate.
    pub peak_time_s: f64,
    /// The force at the peak (N).
    pub peak_force_n: f64,
    /// Whether the run buckles (the force peaks before the stop and falls
    /// by [`buckling::DROP_FRACTION`] of the peak before it).
    pub buckles: bool,
    /// Extruded length at the peak (mm).
    pub peak_length_mm: Option<f64>,
}

impl Scaled {
    /// The critical length over l, for a run that buckles.
    pub fn critical_length_star(&self) -> Option<f64> {
        self.buckles
            .then_some(self.peak_length_mm? / self.bending_length_mm)
    }
}

/// Scale a run with zeta (N s/mm^2) and the wire's rigidity B (N mm^2).
pub fn scale(r: &RunResult, zeta_n_s_mm2: f64, b_n_mm2: f64) -> Scaled {
    let m = &r.measurement;
    let (speed, source) = match m.measured_speed_mm_s {
        Some(u) if u.is_finite() && u > 0.0 => (u, SpeedSource::Measured),
        _ => (m.nominal_speed_mm_s, SpeedSource::Nominal),
    };
    let l = master::bending_length_mm(b_n_mm2, zeta_n_s_mm2, speed);
    let peak = buckling::measured_peak(&m.force_series);
    let lengths: Vec<(f64, f64)> = r
        .frames
        .iter()
        .filter_map(|f| Some((f.measurement.time_s, f.measurement.length_mm?)))
        .collect();
    Scaled {
        speed_mm_s: speed,
        speed_source: source,
        bending_length_mm: l,
        time_scale_s: l / speed,
        force_scale_n: b_n_mm2 / (l * l),
        energy_scale_n_mm: b_n_mm2 / l,
        peak_time_s: peak.time_s,
        peak_force_n: peak.force_n,
        buckles: peak.buckles,
        peak_length_mm: master::interpolate(&lengths, peak.time_s),
    }
}

/// A processed run with its scales: what every campaign-level stage reads.
#[derive(Debug, Clone, Copy)]
pub struct ScaledRun<'a> {
    /// The run's measurement and physics.
    pub run: &'a RunResult,
    /// Its scales.
    pub scaled: &'a Scaled,
}

impl ScaledRun<'_> {
    /// The run's id.
    pub fn id(&self) -> &str {
        &self.run.measurement.run_id
    }

    /// `(t, F)` in s and N over the frames.
    pub fn force(&self) -> Curve {
        self.run
            .frames
            .iter()
            .filter_map(|f| Some((f.measurement.time_s, f.measurement.force_n?)))
            .collect()
    }

    /// `(t, K)` in s and N mm over the frames with an energy.
    pub fn energy(&self) -> Curve {
        self.run
            .frames
            .iter()
            .filter_map(|f| Some((f.measurement.time_s, f.energies?.energy_n_mm)))
            .collect()
    }

    fn star(&self, c: Curve, scale: f64) -> Curve {
        c.iter()
            .map(|(t, v)| (t / self.scaled.time_scale_s, v / scale))
            .collect()
    }

    /// `(t U / l, F l^2 / B)`.
    pub fn force_star(&self) -> Curve {
        self.star(self.force(), self.scaled.force_scale_n)
    }

    /// `(t U / l, K l / B)`.
    pub fn energy_star(&self) -> Curve {
        self.star(self.energy(), self.scaled.energy_scale_n_mm)
    }
}
