//! The load cell's force at any time of a run, at the noise floor the log
//! allows: `force_n` at each frame's time, and the curve the buckling rule
//! reads.
//!
//! The force is smooth but for a few kinks (the motor's start, the peak
//! where the wire buckles, the drop at the stop), and the log's noise is
//! known from the log itself. So the force at a time `t` is the value at
//! `t` of a local quadratic fitted by least squares to the samples within
//! `h` of it, and `h` is chosen per time by the intersection of confidence
//! intervals (ICI: Goldenshluger and Nemirovski 1997, Katkovnik 1999):
//! windows grow by a factor [`WINDOW_GROWTH`] from a few samples, each
//! fit's interval is its estimate plus or minus [`ICI_GAMMA`] standard
//! errors, and the largest window whose interval meets every smaller
//! one's is kept. Where the force is straight (before buckling) the window
//! grows until the noise is averaged over many frame periods; where it
//! turns, it stops before the quadratic's bias exceeds the noise. A
//! quadratic's value at the window's centre has no bias from the force's
//! slope or curvature, only from its third and fourth derivatives.
//!
//! Before that, mains hum (50 or 60 Hz, found in the log, not assumed) is
//! removed: the samples less their running mean over one hum period (which
//! holds no hum) are fitted with a sinusoid whose frequency is searched
//! within a hertz of each candidate, and a sinusoid standing [`HUM_SIGMAS`]
//! standard errors above the noise is subtracted from every sample. The
//! hum is taken as steady over a run (mains drift by hundredths of a hertz
//! over seconds).
//!
//! Long logs are binned first (bins of a thirty-second of the shorter of a
//! frame period and a hum period, each with its sample count as its
//! weight): the same estimates, at a cost and memory set by the run's
//! duration, not by the DAQ's rate.

use std::f64::consts::TAU;

/// Each window is this many times as wide as the one before.
pub const WINDOW_GROWTH: f64 = 1.25;
/// A fit's confidence interval is its estimate +/- this many standard
/// errors (ICI's threshold).
pub const ICI_GAMMA: f64 = 2.0;
/// The fewest samples (bins) a local quadratic is fitted to.
const MIN_BINS: usize = 6;
/// A hum is removed when its amplitude stands this many standard errors
/// above the noise (searched over a few hundred frequencies: a false hum
/// at this level has odds of about one in a million).
pub const HUM_SIGMAS: f64 = 6.0;
/// Samples less their running mean further than this many robust sigmas
/// from nought are the force's kinks, not hum or noise.
const SPIKE_SIGMAS: f64 = 5.0;
/// The mains frequencies looked for (Hz), each within a hertz.
pub const MAINS_HZ: [f64; 2] = [50.0, 60.0];

/// The load cell's samples in time order, each a bin of one or more:
/// run time (s, the bin's mean), tared force (N, its mean) and weight (its
/// sample count).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bins {
    /// Run time (s).
    pub t: Vec<f64>,
    /// Tared force (N).
    pub f: Vec<f64>,
    /// Samples in the bin.
    pub w: Vec<f64>,
}

impl Bins {
    /// How many bins.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// Samples gathered into bins of a fixed width as they come, in time order.
#[derive(Debug, Clone)]
pub struct Binner {
    width_s: f64,
    current: Option<(i64, f64, f64, f64)>,
    bins: Bins,
}

impl Binner {
    /// Bins `width_s` (s) wide; a sample per bin when the samples are
    /// further apart.
    pub fn new(width_s: f64) -> Self {
        Self {
            width_s,
            current: None,
            bins: Bins::default(),
        }
    }

    /// The bin width for frames `period_s` (s) apart: a thirty-second of
    /// the shorter of that and the fastest mains hum's period.
    pub fn width_for(period_s: f64) -> f64 {
        period_s.min(1.0 / MAINS_HZ[1]) / 32.0
    }

