//! The load cell's force: tared, scaled, averaged over each frame's
//! exposure, and the motor's stop found from its drop; each in one read of
//! the log as a stream ([`DaqSamples`]), with the same arithmetic as on a
//! log in memory.

use std::ops::ControlFlow;

use crate::recording::{DaqLog, DaqSamples, DaqSummary, RecordingError};

/// The tare (counts): the mean load count of the baseline, every sample up
/// to a millisecond before the LED's switch-on (a log in memory).
pub fn tare(log: &DaqLog, switch_on_s: f64) -> Option<f64> {
    tare_in(log, switch_on_s).ok().flatten()
}

/// [`tare`] of a log read as a stream: it reads only the baseline.
pub fn tare_in(src: &dyn DaqSamples, switch_on_s: f64) -> Result<Option<f64>, RecordingError> {
    Ok(baseline_in(src, switch_on_s)?.map(|b| b.tare_count))
}

/// The load channel before the switch-on, when the force is nought.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline {
    /// The mean load count (counts): the tare.
    pub tare_count: f64,
    /// The counts' standard deviation (counts): the channel's noise, mains
    /// hum included.
    pub sd_count: f64,
}

/// The baseline of a log read as a stream, every sample up to a
/// millisecond before the LED's switch-on: `None` with fewer than 10.
pub fn baseline_in(
    src: &dyn DaqSamples,
    switch_on_s: f64,
) -> Result<Option<Baseline>, RecordingError> {
    let (mut sum, mut n) = (-0.0f64, 0usize);
    // Welford's running variance.
    let (mut mean, mut m2) = (0.0f64, 0.0f64);
    src.for_each_sample(&mut |s| {
        if s.time_s >= switch_on_s - 1e-3 {
            return ControlFlow::Break(());
        }
        sum += s.load;
        n += 1;
        let d = s.load - mean;
        mean += d / n as f64;
        m2 += d * (s.load - mean);
        ControlFlow::Continue(())
    })?;
    Ok((n >= 10).then(|| Baseline {
        tare_count: sum / n as f64,
        sd_count: (m2 / (n - 1) as f64).sqrt(),
    }))
}

/// Mean force (N) over the DAQ-time window `[from_s, to_s]`; where no
/// sample falls inside it (a gap in the log), the value interpolated at its
/// middle (a log in memory).
pub fn mean_force(
    log: &DaqLog,
    tare: f64,
    n_per_count: f64,
    from_s: f64,
    to_s: f64,
) -> Option<f64> {
    let mut means = WindowMeans::new(vec![(from_s, to_s)]);
    for (&t, &c) in log.time_s.iter().zip(&log.load_count) {
        means.push(t, c);
    }
    means.finish(tare, n_per_count)[0]
}

/// Mean forces over many DAQ-time windows, in one read of the log: each
/// window's mean load over the samples inside it, or, where none is (a gap
/// in the log), the load interpolated at its middle between the samples
/// around it; `None` for a window outside the log.
#[derive(Debug, Clone)]
pub struct WindowMeans {
    /// `[from_s, to_s]` per window, both increasing (frames' exposures).
    windows: Vec<(f64, f64)>,
    sums: Vec<f64>,
    counts: Vec<usize>,
    /// Load count interpolated at the middle of an empty window.
    between: Vec<Option<f64>>,
    /// Windows before this one have ended.
    open: usize,
    previous: Option<(f64, f64)>,
}

impl WindowMeans {
    /// For `windows`, each `(from_s, to_s)`, increasing in both.
    pub fn new(windows: Vec<(f64, f64)>) -> Self {
        let m = windows.len();
        Self {
            windows,
            sums: vec![-0.0; m],
            counts: vec![0; m],
            between: vec![None; m],
            open: 0,
            previous: None,
        }
    }

