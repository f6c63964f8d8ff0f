//! The load cell's force: tared, scaled, averaged over each frame's
//! exposure, and the motor's stop found from its drop.

use crate::recording::DaqLog;

/// The tare (counts): the mean load count of the baseline, every sample up
/// to a millisecond before the LED's switch-on.
pub fn tare(log: &DaqLog, switch_on_s: f64) -> Option<f64> {
    let baseline: Vec<f64> = log
        .time_s
        .iter()
        .zip(&log.load_count)
        .filter(|(t, _)| **t < switch_on_s - 1e-3)
        .map(|(_, c)| *c)
        .collect();
    (baseline.len() >= 10).then(|| baseline.iter().sum::<f64>() / baseline.len() as f64)
}

/// Mean force (N) over the DAQ-time window `[from_s, to_s]`; where no
/// sample falls inside it (a gap in the log), the value interpolated at its
/// middle.
pub fn mean_force(
    log: &DaqLog,
    tare: f64,
    n_per_count: f64,
    from_s: f64,
    to_s: f64,
) -> Option<f64> {
    let t = &log.time_s;
    let a = t.partition_point(|&x| x < from_s);
    let b = t.partition_point(|&x| x <= to_s);
    if b > a {
        let sum: f64 = log.load_count[a..b].iter().sum();
        return Some((sum / (b - a) as f64 - tare) * n_per_count);
    }
    // Between samples a-1 and a.
    if a == 0 || a >= t.len() {
        return None;
    }
    let mid = 0.5 * (from_s + to_s);
    let w = (mid - t[a - 1]) / (t[a] - t[a - 1]);
    let count = log.load_count[a - 1] + w * (log.load_count[a] - log.load_count[a - 1]);
    Some((count - tare) * n_per_count)
}

/// The motor's stop from the force's drop: where the force falls fastest
/// after the switch-on, the stop is the last sample before the drop has
/// covered a twentieth of its height. Returns the DAQ time (s), or `None`
/// when the force never drops by more than `min_drop_n` (N).
pub fn stop_from_force(
    log: &DaqLog,
    tare: f64,
    n_per_count: f64,
    switch_on_s: f64,
    min_drop_n: f64,
) -> Option<f64> {
    let t = &log.time_s;
    let force = |i: usize| (log.load_count[i] - tare) * n_per_count;
    let start = t.partition_point(|&x| x < switch_on_s);
    // Drops over 10 ms windows: the load cell and motor stop within that.
    let rate = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
    let w = ((0.010 * rate).round() as usize).max(2);
    if t.len() < start + 3 * w {
        return None;
    }
    let mean = |a: usize, b: usize| (a..b).map(force).sum::<f64>() / (b - a) as f64;
    // The two windows' sums slide one sample per step: linear in the log's
    // length, with no copy of it (a 10-million-sample log stays one log).
    let (mut best, mut best_drop) = (None, min_drop_n);
    let (half, far) = (w / 2, w);
    let first = start + w;
    let mut near_sum: f64 = (first - half..first + half).map(force).sum();
    let mut far_sum: f64 = (first + far..first + 2 * far).map(force).sum();
    for i in first..(t.len() - 2 * w) {
        if i > first {
            near_sum += force(i + half - 1) - force(i - half - 1);
            far_sum += force(i + 2 * far - 1) - force(i + far - 1);
        }
        let drop = near_sum / (2 * half) as f64 - far_sum / far as f64;
        if drop > best_drop {
            best_drop = drop;
            best = Some(i);
        }
    }
    let i = best?;
    let before = mean(i.saturating_sub(w).max(start), i);
    let after = mean(i + w, i + 2 * w);
    let level = before - 0.05 * (before - after);
    // Walk back from the middle of the drop to its start.
    let mut j = i + w;
    while j > start && force(j) < level {
        j -= 1;
    }
    Some(t[j])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tare_mean_and_stop_on_a_clean_log() {
        // 1 kHz: baseline 100 counts, LED at 0.2 s, force ramps at 0.4 N/s
        // (200 counts/s at 0.002 N/count), stops at 0.7 s and decays in 8 ms.
        let n_per_count = 0.002;
        let time_s: Vec<f64> = (0..1000).map(|i| i as f64 * 1e-3).collect();
        let load_count = time_s
            .iter()
            .map(|&t| {
                let force = if t < 0.2 {
                    0.0
                } else if t <= 0.7 {
                    0.4 * (t - 0.2)
                } else {
                    0.2 * (-(t - 0.7) / 0.008).exp()
                };
                100.0 + force / n_per_count
            })
            .collect();
        let log = DaqLog {
            time_s,
            load_count,
            led_count: vec![0.0; 1000],
        };
        let tare = tare(&log, 0.2).unwrap();
        assert!((tare - 100.0).abs() < 1e-12);
        // Mean over 0.4 +/- 0.0105 s (21 samples) of a ramp is its middle: 0.08 N.
        let f = mean_force(&log, tare, n_per_count, 0.3895, 0.4105).unwrap();
        assert!((f - 0.08).abs() < 1e-9, "{f}");
        let stop = stop_from_force(&log, tare, n_per_count, 0.2, 0.01).unwrap();
        assert!((stop - 0.7).abs() <= 1e-3, "{stop}");
    }
}