    /// One more sample: run time (s) and tared force (N).
    pub fn push(&mut self, t: f64, f: f64) {
        let k = (t / self.width_s).floor() as i64;
        match &mut self.current {
            Some((bin, st, sf, n)) if *bin == k => {
                *st += t;
                *sf += f;
                *n += 1.0;
            }
            _ => {
                self.flush();
                self.current = Some((k, t, f, 1.0));
            }
        }
    }

    fn flush(&mut self) {
        if let Some((_, st, sf, n)) = self.current.take() {
            self.bins.t.push(st / n);
            self.bins.f.push(sf / n);
            self.bins.w.push(n);
        }
    }

    /// The bins.
    pub fn finish(mut self) -> Bins {
        self.flush();
        self.bins
    }
}

/// Mains hum found on the load channel.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Hum {
    /// Its frequency (Hz).
    pub frequency_hz: f64,
    /// Its amplitude (N).
    pub amplitude_n: f64,
    /// Its amplitude over its standard error.
    pub sigmas: f64,
}

/// The force at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceAt {
    /// The estimate (N).
    pub force_n: f64,
    /// Its standard error (N), from the log's noise.
    pub se_n: f64,
    /// The half-width of the window it was fitted over (s).
    pub half_window_s: f64,
}

/// The force estimator of one run's log.
#[derive(Debug, Clone)]
pub struct ForceFit {
    /// The samples, hum removed.
    bins: Bins,
    /// The noise of one sample (N), hum removed.
    noise_n: f64,
    /// The hum removed, if any.
    hum: Option<Hum>,
    /// The widest half-window (s).
    max_half_s: f64,
}

impl ForceFit {
    /// The estimator of `bins` (time order), its windows at most
    /// `max_half_s` (s) either side.
    pub fn new(bins: Bins, max_half_s: f64) -> Self {
        Self::until(bins, max_half_s, f64::INFINITY)
    }

    /// [`ForceFit::new`] of the samples up to run time `end_s` (s): the
    /// motor's stop, after which the force drops (and is no longer the
    /// extrusion's), so that no window reaches past it. The hum is found
    /// on every sample.
    pub fn until(mut bins: Bins, max_half_s: f64, end_s: f64) -> Self {
        let rough = difference_noise(&bins);
        let hum = find_hum(&bins, rough);
        if let Some((h, [a, b])) = hum {
            let omega = TAU * h.frequency_hz;
            for (t, f) in bins.t.iter().zip(bins.f.iter_mut()) {
                let (s, c) = (omega * t).sin_cos();
                *f -= a * c + b * s;
            }
        }
        let keep = bins.t.partition_point(|&t| t <= end_s);
        bins.t.truncate(keep);
        bins.f.truncate(keep);
        bins.w.truncate(keep);
        let noise_n = difference_noise(&bins);
        Self {
            bins,
            noise_n,
            hum: hum.map(|h| h.0),
            max_half_s,
        }
    }

    /// The noise of one sample (N), hum removed.
    pub fn noise_n(&self) -> f64 {
        self.noise_n
    }

    /// The hum removed, if any was found.
    pub fn hum(&self) -> Option<Hum> {
        self.hum
    }

    /// The force at run time `t` (s); `None` outside the log (a few
    /// samples past its end are within it).
    pub fn at(&self, t: f64) -> Option<ForceAt> {
        let b = &self.bins;
        let (first, last) = (*b.t.first()?, *b.t.last()?);
        // A few samples past the last, as far as the fit may reach.
        let reach = 4.0 * (last - first) / b.len().max(2) as f64;
        if !(first..=last + reach).contains(&t) || b.len() < MIN_BINS {
            return None;
        }
        let mut window = Window::around(b, t);
        let mut h = window.grow_to_bins(MIN_BINS);
        let mut best: Option<ForceAt> = None;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        loop {
            if let Some((value, var)) = window.fit(h) {
                let se = self.noise_n * var.sqrt();
                lo = lo.max(value - ICI_GAMMA * se);
                hi = hi.min(value + ICI_GAMMA * se);
                if lo > hi {
                    break;
                }
                best = Some(ForceAt {
                    force_n: value,
                    se_n: se,
                    half_window_s: h,
                });
            }
            if h >= self.max_half_s || window.spans_all() {
                break;
            }
            h = (h * WINDOW_GROWTH).min(self.max_half_s);
            window.grow_to(h);
        }
        best
    }
}

