//! Benchmarks that print tables of speed against error.

use crate::simulate::StepRecord;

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
