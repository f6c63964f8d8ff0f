//! Each run's force peak and critical length, and on dimensionless axes
//! with its own bending length `l = (B / (zeta U))^(1/3)`: times by `l / U`,
//! forces by `B / l^2`, energies by `B / l`, lengths by `l`. The
//! dimensional part needs no zeta; the scales need it.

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

/// A run's scales, from zeta.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales {
    /// `l = (B / (zeta U))^(1/3)` (mm).
    pub bending_length_mm: f64,
    /// Time scale l/U (s).
    pub time_scale_s: f64,
    /// Force scale B/l^2 (N).
    pub force_scale_n: f64,
    /// Energy scale B/l (N mm).
    pub energy_scale_n_mm: f64,
    /// 95 % interval of l (mm): from zeta's interval and the speed's
    /// (1.96 standard errors), the two added at their worst.
    pub bending_length_interval_mm: [f64; 2],
}

impl Scales {
    /// The scales of a run at speed `u` (mm/s) of a wire of rigidity `b`
    /// (N mm^2) in a fluid of friction `zeta` (N s/mm^2).
    pub fn new(b_n_mm2: f64, zeta_n_s_mm2: f64, u_mm_s: f64) -> Self {
        Self::with_interval(b_n_mm2, zeta_n_s_mm2, [zeta_n_s_mm2; 2], u_mm_s, 0.0)
    }

    /// As [`Scales::new`], with zeta's 95 % interval (N s/mm^2) and the
    /// speed's standard error (mm/s) for the interval of l.
    pub fn with_interval(
        b_n_mm2: f64,
        zeta_n_s_mm2: f64,
        zeta_interval: [f64; 2],
        u_mm_s: f64,
        u_se_mm_s: f64,
    ) -> Self {
        let l = master::bending_length_mm(b_n_mm2, zeta_n_s_mm2, u_mm_s);
        let du = 1.96 * u_se_mm_s;
        // l falls as zeta U grows.
        let lo = master::bending_length_mm(b_n_mm2, zeta_interval[1], u_mm_s + du);
        let hi = master::bending_length_mm(b_n_mm2, zeta_interval[0], (u_mm_s - du).max(1e-9));
        Self {
            bending_length_mm: l,
            time_scale_s: l / u_mm_s,
            force_scale_n: b_n_mm2 / (l * l),
            energy_scale_n_mm: b_n_mm2 / l,
            bending_length_interval_mm: [lo.min(l), hi.max(l)],
        }
    }
}

/// A run's speed, force peak and buckling, and its scales once zeta is known.
#[derive(Debug, Clone)]
pub struct Scaled {
    /// The speed used (mm/s): measured, or nominal when it could not be measured.
    pub speed_mm_s: f64,
    /// Which of the two.
    pub speed_source: SpeedSource,
    /// The force peak; `None` when it cannot be decided (`undecided` says why).
    pub peak: Option<buckling::MeasuredPeak>,
    /// Why the peak and the buckling cannot be decided.
    pub undecided: Option<String>,
    /// A warning on a decision close to its rule (a borderline buckling).
    pub note: Option<String>,
    /// Extruded length at the peak (mm).
    pub peak_length_mm: Option<f64>,
    /// Extruded lengths (mm) at the ends of the peak's time interval.
    pub peak_length_interval_mm: Option<[f64; 2]>,
    /// The scales; `None` while zeta is unknown.
    pub scales: Option<Scales>,
}

impl Scaled {
    /// Whether the run buckles (the force peaks before the stop and falls
    /// by [`buckling::DROP_FRACTION`] of the peak before it); `false` when
    /// it cannot be decided.
    pub fn buckles(&self) -> bool {
        self.peak.is_some_and(|p| p.buckles)
    }

    /// The critical length (mm), for a run that buckles.
    pub fn critical_length_mm(&self) -> Option<f64> {
        self.buckles().then_some(self.peak_length_mm).flatten()
    }

    /// The critical length over l, for a run that buckles, once zeta is known.
    pub fn critical_length_star(&self) -> Option<f64> {
        Some(self.critical_length_mm()? / self.scales?.bending_length_mm)
    }

    /// The peak force over B/l^2.
    pub fn peak_force_star(&self) -> Option<f64> {
        Some(self.peak?.force_n / self.scales?.force_scale_n)
    }

    /// 95 % interval of the critical length over l: the lengths where the
    /// peak may lie, over l's interval.
    pub fn critical_length_star_interval(&self) -> Option<[f64; 2]> {
        let lc = self.critical_length_mm()?;
        let [a, b] = self.peak_length_interval_mm.unwrap_or([lc; 2]);
        let [lo, hi] = self.scales?.bending_length_interval_mm;
        Some([a.min(lc) / hi, b.max(lc) / lo])
    }

