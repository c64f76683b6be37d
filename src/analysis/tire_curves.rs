//! Tire characteristic sweeps (T2-T4) for checking a tire data set: pure
//! longitudinal and lateral curves and combined-slip curves at given loads.

use crate::physics::tmeasy::{combined_force, curve_at_load, TireParams};
use serde::Serialize;

/// One point of a characteristic.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TireRow {
    /// Which sweep: `pure_x`, `pure_y`, `combined_x_at_sy=0.1`, `combined_y_at_sx=0.1`, ...
    pub curve: String,
    pub fz_n: f64,
    pub sx: f64,
    pub sy: f64,
    pub fx_n: f64,
    pub fy_n: f64,
}

/// Fixed slips of the combined-slip sweeps.
pub const COMBINED_FIXED_SLIPS: [f64; 3] = [0.05, 0.1, 0.3];

/// Sweeps the slip from -1 to 1 in `n` steps for each load: pure s_x, pure s_y,
/// and s_x (s_y) at each fixed s_y (s_x) of [`COMBINED_FIXED_SLIPS`].
pub fn sweep(t: &TireParams<f64>, loads_n: &[f64], n: usize) -> Vec<TireRow> {
    let mut rows = vec![];
    for &fz in loads_n {
        let q = fz / t.fz_nom;
        let (cx, cy) = (curve_at_load(&t.x, q), curve_at_load(&t.y, q));
        let mut push = |curve: String, sx: f64, sy: f64| {
            let f = combined_force(sx, sy, &cx, &cy);
            rows.push(TireRow { curve, fz_n: fz, sx, sy, fx_n: f.fx, fy_n: f.fy });
        };
        let slips: Vec<f64> = (0..=n).map(|i| -1.0 + 2.0 * i as f64 / n as f64).collect();
        for &s in &slips {
            push("pure_x".into(), s, 0.0);
        }
        for &s in &slips {
            push("pure_y".into(), 0.0, s);
        }
        for fixed in COMBINED_FIXED_SLIPS {
            for &s in &slips {
                push(format!("combined_x_at_sy={fixed}"), s, fixed);
            }
            for &s in &slips {
                push(format!("combined_y_at_sx={fixed}"), fixed, s);
            }
        }
    }
    rows
}
