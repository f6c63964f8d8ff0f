//! Clamped-free (cantilever) beam modes on [0, 1].
//!
//! `phi_n(xi) = cosh(b xi) - cos(b xi) - sigma_n (sinh(b xi) - sin(b xi))`,
//! `sigma_n = (cosh b + cos b) / (sinh b + sin b)`, `b = beta_n` the n-th
//! root of `1 + cos(b) cosh(b) = 0`. They vanish with their slope at 0 (the
//! clamp), have zero curvature and shear at 1 (the free tip), and are
//! orthonormal on [0, 1].
//!
//! Written as above, `cosh` and `sigma sinh` are each about `e^b / 2`
//! (5e12 at n = 10) and cancel to a number of order one: about 12 digits
//! are lost. Here the growing exponentials are combined first:
//! `cosh x - sigma sinh x = (1 - sigma) e^x / 2 + (1 + sigma) e^-x / 2`, and
//! `(1 - sigma) = (sin b - cos b - e^-b) / (sinh b + sin b)` has no
//! cancellation, so `(1 - sigma) e^(b xi)` is computed as
//! `(sin b - cos b - e^-b) * 2 e^(b (xi - 1)) / (1 - e^(-2b) + 2 e^-b sin b)`,
//! every factor of order one.

/// Most modes the pipeline fits.
pub const MAX_MODES: usize = 10;

/// The n-th root (n from 1) of `1 + cos(b) cosh(b) = 0`, to machine precision.
pub fn beta(n: usize) -> f64 {
    assert!(n >= 1, "modes are numbered from 1");
    // cos b + 1 / cosh b = 0 has the same roots and no overflow; Newton
    // from the asymptote (2n - 1) pi / 2.
    let mut b = (2 * n - 1) as f64 * std::f64::consts::FRAC_PI_2;
    if n == 1 {
        b = 1.875;
    }
    for _ in 0..50 {
        let f = b.cos() + 1.0 / b.cosh();
        let df = -b.sin() - b.sinh() / b.cosh().powi(2);
        let step = f / df;
        b -= step;
        if step.abs() <= 1e-16 * b {
            break;
        }
    }
    b
}

/// The first [`MAX_MODES`] eigenvalues.
pub fn betas() -> [f64; MAX_MODES] {
    std::array::from_fn(|i| beta(i + 1))
}

/// One mode, ready to evaluate.
#[derive(Debug, Clone, Copy)]
pub struct Mode {
    /// Its number n, from 1.
    pub n: usize,
    /// Its eigenvalue beta_n, the n-th root of 1 + cos b cosh b = 0.
    pub beta: f64,
    sigma: f64,
    /// `(sin b - cos b - e^-b) / (1 - e^-2b + 2 e^-b sin b)`: (1 - sigma) e^b / 2.
    grow: f64,
    /// `beta_n - (n - 1/2) pi`: -0.0183 at n = 2, then falling as e^-beta.
    offset: f64,
    /// `e^(-(n - 1/2) pi)`, where [`eval_all`] starts the growing
    /// exponentials of the modes from this one on.
    growth_base: f64,
    /// `e^-beta`, the growing exponential at the clamp.
    growth_at_zero: f64,
}

/// `e^-pi`, the step of [`eval_all`]'s growing exponentials from mode to
/// mode (`(-PI).exp()` to the last bit: a test checks).
const E_MINUS_PI: f64 = 0.043_213_918_263_772_26;

impl Mode {
    /// Mode `n` (1-based).
    pub fn new(n: usize) -> Self {
        let b = beta(n);
        let e = (-b).exp();
        let sigma = (b.cosh() + b.cos()) / (b.sinh() + b.sin());
        let grow = (b.sin() - b.cos() - e) / (1.0 - e * e + 2.0 * e * b.sin());
        Self {
            n,
            beta: b,
            sigma,
            grow,
            offset: b - (n as f64 - 0.5) * std::f64::consts::PI,
            growth_base: (-((n as f64 - 0.5) * std::f64::consts::PI)).exp(),
            growth_at_zero: e,
        }
    }

