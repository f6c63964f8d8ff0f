//! From a run's measured centrelines to its physics: the 3-D geometry
//! ([`geometry`]), the nozzle's axis in each view ([`nozzle`]), cantilever
//! modes ([`modes`]) fitted to each view ([`fit`]), a run's natural
//! curvature, which a longer frame keeps at its free end or has lost
//! (`natural.rs`),
//! the bending energy of the 3-D centreline ([`energy`]), and the rule that
//! says whether a force history buckled ([`buckling`]).

pub mod bent;
pub mod buckling;
pub mod energy;
pub mod fit;
pub mod geometry;
pub mod modes;
mod natural;

use natural::{fit_natural_arc, within_reach};
pub use natural::{NaturalArc, NaturalDecision};
pub mod nozzle;

use rayon::prelude::*;

use crate::config::ModesConfig;
use crate::measure::{Flag, FrameMeasurement, RunError, RunMeasurement};
use crate::recording::format::{Setup, View};
use crate::vision::{TraceSettings, ViewTrace};
use energy::Energies;
use fit::{ModeChoice, ModeFit};
pub use nozzle::{nozzle_tilt, tilt, untilt, TILT_WARN_DEG};

/// One frame's physics: its measurement, the modes fitted to each view and
/// the energy of the 3-D centreline they give.
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// What the frame's images and the DAQ gave.
    pub measurement: FrameMeasurement,
    /// Modes used per view (setup order); `None` where the view was not fitted.
    pub modes_used: Vec<Option<usize>>,
    /// Bending energy (N mm) and curvature at the nozzle (1/mm), when both
    /// views were fitted.
    pub energies: Option<Energies>,
    /// A view was measurable but had too few rows for one mode (`too_short`).
    pub too_short: bool,
    /// Each view's mode fit (setup order), on the nozzle's axis (the view's
    /// points turned by its tilt); `None` where the view was not fitted.
    pub fits: Vec<Option<ModeFit>>,
    /// Some view's fit used every mode allowed and still left residuals
    /// beyond [`BASIS_LIMIT`] times the run's typical one (`basis_limited`).
    pub basis_limited: bool,
    /// The views fitted with every mode their rows support, without a
    /// choice: their largest fit's residual was shape, not noise
    /// ([`MISFIT_CORRELATION`]).
    pub all_modes: Vec<bool>,
    /// Which arc the fit could take: a fitted one, or, in a frame longer
    /// than its bending length, the run's natural one (`physics/natural.rs`).
    pub arc: ArcChoice,
}

/// Which uniform-curvature term a frame's fit may take beside the modes.
#[derive(Debug, Clone, PartialEq)]
pub enum ArcChoice {
    /// By BIC, the modes alone or an arc fitted beside them.
    Free,
    /// The run's natural arc, fixed, beside the modes: the wire's free end
    /// keeps its natural curvature.
    Natural(NaturalArc),
    /// The modes alone: the wire has let its arc go.
    Relaxed,
}

impl FrameResult {
    /// The frame's flags, the measurement's and then `too_short`.
    pub fn flags(&self) -> impl Iterator<Item = Flag> + '_ {
        let short = self.too_short.then_some(Flag::TooShort);
        let limited = self.basis_limited.then_some(Flag::BasisLimited);
        self.measurement
            .flags
            .iter()
            .copied()
            .chain(short)
            .chain(limited)
    }

    /// The `flag` column of `timeseries.csv`.
    pub fn flag_text(&self) -> String {
        crate::measure::flag_text(self.flags())
    }
}

/// One run's results before scaling: its measurement, and each frame's physics.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The run as measured (its `frames` moved into `frames` below).
    pub measurement: RunMeasurement,
    /// Every frame from time zero to the motor's stop.
    pub frames: Vec<FrameResult>,
    /// The angle (rad) at which the wire leaves the nozzle in each view,
    /// the campaign's ([`nozzle_tilt`]), undone before the mode fit.
    pub nozzle_tilt_rad: Vec<f64>,
    /// How strongly the run's frames under 2 l prefer its longer frames to
    /// keep its natural arc: the BIC scores of the modes alone less those
    /// beside the arc (positive: keep it); `None` for a run without a
    /// natural curvature (`physics/natural.rs`).
    pub natural_margin_bic: Option<f64>,
}

