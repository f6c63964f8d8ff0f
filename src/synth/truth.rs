//! `truth.json`: what a synthetic campaign really shows, written at the
//! dataset's root beside (never inside) `runs/`. Tests and benchmarks read it
//! back to score the pipeline.

use serde::{Deserialize, Serialize};

/// The whole campaign's truth.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Truth {
    /// The program and version that made the campaign.
    pub generator: String,
    /// The command line that made it.
    pub command: String,
    /// The seed of every random draw.
    pub seed: u64,
    /// Longitudinal friction coefficient (Pa s).
    pub zeta_pa_s: f64,
    /// zeta_perp / zeta_par.
    pub drag_ratio: f64,
    /// Bending rigidity B (N mm^2).
    pub bending_rigidity_n_mm2: f64,
    /// Per run.
    pub runs: Vec<RunTruth>,
}

/// One run's truth.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunTruth {
    /// The run's folder name.
    pub run_id: String,
    /// The speed written in run.toml (mm/s).
    pub nominal_speed_mm_s: f64,
    /// The motor's true steady speed (mm/s).
    pub speed_mm_s: f64,
    /// l = (B / (zeta U))^(1/3) with the true speed (mm).
    pub bending_length_mm: f64,
    /// Initial curvature at t* = 1 beyond the natural one (1/l).
    pub kappa0_star: f64,
    /// The wire's natural curvature (1/l); written only when the wire has
    /// one (a straight wire's truth.json is as before).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub natural_curvature_star: f64,
    /// DAQ time minus video time of the LED's switch-on (s).
    pub sync_offset_s: f64,
    /// Video time of the switch-on (s), i.e. run time zero.
    pub led_video_time_s: f64,
    /// DAQ time of the switch-on (s).
    pub led_daq_time_s: f64,
    /// Angle of the deformation plane to the front view's plane (degrees).
    pub plane_angle_deg: f64,
    /// Motor ramp time constant (s).
    pub motor_tau_s: f64,
    /// Run time at which the motor stops (s).
    pub stop_time_s: f64,
    /// Load-cell count at zero force.
    pub tare_count: f64,
    /// Extruded length at the force peak over l; `None` when the run does
    /// not buckle (the force does not peak and then fall by 2 % of the peak
    /// before the stop).
    pub critical_length_star: Option<f64>,
    /// Peak of the constant-speed force before the stop (B/l^2).
    pub peak_force_star: f64,
    /// Optical blur of each view (px), in setup.toml's view order.
    pub blur_sigma_px: Vec<f64>,
    /// Sensor noise (grey levels).
    pub noise_sigma: f64,
    /// Per frame.
    pub frames: Vec<FrameTruth>,
}

/// One frame's truth, at the centre of its exposure.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrameTruth {
    /// Frame number.
    pub frame: usize,
    /// Run time (s): video time k / fps minus the LED's video time.
    pub time_s: f64,
    /// Extruded length (mm).
    pub length_mm: f64,
    /// Extrusion force at the frame's time (N).
    pub force_n: f64,
    /// Extrusion force averaged over the frame's exposure (N).
    pub force_exposure_n: f64,
    /// Bending energy (N mm) of the 3-D centreline drawn at the frame's
    /// time (between two simulated states, of their blend).
    pub energy_n_mm: f64,
    /// Tip position `[x, y, z]` (mm).
    pub tip_mm: [f64; 3],
    /// Per view, in setup.toml's order.
    pub views: Vec<ViewTruth>,
}

/// The centreline as one view sees it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ViewTruth {
    /// The first pixel row below the nozzle outlet.
    pub first_row: i64,
    /// For each row from `first_row` down to the lowest row the wire
    /// reaches, the column (px) where the centreline crosses the row's
    /// centre; `None` where it crosses more than once (an overhang).
    pub cols: Vec<Option<f64>>,
    /// Whether some row is crossed more than once.
    pub overhang: bool,
    /// Tip `[col, row]` (px); `None` before the wire comes out.
    pub tip_px: Option<[f64; 2]>,
}

impl ViewTruth {
    /// The view's truth for a projected centreline `pts` (`[col, row]`, px,
    /// from the nozzle to the tip) below the nozzle row `nozzle_row`.
    pub fn from_projection(pts: &[[f64; 2]], nozzle_row: f64) -> Self {
        let first_row = nozzle_row.floor() as i64 + 1;
        let tip_px = pts.last().copied();
        let lowest = pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        let n_rows = if lowest >= first_row as f64 {
            (lowest.floor() as i64 - first_row + 1) as usize
        } else {
            0
        };
        let mut crossings: Vec<(u32, f64)> = vec![(0, 0.0); n_rows];
        for seg in pts.windows(2) {
            let ([c0, r0], [c1, r1]) = (seg[0], seg[1]);
            if r1 == r0 {
                continue;
            }
            // Integer rows in [lo, hi): a row through a sample counts once.
            let (lo, hi) = (r0.min(r1), r0.max(r1));
            let mut r = lo.ceil();
            while r < hi {
                let k = r as i64 - first_row;
                if k >= 0 && (k as usize) < n_rows {
                    let e = &mut crossings[k as usize];
                    e.0 += 1;
                    e.1 = c0 + (r - r0) / (r1 - r0) * (c1 - c0);
                }
                r += 1.0;
            }
        }
        let cols: Vec<Option<f64>> = crossings
            .iter()
            .map(|&(n, c)| (n == 1).then_some(c))
            .collect();
        let overhang = crossings.iter().any(|&(n, _)| n > 1);
        Self {
            first_row,
            cols,
            overhang,
            tip_px,
        }
    }
}

/// Serde's test for a straight wire's natural curvature.
fn is_zero(value: &f64) -> bool {
    *value == 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_of_a_straight_and_an_overhanging_line() {
        // Down from (10, 2.5) to (14, 6.5): rows 3..6 at cols 10.5..13.5.
        let line: Vec<[f64; 2]> = (0..=8)
            .map(|i| [10.0 + 0.5 * i as f64, 2.5 + 0.5 * i as f64])
            .collect();
        let t = ViewTruth::from_projection(&line, 2.5);
        assert_eq!(t.first_row, 3);
        assert_eq!(t.cols.len(), 4);
        for (k, c) in t.cols.iter().enumerate() {
            assert!((c.unwrap() - (10.5 + k as f64)).abs() < 1e-12);
        }
        assert!(!t.overhang);
        // A hook: down to row 8.2, then back up to row 6.6.
        let mut hook = vec![[0.0, 0.4], [0.0, 8.2], [1.0, 6.6]];
        hook.insert(1, [0.0, 5.0]);
        let t = ViewTruth::from_projection(&hook, 0.4);
        assert_eq!(t.cols.len(), 8); // rows 1..=8
        assert!(t.overhang);
        assert!(t.cols[5].is_some()); // row 6: only on the way down
        assert!(t.cols[6].is_none() && t.cols[7].is_none()); // rows 7, 8: down and back up
    }
}