    /// The next sample: DAQ time (s) and load count.
    pub fn push(&mut self, t: f64, load: f64) {
        while self.open < self.windows.len() && self.windows[self.open].1 < t {
            let k = self.open;
            if self.counts[k] == 0 {
                // Every sample so far is before the window: the last one
                // and this one bracket it.
                if let Some((t0, c0)) = self.previous {
                    let (from, to) = self.windows[k];
                    let w = (0.5 * (from + to) - t0) / (t - t0);
                    self.between[k] = Some(c0 + w * (load - c0));
                }
            }
            self.open += 1;
        }
        for k in self.open..self.windows.len() {
            if self.windows[k].0 > t {
                break;
            }
            self.sums[k] += load;
            self.counts[k] += 1;
        }
        self.previous = Some((t, load));
    }

    /// The mean forces (N), per window, of the tared counts.
    pub fn finish(self, tare: f64, n_per_count: f64) -> Vec<Option<f64>> {
        self.sums
            .iter()
            .zip(&self.counts)
            .zip(&self.between)
            .map(|((&sum, &n), between)| {
                let count = if n > 0 {
                    Some(sum / n as f64)
                } else {
                    *between
                };
                count.map(|c| (c - tare) * n_per_count)
            })
            .collect()
    }
}

/// The motor's stop from the force's drop: where the force falls fastest
/// after the switch-on, the stop is the last sample before the drop has
/// covered a twentieth of its height. Returns the DAQ time (s), or `None`
/// when the force never drops by more than `min_drop_n` (N) (a log in
/// memory).
pub fn stop_from_force(
    log: &DaqLog,
    tare: f64,
    n_per_count: f64,
    switch_on_s: f64,
    min_drop_n: f64,
) -> Option<f64> {
    let summary = DaqSummary {
        samples: log.time_s.len(),
        first_s: *log.time_s.first()?,
        last_s: *log.time_s.last()?,
    };
    let mut finder = StopFinder::new(&summary, tare, n_per_count, switch_on_s, min_drop_n);
    for (i, (&t, &c)) in log.time_s.iter().zip(&log.load_count).enumerate() {
        finder.push(i, t, c);
    }
    finder.finish()
}

/// [`stop_from_force`] on a log read as a stream: the drop's two windows
/// slide one sample at a time over a ring of the last `4 w` samples, and
/// the samples around the best drop are kept before the ring drops them.
#[derive(Debug, Clone)]
pub struct StopFinder {
    samples: usize,
    tare: f64,
    n_per_count: f64,
    switch_on_s: f64,
    /// Samples per window (10 ms of the mean rate).
    w: usize,
    /// Index of the first sample at or after the switch-on.
    start: Option<usize>,
    ring_t: Vec<f64>,
    ring_f: Vec<f64>,
    near_sum: f64,
    far_sum: f64,
    best: Option<usize>,
    best_drop: f64,
    /// Forces and times from `kept.0` on, around the best drop.
    kept: Option<(usize, Vec<(f64, f64)>)>,
}

impl StopFinder {
    /// For a log of `summary`'s extent; forces from `tare` (counts) and
    /// `n_per_count` (N per count).
    pub fn new(
        summary: &DaqSummary,
        tare: f64,
        n_per_count: f64,
        switch_on_s: f64,
        min_drop_n: f64,
    ) -> Self {
        // Drops over 10 ms windows: the load cell and motor stop within that.
        let w = ((0.010 * summary.rate_hz()).round() as usize).max(2);
        let ring = 4 * w + 8;
        Self {
            samples: summary.samples,
            tare,
            n_per_count,
            switch_on_s,
            w,
            start: None,
            ring_t: vec![0.0; ring],
            ring_f: vec![0.0; ring],
            near_sum: 0.0,
            far_sum: 0.0,
            best: None,
            best_drop: min_drop_n,
            kept: None,
        }
    }

    fn force(&self, i: usize) -> f64 {
        self.ring_f[i % self.ring_f.len()]
    }

    /// The samples `a..b` still in the ring, as (time, force).
    fn keep(&self, a: usize, b: usize) -> (usize, Vec<(f64, f64)>) {
        let r = self.ring_f.len();
        (
            a,
            (a..b)
                .map(|i| (self.ring_t[i % r], self.ring_f[i % r]))
                .collect(),
        )
    }