impl RunResult {
    /// The run's measurement, its frames back in it: to fit it again.
    pub fn into_measurement(self) -> RunMeasurement {
        let mut m = self.measurement;
        m.frames = self.frames.into_iter().map(|r| r.measurement).collect();
        m
    }
}

/// Fit and energy of one measured frame.
///
/// `rho_floor` is the least lag-one correlation of neighbouring rows'
/// errors ([`fit::smoothing_correlation`] of the tracer's smoothing).
///
/// `tilt_rad[v]` is the angle (rad) at which the wire leaves the nozzle in
/// view `v`, measured by [`nozzle_tilt`]: the view's points are turned by
/// it onto the clamped modes' axis before the fit.
pub fn frame_physics(
    f: FrameMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    tilt_rad: &[f64],
) -> FrameResult {
    let caps = vec![modes.max_modes; f.traces.len()];
    let all_modes = vec![false; f.traces.len()];
    let refit = Refit {
        all_modes: &all_modes,
        caps: &caps,
        arc: &ArcChoice::Free,
    };
    frame_physics_capped(f, setup, modes, rho_floor, &refit, tilt_rad)
}

/// How a frame is (re)fitted: at most `caps[v]` modes in view `v`, all of
/// them where `all_modes[v]`, and `arc` beside them.
struct Refit<'a> {
    all_modes: &'a [bool],
    caps: &'a [usize],
    arc: &'a ArcChoice,
}

impl Refit<'_> {
    /// `r`'s own choices but `caps` and `all_modes`.
    fn like<'a>(r: &'a FrameResult, all_modes: &'a [bool], caps: &'a [usize]) -> Refit<'a> {
        Refit {
            all_modes,
            caps,
            arc: &r.arc,
        }
    }
}

/// A view's traced rows as the fit takes them, `[x, w]` (mm, on the
/// nozzle's axis: turned by the view's `tilt` (rad)), those before the
/// tip's fall, and its tip's x (mm); `None` without a tip.
fn view_points(t: &ViewTrace, v: &View, tilt: f64) -> Option<(Vec<[f64; 2]>, f64)> {
    let [col, row] = t.tip_px?;
    let mut tip = [[v.x_mm(row), v.lateral_mm(col)]];
    untilt(&mut tip, tilt);
    let fall = t.fall_row.unwrap_or(f64::INFINITY);
    let rows: Vec<[f64; 2]> = t
        .raw_points
        .iter()
        .copied()
        .filter(|p| p[1] < fall)
        .collect();
    let mut points = geometry::to_mm(v, &rows);
    untilt(&mut points, tilt);
    Some((points, tip[0][0]))
}

/// A view's rows for the fit (mm), its tip's x (mm), its most modes and
/// how they are chosen.
type ViewRows = (Vec<[f64; 2]>, f64, usize, ModeChoice);

/// How many times a frame's views are fitted again with the arc's
/// curvature from the fit before (it converges as the arc's slope squared:
/// three times holds it to a part in a thousand for a tip turned by a
/// third of a radian).
const ARC_ITERATIONS: usize = 3;

/// The most `kappa x_T` of an arc in a view's fit: `sin` of the turn
/// from the nozzle to the tip, at most 72 degrees (a quarter turn is where
/// the arc stops being a function of x).
const ARC_MAX_REACH: f64 = 0.95;

