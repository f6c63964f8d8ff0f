//! The switch-on placed by the physics when the LED leaves it in a dark
//! gap. A switch-on between two exposures shows only in the frame after
//! the gap, fully lit: the frames place it within the gap, at its middle,
//! up to half a gap off. But the motor starts with the LED, and before the
//! wire buckles both the load cell's force (on the DAQ's clock, whose edge
//! is exact to a sample) and the wire's length (on the video's) are
//! proportional to the extruded length, C0 = zeta U L. So the straight
//! lines through each against time, over the same frames, cross zero at the
//! same time when the clocks agree, whatever zeta, the speed and the
//! motor's ramp; the difference of their zero crossings is the video
//! clock's error. It is taken within the gap (the LED's verdict stands),
//! and only there: inside an exposure the LED's own resolution is finer
//! than a length's bias (a fraction of a pixel) over the speed.
//!
//! Only where the force is proportional to the length, as the frames show
//! it: a naturally curved wire, dragged along its arc, pulls less than
//! `zeta U L` as it lengthens (the friction fit's pull factor), and the
//! lines through a force that bends below the length's cross zero apart
//! by up to a gap on a random rig's curved wire. Where the force against
//! the length curves by more than its noise, the LED's verdict stands
//! alone.

use nalgebra::{Matrix3, Vector3};

use crate::recording::force_fit::ForceFit;
use crate::stats::{correlation_inflation, line_fit};

use super::{Flag, FrameMeasurement};
use crate::recording::format::Setup;
use crate::recording::sync::VideoEdge;

/// The switch-on the frames left in a dark gap (`edge.in_gap`) placed
/// inside it by the force and the length ([`clock_shift`]): the edge, its
/// uncertainty and every frame's time moved, each frame's force read again
/// at its new time (flagged `no_force` where there is none).
pub(super) fn place_in_gap(
    edge: &mut VideoEdge,
    frames: &mut [FrameMeasurement],
    fit: &ForceFit,
    setup: &Setup,
) {
    let half_gap_s = 0.5 * (1.0 / setup.camera.fps - setup.camera.exposure());
    let extrusion = setup.wire.extrusion_length_mm;
    let views = &setup.camera.view;
    let mm_per_px = views.iter().map(|v| v.mm_per_px).sum::<f64>() / views.len() as f64;
    let Some((shift, uncertainty_s)) = clock_shift(frames, fit, extrusion, half_gap_s, mm_per_px)
    else {
        return;
    };
    edge.time_s -= shift;
    edge.uncertainty_s = uncertainty_s;
    for f in frames {
        f.time_s += shift;
        f.force_n = fit.at(f.time_s).map(|x| x.force_n);
        f.flags.retain(|&flag| flag != Flag::NoForce);
        if f.force_n.is_none() {
            f.flags.push(Flag::NoForce);
            f.flags.sort();
        }
    }
}

/// The frames the lines are fitted over: lengths between these fractions
/// of the extrusion (well past the motor's ramp, during which the force,
/// zeta v L, lags the length more; before any wire buckles).
const LENGTH_RANGE: [f64; 2] = [0.2, 0.5];

/// A measured length's bias: up to about this many pixels (where the tip
/// sits in its blur), so that the length's zero crossing is this over the
/// speed off.
const LENGTH_BIAS_PX: f64 = 0.5;

/// The fewest frames the lines are fitted over.
const MIN_FRAMES: usize = 4;