/// The noise of one sample (same unit as the bins): 1.4826 median absolute
/// differences of successive bins, each scaled by its two bins' weights
/// (a difference's variance is the noise's times the sum of 1 / weight).
fn difference_noise(b: &Bins) -> f64 {
    let d: Vec<f64> = (1..b.len())
        .map(|i| (b.f[i] - b.f[i - 1]).abs() / (1.0 / b.w[i] + 1.0 / b.w[i - 1]).sqrt())
        .collect();
    1.4826 * crate::stats::median(&d)
}

/// The bins around one time, their moments accumulated as the window
/// grows outward.
struct Window<'a> {
    b: &'a Bins,
    t: f64,
    /// The window's bins: `lo..hi`.
    lo: usize,
    hi: usize,
    /// Sums of w x^k (k = 0..4) and w x^k f (k = 0..2), x = t_i - t (s).
    s: [f64; 5],
    m: [f64; 3],
}

impl<'a> Window<'a> {
    fn around(b: &'a Bins, t: f64) -> Self {
        let at = b.t.partition_point(|&x| x < t);
        Self {
            b,
            t,
            lo: at,
            hi: at,
            s: [0.0; 5],
            m: [0.0; 3],
        }
    }

    fn add(&mut self, i: usize) {
        let x = self.b.t[i] - self.t;
        let (w, f) = (self.b.w[i], self.b.f[i]);
        let mut p = w;
        for k in 0..5 {
            self.s[k] += p;
            if k < 3 {
                self.m[k] += p * f;
            }
            p *= x;
        }
    }

    fn spans_all(&self) -> bool {
        self.lo == 0 && self.hi == self.b.len()
    }

    /// Take every bin within `h` (s) of the time.
    fn grow_to(&mut self, h: f64) {
        while self.lo > 0 && self.t - self.b.t[self.lo - 1] <= h {
            self.lo -= 1;
            self.add(self.lo);
        }
        while self.hi < self.b.len() && self.b.t[self.hi] - self.t <= h {
            self.add(self.hi);
            self.hi += 1;
        }
    }

    /// Grow by the nearest bins until `n` are in; returns the half-width (s).
    fn grow_to_bins(&mut self, n: usize) -> f64 {
        let mut h: f64 = 0.0;
        while self.hi - self.lo < n && !self.spans_all() {
            let left = (self.lo > 0).then(|| self.t - self.b.t[self.lo - 1]);
            let right = (self.hi < self.b.len()).then(|| self.b.t[self.hi] - self.t);
            match (left, right) {
                (Some(l), Some(r)) if l <= r => h = h.max(l),
                (Some(l), None) => h = h.max(l),
                (_, Some(r)) => h = h.max(r),
                (None, None) => break,
            }
            self.grow_to(h);
        }
        h
    }

