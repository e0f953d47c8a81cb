//! The predicted sensitivity of the linearised closed loop
//! ([`crate::stability::predicted_sensitivities`]) over a band, with its peak and
//! ISO 14839-3 zone: what `amb sensitivity` compares a measurement with, and what a
//! live gain change is judged by before it is applied.

use super::estimate::Zone;
use crate::stability::{predicted_sensitivities, CheckOptions, StabilityError};
use amb_controller::ControllerConfig;
use plant_model::RigConfig;

/// The predicted S of one axis over a band.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Predicted {
    pub axis: usize,
    /// (frequency Hz, |S| dB, phase deg) on a log grid over the band.
    pub curve: Vec<(f64, f64, f64)>,
    pub peak_db: f64,
    pub peak_hz: f64,
    pub zone: Zone,
}

/// `n` log-spaced frequencies from `lo_hz` to `hi_hz` (both included).
pub fn log_grid(lo_hz: f64, hi_hz: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    let (a, b) = (lo_hz.ln(), hi_hz.ln());
    (0..n)
        .map(|k| (a + (b - a) * k as f64 / (n - 1) as f64).exp())
        .collect()
}

fn db_phase((re, im): (f64, f64)) -> (f64, f64) {
    (20.0 * re.hypot(im).log10(), im.atan2(re).to_degrees())
}

/// The predicted S of `axis` (or every radial axis) at `speed_rad_s` over
/// `band_hz`, on `points` log-spaced lines; the peak is refined between the grid's
/// neighbours of its largest line (to 1/40 of a grid step).
pub fn predict(
    cfg: &RigConfig,
    ctrl: &ControllerConfig,
    speed_rad_s: f64,
    axis: Option<usize>,
    band_hz: (f64, f64),
    points: usize,
) -> Result<Vec<Predicted>, StabilityError> {
    let opt = CheckOptions::at_speed(speed_rad_s);
    let grid = log_grid(band_hz.0, band_hz.1, points);
    let all = predicted_sensitivities(cfg, ctrl, opt, axis, &grid)?;
    let first = axis.unwrap_or(0);
    let mut out = Vec::with_capacity(all.len());
    for (j, s) in all.iter().enumerate() {
        let curve: Vec<(f64, f64, f64)> = grid
            .iter()
            .zip(s)
            .map(|(&f, &v)| {
                let (d, p) = db_phase(v);
                (f, d, p)
            })
            .collect();
        let k = (0..curve.len())
            .max_by(|&a, &b| curve[a].1.total_cmp(&curve[b].1))
            .unwrap_or(0);
        let lo = grid[k.saturating_sub(1)];
        let hi = grid[(k + 1).min(grid.len() - 1)];
        let fine = log_grid(lo, hi, 81);
        let ax = first + j;
        let sf = predicted_sensitivities(cfg, ctrl, opt, Some(ax), &fine)?;
        let (mut peak_db, mut peak_hz) = (curve[k].1, curve[k].0);
        for (&f, &v) in fine.iter().zip(sf.first().into_iter().flatten()) {
            let d = db_phase(v).0;
            if d > peak_db {
                (peak_db, peak_hz) = (d, f);
            }
        }
        out.push(Predicted {
            axis: ax,
            curve,
            peak_db,
            peak_hz,
            zone: Zone::of_peak(10f64.powf(peak_db / 20.0)),
        });
    }
    Ok(out)
}
