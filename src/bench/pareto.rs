//! The Pareto front of settings measured for cost and error, and its plot.

use std::path::Path;

use plotters::prelude::*;

use crate::outputs::plot::{self, Figure};

/// One measured setting.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// The setting it stands for.
    pub name: String,
    /// Cost (s, or s per frame).
    pub cost: f64,
    /// Error (any positive measure).
    pub error: f64,
    /// The default setting.
    pub default: bool,
}

/// Indices of the points no other point beats in both cost and error
/// (ties in both count as not beaten), sorted by cost.
pub fn front(points: &[Point]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len())
        .filter(|&i| {
            let p = &points[i];
            !points.iter().any(|q| {
                q.cost <= p.cost && q.error <= p.error && (q.cost < p.cost || q.error < p.error)
            })
        })
        .collect();
    idx.sort_by(|&a, &b| points[a].cost.total_cmp(&points[b].cost));
    idx
}

/// The names of the points on the [`front`], by cost.
pub fn front_names(points: &[Point]) -> Vec<String> {
    front(points)
        .iter()
        .map(|&i| points[i].name.clone())
        .collect()
}

/// Which of the settings no other beats in every objective at once (each
/// row: the same objectives, all to be minimised, e.g. the wall time and
/// several errors). One setting beats another when it is no worse in any
/// objective and better in at least one; a NaN counts as the worst value.
pub fn non_dominated(objectives: &[Vec<f64>]) -> Vec<bool> {
    let worse = |a: f64, b: f64| -> bool {
        // a is worse than b
        match (a.is_nan(), b.is_nan()) {
            (true, false) => true,
            (_, true) => false,
            _ => a > b,
        }
    };
    let beats = |q: &[f64], p: &[f64]| -> bool {
        q.iter().zip(p).all(|(&qi, &pi)| !worse(qi, pi))
            && q.iter().zip(p).any(|(&qi, &pi)| worse(pi, qi))
    };
    objectives
        .iter()
        .map(|p| !objectives.iter().any(|q| beats(q, p)))
        .collect()
}

/// A log-log scatter of error against cost with the front drawn.
pub struct ParetoFigure<'a> {
    /// Figure title.
    pub title: String,
    /// Label of the cost (x) axis, with its unit.
    pub cost_label: String,
    /// Label of the error (y) axis, with its unit.
    pub error_label: String,
    /// The settings measured.
    pub points: &'a [Point],
}

impl Figure for ParetoFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (900, 600)
    }
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        let e = |x: &dyn std::fmt::Display| x.to_string();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let ok: Vec<&Point> = self
            .points
            .iter()
            .filter(|p| p.cost > 0.0 && p.error > 0.0)
            .collect();
        let (mut c0, mut c1, mut e0, mut e1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
        for p in &ok {
            c0 = c0.min(p.cost);
            c1 = c1.max(p.cost);
            e0 = e0.min(p.error);
            e1 = e1.max(p.error);
        }
        if ok.is_empty() {
            (c0, c1, e0, e1) = (1.0, 10.0, 1.0, 10.0);
        }
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(
                (c0 / 1.5..c1 * 1.5).log_scale(),
                (e0 / 1.5..e1 * 1.5).log_scale(),
            )
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc(self.cost_label.as_str())
            .y_desc(self.error_label.as_str())
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|x| e(&x))?;
        let owned: Vec<Point> = ok.iter().map(|p| (*p).clone()).collect();
        let on_front = front(&owned);
        let f: Vec<(f64, f64)> = on_front
            .iter()
            .map(|&i| (owned[i].cost, owned[i].error))
            .collect();
        chart
            .draw_series(LineSeries::new(f, RGBColor(214, 39, 40).stroke_width(2)))
            .map_err(|x| e(&x))?
            .label("Pareto front")
            .legend(|(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 18, y)],
                    RGBColor(214, 39, 40).stroke_width(3),
                )
            });
        // Only the front and the default are named: with dozens of points
        // every label would sit on another.
        for (i, p) in ok.iter().enumerate() {
            let named = p.default || on_front.contains(&i);
            let colour = if p.default {
                RGBColor(214, 39, 40)
            } else {
                RGBColor(31, 119, 180)
            };
            let size = if p.default { 7 } else { 4 };
            chart
                .draw_series(std::iter::once(Circle::new(
                    (p.cost, p.error),
                    size,
                    colour.filled(),
                )))
                .map_err(|x| e(&x))?;
            if !named {
                continue;
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    p.name.clone(),
                    (p.cost, p.error),
                    ("sans-serif", 11).into_font().color(&BLACK),
                )))
                .map_err(|x| e(&x))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|x| e(&x))?;
        Ok(())
    }
}

/// A log axis' tick at three significant digits (0.30000000000000004 is
/// 0.3).
fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    let text = format!("{v:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// Write the figure as `<stem>.png` and `.svg`.
pub fn save(stem: &Path, figure: &ParetoFigure) -> Result<(), plot::PlotError> {
    plot::save(figure, stem)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(tick(0.0125), "0.0125");
        assert_eq!(tick(100000.0), "100000");
        assert_eq!(tick(2.5), "2.5");
    }

    #[test]
    fn a_setting_is_beaten_only_by_one_no_worse_anywhere() {
        let rows = vec![
            vec![1.0, 0.5, 0.2],      // fast, poor in one error
            vec![2.0, 0.1, 0.1],      // slower, better in both errors
            vec![2.0, 0.1, 0.3],      // beaten by the one above
            vec![0.5, f64::NAN, 0.1], // NaN: worst in that error, fastest
            vec![3.0, 0.1, 0.1],      // beaten: same errors, slower
        ];
        assert_eq!(non_dominated(&rows), vec![true, true, false, true, false]);
    }

    #[test]
    fn the_front_keeps_only_unbeaten_points() {
        let p = |name: &str, cost, error| Point {
            name: name.into(),
            cost,
            error,
            default: false,
        };
        let pts = vec![
            p("a", 1.0, 10.0),
            p("b", 2.0, 5.0),
            p("c", 3.0, 6.0),
            p("d", 4.0, 1.0),
            p("e", 2.0, 5.0),
        ];
        let f: Vec<&str> = front(&pts).iter().map(|&i| pts[i].name.as_str()).collect();
        assert_eq!(f, ["a", "b", "e", "d"]);
    }
}
