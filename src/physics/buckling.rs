//! Whether a force history buckled, and where: the recording format's rule,
//! one for measured and simulated runs alike. A run buckles when its force
//! peaks before the motor's stop and then falls by at least
//! [`DROP_FRACTION`] of the peak before the stop; the extruded length at
//! the peak is the critical length.

use crate::simulate::StepRecord;

/// The fall after the peak, as a fraction of the peak force, that says a
/// run buckled.
pub const DROP_FRACTION: f64 = 0.02;

/// Whether a history that peaks at `peak` and falls to `later_min` after it
/// (same unit) buckled.
pub fn falls_after_peak(peak: f64, later_min: f64) -> bool {
    later_min <= (1.0 - DROP_FRACTION) * peak
}

/// A measured run's force peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredPeak {
    /// Run time of the peak (s).
    pub time_s: f64,
    /// The force at the peak (N).
    pub force_n: f64,
    /// Whether the force falls by [`DROP_FRACTION`] of the peak after it.
    pub buckles: bool,
    /// The force's fall from the peak to its lowest after it, as a
    /// fraction of the peak (the run buckles at [`DROP_FRACTION`] or more).
    pub drop: f64,
    /// Run times (s) between which the force stays within two of the
    /// peak's standard errors of it: where the peak may lie.
    pub time_interval_s: [f64; 2],
    /// The force's standard error at the peak (N).
    pub force_se_n: f64,
}

/// A point of a measured force curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForcePoint {
    /// Run time (s).
    pub time_s: f64,
    /// The force (N).
    pub force_n: f64,
    /// Its standard error (N).
    pub se_n: f64,
}

/// The peak of a measured force curve (time order), the estimator's
/// ([`crate::recording::force_fit`]): the largest point, whether the curve
/// falls by [`DROP_FRACTION`] of it after it, and the times between which
/// the curve stays within two of the peak's standard errors of it.
pub fn measured_peak(curve: &[ForcePoint]) -> MeasuredPeak {
    let Some((peak_i, peak)) = curve
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.force_n.total_cmp(&b.1.force_n))
    else {
        return MeasuredPeak {
            time_s: 0.0,
            force_n: 0.0,
            buckles: false,
            drop: 0.0,
            time_interval_s: [0.0; 2],
            force_se_n: 0.0,
        };
    };
    let after_min = curve[peak_i..]
        .iter()
        .map(|p| p.force_n)
        .fold(f64::INFINITY, f64::min);
    let buckles = peak_i + 1 < curve.len() && falls_after_peak(peak.force_n, after_min);
    let drop = if peak.force_n > 0.0 && after_min.is_finite() {
        (peak.force_n - after_min) / peak.force_n
    } else {
        0.0
    };
    let band = 2.0 * peak.se_n;
    let near = |i: &usize| curve[*i].force_n >= peak.force_n - band;
    let first = (0..=peak_i).rev().take_while(near).last().unwrap_or(peak_i);
    let last = (peak_i..curve.len())
        .take_while(near)
        .last()
        .unwrap_or(peak_i);
    MeasuredPeak {
        time_s: peak.time_s,
        force_n: peak.force_n,
        buckles,
        drop,
        time_interval_s: [curve[first].time_s, curve[last].time_s],
        force_se_n: peak.se_n,
    }
}

/// The force peak of a simulated history: the largest sample refined by the
/// parabola through it and its two neighbours, so the peak's value and time
/// are not limited to the output grid. Returns `(time, force)` (l/U, B/l^2).
pub fn force_peak(records: &[StepRecord]) -> Option<(f64, f64)> {
    let (i, _) = records
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.force.total_cmp(&b.1.force))?;
    if i == 0 || i + 1 >= records.len() {
        return Some((records[i].time, records[i].force));
    }
    let (t0, t1, t2) = (records[i - 1].time, records[i].time, records[i + 1].time);
    let (f0, f1, f2) = (records[i - 1].force, records[i].force, records[i + 1].force);
    // Parabola through three points with unequal spacing.
    let d01 = (f1 - f0) / (t1 - t0);
    let d12 = (f2 - f1) / (t2 - t1);
    let curvature = (d12 - d01) / (t2 - t0);
    if curvature >= 0.0 {
        return Some((t1, f1));
    }
    let slope_at_t1 = d01 + curvature * (t1 - t0);
    let dt = -slope_at_t1 / (2.0 * curvature);
    Some((t1 + dt, f1 + slope_at_t1 * dt + curvature * dt * dt))
}