    /// The next sample: its index, DAQ time (s) and load count.
    pub fn push(&mut self, j: usize, t: f64, load: f64) {
        let r = self.ring_f.len();
        self.ring_t[j % r] = t;
        self.ring_f[j % r] = (load - self.tare) * self.n_per_count;
        if self.start.is_none() && t >= self.switch_on_s {
            self.start = Some(j);
        }
        let Some(start) = self.start else { return };
        let (w, n) = (self.w, self.samples);
        if n < start + 3 * w {
            return;
        }
        let (half, far) = (w / 2, w);
        let first = start + w;
        // Position i is judged once sample i + 2 far - 1 is in.
        if j + 1 < first + 2 * far {
            return;
        }
        let i = j + 1 - 2 * far;
        if i >= n - 2 * w {
            return;
        }
        if i == first {
            self.near_sum = (first - half..first + half).map(|x| self.force(x)).sum();
            self.far_sum = (first + far..first + 2 * far).map(|x| self.force(x)).sum();
        } else {
            self.near_sum += self.force(i + half - 1) - self.force(i - half - 1);
            self.far_sum += self.force(i + 2 * far - 1) - self.force(i + far - 1);
        }
        let drop = self.near_sum / (2 * half) as f64 - self.far_sum / far as f64;
        if drop > self.best_drop {
            self.best_drop = drop;
            self.best = Some(i);
            self.kept = None;
        }
        // Keep the best's neighbourhood, a window back to two ahead, before
        // the ring drops it (not at once: a best is often beaten within a
        // window, and each keep copies three).
        if let Some(b) = self.best {
            if self.kept.is_none() && j + 1 >= b + 3 * w {
                self.kept = Some(self.keep(b.saturating_sub(w).max(start), b + 2 * w));
            }
        }
    }

    /// The stop's DAQ time (s).
    ///
    /// The walk back from the middle of the drop stops inside the window
    /// before it, so the samples kept are all it needs: were every force
    /// from `i - w` to `i + w` below the level `0.95 before + 0.05 after`,
    /// the mean before the drop would be below the level, hence below the
    /// mean after it, and the near window's mean (inside that stretch) below
    /// the far one's: no drop at `i`.
    pub fn finish(mut self) -> Option<f64> {
        let (i, start) = (self.best?, self.start?);
        let w = self.w;
        if self.kept.is_none() {
            self.kept = Some(self.keep(i.saturating_sub(w).max(start), i + 2 * w));
        }
        let (k0, kept) = self.kept.as_ref()?;
        let f = |x: usize| kept[x - k0].1;
        let mean = |a: usize, b: usize| (a..b).map(f).sum::<f64>() / (b - a) as f64;
        let before = mean(i.saturating_sub(w).max(start), i);
        let after = mean(i + w, i + 2 * w);
        let level = before - 0.05 * (before - after);
        // Walk back from the middle of the drop to its start.
        let mut j = i + w;
        while j > start && j > *k0 && f(j) < level {
            j -= 1;
        }
        Some(kept[j - k0].0)
    }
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

    /// The slice algorithms the streamed ones replace, as they were.
    mod slice {
        pub fn mean_force(
            t: &[f64],
            c: &[f64],
            tare: f64,
            k: f64,
            from: f64,
            to: f64,
        ) -> Option<f64> {
            let a = t.partition_point(|&x| x < from);
            let b = t.partition_point(|&x| x <= to);
            if b > a {
                let sum: f64 = c[a..b].iter().sum();
                return Some((sum / (b - a) as f64 - tare) * k);
            }
            if a == 0 || a >= t.len() {
                return None;
            }
            let mid = 0.5 * (from + to);
            let w = (mid - t[a - 1]) / (t[a] - t[a - 1]);
            Some((c[a - 1] + w * (c[a] - c[a - 1]) - tare) * k)
        }