    /// [`Mode::eval`] from the mode's sine, cosine and two exponentials:
    /// `sin(b xi)`, `cos(b xi)`, `e^(-b xi)` and `e^(b (xi - 1))`.
    #[inline]
    fn combine(&self, sin: f64, cos: f64, decay: f64, growth: f64) -> [f64; 3] {
        let (b, s) = (self.beta, self.sigma);
        // (1 - sigma) e^(b xi) / 2 and (1 + sigma) e^(-b xi) / 2.
        let up = self.grow * growth;
        let down = 0.5 * (1.0 + s) * decay;
        [
            up + down - cos + s * sin,
            b * (up - down + sin + s * cos),
            b * b * (up + down + cos - s * sin),
        ]
    }

    /// `[phi, dphi/dxi, d2phi/dxi2]` at `xi`, stably.
    pub fn eval(&self, xi: f64) -> [f64; 3] {
        let p = self.parts(xi);
        self.combine(p.sin, p.cos, p.decay, p.growth)
    }

    /// This mode's [`Parts`] at `xi`, on its own.
    fn parts(&self, xi: f64) -> Parts {
        let bx = self.beta * xi;
        let (sin, cos) = bx.sin_cos();
        Parts {
            sin,
            cos,
            decay: (-bx).exp(),
            growth: (self.beta * (xi - 1.0)).exp(),
        }
    }

    /// The integrals from 0 to `xi` of `phi'(t) cos(b t)` and `phi'(t)
    /// sin(b t)` (dimensionless), in closed form, for `0 <= b < beta`
    /// (`sin_cos_b` is `(sin(b xi), cos(b xi))`): `phi'` is a sum of
    /// `e^(beta (t - 1))`, `e^(-beta t)`, `sin(beta t)` and `cos(beta t)`,
    /// each of whose products with `cos(b t)` and `sin(b t)` integrates to
    /// elementary functions, every one bounded (no growing exponential
    /// stands alone). For `b = 0` the first is `phi(xi)`.
    pub fn slope_moments(&self, xi: f64, b: f64, sin_cos_b: (f64, f64)) -> (f64, f64) {
        self.eval_with_moments(self.parts(xi), b, sin_cos_b).1
    }

    /// [`Mode::eval`] and [`Mode::slope_moments`] at once, from the mode's
    /// [`Parts`] at `xi` ([`parts_all`]).
    pub fn eval_with_moments(
        &self,
        parts: Parts,
        b: f64,
        sin_cos_b: (f64, f64),
    ) -> ([f64; 3], (f64, f64)) {
        let beta = self.beta;
        let (sb, cb) = sin_cos_b;
        let Parts {
            sin: sn,
            cos: cs,
            decay,
            growth: grow_end,
        } = parts;
        let r2 = beta * beta + b * b;
        let grow_start = self.growth_at_zero;
        let values = self.combine(sn, cs, decay, grow_end);
        // e^(beta (t - 1)) and e^(-beta t) against cos(b t) and sin(b t).
        let up_c = (grow_end * (beta * cb + b * sb) - grow_start * beta) / r2;
        let up_s = (grow_end * (beta * sb - b * cb) + grow_start * b) / r2;
        let down_c = (decay * (-beta * cb + b * sb) + beta) / r2;
        let down_s = (decay * (-beta * sb - b * cb) + b) / r2;
        // sin and cos of (beta -+ b) xi, and their integrals.
        let (p, q) = (beta - b, beta + b);
        let (sp, cp) = (sn * cb - cs * sb, cs * cb + sn * sb);
        let (sq, cq) = (sn * cb + cs * sb, cs * cb - sn * sb);
        let sin_cos = 0.5 * ((1.0 - cp) / p + (1.0 - cq) / q);
        let cos_cos = 0.5 * (sp / p + sq / q);
        let sin_sin = 0.5 * (sp / p - sq / q);
        let cos_sin = 0.5 * ((1.0 - cq) / q - (1.0 - cp) / p);
        let down = 0.5 * (1.0 + self.sigma);
        let moments = (
            beta * (self.grow * up_c - down * down_c + sin_cos + self.sigma * cos_cos),
            beta * (self.grow * up_s - down * down_s + sin_sin + self.sigma * cos_sin),
        );
        (values, moments)
    }

