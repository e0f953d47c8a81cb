//! Position-based severity indicators (000_… section 6.1, 001_… section 5.3).
//!
//! - D_val (Janse van Rensburg): length of the rotor centre's trajectory in a bearing
//!   plane, Σ |Δr| of the sampled (x, y), divided by the nominal radial air gap.
//! - Largest radial displacement |r| (air gap plus deformation, 001_… 5.3) and largest
//!   penetration, against the allowed displacement when the metadata gives one.

/// Length of the polyline through the points (x_i, y_i), m.
pub fn trajectory_length(x: &[f64], y: &[f64]) -> f64 {
    x.windows(2)
        .zip(y.windows(2))
        .map(|(a, b)| (a[1] - a[0]).hypot(b[1] - b[0]))
        .sum()
}

/// D_val = trajectory length / nominal radial clearance.
pub fn d_val(x: &[f64], y: &[f64], clearance_m: f64) -> f64 {
    trajectory_length(x, y) / clearance_m
}

/// Largest radial displacement √(x² + y²) and its sample index.
pub fn max_displacement(x: &[f64], y: &[f64]) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, (a, b)) in x.iter().zip(y).enumerate() {
        let r = a.hypot(*b);
        let better = match best {
            None => true,
            Some((m, _)) => r > m,
        };
        if better {
            best = Some((r, i));
        }
    }
    best
}

/// Length of the hodograph of the sampled motion: Σ |Δv| over the finite-difference
/// velocities v_i = Δr_i / Δt_i of the rotor centre, m/s. Samples with Δt ≤ 0 are
/// skipped.
pub fn hodograph_length(t: &[f64], x: &[f64], y: &[f64]) -> f64 {
    let n = t.len().min(x.len()).min(y.len());
    let mut prev: Option<(f64, f64)> = None;
    let mut total = 0.0;
    for i in 1..n {
        let dt = t[i] - t[i - 1];
        if dt <= 0.0 || !dt.is_finite() {
            continue;
        }
        let v = ((x[i] - x[i - 1]) / dt, (y[i] - y[i - 1]) / dt);
        if let Some(p) = prev {
            total += (v.0 - p.0).hypot(v.1 - p.1);
        }
        prev = Some(v);
    }
    total
}

/// V_val, the velocity counterpart of D_val (Janse van Rensburg 2015, used with D_val
/// by the BBSim2 authors to follow backup-bearing wear over repeated drops; 000_… 6.1
/// names the D_val idea but gives no V_val formula): the hodograph length of the rotor
/// centre in the bearing plane divided by the nominal radial clearance, 1/s. Every
/// impact adds its velocity change, so V_val grows with the number and violence of the
/// impacts where D_val grows with the distance travelled. It depends on the sample rate
/// where the velocity changes within one sample; compare drops recorded at one rate.
pub fn v_val(t: &[f64], x: &[f64], y: &[f64], clearance_m: f64) -> f64 {
    hodograph_length(t, x, y) / clearance_m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A circular orbit of radius r at angular rate w has speed r·w and a hodograph of
    /// radius r·w: over one turn its length is 2π·r·w.
    #[test]
    fn v_val_of_a_circular_orbit_is_its_hodograph_over_the_gap() {
        let (r, w, c) = (1e-4, 2.0 * std::f64::consts::PI * 50.0, 2e-4);
        let n = 20_000;
        let t: Vec<f64> = (0..=n).map(|i| i as f64 / n as f64 / 50.0).collect();
        let x: Vec<f64> = t.iter().map(|t| r * (w * t).cos()).collect();
        let y: Vec<f64> = t.iter().map(|t| r * (w * t).sin()).collect();
        let expect = std::f64::consts::TAU * r * w / c;
        let got = v_val(&t, &x, &y, c);
        assert!((got - expect).abs() < 1e-3 * expect, "{got} vs {expect}");
        // A straight flight at constant velocity has no velocity change (up to the
        // rounding of the finite differences).
        let xs: Vec<f64> = t.iter().map(|t| 0.01 * t).collect();
        assert!(v_val(&t, &xs, &vec![0.0; t.len()], c) < 1e-6 * expect);
    }
}