/// The wire's curvature (1/mm) from its views' arcs fitted alone: each
/// view sees the arc's projection on its plane, `c_v kappa / 2` in its
/// amplitude over its length squared (`c_v` the cosine of the angle
/// between the plane the wire bends in and the view's), and the views'
/// planes are orthogonal, so `kappa = 2 sqrt(sum_v (a_v / x_T,v^2)^2)`;
/// at most [`ARC_MAX_REACH`] over the longest view.
fn arc_curvature(families: &[Option<fit::Families>]) -> f64 {
    let views = families.iter().flatten();
    let sq: f64 = views
        .clone()
        .filter_map(|f| Some((f.arc_alone_mm? / f.x_tip_mm.powi(2)).powi(2)))
        .sum();
    let longest = views.map(|f| f.x_tip_mm).fold(0.0, f64::max);
    (2.0 * sq.sqrt()).min(ARC_MAX_REACH / longest)
}

/// Whether a frame's wire is shorter than its bending length, measured on
/// the frame itself (`l = (B L / F)^(1/3)` from its force `F = zeta U L`):
/// a wire drawn straight along its axis is bent only by its compression,
/// which amplifies its natural shape by `1 / (1 - (L / L_c)^3)`, under
/// 0.3 % a critical length of 7 l below; what such a frame shows is the
/// wire's natural shape, which for a uniform natural curvature is the arc.
/// There the frame takes the arc family whenever a view fitted it: on 13
/// to 40 rows (3 to 10 independent) the arc and a mode are told apart by
/// noise, and a mode, flat in curvature at its free end, has half an
/// arc's energy for the same deflection.
fn natural_shape(f: &FrameMeasurement, setup: &Setup) -> bool {
    within_bending_lengths(f, setup.wire.bending_rigidity_n_mm2, 1.0)
}

/// Whether a frame is shorter than `lengths` bending lengths of a wire of
/// rigidity `b_n_mm2` (N mm^2), measured on the frame itself
/// ([`shorter_than_bending_lengths`]); false without a length and a force.
fn within_bending_lengths(f: &FrameMeasurement, b_n_mm2: f64, lengths: f64) -> bool {
    match (f.length_mm, f.force_n) {
        (Some(len), Some(force)) => shorter_than_bending_lengths(len, force, b_n_mm2, lengths),
        _ => false,
    }
}

/// Whether `length_mm` is shorter than `lengths` bending lengths `(B L /
/// F)^(1/3)` (mm) of a wire of rigidity `b_n_mm2` (N mm^2) pushed by
/// `force_n` (N); false for a force or length not positive.
fn shorter_than_bending_lengths(length_mm: f64, force_n: f64, b_n_mm2: f64, lengths: f64) -> bool {
    force_n > 0.0 && length_mm > 0.0 && length_mm < lengths * (b_n_mm2 * length_mm / force_n).cbrt()
}

/// `r`'s frame fitted again as `refit` says.
fn refitted(
    r: &FrameResult,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    refit: &Refit,
    tilt_rad: &[f64],
) -> FrameResult {
    frame_physics_capped(
        r.measurement.clone(),
        setup,
        modes,
        rho_floor,
        refit,
        tilt_rad,
    )
}

