//! The angle at which the wire leaves the nozzle in each view.
//!
//! The mode fit's clamp is the nozzle: no deflection and no slope there. A
//! view's columns need not be parallel to the nozzle's axis, and a wire
//! leaving at an angle `d` (rad) adds `d x` to the view's deflection,
//! which no clamped mode holds: fitted as it is, it is curvature at the
//! clamp. The angle is one number per view, the rig's: measured on the
//! early frames of every run and turned back before every frame's fit.
//!
//! Its error is the energy's: on a naturally curved wire's relaxed arc
//! (0.001-0.007 B/l at 1.25-2 l) a tilt a fraction of a degree off is a
//! fifth of the energy (docs/benchmarks.md, session 17). The tilt needs a long lever
//! (a slope's standard error falls as the length to the power -3/2), so
//! each early frame's slope at the nozzle is taken beside the frame's own
//! clamped shape over its whole length; the frames are combined by their
//! standard errors, the background's noise, which every frame of a run
//! shares, included; the runs by their random-effects mean, which allows
//! for what a run's frames share beyond it; and the tilt is turned back
//! only where it stands out of that noise.

use nalgebra::{DMatrix, DVector};

use crate::measure::RunMeasurement;
use crate::physics::fit::{arc_shape, NestedFits, ROWS_PER_MODE};
use crate::physics::modes::{self, MAX_MODES};
use crate::recording::format::Setup;
use crate::stats::{self, correlation_inflation};

/// Points `[x, y]` (mm from the nozzle) turned by `-angle` (rad): a wire
/// leaving the nozzle at `angle` to x comes to leave it along x.
/// [`tilt`] undoes it.
pub fn untilt(points: &mut [[f64; 2]], angle: f64) {
    if angle == 0.0 {
        return;
    }
    let (s, c) = angle.sin_cos();
    for p in points {
        *p = [p[0] * c + p[1] * s, -p[0] * s + p[1] * c];
    }
}

/// Points on the nozzle's axis turned back into the view's (mm): the
/// inverse of [`untilt`].
pub fn tilt(points: &mut [[f64; 2]], angle: f64) {
    untilt(points, -angle);
}

/// A nozzle tilt beyond this (degrees) is named in the run's message.
pub const TILT_WARN_DEG: f64 = 1.0;

/// The fewest rows of wire a frame needs to take part in [`nozzle_tilt`].
const TILT_MIN_ROWS: usize = 24;
/// Frames up to this fraction of the extrusion length take part in
/// [`nozzle_tilt`]: the wire before it buckles (a run buckles past about
/// 7 bending lengths, beyond 30 % of any extrusion shorter than 23 of
/// them), whose shape few modes hold.
const TILT_MAX_FRACTION: f64 = 0.3;
/// Frames taken, the shortest first, when none is that short.
const TILT_FALLBACK_FRAMES: usize = 5;
/// A measured tilt is turned back only when it stands this many standard
/// errors out of the frames' noise (as the highest mode must,
/// [`crate::physics::fit::MODE_T_MIN`]): an aligned nozzle's tilt is
/// noise, and turning noise back puts its error into every frame's clamp.
const TILT_T_MIN: f64 = 3.0;
/// Most modes beside the slope in a frame's fit for [`nozzle_tilt`]: an
/// unbuckled wire's shape.
const TILT_MAX_MODES: usize = 6;