    /// The local quadratic's value at the time and its variance over the
    /// noise's (per unit noise variance of one sample), on the window of
    /// half-width `h` (s), in coordinates scaled by `h` so that the 3 x 3
    /// system is well conditioned; `None` when it is singular.
    fn fit(&self, h: f64) -> Option<(f64, f64)> {
        if self.hi - self.lo < MIN_BINS || h <= 0.0 {
            return None;
        }
        let s: [f64; 5] = std::array::from_fn(|k| self.s[k] / h.powi(k as i32));
        let m: [f64; 3] = std::array::from_fn(|k| self.m[k] / h.powi(k as i32));
        let det3 = |a: [[f64; 3]; 3]| {
            a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
        };
        let full = det3([[s[0], s[1], s[2]], [s[1], s[2], s[3]], [s[2], s[3], s[4]]]);
        if full.abs().partial_cmp(&(1e-12 * s[0].powi(3))) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let value = det3([[m[0], s[1], s[2]], [m[1], s[2], s[3]], [m[2], s[3], s[4]]]) / full;
        // The intercept's entry of the inverse: its cofactor over the determinant.
        let var = (s[2] * s[4] - s[3] * s[3]) / full;
        Some((value, var))
    }
}

/// The hum on `b` (noise `noise` per sample), with its fitted cosine and
/// sine amplitudes (same unit) at run time 0; `None` when none stands
/// [`HUM_SIGMAS`] above the noise.
fn find_hum(b: &Bins, noise: f64) -> Option<(Hum, [f64; 2])> {
    let span = b.t.last()? - b.t.first()?;
    if span <= 0.0 || noise.is_nan() || noise <= 0.0 {
        return None;
    }
    let total: f64 = b.w.iter().sum();
    let se = noise * (2.0 / total).sqrt();
    let mut best: Option<(Hum, [f64; 2])> = None;
    for f0 in MAINS_HZ {
        let mut r = less_running_mean(b, 1.0 / f0);
        // The force's kinks (the motor's start, its stop's drop) leave
        // spikes of many noise sigmas in the samples less their running
        // mean, whose broad spectrum would pull the sinusoid: left out.
        let kept: Vec<f64> = r.iter().copied().filter(|x| !x.is_nan()).collect();
        let spread = crate::stats::robust_sigma(&kept);
        for x in r.iter_mut().filter(|x| x.abs() > SPIKE_SIGMAS * spread) {
            *x = f64::NAN;
        }
        let power = |f: f64| sinusoid(b, &r, f).map_or(0.0, |[a, c]| a * a + c * c);
        // A scan finer than the spectrum's resolution, 1 / span, then a
        // golden-section search about the best.
        let step = 0.25 / span;
        let n = (2.0 / step).ceil() as usize;
        let (mut fb, mut pb) = (f0, 0.0);
        for i in 0..=n {
            let f = f0 - 1.0 + i as f64 * step;
            let p = power(f);
            if p > pb {
                (fb, pb) = (f, p);
            }
        }
        let f = golden_max(&power, fb - step, fb + step);
        let Some([a, c]) = sinusoid(b, &r, f) else {
            continue;
        };
        let amplitude = a.hypot(c);
        let sigmas = amplitude / se;
        if sigmas >= HUM_SIGMAS && best.as_ref().is_none_or(|x| amplitude > x.0.amplitude_n) {
            best = Some((
                Hum {
                    frequency_hz: f,
                    amplitude_n: amplitude,
                    sigmas,
                },
                [a, c],
            ));
        }
    }
    best
}

/// Each bin less the weighted mean of the bins within half of `period_s`
/// of it, which holds no hum of that period; NaN where the window runs
/// past the log's ends.
fn less_running_mean(b: &Bins, period_s: f64) -> Vec<f64> {
    let n = b.len();
    let half = 0.5 * period_s;
    let (first, last) = (b.t[0], b.t[n - 1]);
    let (mut lo, mut hi) = (0usize, 0usize);
    let (mut sw, mut swf) = (0.0, 0.0);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let t = b.t[i];
        while hi < n && b.t[hi] <= t + half {
            sw += b.w[hi];
            swf += b.w[hi] * b.f[hi];
            hi += 1;
        }
        while b.t[lo] < t - half {
            sw -= b.w[lo];
            swf -= b.w[lo] * b.f[lo];
            lo += 1;
        }
        let inside = t - half >= first && t + half <= last;
        out.push(if inside { b.f[i] - swf / sw } else { f64::NAN });
    }
    out
}

