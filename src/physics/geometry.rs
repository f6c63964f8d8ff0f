//! From pixel traces to the wire's 3-D centreline in mm.
//!
//! Each view has its own nozzle row and scale, so the two views are paired
//! on x in mm, never on row index: both are resampled on one x grid, where
//! the front view gives y(x) and the mirror view z(x).

use crate::recording::format::View;

/// A view's centreline in mm: `[x, lateral]` pairs (x down from the
/// nozzle, lateral = y in the front view and z in the mirror), x increasing,
/// starting at the nozzle `[0, 0]`.
pub fn to_mm(view: &View, points_px: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(points_px.len() + 1);
    out.push([0.0, 0.0]);
    out.extend(
        points_px
            .iter()
            .map(|&[c, r]| [view.x_mm(r), view.lateral_mm(c)])
            .filter(|p| p[0] > 0.0),
    );
    out
}

/// Linear interpolation of `curve` (x increasing) at `x`; `None` outside it.
pub fn interpolate(curve: &[[f64; 2]], x: f64) -> Option<f64> {
    let i = curve.partition_point(|p| p[0] < x);
    if i == 0 {
        return (curve.first()?[0] == x).then(|| curve[0][1]);
    }
    if i >= curve.len() {
        return None;
    }
    let ([x0, y0], [x1, y1]) = (curve[i - 1], curve[i]);
    Some(y0 + (x - x0) / (x1 - x0) * (y1 - y0))
}

/// The 3-D centreline `[x, y, z]` (mm) on a grid of spacing `step_mm` from
/// the nozzle to the end of the shorter view.
pub fn pair_views(front: &[[f64; 2]], mirror: &[[f64; 2]], step_mm: f64) -> Vec<[f64; 3]> {
    let end = front
        .last()
        .map_or(0.0, |p| p[0])
        .min(mirror.last().map_or(0.0, |p| p[0]));
    let n = (end / step_mm).floor() as usize;
    let mut xs: Vec<f64> = (0..=n).map(|j| j as f64 * step_mm).collect();
    if end - n as f64 * step_mm > 1e-9 {
        xs.push(end);
    }
    xs.iter()
        .filter_map(|&x| Some([x, interpolate(front, x)?, interpolate(mirror, x)?]))
        .collect()
}

/// Arc length (mm) of a polyline.
pub fn arc_length(points: &[[f64; 3]]) -> f64 {
    points
        .windows(2)
        .map(|w| {
            ((w[1][0] - w[0][0]).powi(2)
                + (w[1][1] - w[0][1]).powi(2)
                + (w[1][2] - w[0][2]).powi(2))
            .sqrt()
        })
        .sum()
}

/// Arc length (mm) of a 2-D curve from `x_from` on.
fn arc_length_2d_from(curve: &[[f64; 2]], x_from: f64) -> f64 {
    let Some(start) = interpolate(curve, x_from) else {
        return 0.0;
    };
    let mut previous = [x_from, start];
    let mut total = 0.0;
    for &p in curve.iter().filter(|p| p[0] > x_from) {
        total += ((p[0] - previous[0]).powi(2) + (p[1] - previous[1]).powi(2)).sqrt();
        previous = p;
    }
    total
}

/// The extruded length (mm): the 3-D arc length of the paired views from
/// the nozzle to the end of the shorter one, plus the longer view's own arc
/// length beyond it (its tip lies lower in that view by less than a pixel
/// or two; the other lateral coordinate is taken as constant there), each
/// view ending at its tip.
pub fn extruded_length(front: &[[f64; 2]], mirror: &[[f64; 2]], step_mm: f64) -> f64 {
    let paired = pair_views(front, mirror, step_mm);
    let end = paired.last().map_or(0.0, |p| p[0]);
    let longer = if front.last().map_or(0.0, |p| p[0]) > mirror.last().map_or(0.0, |p| p[0]) {
        front
    } else {
        mirror
    };
    arc_length(&paired) + arc_length_2d_from(longer, end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_helix_like_wire_has_its_3d_length() {
        // y = a sin(k x), z = b (1 - cos(k x)): length by fine quadrature.
        let (a, b, k) = (5.0, 3.0, 0.05);
        let front: Vec<[f64; 2]> = (0..=200)
            .map(|i| i as f64 * 0.73)
            .map(|x| [x, a * (k * x).sin()])
            .collect();
        let mirror: Vec<[f64; 2]> = (0..=190)
            .map(|i| i as f64 * 0.76)
            .map(|x| [x, b * (1.0 - (k * x).cos())])
            .collect();
        let end = 190.0 * 0.76;
        let exact: f64 = (0..100_000)
            .map(|i| {
                let x = (i as f64 + 0.5) * end / 100_000.0;
                (1.0 + (a * k * (k * x).cos()).powi(2) + (b * k * (k * x).sin()).powi(2)).sqrt()
                    * end
                    / 100_000.0
            })
            .sum();
        let paired = arc_length(&pair_views(&front, &mirror, 2.0));
        assert!((paired - exact).abs() < 1e-3 * exact, "{paired} vs {exact}");
        // The front view goes on 1.6 mm further: its own arc is added.
        let total = extruded_length(&front, &mirror, 2.0);
        assert!(total > paired + 1.5 && total < paired + 2.5, "{total}");
    }
}