/// The slope (1) at which the wire leaves the nozzle in each view of one
/// run, with its standard error, from the run's frames (traced on a
/// background of the frames before the LED lit): over the frames shorter
/// than `TILT_MAX_FRACTION` of the extrusion (at least `TILT_MIN_ROWS`
/// rows; the `TILT_FALLBACK_FRAMES` shortest when none is), the weighted
/// median of each frame's [`frame_tilt`] by its inverse variance
/// ([`combine`]), each frame's arc the curvature its views' first fits see
/// in quadrature. `None` where no frame qualifies.
fn run_slopes(m: &RunMeasurement, setup: &Setup) -> Vec<Option<(f64, f64)>> {
    let views = &setup.camera.view;
    let short_mm = TILT_MAX_FRACTION * setup.wire.extrusion_length_mm;
    // A frame's view, when it takes part: its length (mm), points and tip
    // x (mm).
    let view_of = |f: &crate::measure::FrameMeasurement, v: usize| {
        if f.flags.iter().any(|x| x.spoils_shape()) {
            return None;
        }
        let t = f.traces.get(v)?;
        let length = f.length_mm?;
        let (points, tip_x) = super::view_points(t, &views[v], 0.0)?;
        (t.raw_points.len() >= TILT_MIN_ROWS).then_some((length, points, tip_x))
    };
    let chosen: Vec<Vec<usize>> = (0..views.len())
        .map(|v| {
            let mut usable: Vec<(f64, usize)> = m
                .frames
                .iter()
                .enumerate()
                .filter_map(|(i, f)| Some((view_of(f, v)?.0, i)))
                .collect();
            usable.sort_by(|a, b| a.0.total_cmp(&b.0));
            let short = usable.iter().filter(|u| u.0 <= short_mm).count();
            usable
                .iter()
                .take(short.max(TILT_FALLBACK_FRAMES))
                .map(|u| u.1)
                .collect()
        })
        .collect();
    // Each chosen frame's first fit in every view: the views see the arc's
    // projections on orthogonal planes, so its curvature is theirs in
    // quadrature, and each view's second fit takes that whole arc.
    let mut firsts: std::collections::BTreeMap<usize, Vec<Option<FirstFit>>> =
        std::collections::BTreeMap::new();
    for &i in chosen.iter().flatten() {
        firsts.entry(i).or_insert_with(|| {
            (0..views.len())
                .map(|v| {
                    let (_, points, tip_x) = view_of(&m.frames[i], v)?;
                    let first = slope_fit(&points, tip_x, 0.0, None)?;
                    Some((points, tip_x, first))
                })
                .collect()
        });
    }
    chosen
        .iter()
        .enumerate()
        .map(|(v, frames)| {
            let slopes: Vec<(f64, f64)> = frames
                .iter()
                .filter_map(|i| {
                    let fits = &firsts[i];
                    let (points, tip_x, first) = fits[v].as_ref()?;
                    let kappa = fits
                        .iter()
                        .flatten()
                        .map(|f| f.2.kappa_per_mm)
                        .fold(0.0, f64::hypot);
                    frame_tilt(points, *tip_x, first, kappa)
                })
                .collect();
            combine(&slopes, m.video_edge.first_lit_frame)
        })
        .collect()
}

/// A frame's view in [`run_slopes`]: its points and tip x (mm) and their
/// first [`slope_fit`].
type FirstFit = (Vec<[f64; 2]>, f64, SlopeFit);

/// The angle (rad) at which the wire leaves the nozzle in each view, from
/// the campaign's measured runs: one nozzle and one camera, so one angle,
/// the runs' [`run_slopes`] combined, kept where it stands `TILT_T_MIN`
/// standard errors out. Zero where it does not, or no run measured it.
///
/// The runs are combined by their random-effects mean
/// ([`stats::random_effects_mean`]), not by their standard errors alone:
/// a run's frames share more than its background (one wire, one plane of
/// bending, shapes that change slowly from frame to frame), so a run's
/// standard error can understate its error, most on a naturally curved
/// wire, whose arc the modes beside it hold least well. Weighted by their
/// own errors, the most precise run outweighed the rest and put its own
/// error into the tilt (docs/benchmarks.md, session 22).
pub fn nozzle_tilt(runs: &[&RunMeasurement], setup: &Setup) -> Vec<f64> {
    let slopes: Vec<Vec<Option<(f64, f64)>>> = runs.iter().map(|m| run_slopes(m, setup)).collect();
    (0..setup.camera.view.len())
        .map(|v| {
            let per_run: Vec<(f64, f64)> = slopes
                .iter()
                .filter_map(|s| s.get(v).copied().flatten())
                .collect();
            campaign_tilt(&per_run)
        })
        .collect()
}

/// [`nozzle_tilt`]'s angle (rad) from one view's runs' slopes and their
/// standard errors.
fn campaign_tilt(per_run: &[(f64, f64)]) -> f64 {
    match stats::random_effects_mean(per_run) {
        Some((slope, se)) if slope.abs() >= TILT_T_MIN * se => slope.atan(),
        _ => 0.0,
    }
}