    /// The textbook form, for comparison only: loses ~12 digits at n = 10.
    pub fn eval_textbook(&self, xi: f64) -> f64 {
        let bx = self.beta * xi;
        bx.cosh() - bx.cos() - self.sigma * (bx.sinh() - bx.sin())
    }
}

/// The first `n` modes.
pub fn modes(n: usize) -> Vec<Mode> {
    (1..=n).map(Mode::new).collect()
}

/// The first [`MAX_MODES`] modes, made once: every mode fit takes its
/// modes from here (each [`Mode::new`] finds its eigenvalue by Newton's
/// method, and a run's fits made them thousands of times).
pub fn first_modes() -> &'static [Mode; MAX_MODES] {
    static MODES: std::sync::OnceLock<[Mode; MAX_MODES]> = std::sync::OnceLock::new();
    MODES.get_or_init(|| std::array::from_fn(|i| Mode::new(i + 1)))
}

/// `modes[k].eval(xi)` into `out[k]` for every k, sharing the work of
/// modes 2, 3, ... when they follow each other.
///
/// Evaluated one by one, every mode costs a sine, a cosine and two
/// exponentials, and they were most of a mode fit's time (each fit builds
/// a design matrix of up to 10 modes on 300 rows). But `beta_n = (n - 1/2)
/// pi + d_n` with `d_n` small (-0.018 at n = 2, 7.8e-4 at 3, then falling
/// as `e^-beta_n`): so `sin` and `cos` of `(n - 1/2) pi xi` come from one
/// rotation by `pi xi` per mode, `e^(-(n - 1/2) pi xi)` from one product
/// by `e^(-pi xi)` (and the same in `1 - xi` for the growing
/// exponential), and the small remainder `d_n xi` enters by its Taylor
/// series, exact to rounding at these sizes. Ten modes take two sines
/// and cosines and three exponentials instead of ten and twenty; the values
/// agree with [`Mode::eval`] to a few units in the last place of the
/// largest term (1e-14 of each mode's scale; the test asks 1e-13).
pub fn eval_all(modes: &[Mode], xi: f64, out: &mut [[f64; 3]]) {
    assert_eq!(modes.len(), out.len(), "a value per mode");
    let mut parts = [Parts::default(); MAX_MODES];
    let parts = &mut parts[..modes.len()];
    parts_all(modes, xi, parts);
    for ((o, m), p) in out.iter_mut().zip(modes).zip(parts.iter()) {
        *o = m.combine(p.sin, p.cos, p.decay, p.growth);
    }
}

/// What a mode is made of at `xi`: `sin(beta xi)`, `cos(beta xi)`,
/// `e^(-beta xi)` and `e^(beta (xi - 1))`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Parts {
    sin: f64,
    cos: f64,
    decay: f64,
    growth: f64,
}