/// [`frame_physics`] as `refit` says.
fn frame_physics_capped(
    f: FrameMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    refit: &Refit,
    tilt_rad: &[f64],
) -> FrameResult {
    let (all_modes, caps) = (refit.all_modes, refit.caps);
    let blocked = f.flags.iter().any(|x| x.spoils_shape());
    let natural = natural_shape(&f, setup);
    let fits: Vec<Option<ModeFit>> = if blocked {
        vec![None; f.centreline_mm.len()]
    } else {
        // The fit takes the rows as traced, before smoothing along the wire:
        // the modes do that smoothing, and their number is chosen on
        // independent errors.
        let views: Vec<Option<ViewRows>> = f
            .traces
            .iter()
            .zip(&setup.camera.view)
            .zip(caps.iter().zip(all_modes))
            .zip(tilt_rad.iter().chain(std::iter::repeat(&0.0)))
            .map(|(((t, v), (&cap, &all)), &tilt)| {
                let (points, tip_x) = view_points(t, v, tilt)?;
                let most = cap.min(modes.max_modes).max(1);
                let choice = if all { ModeChoice::Fixed } else { modes.choice };
                Some((points, tip_x, most, choice))
            })
            .collect();
        match refit.arc {
            ArcChoice::Free => fit_free_arc(&views, rho_floor, natural),
            ArcChoice::Natural(arc) if within_reach(&views, arc.kappa_per_mm) => {
                fit_natural_arc(&views, rho_floor, arc)
            }
            // Beyond a function of x, the arc is BIC's, at its most.
            ArcChoice::Natural(_) => fit_free_arc(&views, rho_floor, false),
            ArcChoice::Relaxed => views
                .iter()
                .map(|v| {
                    let (points, tip_x, most, choice) = v.as_ref()?;
                    fit::fit_families(points, *tip_x, (*most, *choice), rho_floor, 0.0)?
                        .plain
                        .map(|x| x.0)
                })
                .collect(),
        }
    };
    let front = setup.camera.front_view();
    let energies = match (fits.get(front), fits.get(1 - front)) {
        (Some(Some(a)), Some(Some(b))) => {
            let mut e = energy::energies(a, b, setup.wire.bending_rigidity_n_mm2);
            if let ArcChoice::Natural(arc) = refit.arc {
                e.energy_se_n_mm = e
                    .energy_se_n_mm
                    .hypot(arc.energy_share(&fits) * e.energy_n_mm);
            }
            Some(e)
        }
        _ => None,
    };
    let too_short = !blocked && energies.is_none();
    FrameResult {
        modes_used: fits
            .iter()
            .map(|x| x.as_ref().map(ModeFit::modes))
            .collect(),
        fits,
        measurement: f,
        energies,
        too_short,
        basis_limited: false,
        all_modes: all_modes.to_vec(),
        arc: refit.arc.clone(),
    }
}

/// The views' fits by BIC, the modes alone or a fitted arc beside them:
/// the frame's views take the arc together or neither does (both see one
/// wire), by the sum of their scores, always where the frame shows the
/// wire's natural shape (`natural`).
fn fit_free_arc(views: &[Option<ViewRows>], rho_floor: f64, natural: bool) -> Vec<Option<ModeFit>> {
    let fit_all = |kappa: f64| -> (Vec<Option<ModeFit>>, f64) {
        let families: Vec<Option<fit::Families>> = views
            .iter()
            .map(|v| {
                let (points, tip_x, most, choice) = v.as_ref()?;
                fit::fit_families(points, *tip_x, (*most, *choice), rho_floor, kappa)
            })
            .collect();
        let arc = families.iter().flatten().any(|f| f.arc.is_some())
            && (natural
                || total_score(&families, |f| &f.arc) < total_score(&families, |f| &f.plain));
        let next = arc_curvature(&families);
        (
            take_family(families, |f| if arc { f.arc.or(f.plain) } else { f.plain }),
            next,
        )
    };
    // The views' arcs are projections of one: their curvature from both
    // views' amplitudes of the arc alone, and the views fitted again with
    // it, whichever family the fit before chose (it chose against a
    // parabola, which a tip turned by half a radian is not).
    let (mut fits, mut kappa) = fit_all(0.0);
    for _ in 0..ARC_ITERATIONS {
        if kappa == 0.0 {
            break;
        }
        (fits, kappa) = fit_all(kappa);
    }
    fits
}

/// The sum over the views of one family's scores, each view's own where it
/// has none of that family.
fn total_score(
    families: &[Option<fit::Families>],
    family: impl Fn(&fit::Families) -> &Option<(ModeFit, f64)>,
) -> f64 {
    families
        .iter()
        .flatten()
        .filter_map(|f| family(f).as_ref().or(f.plain.as_ref()).map(|x| x.1))
        .sum()
}

/// Each view's fit of the family `pick` takes.
pub(super) fn take_family(
    families: Vec<Option<fit::Families>>,
    pick: impl Fn(fit::Families) -> Option<(ModeFit, f64)>,
) -> Vec<Option<ModeFit>> {
    families
        .into_iter()
        .map(|f| pick(f?).map(|x| x.0))
        .collect()
}

