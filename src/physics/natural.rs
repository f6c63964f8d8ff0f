//! A naturally curved wire's curvature belongs to its material: one wire,
//! drawn along its own axis, shows the same natural curvature in every
//! frame of a run, and its moment-free tip keeps it. Frames shorter than
//! their bending length show it undisturbed (they take the arc whenever a
//! view fits one: the parent module's `natural_shape`), and give it. A
//! longer frame either keeps it at its free end, beside the modes that
//! carry the load's bend, or has let it go (the paper's model's initial
//! arc relaxes within its first step): BIC chooses between the modes
//! beside the natural arc and the modes alone. An arc fitted freely
//! beside the few modes the noise allows would take up the load's bend
//! too (docs/pipeline.md, the fit).

use rayon::prelude::*;

use super::fit::ModeFit;
use super::nozzle::usable;
use super::{
    fit, natural_shape, refitted, take_family, within_bending_lengths, ArcChoice, FrameResult,
    Refit, ViewRows, ARC_MAX_REACH,
};
use crate::config::ModesConfig;
use crate::recording::format::Setup;

/// The curvature (1/mm) of the arc a frame's views took together, and its
/// standard error (1/mm): `kappa = 2 sqrt(sum_v (a_v / x_T,v^2)^2)` from
/// each view's arc amplitude `a_v` (mm, its variance the fit's), as the
/// views see the arc's projections on orthogonal planes; `None` unless
/// every fitted view has the arc, or when it is flat.
pub(super) fn arc_curvature_se(fits: &[Option<ModeFit>]) -> Option<(f64, f64)> {
    let views: Vec<&ModeFit> = fits.iter().flatten().collect();
    if views.is_empty() || !views.iter().all(|f| f.has_arc_parameter()) {
        return None;
    }
    let terms: Vec<(f64, f64)> = views.iter().map(|f| arc_projection(f)).collect();
    let s = terms.iter().map(|(c, _)| c * c).sum::<f64>().sqrt();
    if s == 0.0 {
        return None;
    }
    // d kappa / d c_v = 2 c_v / s.
    let se = 2.0
        * terms
            .iter()
            .map(|(c, e)| (c / s * e).powi(2))
            .sum::<f64>()
            .sqrt();
    Some((2.0 * s, se))
}

/// The weighted mean of `(value, standard error)` pairs and its standard
/// error, inflated by their scatter where it exceeds their errors
/// (`sqrt(chi^2 / (n - 1))`); `None` for no finite pair with a positive
/// error (the pairs weighed as the nozzle's tilts are, [`usable`]).
pub(super) fn combine(values: &[(f64, f64)]) -> Option<(f64, f64)> {
    let kept: Vec<(f64, f64)> = usable(values).collect();
    let weight: f64 = kept.iter().map(|v| v.1).sum();
    if kept.is_empty() || !weight.is_finite() {
        return None;
    }
    let mean = kept.iter().map(|v| v.0 * v.1).sum::<f64>() / weight;
    let chi2: f64 = kept.iter().map(|v| v.1 * (v.0 - mean).powi(2)).sum();
    let inflation = if kept.len() > 1 {
        (chi2 / (kept.len() - 1) as f64).sqrt().max(1.0)
    } else {
        1.0
    };
    Some((mean, inflation / weight.sqrt()))
}

/// A view's arc as it sees it: its amplitude over its length squared `a_v
/// / x_T,v^2` (1/mm) and that ratio's standard error (1/mm).
fn arc_projection(f: &ModeFit) -> (f64, f64) {
    let x2 = f.x_tip_mm.powi(2);
    (f.arc_mm / x2, f.covariance_mm2[(0, 0)].max(0.0).sqrt() / x2)
}

/// The run's natural curvature, when its frames shorter than their
/// bending length measure one: at least half of those fitted took the arc
/// (a straight wire's take it only where noise makes one), their
/// curvatures [`combine`]d, and each view's projection from its
/// amplitudes likewise; `None` otherwise.
fn natural_arc(results: &[FrameResult], setup: &Setup) -> Option<NaturalArc> {
    let short: Vec<&FrameResult> = results
        .iter()
        .filter(|r| r.energies.is_some() && natural_shape(&r.measurement, setup))
        .collect();
    let (arcs, curvatures): (Vec<&FrameResult>, Vec<(f64, f64)>) = short
        .iter()
        .filter_map(|r| Some((*r, arc_curvature_se(&r.fits)?)))
        .unzip();
    if 2 * arcs.len() < short.len() {
        return None;
    }
    let (kappa, kappa_se) = combine(&curvatures)?;
    let views = setup.camera.view.len();
    let projection_per_mm = (0..views)
        .map(|v| {
            let amplitudes: Vec<(f64, f64)> = arcs
                .iter()
                .filter_map(|r| r.fits.get(v)?.as_ref())
                .map(arc_projection)
                .collect();
            combine(&amplitudes).map_or(0.0, |c| c.0)
        })
        .collect();
    Some(NaturalArc {
        kappa_per_mm: kappa,
        kappa_se_per_mm: kappa_se,
        projection_per_mm,
    })
}