/// Every mode's [`Parts`] at `xi`, sharing the work as [`eval_all`] says.
pub fn parts_all(modes: &[Mode], xi: f64, out: &mut [Parts]) {
    assert_eq!(modes.len(), out.len(), "parts per mode");
    // The modes from the first one past mode 1 must follow each other
    // (n, n + 1, ...) to share; mode 1 (beta far from pi / 2) goes alone.
    let start = modes.iter().position(|m| m.n >= 2);
    let shared = start.filter(|&k| {
        modes[k..]
            .iter()
            .enumerate()
            .all(|(i, m)| m.n == modes[k].n + i && m.offset.abs() < 0.02)
    });
    let Some(k0) = shared.filter(|&k| modes.len() - k >= 2) else {
        for (o, m) in out.iter_mut().zip(modes) {
            *o = m.parts(xi);
        }
        return;
    };
    for (o, m) in out[..k0].iter_mut().zip(&modes[..k0]) {
        *o = m.parts(xi);
    }
    let pi = std::f64::consts::PI;
    let eta = 1.0 - xi;
    // The half angle pi xi / 2 and its exponential give everything else:
    // the step pi xi by doubling, (n - 1/2) pi xi by rotations from it, and
    // the exponentials in 1 - xi as e^(-c) / e^(-c xi).
    let (sin_h, cos_h) = (0.5 * pi * xi).sin_cos();
    let decay_h = (-0.5 * pi * xi).exp();
    let (step_sin, step_cos) = (2.0 * sin_h * cos_h, 1.0 - 2.0 * sin_h * sin_h);
    let step_decay = decay_h * decay_h;
    // From mode n's angle and decay to mode n + 1's.
    let next = |(sin, cos, decay): (f64, f64, f64)| {
        (
            sin * step_cos + cos * step_sin,
            cos * step_cos - sin * step_sin,
            decay * step_decay,
        )
    };
    let mut angle = (sin_h, cos_h, decay_h);
    for _ in 1..modes[k0].n {
        angle = next(angle);
    }
    let mut growth_a = modes[k0].growth_base / angle.2;
    let step_growth = E_MINUS_PI / step_decay;
    for (i, (o, m)) in out[k0..].iter_mut().zip(&modes[k0..]).enumerate() {
        if i > 0 {
            angle = next(angle);
            growth_a *= step_growth;
        }
        let (sin_a, cos_a, decay_a) = angle;
        let (d, e) = (m.offset * xi, m.offset * eta);
        let (sin_d, cos_d) = small_sin_cos(d);
        *o = Parts {
            sin: sin_a * cos_d + cos_a * sin_d,
            cos: cos_a * cos_d - sin_a * sin_d,
            decay: decay_a * small_exp(-d),
            growth: growth_a * small_exp(-e),
        };
    }
}

/// Intervals of [`values_all`]'s table on [0, 1].
const TABLE_INTERVALS: usize = 1024;

/// Per node `xi = i / TABLE_INTERVALS` of [0, 1], per mode, `[phi, h
/// dphi/dxi, h^2 d2phi/dxi2]` with `h` the node spacing: the data of a
/// quintic Hermite interpolant (246 kB).
fn value_table() -> &'static [[[f64; 3]; MAX_MODES]] {
    static TABLE: std::sync::OnceLock<Vec<[[f64; 3]; MAX_MODES]>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let h = 1.0 / TABLE_INTERVALS as f64;
        (0..=TABLE_INTERVALS)
            .map(|i| {
                let mut node = [[0.0; 3]; MAX_MODES];
                for (v, m) in node.iter_mut().zip(first_modes()) {
                    let [p, d, c] = m.eval(i as f64 * h);
                    *v = [p, h * d, h * h * c];
                }
                node
            })
            .collect()
    })
}

/// `phi_n(xi)` of the first `out.len()` modes (at most [`MAX_MODES`]), for
/// `xi` in [0, 1] (a little beyond extrapolates), by quintic Hermite
/// interpolation between the nodes of a table of the modes' values, slopes
/// and curvatures: within 1e-13 of [`Mode::eval`] (the error goes as `(h
/// beta)^6`: 2.6e-14 at mode 10; a test checks every mode).
///
/// A mode fit's design matrix wants only values, of ten modes at each of
/// up to 300 rows, and [`eval_all`]'s sines, cosines and exponentials were
/// half of a fit's cost (docs/benchmarks.md). Curvatures (the energies)
/// come from [`eval_all`]: an interpolant's second derivative is only good
/// to `(h beta)^4`.
pub fn values_all(xi: f64, out: &mut [f64]) {
    let table = value_table();
    let t = xi.max(0.0) * TABLE_INTERVALS as f64;
    let i = (t as usize).min(TABLE_INTERVALS - 1);
    let u = t - i as f64;
    let (u2, u3) = (u * u, u * u * u);
    let (u4, u5) = (u3 * u, u3 * u2);
    let h = [
        1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5,
        u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5,
        0.5 * (u2 - 3.0 * u3 + 3.0 * u4 - u5),
        10.0 * u3 - 15.0 * u4 + 6.0 * u5,
        -4.0 * u3 + 7.0 * u4 - 3.0 * u5,
        0.5 * (u3 - 2.0 * u4 + u5),
    ];
    let (a, b) = (&table[i], &table[i + 1]);
    for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
        *o = h[0] * a[0] + h[1] * a[1] + h[2] * a[2] + h[3] * b[0] + h[4] * b[1] + h[5] * b[2];
    }
}