    /// 95 % interval of the peak force over B/l^2 (F l^2 / B), from l's.
    pub fn peak_force_star_interval(&self) -> Option<[f64; 2]> {
        let f = self.peak?.force_n;
        let s = self.scales?;
        let b = s.force_scale_n * s.bending_length_mm * s.bending_length_mm;
        let [lo, hi] = s.bending_length_interval_mm;
        Some([f * lo * lo / b, f * hi * hi / b])
    }
}

/// A run that falls after its peak by this fraction of the buckling rule's
/// drop, or more, without buckling, is borderline (warned).
const BORDERLINE: f64 = 0.25;

/// A length at the force peak beyond the extrusion length by more than this
/// fraction is implausible (a wrong scale).
const EXTRUSION_TOLERANCE: f64 = 0.05;

/// A run's speed and force peak (no zeta needed), for a wire extruded to
/// `extrusion_length_mm` (mm).
pub fn peak(r: &RunResult, extrusion_length_mm: f64) -> Scaled {
    let m = &r.measurement;
    let (speed, source) = match m.measured_speed_mm_s {
        Some(u) if u.is_finite() && u > 0.0 => (u, SpeedSource::Measured),
        _ => (m.nominal_speed_mm_s, SpeedSource::Nominal),
    };
    // A log that ends before the stop may hide the peak or the fall after it.
    let undecided = (m.daq_end_s < m.stop_time_s).then(|| {
        format!(
            "the DAQ log ends at {:.3} s, before the motor's stop at {:.3} s: whether and where the run buckles cannot be decided",
            m.daq_end_s, m.stop_time_s
        )
    });
    let peak = undecided
        .is_none()
        .then(|| buckling::measured_peak(&m.force_curve));
    let lengths: Vec<(f64, f64)> = r
        .frames
        .iter()
        .filter_map(|f| Some((f.measurement.time_s, f.measurement.length_mm?)))
        .collect();
    let mut peak_length_mm = peak.and_then(|p| master::interpolate(&lengths, p.time_s));
    let at = |t: f64| {
        master::interpolate(&lengths, t)
            .or_else(|| lengths.last().filter(|l| t >= l.0).map(|l| l.1))
    };
    // Where the peak may lie in the force, and where the frames may lie
    // in time against the force (the sync's uncertainty).
    let u = m.sync_uncertainty_s;
    let peak_length_interval_mm =
        peak.and_then(|p| Some([at(p.time_interval_s[0] - u)?, at(p.time_interval_s[1] + u)?]));
    let mut undecided = undecided;
    if let Some(l) =
        peak_length_mm.filter(|&l| l > extrusion_length_mm * (1.0 + EXTRUSION_TOLERANCE))
    {
        undecided = Some(format!(
            "the length at the force peak, {l:.1} mm, exceeds the extrusion length {extrusion_length_mm} mm: check mm_per_px; no critical length"
        ));
        peak_length_mm = None;
    }
    let note = peak
        .filter(|p| {
            // A fall larger than a quarter of the rule's and than the
            // smoothed force's noise (3 standard errors of each end).
            let noise = 3.0 * std::f64::consts::SQRT_2 * p.force_se_n / p.force_n;
            !p.buckles && p.drop >= BORDERLINE * buckling::DROP_FRACTION && p.drop > noise
        })
        .map(|p| {
            format!(
                "borderline: the force falls {:.2} % after its peak, under the {:.0} % that says it buckled",
                100.0 * p.drop,
                100.0 * buckling::DROP_FRACTION
            )
        });
    Scaled {
        speed_mm_s: speed,
        speed_source: source,
        note,
        peak_length_mm,
        peak_length_interval_mm,
        peak,
        undecided,
        scales: None,
    }
}

/// A processed run with its peak and scales: what every campaign-level stage reads.
#[derive(Debug, Clone, Copy)]
pub struct ScaledRun<'a> {
    /// The run's measurement and physics.
    pub run: &'a RunResult,
    /// Its peak and scales.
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

    fn star(&self, c: Curve, scale: impl Fn(&Scales) -> f64) -> Curve {
        let Some(s) = self.scaled.scales else {
            return Curve::new();
        };
        c.iter()
            .map(|(t, v)| (t / s.time_scale_s, v / scale(&s)))
            .collect()
    }

    /// `(t U / l, F l^2 / B)`; empty while zeta is unknown.
    pub fn force_star(&self) -> Curve {
        self.star(self.force(), |s| s.force_scale_n)
    }

    /// `(t U / l, K l / B)`; empty while zeta is unknown.
    pub fn energy_star(&self) -> Curve {
        self.star(self.energy(), |s| s.energy_scale_n_mm)
    }
}