/// A view's fit whose largest candidate's residuals correlate so much more
/// than the run's typical frame's that they count as fewer than this
/// fraction of its effective rows (`m (1 - rho) / (1 + rho)`) has not
/// measured its noise but the shape the modes leave: a wire folded beyond
/// the basis leaves a smooth residual (rho 0.93 and more), and BIC and the
/// modes' significance, taking it for noise, kept six modes where ten
/// follow the shape better (a curved wire at 9.8 l: +16 %). Such a view is
/// fitted with every mode its rows support. The run's correlation is at
/// least the floor the tracer's smoothing makes (0.78 at its default 1 px),
/// and the tracer's noise correlates at 0.53 to 0.77 (10th and 90th
/// percentiles over data-samples and a curved campaign): a view above 0.88
/// is refitted when its residual is also over [`BASIS_LIMIT`] times the
/// run's median (a straight wire's correlated wiggle is not a shape the
/// modes miss).
pub const MISFIT_CORRELATION: f64 = 0.5;

/// Each view's median of `of` over the run's fits (NaN values left out;
/// NaN where none is left).
fn view_medians(results: &[FrameResult], views: usize, of: impl Fn(&ModeFit) -> f64) -> Vec<f64> {
    (0..views)
        .map(|v| {
            let values: Vec<f64> = results
                .iter()
                .filter_map(|r| r.fits.get(v)?.as_ref())
                .map(&of)
                .filter(|x| !x.is_nan())
                .collect();
            crate::stats::median(&values)
        })
        .collect()
}

/// Refit with every mode the views whose residual is the shape's, not the
/// noise's: correlated beyond [`MISFIT_CORRELATION`] of the run's median
/// correlation, and larger than [`BASIS_LIMIT`] times the run's median
/// residual (a residual at the noise's level says nothing of the shape,
/// however correlated).
fn refit_misfits(
    results: &mut [FrameResult],
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    tilt_rad: &[f64],
) {
    if modes.choice == ModeChoice::Fixed {
        return;
    }
    let views = setup.camera.view.len();
    let typical = view_medians(results, views, |f| f.residual_correlation);
    let typical_rms = view_medians(results, views, |f| f.rms_mm);
    let effective = |rho: f64| {
        let rho = rho.clamp(0.0, 0.95);
        (1.0 - rho) / (1.0 + rho)
    };
    results.par_iter_mut().for_each(|r| {
        let all_modes: Vec<bool> = (0..r.fits.len())
            .map(|v| {
                let run = typical.get(v).copied().unwrap_or(f64::NAN).max(rho_floor);
                r.fits[v].as_ref().is_some_and(|f| {
                    let own = f.residual_correlation;
                    own.is_finite()
                        && effective(own.max(rho_floor)) < MISFIT_CORRELATION * effective(run)
                        && f.rms_mm > BASIS_LIMIT * typical_rms[v]
                })
            })
            .collect();
        if all_modes.iter().any(|&a| a) {
            let caps = vec![modes.max_modes; all_modes.len()];
            let refit = Refit::like(r, &all_modes, &caps);
            *r = refitted(r, setup, modes, rho_floor, &refit, tilt_rad);
        }
    });
}

/// A view's mode count may exceed the larger of its neighbouring frames'
/// by at most this many: the shape changes little in a frame period, and a
/// count that jumps up for one frame and back has followed noise.
const MODE_JUMP: usize = 2;