/// `sin x` and `cos x` for `|x| < 0.02`, by their Taylor series to the
/// first term under 1e-20 (Horner, on the coefficients as constants).
#[inline]
fn small_sin_cos(x: f64) -> (f64, f64) {
    const S: [f64; 4] = [1.0, -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0];
    const C: [f64; 5] = [1.0, -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0];
    let x2 = x * x;
    let sin = x * (S[0] + x2 * (S[1] + x2 * (S[2] + x2 * S[3])));
    let cos = C[0] + x2 * (C[1] + x2 * (C[2] + x2 * (C[3] + x2 * C[4])));
    (sin, cos)
}

/// `e^x` for `|x| < 0.02`, by its Taylor series to the first term under
/// 1e-20 (Horner, on the coefficients as constants).
#[inline]
fn small_exp(x: f64) -> f64 {
    const E: [f64; 9] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
    ];
    E.iter().rev().fold(0.0, |acc, &e| acc * x + e)
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre
/// polynomial from Chebyshev guesses; exact for polynomials of degree 2n-1).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // P_n(x) and its derivative by the three-term recurrence.
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let p = if n == 0 { 1.0 } else { p1 };
            let pm1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (x * p - pm1) / (x * x - 1.0);
            let step = p / dp;
            x -= step;
            if step.abs() < 1e-16 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Composite Gauss-Legendre rule on [a, b]: `panels` panels of `order` points.