/// Fit again every frame longer than its bending length of a run with a
/// natural curvature ([`natural_arc`], which only BIC's arcs give), all of
/// them alike: beside the natural arc, fixed (a wire whose curvature is
/// its material's, its free end keeping it), or with the modes alone (the
/// shape has let the arc go, as the paper's model's initial arc does),
/// whichever the BIC scores of the frames shorter than
/// [`DECIDING_LENGTHS`] bending lengths prefer, summed, by
/// [`DECISIVE_BIC`], or as `decision` (the campaign's) says; else each
/// frame by its own, by as much (the modes alone without it). Frame by
/// frame the two are told apart by noise, a run's frames together are
/// not; a longer wire's shape, bent by its load beyond the modes the noise
/// allows, is neither. Returns the run's margin (the BIC scores of the
/// modes alone less those beside the arc), `None` without a natural
/// curvature.
pub(super) fn keep_arcs_natural(
    results: &mut [FrameResult],
    setup: &Setup,
    modes: &ModesConfig,
    (rho_floor, tilt_rad): (f64, &[f64]),
    decision: NaturalDecision,
) -> Option<f64> {
    let natural = natural_arc(results, setup)?;
    let long: Vec<usize> = (0..results.len())
        .filter(|&i| {
            results[i].energies.is_some() && !natural_shape(&results[i].measurement, setup)
        })
        .collect();
    let refit_all = |arc: &ArcChoice| -> Vec<FrameResult> {
        long.par_iter()
            .map(|&i| {
                let r = &results[i];
                let refit = Refit {
                    all_modes: &r.all_modes,
                    caps: &vec![modes.max_modes; r.fits.len()],
                    arc,
                };
                refitted(r, setup, modes, rho_floor, &refit, tilt_rad)
            })
            .collect()
    };
    let kept = refit_all(&ArcChoice::Natural(natural));
    let relaxed = refit_all(&ArcChoice::Relaxed);
    let b = setup.wire.bending_rigidity_n_mm2;
    let run_score = |frames: &[FrameResult]| -> f64 {
        frames
            .iter()
            .filter(|r| within_bending_lengths(&r.measurement, b, DECIDING_LENGTHS))
            .map(frame_score)
            .sum()
    };
    // Decisive evidence (Kass and Raftery's) either way, or each frame's
    // own (a fast run has one or two frames under 2 l); without it, the
    // modes alone, the paper's fit: forcing an arc on a wire that let it go
    // costs more energy than the arc the modes miss.
    let margin = run_score(&relaxed) - run_score(&kept);
    let chosen: Vec<FrameResult> = if decision == NaturalDecision::Keep || margin > DECISIVE_BIC {
        kept
    } else if decision == NaturalDecision::Relax || margin < -DECISIVE_BIC {
        relaxed
    } else {
        kept.into_iter()
            .zip(relaxed)
            .map(|(k, r)| {
                if frame_score(&r) - frame_score(&k) > DECISIVE_BIC {
                    k
                } else {
                    r
                }
            })
            .collect()
    };
    for (i, r) in long.into_iter().zip(chosen) {
        results[i] = r;
    }
    Some(margin)
}

/// Who decides whether a run's longer frames keep its natural arc.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NaturalDecision {
    /// The run's own frames ([`keep_arcs_natural`]).
    Run,
    /// The campaign: they keep it.
    Keep,
    /// The campaign: they let it go.
    Relax,
}

impl NaturalDecision {
    /// The campaign's decision from its runs' BIC margins (`relaxed -
    /// kept`, [`keep_arcs_natural`]'s): one wire, so one answer, when their
    /// sum is decisive; `Run` otherwise.
    pub fn of_campaign(margins: impl Iterator<Item = f64>) -> Self {
        let total: f64 = margins.sum();
        if total > DECISIVE_BIC {
            NaturalDecision::Keep
        } else if total < -DECISIVE_BIC {
            NaturalDecision::Relax
        } else {
            NaturalDecision::Run
        }
    }

    /// Whether a run's own margin (BIC) left the choice to its frames.
    pub fn undecided(margin: f64) -> bool {
        margin.abs() <= DECISIVE_BIC
    }
}

/// A difference of BIC scores that is very strong evidence (Kass and
/// Raftery, 1995): a run whose frames do not give it leaves each frame to
/// choose on its own.
const DECISIVE_BIC: f64 = 10.0;

/// A frame's score: its views' BIC (or GCV) scores summed.
fn frame_score(r: &FrameResult) -> f64 {
    r.fits.iter().flatten().map(|f| f.score).sum()
}

/// The frames that decide whether a run's wire keeps its natural arc are
/// shorter than this many bending lengths (each measured on the frame
/// itself, as `natural_shape` does).
const DECIDING_LENGTHS: f64 = 2.0;

/// A run's natural curvature, as its frames shorter than their bending
/// length show it.
#[derive(Debug, Clone, PartialEq)]
pub struct NaturalArc {
    /// The curvature (1/mm).
    pub kappa_per_mm: f64,
    /// Its standard error (1/mm).
    pub kappa_se_per_mm: f64,
    /// Per view (setup order), the arc's projection `c` (1/mm): the view
    /// sees `c h(x)`, [`fit::arc_shape`]'s `h` at `kappa_per_mm`.
    pub projection_per_mm: Vec<f64>,
}