/// The critical length (l) of a simulated constant-speed history (where
/// L* = t*), by the rule above, with the peak refined by [`force_peak`];
/// `None` when it does not buckle. Also returns the peak force (B/l^2).
pub fn critical_length(records: &[StepRecord]) -> (Option<f64>, f64) {
    let Some(peak_index) = records
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.force.total_cmp(&b.1.force))
        .map(|(i, _)| i)
    else {
        return (None, 0.0);
    };
    let peak = records[peak_index].force;
    let later_min = records[peak_index..]
        .iter()
        .map(|r| r.force)
        .fold(f64::INFINITY, f64::min);
    if peak_index + 1 < records.len() && falls_after_peak(peak, later_min) {
        let (t, f) = force_peak(records).unwrap_or((records[peak_index].time, peak));
        (Some(t), f)
    } else {
        (None, peak)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(time: f64, force: f64) -> StepRecord {
        StepRecord {
            time,
            force,
            energy: 0.0,
            base_curvature: 0.0,
            tip_x: 0.0,
            tip_y: 0.0,
            newton_iterations: 0,
            substeps: 1,
        }
    }

    #[test]
    fn peak_between_samples_of_a_parabola_is_exact() {
        // f = 5 - 2 (t - 1.37)^2 sampled at unequal steps.
        let f = |t: f64| 5.0 - 2.0 * (t - 1.37f64).powi(2);
        let records: Vec<_> = [0.9, 1.1, 1.3, 1.45, 1.7, 2.0]
            .iter()
            .map(|&t| record(t, f(t)))
            .collect();
        let (t, v) = force_peak(&records).unwrap();
        assert!(
            (t - 1.37).abs() < 1e-12 && (v - 5.0).abs() < 1e-12,
            "{t} {v}"
        );
    }

    #[test]
    fn peak_at_the_end_is_the_last_sample() {
        let records: Vec<_> = (0..5).map(|i| record(i as f64, i as f64)).collect();
        assert_eq!(force_peak(&records), Some((4.0, 4.0)));
    }

    #[test]
    fn a_two_percent_fall_after_the_peak_is_buckling_and_one_percent_is_not() {
        let history = |fall: f64| -> Vec<StepRecord> {
            (0..40)
                .map(|i| {
                    let t = i as f64 * 0.5;
                    let f = if t <= 10.0 {
                        t
                    } else {
                        10.0 * (1.0 - fall * (t - 10.0) / 9.5)
                    };
                    record(t, f)
                })
                .collect()
        };
        let (lc, peak) = critical_length(&history(0.021));
        assert!(
            (lc.unwrap() - 10.0).abs() < 0.5 && (peak - 10.0).abs() < 0.5,
            "{lc:?} {peak}"
        );
        assert_eq!(critical_length(&history(0.01)).0, None);
        // Measured: a rise then a 3 % fall is buckling, a plateau is not;
        // the peak's time interval is where the curve is within two of its
        // standard errors of the peak.
        let point = |t: f64, f: f64| ForcePoint {
            time_s: t,
            force_n: f,
            se_n: 0.01,
        };
        let rise_fall: Vec<ForcePoint> = (0..2000)
            .map(|i| {
                let t = i as f64 * 1e-3;
                point(t, if t < 1.5 { t } else { 1.5 - 0.09 * (t - 1.5) })
            })
            .collect();
        let p = measured_peak(&rise_fall);
        assert!(p.buckles && (p.time_s - 1.5).abs() < 0.002, "{p:?}");
        assert!((p.drop - 0.09 * 0.499 / 1.5).abs() < 1e-3, "{p:?}");
        // Within 0.02 N: from 1.48 s on the rise, to 1.5 + 0.02 / 0.09 on the fall.
        let [a, b] = p.time_interval_s;
        assert!((a - 1.48).abs() < 2e-3 && (b - 1.722).abs() < 2e-3, "{p:?}");
        let plateau: Vec<ForcePoint> = (0..2000).map(|i| point(i as f64 * 1e-3, 1.0)).collect();
        assert!(!measured_peak(&plateau).buckles);
    }
}