/// The run's messages on its tilts (rad, per view): one beyond
/// [`TILT_WARN_DEG`].
pub fn warnings(tilt_rad: &[f64], setup: &Setup) -> Vec<String> {
    setup
        .camera
        .view
        .iter()
        .zip(tilt_rad)
        .filter(|(_, t)| t.abs().to_degrees() > TILT_WARN_DEG)
        .map(|(v, t)| {
            format!(
                "the wire leaves the nozzle at {:.2} degrees to the columns of view `{}`: turned back before the mode fit (check the camera's alignment)",
                t.to_degrees(),
                v.name
            )
        })
        .collect()
}

/// Values and their standard errors combined, `(value, standard error)`:
/// their [`weighted_median`], and its standard error: the weighted mean's,
/// inflated by their scatter when they scatter more than their own
/// standard errors say (reduced chi-square over 1), times `sqrt(pi / 2)`
/// (a median of normal errors uses `2 / pi` of the information the mean
/// does), with in quadrature the
/// share every frame has alike: the background's, `background_frames`
/// frames' mean, whose noise is in every frame traced on it (the weighted
/// mean of the frames' standard errors over the root of their number).
fn combine(values: &[(f64, f64)], background_frames: usize) -> Option<(f64, f64)> {
    let centre = weighted_median(values)?;
    let weights: Vec<(f64, f64)> = usable(values).collect();
    let total: f64 = weights.iter().map(|w| w.1).sum();
    let n = weights.len();
    let chi2: f64 = weights.iter().map(|(x, w)| w * (x - centre).powi(2)).sum();
    let inflation = if n > 1 {
        (chi2 / (n - 1) as f64).max(1.0)
    } else {
        1.0
    };
    let mean_se = weights.iter().map(|(_, w)| w.sqrt()).sum::<f64>() / total;
    let shared = mean_se * mean_se / background_frames.max(1) as f64;
    let median = std::f64::consts::FRAC_PI_2 * inflation / total;
    Some((centre, (median + shared).sqrt()))
}

/// The finite `(value, standard error)` pairs as `(value, weight)`, the
/// weight the inverse variance.
pub(super) fn usable(values: &[(f64, f64)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    values
        .iter()
        .filter(|(x, se)| x.is_finite() && se.is_finite() && *se > 0.0)
        .map(|&(x, se)| (x, 1.0 / (se * se)))
}

/// The median of `(value, standard error)` pairs weighted by their
/// inverse variances: robust to a frame whose trace went astray, and
/// close to the weighted mean's precision.
fn weighted_median(values: &[(f64, f64)]) -> Option<f64> {
    let mut v: Vec<(f64, f64)> = usable(values).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|p| p.1).sum();
    let mut below = 0.0;
    for (i, &(x, w)) in v.iter().enumerate() {
        below += w;
        if below >= 0.5 * total {
            // Halfway between two values when the half falls on their border.
            return Some(if below == 0.5 * total && i + 1 < v.len() {
                0.5 * (x + v[i + 1].0)
            } else {
                x
            });
        }
    }
    None
}

/// The slope at the nozzle (1) of one frame's view, `[x, y]` points (mm
/// from the exit, the exit `[0, 0]` left out) up to `tip_x` (mm), and its
/// standard error: the coefficient of `x` in the least-squares fit of `y`
/// on it beside the first clamped-free modes on `[0, tip_x]` and an arc
/// ([`arc_shape`]: a naturally curved wire keeps its curvature at the free
/// end, which no mode has). First with the arc or not and the modes' number
/// (up to `TILT_MAX_MODES` and a mode per `ROWS_PER_MODE` rows) chosen by
/// the Bayesian information criterion on the effective number of
/// independent rows (the residuals' lag-one correlation `rho` counts
/// `m (1 - rho) / (1 + rho)` of `m`, and inflates the standard error); then,
/// on the points turned by that slope (the rotation's second order), with
/// the arc at `kappa_per_mm` (the wire's, from every view's first fit) and
/// one mode more: a shape the criterion finds just short of the wire's
/// leans on the slope, and one mode more is unbiased at the cost of noise,
/// which the frames average. The first fit is `first`, on `points`. A
/// view sees a fraction of the wire's arc, not an arc of the curvature it
/// sees: where `kappa x` nears 1 the two differ, and the difference leans
/// on the slope (the tests).
fn frame_tilt(
    points: &[[f64; 2]],
    tip_x: f64,
    first: &SlopeFit,
    kappa_per_mm: f64,
) -> Option<(f64, f64)> {
    let angle = first.slope.atan();
    let mut turned = points.to_vec();
    untilt(&mut turned, angle);
    let second = slope_fit(&turned, tip_x, kappa_per_mm, Some(first.modes + 1))?;
    Some(((angle + second.slope.atan()).tan(), second.se))
}

