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