        pub fn stop(
            t: &[f64],
            c: &[f64],
            tare: f64,
            k: f64,
            on: f64,
            min_drop: f64,
        ) -> Option<f64> {
            let force = |i: usize| (c[i] - tare) * k;
            let start = t.partition_point(|&x| x < on);
            let rate = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
            let w = ((0.010 * rate).round() as usize).max(2);
            if t.len() < start + 3 * w {
                return None;
            }
            let mean = |a: usize, b: usize| (a..b).map(force).sum::<f64>() / (b - a) as f64;
            let (mut best, mut best_drop) = (None, min_drop);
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
            let mut j = i + w;
            while j > start && force(j) < level {
                j -= 1;
            }
            Some(t[j])
        }
    }

    /// Uniform draws in [0, 1), from `seed`.
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        move || rng.random::<f64>()
    }

    /// A random log: noise, a ramp, a drop, spikes and dips of any width,
    /// and, in some, gaps.
    fn random_log(seed: u64) -> DaqLog {
        let mut next = uniform(seed);
        let n = 200 + (next() * 3000.0) as usize;
        let mut t = 0.0;
        let (mut time_s, mut load_count) = (Vec::new(), Vec::new());
        let drop_at = 0.3 + 0.6 * next();
        let mut level = 100.0;
        for i in 0..n {
            t += if next() < 0.01 {
                0.005 * next() + 1e-3
            } else {
                1e-3
            };
            let frac = i as f64 / n as f64;
            level += if frac < drop_at {
                0.2 * next()
            } else {
                -2.0 * next()
            };
            let spike = if next() < 0.02 {
                80.0 * (next() - 0.5)
            } else {
                0.0
            };
            time_s.push(t);
            load_count.push((level + 3.0 * next() + spike).round().max(0.0));
        }
        DaqLog {
            led_count: vec![0.0; n],
            time_s,
            load_count,
        }
    }

    /// A random staircase: levels held for 1 to 40 samples, with steps of
    /// any height and sign, where the windows' sums tie and a best drop is
    /// often beaten.
    fn random_staircase(seed: u64) -> DaqLog {
        let mut next = uniform(seed);
        let n = 300 + (next() * 600.0) as usize;
        let mut load_count = Vec::with_capacity(n);
        while load_count.len() < n {
            let level = (1000.0 * next()).round();
            let hold = 1 + (next() * 40.0) as usize;
            load_count.extend(std::iter::repeat_n(level, hold.min(n - load_count.len())));
        }
        DaqLog {
            time_s: (0..n).map(|i| i as f64 * 1e-3).collect(),
            led_count: vec![0.0; n],
            load_count,
        }
    }

    #[test]
    fn streamed_means_and_stop_are_the_slice_algorithms_bit_for_bit() {
        for seed in 0..600u64 {
            let log = if seed % 2 == 0 {
                random_log(seed)
            } else {
                random_staircase(seed)
            };
            let (t, c) = (&log.time_s, &log.load_count);
            let on = t[t.len() / 10];
            let tare = tare(&log, on).unwrap_or(100.0);
            for min_drop in [0.001, 0.05] {
                let got = stop_from_force(&log, tare, 0.002, on, min_drop);
                let want = slice::stop(t, c, tare, 0.002, on, min_drop);
                assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "seed {seed}");
            }
            // Windows from before the log to after it, narrower and wider
            // than a sample's spacing.
            let end = *t.last().unwrap();
            let mut windows = Vec::new();
            let mut mid = -0.01;
            while mid < end + 0.01 {
                windows.push((
                    mid - 0.0004 * (1.0 + (seed % 7) as f64),
                    mid + 0.0004 * (1.0 + (seed % 7) as f64),
                ));
                mid += 0.0037;
            }
            let mut means = WindowMeans::new(windows.clone());
            for (&ti, &ci) in t.iter().zip(c) {
                means.push(ti, ci);
            }
            for ((from, to), got) in windows.iter().zip(means.finish(tare, 0.002)) {
                let want = slice::mean_force(t, c, tare, 0.002, *from, *to);
                assert_eq!(
                    got.map(f64::to_bits),
                    want.map(f64::to_bits),
                    "seed {seed} window {from}"
                );
            }
        }
    }
}