/// Refit, capped, every frame whose mode count in a view exceeds both
/// neighbours' (the frames before and after it with a fit in that view)
/// by more than [`MODE_JUMP`]. The caps come from the first fits, so the
/// result does not depend on the order frames are visited in.
fn keep_modes_consistent(
    results: &mut [FrameResult],
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    tilt_rad: &[f64],
) {
    if modes.choice == ModeChoice::Fixed {
        return;
    }
    let views = setup.camera.view.len();
    let first: Vec<Vec<Option<usize>>> = results.iter().map(|r| r.modes_used.clone()).collect();
    let neighbour = |i: usize, v: usize, step: isize| -> Option<usize> {
        let mut j = i as isize + step;
        while j >= 0 && (j as usize) < first.len() {
            if let Some(n) = first[j as usize].get(v).copied().flatten() {
                return Some(n);
            }
            j += step;
        }
        None
    };
    for i in 0..results.len() {
        // A view fitted with all its modes follows a shape, not noise.
        let caps: Vec<usize> = (0..views)
            .map(|v| match (neighbour(i, v, -1), neighbour(i, v, 1)) {
                _ if results[i].all_modes.get(v) == Some(&true) => modes.max_modes,
                (Some(a), Some(b)) => a.max(b) + MODE_JUMP,
                _ => modes.max_modes,
            })
            .collect();
        let over = first[i]
            .iter()
            .zip(&caps)
            .any(|(n, cap)| n.is_some_and(|n| n > *cap));
        if over {
            let all_modes = results[i].all_modes.clone();
            let refit = Refit::like(&results[i], &all_modes, &caps);
            results[i] = refitted(&results[i], setup, modes, rho_floor, &refit, tilt_rad);
        }
    }
}

/// A fit at the most modes allowed whose RMS residual exceeds this many
/// times the run's median residual in that view has not followed the shape:
/// most of a run's frames are fitted down to the tracing noise, so the
/// median is that noise, measured on the run itself.
pub const BASIS_LIMIT: f64 = 3.0;

/// The residual a fit beyond its basis leaves is smoothed over this many
/// rows either side of each row: the rows' noise, differentiated twice,
/// falls as the window's 2.5th power, and the residual of modes beyond the
/// tenth spans some 50 rows a wave. On the exact centrelines of a fast run
/// at 9.7 to 10.4 l (2 views of 260 rows), 3 rows either side leave -0.3 %
/// to 0, 12 rows +1.2 to -0.2 %. On the same run as traced (60 fps, a
/// full-period exposure), with the residual's curvature added to every
/// frame at 10 modes, the energy after buckling at 360 mm/s was 44.8 % RMS
/// at 4 rows, 8.0 at 6, 2.9 at 8, 1.6 at 12 and at 16; added to the
/// flagged frames only, as here, 1.8 % at 12.
pub const RESIDUAL_HALF_ROWS: usize = 12;

/// Mark the frames whose shape the mode basis could not follow
/// ([`BASIS_LIMIT`]); returns, per frame, which views could not.
fn mark_basis_limited(results: &mut [FrameResult], max_modes: usize) -> Vec<Vec<bool>> {
    let views = results.iter().map(|r| r.fits.len()).max().unwrap_or(0);
    let mut limited = vec![vec![false; views]; results.len()];
    let rms_of = |r: &FrameResult, v: usize| Some(r.fits.get(v)?.as_ref()?.rms_mm);
    let cap = max_modes.min(modes::MAX_MODES);
    let typical_rms = view_medians(results, views, |f| f.rms_mm);
    for (v, &typical) in typical_rms.iter().enumerate() {
        if !typical.is_finite() {
            continue;
        }
        for (r, limited) in results.iter_mut().zip(&mut limited) {
            let at_cap = r
                .modes_used
                .get(v)
                .copied()
                .flatten()
                .is_some_and(|n| n >= cap);
            if at_cap && rms_of(r, v).is_some_and(|x| x > BASIS_LIMIT * typical) {
                r.basis_limited = true;
                limited[v] = true;
            }
        }
    }
    limited
}

