//! Friction-driven backward whirl (000_… section 4.3: "Typically the tangentially
//! acting friction force causes backward whirl motions"; 002_… section I: friction
//! backup bearings promote backward whirl).
//!
//! A rigid rotor dropped with a sideways velocity into a dry-friction bushing goes
//! into backward dry whirl: the orbit locks onto the natural frequency of the rotor on
//! its contact stiffness, where the centrifugal force of the orbit balances the
//! contact force, m ω² r = k (r − c) per bearing, and friction brakes the spin until
//! the rotor rolls on the bushing without slip. In a
//! rolling-element bearing without drag the inner race takes up the rotor's surface
//! speed until the slip at the contact vanishes.

use plant_model::{InitialCondition, Plant, RigConfig};

const K: f64 = 1.0e8;
const C: f64 = 0.1e-3;
const RS: f64 = 0.03;

fn rig(kind: &str) -> RigConfig {
    let race = if kind == "rolling" {
        "[backup_bearings.race]\ninertia_kg_m2 = 2.0e-4\n"
    } else {
        ""
    };
    let mut s = String::from(
        r#"
[rig]
name = "whirl"
orientation = "horizontal"
top_speed_rpm = 30000.0

[rotor]
model = "rigid"

[rotor.materials.steel]
density_kg_m3 = 7850.0
youngs_modulus_pa = 2.1e11
poisson_ratio = 0.3

[[rotor.sections]]
length_m = 0.4
outer_diameter_m = 0.06
elements = 2
material = "steel"
"#,
    );
    for (name, node) in [("a", 0), ("b", 2)] {
        s += &format!(
            r#"
[[backup_bearings]]
name = "{name}"
node = {node}
kind = "{kind}"
radial_clearance_m = {C}
sleeve_radius_m = {RS}
friction_coefficient = 0.3
damping = {{ model = "restitution", coefficient_of_restitution = 0.75 }}
[backup_bearings.stiffness.mount]
stiffness_n_m = {K}
{race}
"#
        );
    }
    RigConfig::from_toml_str(&s, "<whirl>").unwrap()
}

struct Whirl {
    /// Mean orbital angular velocity (positive: the sense of the spin).
    rate_rad_s: f64,
    mean_radius_m: f64,
    /// Mean slip speed at the contact over the window, m/s.
    mean_slip_m_s: f64,
    mass_kg: f64,
}

fn whirl(kind: &str) -> Whirl {
    let cfg = rig(kind);
    let mut p = Plant::new(&cfg).unwrap();
    p.set_initial(InitialCondition {
        speed_rad_s: 1000.0,
        position_m: [0.0, 0.0],
        velocity_m_s: [0.1, 0.0],
    });
    let input = p.idle_input();
    let dt = 1e-5;
    let (mut turned, mut time, mut r_sum, mut slip_sum, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut prev: Option<(f64, f64)> = None;
    for k in 0..40_000 {
        let o = p.step(dt, &input).unwrap();
        let b = o.bearings[0];
        let ang = b.y_m.atan2(b.x_m);
        let r = b.x_m.hypot(b.y_m);
        if k >= 20_000 {
            if let Some((a0, r0)) = prev {
                let d = (ang - a0 + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
                turned += d;
                time += dt;
                r_sum += r;
                n += 1.0;
                // Slip = tangential centre speed + Ω R_s − ω_race R_race.
                let vt = d / dt * 0.5 * (r + r0);
                slip_sum += vt + o.speed_rad_s * RS - b.race_speed_rad_s * (RS + C);
            }
        }
        prev = Some((ang, r));
    }
    Whirl {
        rate_rad_s: turned / time,
        mean_radius_m: r_sum / n,
        mean_slip_m_s: slip_sum / n,
        mass_kg: p.properties().mass_kg,
    }
}

#[test]
fn bushing_goes_into_backward_dry_whirl_at_the_contact_natural_frequency() {
    let w = whirl("bushing");
    let r = w.mean_radius_m;
    // Two bearings share the rotor: each carries m/2.
    let expected = (K * (r - C) / (0.5 * w.mass_kg * r)).sqrt();
    eprintln!(
        "bushing whirl {:.1} rad/s at r = {:.4e} m, theory {:.1} rad/s, slip {:.2} m/s",
        w.rate_rad_s, r, expected, w.mean_slip_m_s
    );
    assert!(
        w.rate_rad_s < 0.0,
        "whirl must be backward: {}",
        w.rate_rad_s
    );
    assert!(
        r > 2.0 * C,
        "a full whirl orbit loads the contact: r = {r:e}"
    );
    assert!((w.rate_rad_s.abs() - expected).abs() / expected < 0.02);
    // Developed dry whirl: friction has braked the spin until the rotor rolls on the
    // bushing without slip (Ω R_s = |ω_whirl| r), far below its initial 30 m/s.
    assert!(
        w.mean_slip_m_s.abs() < 0.01 * 1000.0 * RS,
        "slip {}",
        w.mean_slip_m_s
    );
}

#[test]
fn free_race_synchronises_and_the_slip_vanishes() {
    let w = whirl("rolling");
    eprintln!(
        "rolling whirl {:.1} rad/s at r = {:.4e} m, slip {:.4} m/s",
        w.rate_rad_s, w.mean_radius_m, w.mean_slip_m_s
    );
    // Relative to the rotor's surface speed of 30 m/s.
    assert!(
        w.mean_slip_m_s.abs() < 0.01 * 1000.0 * RS,
        "slip {}",
        w.mean_slip_m_s
    );
}