pub fn composite_gauss(a: f64, b: f64, panels: usize, order: usize) -> Vec<(f64, f64)> {
    let rule = gauss_legendre(order);
    let h = (b - a) / panels as f64;
    (0..panels)
        .flat_map(|p| {
            let mid = a + (p as f64 + 0.5) * h;
            rule.iter()
                .map(move |&(x, w)| (mid + 0.5 * h * x, 0.5 * h * w))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form moments of every mode's slope against cos(b t) and
    /// sin(b t) are the integrals a 16-panel, 8-point Gauss rule makes, for
    /// b from 0 to pi / 2 (an arc turning a quarter turn) and xi across
    /// [0, 1].
    #[test]
    fn slope_moments_are_the_integrals() {
        for mode in first_modes() {
            for b in [0.0, 0.3, 1.0, 1.5] {
                for xi in [0.0, 0.1, 0.37, 0.8, 1.0] {
                    let (c, s) = mode.slope_moments(xi, b, (b * xi).sin_cos());
                    let (mut c_q, mut s_q) = (0.0, 0.0);
                    for (t, w) in composite_gauss(0.0, xi, 16, 8) {
                        let d = mode.eval(t)[1];
                        c_q += w * d * (b * t).cos();
                        s_q += w * d * (b * t).sin();
                    }
                    let scale = mode.beta;
                    assert!(
                        (c - c_q).abs() < 1e-11 * scale && (s - s_q).abs() < 1e-11 * scale,
                        "mode {} b {b} xi {xi}: ({c}, {s}) against ({c_q}, {s_q})",
                        mode.n
                    );
                }
            }
        }
    }

    #[test]
    fn eigenvalues_to_machine_precision() {
        let known = [
            (1, 1.875_104_068_711_961_1),
            (2, 4.694_091_132_974_175),
            (3, 7.854_757_438_237_613),
            (4, 10.995_540_734_875_467),
            (10, 29.845_130_209_102_816),
        ];
        for (n, b) in known {
            assert!(
                (beta(n) - b).abs() <= 1e-12 * b,
                "beta_{n} = {} vs {b}",
                beta(n)
            );
        }
        // (2n - 1) pi / 2 is only the asymptote: 4 % off at n = 1.
        assert!((beta(1) / std::f64::consts::FRAC_PI_2 - 1.0).abs() > 0.15);
        for n in 1..=10 {
            let b = beta(n);
            assert!((1.0 + b.cos() * b.cosh()).abs() < 1e-9 * b.cosh());
        }
    }

    #[test]
    fn stable_modes_are_orthonormal_and_the_textbook_form_is_not() {
        let quad = composite_gauss(0.0, 1.0, 20, 10);
        let m = modes(10);
        for i in 0..10 {
            for j in 0..10 {
                let dot: f64 = quad
                    .iter()
                    .map(|&(x, w)| w * m[i].eval(x)[0] * m[j].eval(x)[0])
                    .sum();
                let expected = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (dot - expected).abs() < 1e-10,
                    "<phi_{}, phi_{}> = {dot}",
                    i + 1,
                    j + 1
                );
            }
        }
        // The textbook form at the tip of mode 10 (where |phi| = 2) is off
        // by many orders more than the stable one.
        let tip_stable = m[9].eval(1.0)[0];
        assert!((tip_stable.abs() - 2.0).abs() < 1e-12, "{tip_stable}");
        let worst = (0..=1000)
            .map(|i| i as f64 / 1000.0)
            .map(|x| (m[9].eval_textbook(x) - m[9].eval(x)[0]).abs())
            .fold(0.0, f64::max);
        eprintln!("textbook form, mode 10: worst difference {worst:e}");
        assert!(worst > 1e-6, "textbook {worst}");
        let norm_textbook: f64 = quad
            .iter()
            .map(|&(x, w)| w * m[9].eval_textbook(x).powi(2))
            .sum();
        assert!(
            (norm_textbook - 1.0).abs() > 1e-8,
            "textbook norm {norm_textbook}"
        );
    }

    #[test]
    fn boundary_conditions_and_derivatives() {
        for mode in modes(10) {
            let [p0, d0, _] = mode.eval(0.0);
            let [_, _, c1] = mode.eval(1.0);
            assert!(p0.abs() < 1e-12 && d0.abs() < 1e-12 * mode.beta);
            assert!(c1.abs() < 1e-9 * mode.beta.powi(2));
            // Derivatives against central differences.
            let (x, h) = (0.37, 1e-5);
            let [p, d, c] = mode.eval(x);
            let fd1 = (mode.eval(x + h)[0] - mode.eval(x - h)[0]) / (2.0 * h);
            let fd2 = (mode.eval(x + h)[0] - 2.0 * p + mode.eval(x - h)[0]) / (h * h);
            assert!((d - fd1).abs() < 1e-6 * mode.beta, "{d} vs {fd1}");
            assert!((c - fd2).abs() < 1e-3 * mode.beta.powi(2), "{c} vs {fd2}");
            // phi'''' = beta^4 phi: the beam equation.
            let fd4 = (mode.eval(x + 2e-3)[2] - 2.0 * c + mode.eval(x - 2e-3)[2]) / 4e-6;
            assert!((fd4 - mode.beta.powi(4) * p).abs() < 1e-3 * mode.beta.powi(4));
        }
    }

    #[test]
    fn modes_evaluated_together_are_the_modes_evaluated_one_by_one() {
        // Every mode, its slope and its curvature, at 2001 points and the
        // ends, against the direct form, to 1e-13 of each's scale (1, beta,
        // beta^2); and other lists: one mode alone (3, or 1), modes from 2
        // without mode 1 (shared), a gap and mode 12 beyond the table (not
        // shared).
        let all = modes(MAX_MODES);
        let mut out = vec![[0.0; 3]; MAX_MODES];
        let mut worst = [0.0f64; 3];
        for i in 0..=2000 {
            let xi = i as f64 / 2000.0;
            eval_all(&all, xi, &mut out);
            for (m, got) in all.iter().zip(&out) {
                let want = m.eval(xi);
                for d in 0..3 {
                    let err = (got[d] - want[d]).abs() / m.beta.powi(d as i32);
                    worst[d] = worst[d].max(err);
                }
            }
        }
        eprintln!("modes together against one by one: worst {worst:?}");
        assert!(worst.iter().all(|&e| e < 1e-13), "{worst:?}");
        for list in [
            vec![3],
            vec![1],
            vec![2, 3, 4],
            vec![1, 2, 4, 5],
            vec![1, 12],
        ] {
            let ms: Vec<Mode> = list.iter().map(|&n| Mode::new(n)).collect();
            let mut out = vec![[0.0; 3]; ms.len()];
            eval_all(&ms, 0.37, &mut out);
            for (m, got) in ms.iter().zip(&out) {
                let want = m.eval(0.37);
                for d in 0..3 {
                    assert!(
                        (got[d] - want[d]).abs() < 1e-13 * m.beta.powi(d as i32),
                        "{list:?}"
                    );
                }
            }
        }
        // The remainder's series, by hand at its largest argument.
        let x = -0.0183;
        assert!((small_exp(x) - x.exp()).abs() < 1e-16);
        let (s, c) = small_sin_cos(x);
        assert!((s - x.sin()).abs() < 1e-17 && (c - x.cos()).abs() < 1e-16);
    }

    #[test]
    fn the_table_s_values_are_the_modes_within_1e_13() {
        // Every mode at 20 000 points of [0, 1] (nodes, midpoints, random),
        // and a little beyond the tip, against the direct evaluation.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = TABLE_INTERVALS as f64;
        let points: Vec<f64> = (0..=TABLE_INTERVALS)
            .map(|i| i as f64 / n)
            .chain((0..TABLE_INTERVALS).map(|i| (i as f64 + 0.5) / n))
            .chain((0..18_000).map(|_| rng.random::<f64>()))
            .chain([1.0 + 1e-9, 1.0 - 1e-12, 1e-12])
            .collect();
        let mut worst = [0.0f64; MAX_MODES];
        let mut out = [0.0; MAX_MODES];
        for &xi in &points {
            values_all(xi, &mut out);
            for (k, m) in first_modes().iter().enumerate() {
                worst[k] = worst[k].max((out[k] - m.eval(xi)[0]).abs());
            }
        }
        eprintln!("worst |table - eval| per mode: {worst:?}");
        assert!(worst.iter().all(|&w| w < 1e-13), "{worst:?}");
        // Fewer modes: the same values.
        let mut three = [0.0; 3];
        values_all(0.37, &mut three);
        values_all(0.37, &mut out);
        assert_eq!(three, out[..3]);
    }

    #[test]
    fn the_shared_constants_are_what_they_stand_for() {
        // eval_all's e^-pi and each mode's e^(-(n - 1/2) pi), to the bit.
        let pi = std::f64::consts::PI;
        assert_eq!(E_MINUS_PI.to_bits(), (-pi).exp().to_bits());
        for (i, m) in first_modes().iter().enumerate() {
            let n = i + 1;
            assert_eq!(m.n, n);
            assert_eq!(m.beta.to_bits(), beta(n).to_bits());
            let first = (n as f64 - 0.5) * pi;
            assert_eq!(m.growth_base.to_bits(), (-first).exp().to_bits());
        }
    }

    #[test]
    fn gauss_legendre_is_exact_to_degree_2n_minus_1() {
        for n in [1, 2, 5, 10] {
            let rule = gauss_legendre(n);
            for k in 0..2 * n {
                let q: f64 = rule.iter().map(|&(x, w)| w * x.powi(k as i32)).sum();
                let exact = if k % 2 == 1 {
                    0.0
                } else {
                    2.0 / (k as f64 + 1.0)
                };
                assert!((q - exact).abs() < 1e-13, "n {n} k {k}: {q} vs {exact}");
            }
        }
    }
}