/// One fit of [`frame_tilt`].
struct SlopeFit {
    /// The slope at the nozzle (1).
    slope: f64,
    /// Its standard error.
    se: f64,
    /// The curvature (1/mm) of the arc among the columns, 0 for none.
    kappa_per_mm: f64,
    /// Modes beside the slope and the arc.
    modes: usize,
}

/// The slope of `points` beside the modes and the arc of curvature `kappa`
/// (1/mm): by BIC over the arc or not and 0 to the most modes, or with the
/// arc and `fixed` modes (at most the most).
fn slope_fit(
    points: &[[f64; 2]],
    tip_x: f64,
    kappa: f64,
    fixed: Option<usize>,
) -> Option<SlopeFit> {
    let data: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[0] > 0.0 && p[0] <= tip_x * (1.0 + 1e-9))
        .collect();
    let m = data.len();
    let most = TILT_MAX_MODES.min(MAX_MODES).min(m / ROWS_PER_MODE);
    if most == 0 || tip_x.is_nan() || tip_x <= 0.0 {
        return None;
    }
    let w = DVector::from_iterator(m, data.iter().map(|p| p[1]));
    // Columns: x, then the arc (or not), then the modes.
    let design = |arc: bool, modes: usize| {
        let first = 1 + usize::from(arc);
        let mut a = DMatrix::zeros(m, first + modes);
        let mut values = [0.0; MAX_MODES];
        for (i, p) in data.iter().enumerate() {
            let xi = p[0] / tip_x;
            a[(i, 0)] = p[0];
            if arc {
                a[(i, 1)] = arc_shape(p[0], kappa)[0] / (tip_x * tip_x);
            }
            modes::values_all(xi, &mut values[..modes]);
            for (j, &v) in values[..modes].iter().enumerate() {
                a[(i, first + j)] = v;
            }
        }
        a
    };
    // The effective rows from the largest fit's residuals; its QR holds
    // every fit with the arc, one without it every fit without.
    let largest = design(true, most);
    let with_arc = NestedFits::new(largest.clone(), &w);
    let (coef, _) = with_arc.solve(largest.ncols())?;
    let residual = &w - largest * DVector::from_vec(coef);
    let m_eff = (m as f64 / correlation_inflation(residual.as_slice())).max(most as f64 + 4.0);
    let candidates: Vec<(bool, usize)> = match fixed {
        Some(k) => vec![(true, k.min(most))],
        None => [false, true]
            .into_iter()
            .flat_map(|arc| (0..=most).map(move |k| (arc, k)))
            .collect(),
    };
    let without_arc = fixed
        .is_none()
        .then(|| NestedFits::new(design(false, most), &w));
    let mut best: Option<(f64, SlopeFit)> = None;
    for (arc, modes) in candidates {
        let Some(fits) = (if arc {
            Some(&with_arc)
        } else {
            without_arc.as_ref()
        }) else {
            continue;
        };
        let p = 1 + usize::from(arc) + modes;
        if m <= p + 1 {
            continue;
        }
        let Some((coef, rss)) = fits.solve(p) else {
            continue;
        };
        let bic = m_eff * (rss.max(1e-300) / m as f64).ln() + p as f64 * m_eff.ln();
        if best.as_ref().is_none_or(|b| bic < b.0) {
            let variance = rss / (m - p) as f64 * m as f64 / m_eff;
            // The arc's second derivative at the nozzle is 2.
            let kappa_per_mm = if arc {
                2.0 * coef[1] / (tip_x * tip_x)
            } else {
                0.0
            };
            let fit = SlopeFit {
                slope: coef[0],
                se: variance.sqrt() * fits.first_row_norm(p),
                kappa_per_mm,
                modes,
            };
            best = Some((bic, fit));
        }
    }
    best.map(|b| b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame's points (mm, the nozzle first) every `dx` to `len`: a
    /// line of slope `slope` plus `shape(x)`, and noise of `sigma` (mm).
    fn frame(
        slope: f64,
        len: f64,
        dx: f64,
        sigma: f64,
        shape: impl Fn(f64) -> f64,
        seed: u64,
    ) -> Vec<[f64; 2]> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let n = (len / dx) as usize;
        let mut pts = vec![[0.0, 0.0]];
        pts.extend((1..=n).map(|i| {
            let x = i as f64 * dx;
            // Box-Muller, two uniforms to a normal.
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            let noise = (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos();
            [x, slope * x + shape(x) + sigma * noise]
        }));
        pts
    }

    /// A frame's tilt in a view that sees the whole of its arc.
    fn one_view_tilt(points: &[[f64; 2]], tip_x: f64) -> Option<(f64, f64)> {
        let first = slope_fit(points, tip_x, 0.0, None)?;
        frame_tilt(points, tip_x, &first, first.kappa_per_mm.abs())
    }

    #[test]
    fn an_arc_seen_at_an_angle_is_fitted_at_its_own_curvature() {
        // A naturally curved wire of 0.0133 /mm (0.45 /l at l = 34 mm) over
        // 60 mm, bending in a plane at 53 degrees to the view's: the view
        // sees 0.6 of its arc, 0.6 (1 - sqrt(1 - (k x)^2)) / k, no tilt,
        // noise 0.02 mm. Fitted beside the arc of the views' curvature in
        // quadrature (the 3-D one) the tilt is unbiased; beside an arc of
        // the view's own projected curvature (0.6 k, another shape where
        // k x nears 1) it leans by many standard errors.
        let (k, c) = (0.0133, 0.6);
        let shape = |x: f64| c * (1.0 - (1.0 - (k * x).powi(2)).sqrt()) / k;
        let (mut whole, mut projected) = (Vec::new(), Vec::new());
        for seed in 0..40 {
            let pts = frame(0.0, 60.0, 0.1, 0.02, shape, seed);
            let first = slope_fit(&pts, 60.0, 0.0, None).unwrap();
            whole.push(frame_tilt(&pts, 60.0, &first, k).unwrap());
            projected.push(frame_tilt(&pts, 60.0, &first, first.kappa_per_mm.abs()).unwrap());
        }
        let (mean, _, se) = spread(&whole);
        let (lean, _, _) = spread(&projected);
        let bound = 3.0 * se / 40f64.sqrt();
        eprintln!(
            "tilt beside the 3-D arc {:+.4} deg, beside the projected one {:+.4} deg (a frame's standard error {:.4} deg)",
            mean.atan().to_degrees(),
            lean.atan().to_degrees(),
            se.atan().to_degrees()
        );
        assert!(mean.abs() < bound, "{mean} +/- {se}");
        assert!(
            lean.abs() > bound,
            "the projected arc's tilt {lean}, bound {bound}"
        );
    }

    /// The mean, standard deviation and mean standard error of
    /// `(value, standard error)` pairs.
    fn spread(v: &[(f64, f64)]) -> (f64, f64, f64) {
        let n = v.len() as f64;
        let mean = v.iter().map(|f| f.0).sum::<f64>() / n;
        let sd = (v.iter().map(|f| (f.0 - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        (mean, sd, v.iter().map(|f| f.1).sum::<f64>() / n)
    }

    #[test]
    fn a_bent_frames_tilt_is_measured_within_its_standard_error() {
        // A first-mode bend of 1 mm at the tip and a circular arc of
        // curvature 0.01 /mm over 40 mm, tilted by 0.02: over 40 noise
        // draws the slope's mean is within 3 standard errors of the mean,
        // and the standard errors say the scatter (the rows are
        // independent here).
        let mode = modes::first_modes()[0];
        type Shape = Box<dyn Fn(f64) -> f64>;
        let shapes: [(&str, Shape); 2] = [
            ("mode", Box::new(move |x: f64| 0.5 * mode.eval(x / 40.0)[0])),
            (
                "arc",
                Box::new(|x: f64| 100.0 - (100.0f64.powi(2) - x * x).sqrt()),
            ),
        ];
        for (name, shape) in shapes {
            let v: Vec<(f64, f64)> = (0..40)
                .map(|seed| {
                    one_view_tilt(&frame(0.02, 40.0, 0.1, 0.02, &shape, seed), 40.0).unwrap()
                })
                .collect();
            let (mean, sd, se) = spread(&v);
            assert!(
                (mean - 0.02).abs() < 3.0 * se / 40f64.sqrt(),
                "{name}: {mean} +/- {se}"
            );
            assert!((0.6..1.6).contains(&(sd / se)), "{name}: sd {sd}, se {se}");
        }
    }

    #[test]
    fn a_bent_wire_turned_by_three_degrees_is_measured_to_second_order() {
        // A first-mode bend of 4 mm at the tip of 60 mm, noise-free, turned
        // by 3 degrees as a tilted nozzle turns it (x shrinks too, so the
        // slope is not linear in the points): within 1e-6 rad.
        let mode = modes::first_modes()[0];
        let mut pts = frame(0.0, 60.0, 0.15, 0.0, |x| 2.0 * mode.eval(x / 60.0)[0], 1);
        let angle = 3f64.to_radians();
        tilt(&mut pts, angle);
        let tip = pts.last().unwrap()[0];
        let (slope, _) = one_view_tilt(&pts, tip).unwrap();
        assert!((slope.atan() - angle).abs() < 1e-6, "{slope}");
    }

    #[test]
    fn combined_frames_keep_the_backgrounds_share_of_their_noise() {
        // 100 frames agreeing at 1 +/- 0.1: the median's 0.01 sqrt(pi / 2),
        // and the background's noise, shared by all, 0.1 / sqrt(4) over 4
        // background frames.
        let v = vec![(1.0, 0.1); 100];
        let (c, se) = combine(&v, 4).unwrap();
        assert_eq!(c, 1.0);
        let own = 0.01 * std::f64::consts::FRAC_PI_2.sqrt();
        assert!(
            (se - (own.powi(2) + 0.05f64.powi(2)).sqrt()).abs() < 1e-12,
            "{se}"
        );
        // Scattered twice as much as they say: the scatter counts.
        let v: Vec<(f64, f64)> = (0..100)
            .map(|i| (if i % 2 == 0 { 0.8 } else { 1.2 }, 0.1))
            .collect();
        let (_, se) = combine(&v, 1_000_000).unwrap();
        let scattered = 0.02 * (100f64 / 99.0).sqrt() * std::f64::consts::FRAC_PI_2.sqrt();
        assert!((se - scattered).abs() < 1e-4, "{se}");
    }

    /// The weighted median's stated standard error against its scatter over
    /// 4000 sets of 25 normal values with errors of 0.05 to 0.2.
    #[test]
    fn the_medians_error_is_its_scatter() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let (mut centres, mut stated) = (Vec::new(), Vec::new());
        for _ in 0..4000 {
            let v: Vec<(f64, f64)> = (0..25)
                .map(|i| {
                    let se = 0.05 + 0.15 * f64::from(i) / 24.0;
                    (se * unit.sample(&mut rng), se)
                })
                .collect();
            let (c, se) = combine(&v, usize::MAX).unwrap();
            centres.push(c);
            stated.push(se * se);
        }
        let n = centres.len() as f64;
        let scatter = (centres.iter().map(|c| c * c).sum::<f64>() / n).sqrt();
        let said = (stated.iter().sum::<f64>() / n).sqrt();
        assert!(
            (said / scatter - 1.0).abs() < 0.1,
            "stated {said}, scatter {scatter}"
        );
    }

    /// The runs' slopes (degrees, standard errors) of a naturally curved
    /// synthetic campaign's mirror view (seed 8 of docs/benchmarks.md's
    /// session 21), whose nozzle is straight: the most precise run reads
    /// 3.1 of its standard errors off, and weighted by their own errors the
    /// runs' median was that run, 3.0 standard errors out. Their scatter
    /// says the runs' errors exceed what they state, and the campaign's
    /// tilt stays 0. Nine runs that agree on a tilt of 0.5 degrees as well
    /// as they say keep it.
    #[test]
    fn a_tilt_is_turned_back_only_where_the_runs_agree_on_it() {
        let runs_deg: [(f64, f64); 9] = [
            (0.16, 0.38),
            (-0.72, 0.23),
            (-0.35, 0.36),
            (-0.96, 1.09),
            (-0.92, 0.60),
            (-0.20, 0.50),
            (2.30, 1.76),
            (2.07, 2.31),
            (-0.08, 1.00),
        ];
        let slopes: Vec<(f64, f64)> = runs_deg
            .iter()
            .map(|&(a, se)| (a.to_radians().tan(), se.to_radians().tan()))
            .collect();
        let (median, se) = combine(&slopes, usize::MAX).unwrap();
        assert!(median.abs() >= 2.9 * se, "{median} {se}");
        assert_eq!(campaign_tilt(&slopes), 0.0);
        let agreeing: Vec<(f64, f64)> = (0..9)
            .map(|i| {
                let a = 0.5 + 0.1 * (f64::from(i) - 4.0) / 4.0;
                (a.to_radians().tan(), 0.1f64.to_radians().tan())
            })
            .collect();
        let kept = campaign_tilt(&agreeing).to_degrees();
        assert!((kept - 0.5).abs() < 1e-5, "{kept}");
    }

    /// Nine runs' slopes whose stated errors (0.05 to 0.4 degrees) miss an
    /// error of 0.2 degrees each holds of its own (their wire's shape), on
    /// a straight nozzle, over 4000 campaigns: weighted by their own
    /// errors, their median stood 3 of its errors out in more than one
    /// campaign in ten; their random-effects mean stands out in a few in
    /// a hundred.
    #[test]
    fn runs_that_understate_their_errors_rarely_make_a_tilt() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let (mut median_tilts, mut tilts) = (0, 0);
        let campaigns = 4000;
        for _ in 0..campaigns {
            let runs: Vec<(f64, f64)> = (0..9)
                .map(|i| {
                    let se = (0.05 + 0.35 * f64::from(i) / 8.0f64).to_radians();
                    let own = 0.2f64.to_radians();
                    (se * unit.sample(&mut rng) + own * unit.sample(&mut rng), se)
                })
                .collect();
            let (median, se) = combine(&runs, usize::MAX).unwrap();
            median_tilts += usize::from(median.abs() >= TILT_T_MIN * se);
            tilts += usize::from(campaign_tilt(&runs) != 0.0);
        }
        let n = campaigns as f64;
        assert!(
            median_tilts as f64 / n > 0.1,
            "{median_tilts} of {campaigns}"
        );
        assert!(tilts as f64 / n < 0.05, "{tilts} of {campaigns}");
    }

    #[test]
    fn turning_onto_the_axis_and_back_is_the_identity() {
        let mut pts = vec![[0.0, 0.0], [10.0, 0.5], [25.0, -1.2]];
        let before = pts.clone();
        untilt(&mut pts, -0.04);
        assert!((pts[1][1] - (0.5 * 0.04f64.cos() + 10.0 * 0.04f64.sin())).abs() < 1e-12);
        tilt(&mut pts, -0.04);
        for (p, q) in pts.iter().zip(&before) {
            assert!((p[0] - q[0]).abs() < 1e-12 && (p[1] - q[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn the_weighted_median_follows_the_weights_and_ignores_an_outlier() {
        assert_eq!(
            weighted_median(&[(1.0, 1.0), (2.0, 1.0), (3.0, 1.0)]),
            Some(2.0)
        );
        assert_eq!(weighted_median(&[(1.0, 1.0), (3.0, 1.0)]), Some(2.0));
        // The precise value outweighs two loose ones.
        assert_eq!(
            weighted_median(&[(1.0, 0.1), (2.0, 1.0), (3.0, 1.0)]),
            Some(1.0)
        );
        assert_eq!(
            weighted_median(&[(0.01, 0.01), (0.011, 0.01), (5.0, 0.01)]),
            Some(0.011)
        );
        assert_eq!(weighted_median(&[]), None);
    }
}