/// How much later (s) the frames' run times are than they should be, and
/// how far off that may be (s, two standard errors): the
/// force and the length's estimate (limited to `half_gap_s` (s) either
/// way) weighed against the gap's, a switch-on anywhere in it (a variance
/// of its width squared over 12), by their variances, the length's from a
/// bias of [`LENGTH_BIAS_PX`] at `mm_per_px` (mm/px); `None` with too few
/// frames in [`LENGTH_RANGE`] of `extrusion_mm`.
pub(super) fn clock_shift(
    frames: &[FrameMeasurement],
    fit: &ForceFit,
    extrusion_mm: f64,
    half_gap_s: f64,
    mm_per_px: f64,
) -> Option<(f64, f64)> {
    let [lo, hi] = LENGTH_RANGE.map(|f| f * extrusion_mm);
    let (mut lengths, mut forces) = (Vec::new(), Vec::new());
    for f in frames {
        let Some(l) = f.length_mm.filter(|l| (lo..=hi).contains(l)) else {
            continue;
        };
        let Some(force) = fit.at(f.time_s) else {
            continue;
        };
        lengths.push((f.time_s, l));
        forces.push((f.time_s, force.force_n));
    }
    if lengths.len() < MIN_FRAMES {
        return None;
    }
    let pairs: Vec<(f64, f64)> = lengths
        .iter()
        .zip(&forces)
        .map(|(l, f)| (l.1, f.1))
        .collect();
    if !proportional(&pairs) {
        return None;
    }
    let (length, force) = (line_fit(&lengths)?, line_fit(&forces)?);
    if !(length.slope > 0.0 && force.slope > 0.0) {
        return None;
    }
    let shift = force.x_at(0.0) - length.x_at(0.0);
    let var_gap = (2.0 * half_gap_s).powi(2) / 12.0;
    let var_physics = (LENGTH_BIAS_PX * mm_per_px / length.slope).powi(2);
    let weight = var_gap / (var_gap + var_physics);
    let se = (weight * var_physics).sqrt();
    shift
        .is_finite()
        .then(|| (weight * shift.clamp(-half_gap_s, half_gap_s), 2.0 * se))
}

/// The force against the length curves when its quadratic term stands this
/// many standard errors out (as a mode must, [`crate::physics::fit::MODE_T_MIN`]).
const PROPORTIONAL_T: f64 = 3.0;

/// Whether the forces (N) at the frames' lengths (mm), `(length, force)`
/// pairs, lie on a line, up to their noise: the quadratic term of
/// `F = c0 + c1 u + c2 u^2` (`u` the length centred and scaled) within
/// [`PROPORTIONAL_T`] standard errors of 0, the residuals' correlation
/// from frame to frame (the force estimator's window may span frames)
/// counted. True with too few pairs to tell.
fn proportional(pairs: &[(f64, f64)]) -> bool {
    let n = pairs.len();
    if n < 4 {
        return true;
    }
    let mean = pairs.iter().map(|p| p.0).sum::<f64>() / n as f64;
    let scale = pairs.iter().map(|p| (p.0 - mean).abs()).fold(0.0, f64::max);
    if scale <= 0.0 {
        return true;
    }
    let row = |l: f64| {
        let u = (l - mean) / scale;
        Vector3::new(1.0, u, u * u)
    };
    let (mut ata, mut atb) = (Matrix3::zeros(), Vector3::zeros());
    for &(l, f) in pairs {
        let a = row(l);
        ata += a * a.transpose();
        atb += a * f;
    }
    let Some(inverse) = ata.try_inverse() else {
        return true;
    };
    let c = inverse * atb;
    let residuals: Vec<f64> = pairs.iter().map(|&(l, f)| f - row(l).dot(&c)).collect();
    let rss: f64 = residuals.iter().map(|r| r * r).sum();
    let variance = rss / (n - 3) as f64 * correlation_inflation(&residuals);
    let se = (variance * inverse[(2, 2)]).sqrt();
    // A standard error that is not a number tells nothing: a line.
    let curved = c[2].abs() > PROPORTIONAL_T * se;
    !curved
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Forces along 60 frames, with noise of 0.2 % of the last: on the
    /// line a straight wire pulls (with an offset, a clock's error) the
    /// test passes; a pull that falls 4 % below that line across the
    /// window, as a naturally curved wire's does, fails it; three frames
    /// cannot tell.
    #[test]
    fn a_force_bending_below_the_length_is_not_proportional() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.002 * 0.03).unwrap();
        let lengths: Vec<f64> = (0..60).map(|i| 40.0 + f64::from(i)).collect();
        let straight: Vec<(f64, f64)> = lengths
            .iter()
            .map(|&l| (l, 3e-4 * (l + 1.5) + noise.sample(&mut rng)))
            .collect();
        assert!(proportional(&straight));
        let curved: Vec<(f64, f64)> = lengths
            .iter()
            .map(|&l| {
                let g = 1.0 - 0.04 * ((l - 40.0) / 59.0).powi(2);
                (l, 3e-4 * l * g + noise.sample(&mut rng))
            })
            .collect();
        assert!(!proportional(&curved));
        assert!(proportional(&straight[..3]));
    }
}