impl NaturalArc {
    /// The relative standard error its own error gives a frame's energy
    /// when some view of `fits` took it (fixed, so not in the fit's
    /// covariance): `2 se / kappa`, as if the arc held all the energy (a
    /// bound), 0 otherwise.
    pub(super) fn energy_share(&self, fits: &[Option<ModeFit>]) -> f64 {
        let took = fits
            .iter()
            .flatten()
            .any(|f| f.arc_mm != 0.0 && !f.has_arc_parameter());
        if took && self.kappa_per_mm != 0.0 {
            2.0 * self.kappa_se_per_mm / self.kappa_per_mm.abs()
        } else {
            0.0
        }
    }
}

/// Whether an arc of curvature `kappa` (1/mm) is a function of x over every
/// view ([`ARC_MAX_REACH`]).
pub(super) fn within_reach(views: &[Option<ViewRows>], kappa: f64) -> bool {
    views
        .iter()
        .flatten()
        .all(|v| kappa.abs() * v.1 <= ARC_MAX_REACH)
}

/// The views' fits beside the run's natural arc (fixed), each view's modes
/// alone where it has no such fit.
pub(super) fn fit_natural_arc(
    views: &[Option<ViewRows>],
    rho_floor: f64,
    arc: &NaturalArc,
) -> Vec<Option<ModeFit>> {
    let families: Vec<Option<fit::Families>> = views
        .iter()
        .zip(arc.projection_per_mm.iter().chain(std::iter::repeat(&0.0)))
        .map(|(v, &c)| {
            let (points, tip_x, most, choice) = v.as_ref()?;
            let natural = (c, arc.kappa_per_mm);
            fit::fit_families_beside(points, *tip_x, (*most, *choice), rho_floor, natural)
        })
        .collect();
    take_family(families, |f| f.natural.or(f.plain))
}

#[cfg(test)]
mod tests {
    use super::{arc_curvature_se, combine};
    use crate::physics::fit::{arc_shape, fit_families, ModeChoice};

    /// An arc of 0.02 /mm in a plane at 30 degrees to the front view's,
    /// 40 rows 0.73 mm apart in each view, 0.02 mm of independent noise:
    /// over 400 copies the arcs' curvature comes back unbiased, and its
    /// standard error is its scatter.
    #[test]
    fn an_arcs_curvature_and_its_error() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (kappa, x_t) = (0.02, 29.2);
        let projection = [30f64.to_radians().cos(), 30f64.to_radians().sin()];
        let noise = Normal::new(0.0, 0.02).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut found, mut errors) = (Vec::new(), Vec::new());
        for _ in 0..400 {
            let fits: Vec<_> = projection
                .iter()
                .map(|c| {
                    let pts: Vec<[f64; 2]> = (1..=40)
                        .map(|i| i as f64 * 0.73)
                        .map(|x| {
                            [
                                x,
                                c * kappa * arc_shape(x, kappa)[0] / 2.0 + noise.sample(&mut rng),
                            ]
                        })
                        .collect();
                    let families = fit_families(&pts, x_t, (1, ModeChoice::Bic), 0.0, kappa);
                    Some(families.unwrap().arc.unwrap().0)
                })
                .collect();
            let (k, se) = arc_curvature_se(&fits).unwrap();
            found.push(k);
            errors.push(se);
        }
        let n = found.len() as f64;
        let mean = found.iter().sum::<f64>() / n;
        let scatter = (found.iter().map(|k| (k - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let stated = errors.iter().sum::<f64>() / n;
        assert!(
            (mean / kappa - 1.0).abs() < 3.0 * scatter / n.sqrt() / kappa + 1e-3,
            "{mean}"
        );
        assert!(
            (stated / scatter - 1.0).abs() < 0.15,
            "error {stated} /mm, scatter {scatter} /mm"
        );
    }

    #[test]
    fn combining_weighs_by_the_errors_and_keeps_the_scatter() {
        // 1 +/- 0.1 and 2 +/- 0.2: weights 100 and 25, mean (100 + 50) /
        // 125 = 1.2; chi^2 = (0.2 / 0.1)^2 + (0.8 / 0.2)^2 = 20 on 1
        // degree of freedom, the error 1 / sqrt(125) times sqrt(20) = 0.4.
        let (mean, se) = combine(&[(1.0, 0.1), (2.0, 0.2)]).unwrap();
        assert!((mean - 1.2).abs() < 1e-12, "{mean}");
        assert!((se - 0.4).abs() < 1e-12, "{se}");
        // Agreeing values keep the errors' own: 1 / sqrt(200).
        let (_, se) = combine(&[(1.0, 0.1), (1.0, 0.1)]).unwrap();
        assert!((se - 0.1 / 2f64.sqrt()).abs() < 1e-12);
        assert!(combine(&[]).is_none());
        assert!(combine(&[(1.0, 0.0)]).is_none());
    }
}
