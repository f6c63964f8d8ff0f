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
use super::{natural_shape, refitted, ArcChoice, FrameResult, NaturalArc, Refit};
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
    let terms: Vec<(f64, f64)> = views
        .iter()
        .map(|f| {
            let x2 = f.x_tip_mm.powi(2);
            (f.arc_mm / x2, f.covariance_mm2[(0, 0)].max(0.0).sqrt() / x2)
        })
        .collect();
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
    let arcs: Vec<&FrameResult> = short
        .iter()
        .copied()
        .filter(|r| arc_curvature_se(&r.fits).is_some())
        .collect();
    if 2 * arcs.len() < short.len() {
        return None;
    }
    let curvatures: Vec<(f64, f64)> = arcs
        .iter()
        .filter_map(|r| arc_curvature_se(&r.fits))
        .collect();
    let (kappa, _) = combine(&curvatures)?;
    let views = setup.camera.view.len();
    let projection_per_mm = (0..views)
        .map(|v| {
            let amplitudes: Vec<(f64, f64)> = arcs
                .iter()
                .filter_map(|r| r.fits.get(v)?.as_ref())
                .map(|f| {
                    let x2 = f.x_tip_mm.powi(2);
                    (f.arc_mm / x2, f.covariance_mm2[(0, 0)].max(0.0).sqrt() / x2)
                })
                .collect();
            combine(&amplitudes).map_or(0.0, |c| c.0)
        })
        .collect();
    Some(NaturalArc {
        kappa_per_mm: kappa,
        projection_per_mm,
    })
}

/// Fit again every frame longer than its bending length of a run with a
/// natural curvature ([`natural_arc`]): by BIC, the modes alone (the shape
/// has relaxed: a straight wire's initial arc) or beside the natural arc,
/// kept at its free end, fixed (a fitted arc would take up the load's
/// bend too: the module's comment).
pub(super) fn keep_arcs_natural(
    results: &mut [FrameResult],
    setup: &Setup,
    modes: &ModesConfig,
    rho_floor: f64,
    tilt_rad: &[f64],
) {
    let Some(natural) = natural_arc(results, setup) else {
        return;
    };
    let arc = ArcChoice::Natural(natural);
    results.par_iter_mut().for_each(|r| {
        if natural_shape(&r.measurement, setup) || r.energies.is_none() {
            return;
        }
        let refit = Refit {
            all_modes: &r.all_modes.clone(),
            caps: &vec![modes.max_modes; r.fits.len()],
            arc: &arc,
        };
        *r = refitted(r, setup, modes, rho_floor, &refit, tilt_rad);
    });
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