/// The weighted least-squares cosine and sine amplitudes of `r` (NaNs left
/// out) at frequency `f` (Hz), phases at run time 0.
fn sinusoid(b: &Bins, r: &[f64], f: f64) -> Option<[f64; 2]> {
    let omega = TAU * f;
    let (mut cc, mut cs, mut ss, mut rc, mut rs) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((t, w), &y) in b.t.iter().zip(&b.w).zip(r) {
        if y.is_nan() {
            continue;
        }
        let (s, c) = (omega * t).sin_cos();
        cc += w * c * c;
        cs += w * c * s;
        ss += w * s * s;
        rc += w * y * c;
        rs += w * y * s;
    }
    let det = cc * ss - cs * cs;
    (det > 0.0).then(|| [(rc * ss - rs * cs) / det, (rs * cc - rc * cs) / det])
}

/// The maximum of a unimodal `g` over `[a, b]`, by golden sections.
fn golden_max(g: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut g1, mut g2) = (g(x1), g(x2));
    for _ in 0..30 {
        if g1 < g2 {
            a = x1;
            (x1, g1) = (x2, g2);
            x2 = a + ratio * (b - a);
            g2 = g(x2);
        } else {
            b = x2;
            (x2, g2) = (x1, g1);
            x1 = b - ratio * (b - a);
            g1 = g(x1);
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// A log at `rate` Hz from -0.5 to 2 s of `force(t)` plus noise
    /// `sigma` and a hum of `hum` (amplitude, Hz), binned for frames at 60 fps.
    fn log(
        force: impl Fn(f64) -> f64,
        rate: f64,
        sigma: f64,
        hum: Option<(f64, f64)>,
        seed: u64,
    ) -> Bins {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma).unwrap();
        let mut binner = Binner::new(Binner::width_for(1.0 / 60.0));
        let n = (2.5 * rate) as usize;
        for i in 0..=n {
            let t = -0.5 + i as f64 / rate;
            let h = hum.map_or(0.0, |(a, f)| a * (TAU * f * t + 0.7).sin());
            binner.push(t, force(t) + h + noise.sample(&mut rng));
        }
        binner.finish()
    }

    /// A force like a run's: nought, then a rise that turns over a peak at
    /// 1.4 s and falls (N).
    fn run_force(t: f64) -> f64 {
        if t < 0.0 {
            0.0
        } else {
            0.2 * t - 0.3 * (t - 1.4).max(0.0).powi(2) - 0.04 * (t - 1.4).max(0.0)
        }
    }

    fn rms_error(fit: &ForceFit, force: impl Fn(f64) -> f64) -> f64 {
        let times: Vec<f64> = (1..=110).map(|k| k as f64 / 60.0).collect();
        let sq: f64 = times
            .iter()
            .map(|&t| (fit.at(t).unwrap().force_n - force(t)).powi(2))
            .sum();
        (sq / times.len() as f64).sqrt()
    }

    #[test]
    fn a_straight_force_is_fitted_over_wide_windows_at_the_noise_floor() {
        // A straight line: the quadratic has no bias, the window grows to
        // its cap, and the error is the noise over the samples it holds.
        let line = |t: f64| 0.05 + 0.2 * t;
        let bins = log(line, 1000.0, 0.002, None, 1);
        let fit = ForceFit::new(bins, 0.5);
        assert!(
            (fit.noise_n() / 0.002 - 1.0).abs() < 0.1,
            "{}",
            fit.noise_n()
        );
        let at = fit.at(1.0).unwrap();
        assert!(at.half_window_s > 0.3, "{at:?}");
        // Three standard errors: a quadratic's centre value over 2 h of
        // samples has a variance 9/4 of their mean's.
        let floor = 1.5 * 0.002 / (2.0 * at.half_window_s * 1000.0).sqrt();
        assert!(
            (at.se_n / floor - 1.0).abs() < 0.1,
            "{at:?} against {floor}"
        );
        assert!((at.force_n - line(1.0)).abs() < 3.0 * at.se_n, "{at:?}");
    }

    #[test]
    fn where_the_force_turns_the_window_shrinks_and_the_error_stays_small() {
        let sigma = 0.002;
        let fit = ForceFit::new(log(run_force, 1000.0, sigma, None, 2), 0.5);
        let far = fit.at(0.7).unwrap();
        let near = fit.at(1.45).unwrap();
        assert!(near.half_window_s < far.half_window_s, "{near:?} {far:?}");
        // Within 1 % of the RMS force, far within it.
        let rms: f64 = ((1..=110)
            .map(|k| run_force(k as f64 / 60.0).powi(2))
            .sum::<f64>()
            / 110.0)
            .sqrt();
        let e = rms_error(&fit, run_force);
        assert!(e < 0.003 * rms, "{e} against an RMS force of {rms}");
    }

    #[test]
    fn mains_hum_is_found_and_removed_at_50_or_60_hz() {
        let sigma = 0.002;
        let quiet = rms_error(
            &ForceFit::new(log(run_force, 2000.0, sigma, None, 3), 0.5),
            run_force,
        );
        for f in [50.0, 60.0, 49.93] {
            let fit = ForceFit::new(
                log(run_force, 2000.0, sigma, Some((2.0 * sigma, f)), 3),
                0.5,
            );
            let hum = fit.hum().expect("a hum of 2 noise sigmas is found");
            assert!((hum.frequency_hz - f).abs() < 0.01, "{hum:?} at {f}");
            assert!(
                (hum.amplitude_n / (2.0 * sigma) - 1.0).abs() < 0.05,
                "{hum:?}"
            );
            assert!(
                (fit.noise_n() / sigma - 1.0).abs() < 0.1,
                "{}",
                fit.noise_n()
            );
            // The same forces as without it (within their noise).
            let e = rms_error(&fit, run_force);
            assert!(
                e < 1.5 * quiet,
                "{e} with hum at {f} Hz against {quiet} without"
            );
        }
        // No hum is invented.
        for seed in 0..5 {
            let fit = ForceFit::new(log(run_force, 2000.0, sigma, None, 10 + seed), 0.5);
            assert!(fit.hum().is_none(), "{:?}", fit.hum());
        }
    }

    #[test]
    fn a_long_log_binned_gives_the_samples_estimates() {
        // 100 kHz binned into bins of 0.52 ms against the same force at 1 kHz
        // with the noise each bin's mean has.
        let fine = log(run_force, 100_000.0, 0.02, None, 4);
        assert!(fine.len() < 6000, "{} bins", fine.len());
        let inner = &fine.w[1..fine.len() - 1];
        assert!(
            inner.iter().all(|&w| (51.0..=53.0).contains(&w)),
            "{inner:?}"
        );
        let fit = ForceFit::new(fine, 0.5);
        assert!(
            (fit.noise_n() / 0.02 - 1.0).abs() < 0.1,
            "{}",
            fit.noise_n()
        );
        // The same noise per unit time as 1 kHz at 0.002 N.
        let coarse = ForceFit::new(log(run_force, 1000.0, 0.002, None, 4), 0.5);
        let (e, e_coarse) = (rms_error(&fit, run_force), rms_error(&coarse, run_force));
        assert!(e < 1.3 * e_coarse, "{e} binned, {e_coarse} at 1 kHz");
    }

    #[test]
    fn outside_the_log_there_is_no_force() {
        let fit = ForceFit::new(log(run_force, 1000.0, 0.002, None, 5), 0.5);
        assert!(fit.at(-0.6).is_none());
        assert!(fit.at(2.01).is_none());
        assert!(fit.at(2.002).is_some());
        assert!(fit.at(2.0).is_some());
    }
}