/// The energy of every frame some view of which the modes could not follow
/// (`limited`, per frame and view), again with those views' residual slope
/// and curvature added to the modes' ([`energy::ResidualCurvature`], over
/// [`RESIDUAL_HALF_ROWS`] rows either side). Only there: where the modes
/// follow the shape, the residual is the tracer's noise, and its curvature
/// would only add energy.
fn add_residual_curvature(
    results: &mut [FrameResult],
    limited: &[Vec<bool>],
    setup: &Setup,
    tilt_rad: &[f64],
) {
    let front = setup.camera.front_view();
    for (r, limited) in results.iter_mut().zip(limited) {
        if !limited.iter().any(|&x| x) || r.energies.is_none() {
            continue;
        }
        let residuals: Vec<Option<energy::ResidualCurvature>> = (0..r.fits.len())
            .map(|v| {
                let fit = r.fits[v].as_ref().filter(|_| limited[v])?;
                let tilt = tilt_rad.get(v).copied().unwrap_or(0.0);
                let (points, _) =
                    view_points(&r.measurement.traces[v], &setup.camera.view[v], tilt)?;
                Some(energy::ResidualCurvature::new(
                    &points,
                    fit,
                    RESIDUAL_HALF_ROWS,
                ))
            })
            .collect();
        if let (Some(Some(a)), Some(Some(b))) = (r.fits.get(front), r.fits.get(1 - front)) {
            r.energies = Some(energy::energies_with_residuals(
                a,
                b,
                [residuals[front].as_ref(), residuals[1 - front].as_ref()],
                setup.wire.bending_rigidity_n_mm2,
            ));
        }
    }
}

/// Fit every frame of a measured run (in parallel), traced by a tracer
/// with settings `trace` (its smoothing correlates the rows' errors), the
/// wire leaving the nozzle at `tilt_rad` (per view, [`nozzle_tilt`]), its
/// longer frames keeping its natural arc as `decision` says. Fails when no
/// frame holds enough rows of wire for one mode: such a run says nothing.
pub fn fit_run(
    mut m: RunMeasurement,
    setup: &Setup,
    modes: &ModesConfig,
    trace: &TraceSettings,
    run_dir: &std::path::Path,
    tilt_rad: &[f64],
    decision: NaturalDecision,
) -> Result<RunResult, RunError> {
    let rho_floor = fit::smoothing_correlation(f64::from(trace.smoothing_px));
    let frames: Vec<FrameMeasurement> = std::mem::take(&mut m.frames);
    let tilt_rad = tilt_rad.to_vec();
    // Once, however often the run is fitted.
    for w in nozzle::warnings(&tilt_rad, setup) {
        if !m.warnings.contains(&w) {
            m.warnings.push(w);
        }
    }
    let mut results: Vec<FrameResult> = frames
        .into_par_iter()
        .map(|f| frame_physics(f, setup, modes, rho_floor, &tilt_rad))
        .collect();
    let natural_margin_bic =
        natural::keep_arcs_natural(&mut results, setup, modes, (rho_floor, &tilt_rad), decision);
    refit_misfits(&mut results, setup, modes, rho_floor, &tilt_rad);
    keep_modes_consistent(&mut results, setup, modes, rho_floor, &tilt_rad);
    let limited = mark_basis_limited(&mut results, modes.max_modes);
    add_residual_curvature(&mut results, &limited, setup, &tilt_rad);
    if results.iter().all(|r| r.energies.is_none()) {
        return Err(RunError::Unusable(format!(
            "{}: no frame holds enough rows of wire for one mode ({} rows per mode)",
            run_dir.display(),
            fit::ROWS_PER_MODE
        )));
    }
    Ok(RunResult {
        measurement: m,
        frames: results,
        nozzle_tilt_rad: tilt_rad,
        natural_margin_bic,
    })
}

#[cfg(test)]
mod tests {
    use super::shorter_than_bending_lengths;

    #[test]
    fn the_bending_length_is_read_off_the_force() {
        // B = 22 N mm^2, L = 10 mm: at 0.0022 N, l = (22 * 10 / 0.0022)^(1/3)
        // = 46.4 mm; at 0.3 N, 9.02 mm; at 0.22 N exactly 10 mm.
        assert!(shorter_than_bending_lengths(10.0, 0.0022, 22.0, 1.0));
        assert!(!shorter_than_bending_lengths(10.0, 0.3, 22.0, 1.0));
        assert!(shorter_than_bending_lengths(10.0, 0.219, 22.0, 1.0));
        assert!(!shorter_than_bending_lengths(10.0, 0.221, 22.0, 1.0));
        assert!(!shorter_than_bending_lengths(10.0, 0.0, 22.0, 1.0));
        assert!(!shorter_than_bending_lengths(0.0, 0.1, 22.0, 1.0));
    }
}
