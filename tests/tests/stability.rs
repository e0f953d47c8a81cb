//! The load-time closed-loop stability check (`amb_tools::stability`) against numbers
//! it must reproduce:
//!
//! - a rigid rotor on two AMBs symmetric about its centre of gravity, sensors at the
//!   AMBs, PD control: each AMB axis is a 1-DOF mass m/2 with
//!   `(m/2) s² + kd ki s + (kp ki − ks) = 0` (and the tilt `m₁ s² + Σφ² (kd ki s +
//!   kp ki − ks) = 0` with the model's modal mass and shape). With a high loop rate, a
//!   fast coil and the shortest derivative filter, the discrete eigenvalues mapped by
//!   `s = ln z / T` land on these continuous roots within 2 %;
//! - the same rotor with kp·ki < ks is refused, and the report names the real,
//!   divergent mode at the positive root; a negative kp is refused by the controller's
//!   own validation, naming the key;
//! - the expander's controller (`controller/tests/data/expander-controller.toml`, and
//!   the `[controller]` section of `configs/rigs/expander.toml` where there is one) is
//!   stable at 0 and 30 000 rpm;
//! - every rig file with a `[controller]` section is stable at 0 rpm and at its top
//!   speed, its rigid-body modes are damped ζ ≥ 0.1, and the check takes well under a
//!   second; the motor-9t, flywheel-rig and eta290 gains (tuned with this check) keep
//!   every mode other than bending and pedestal modes at ζ ≥ 0.1 and every bending
//!   mode at least at half its structural damping;
//! - the pedestals are in the model, decoupled from the levitated rotor: their modes
//!   are exactly their own.

use amb_controller::config::ControllerConfig;
use amb_tools::stability::{check, ClosedLoopMode, Part, StabilityError, StabilityReport};
use amb_units::{rad_s_to_rpm, rpm_to_rad_s};
use plant_model::config::workspace_config;
use plant_model::{Plant, RigConfig};
use std::f64::consts::PI;
use std::path::Path;
use std::time::{Duration, Instant};

/// Longest accepted time of one check (a release build is the yardstick; an
/// unoptimised build is given more).
fn time_limit() -> Duration {
    if cfg!(debug_assertions) {
        Duration::from_secs(30)
    } else {
        Duration::from_secs(1)
    }
}

/// A rig file split into the plant's config and its `[controller]` section (parsed
/// from the file's text, so this does not depend on how `RigConfig` carries it).
fn load_rig(path: &Path) -> (RigConfig, Option<ControllerConfig>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut value: toml::Value =
        toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let ctrl = value
        .as_table_mut()
        .and_then(|t| t.remove("controller"))
        .map(|c| {
            c.try_into::<ControllerConfig>()
                .unwrap_or_else(|e| panic!("{}: [controller]: {e}", path.display()))
        });
    let plant_text = toml::to_string(&value).unwrap();
    let cfg = RigConfig::from_toml_str_at(&plant_text, &path.display().to_string(), path.parent())
        .unwrap_or_else(|e| panic!("{e}"));
    (cfg, ctrl)
}

fn controller_from(text: &str) -> ControllerConfig {
    let v: toml::Value = toml::from_str(text).unwrap();
    v.get("controller")
        .expect("a [controller] table")
        .clone()
        .try_into()
        .unwrap_or_else(|e| panic!("[controller]: {e}"))
}

// ---- The symmetric rigid rotor -------------------------------------------------

/// Loop rate of the 1-DOF comparison: high, so that the ZOH and the one-sample
/// derivative are negligible against the ~60 Hz modes.
const FAST_RATE_HZ: f64 = 100_000.0;

/// A rigid 0.4 m × 80 mm steel shaft (nodes every 50 mm, CG at node 4), em-bias AMBs
/// at nodes 1 and 7 (±0.15 m from the CG; ki = 400 N/A, ks = 1.25e6 N/m), sensors at
/// the same nodes without delay, a 50 kHz current loop.
fn symmetric_rigid_rig() -> RigConfig {
    let amb = |name: &str, node: usize| {
        format!(
            r#"
[[ambs]]
name = "{name}"
node = {node}
air_gap_m = 0.8e-3
[ambs.actuator]
kind = "em-bias"
bias_current_a = 2.5
force_constant_n_m2_a2 = 2.56e-5
max_magnet_force_n = 1000.0
max_control_current_a = 2.5
bandwidth_hz = 50000.0
inductance_h = 1.0e-3
max_voltage_v = 1000.0
"#
        )
    };
    let sensor = |name: &str, node: usize| {
        format!(
            r#"
[[sensors]]
name = "{name}"
node = {node}
delay_samples = 0
"#
        )
    };
    let text = format!(
        r#"
[rig]
name = "symmetric-rigid"
orientation = "vertical"
top_speed_rpm = 10000.0

[rotor]
model = "rigid"
[rotor.materials.steel]
density_kg_m3 = 7850.0
youngs_modulus_pa = 2.1e11
poisson_ratio = 0.3
[[rotor.sections]]
length_m = 0.4
outer_diameter_m = 0.08
elements = 8
material = "steel"

[[backup_bearings]]
name = "lower"
node = 0
kind = "bushing"
radial_clearance_m = 0.3e-3
sleeve_radius_m = 0.04
friction_coefficient = 0.1
[backup_bearings.stiffness.mount]
stiffness_n_m = 1.0e8
{a0}{a1}{s0}{s1}"#,
        a0 = amb("amb-lower", 1),
        a1 = amb("amb-upper", 7),
        s0 = sensor("sensor-lower", 1),
        s1 = sensor("sensor-upper", 7),
    );
    RigConfig::from_toml_str(&text, "<symmetric-rigid>").unwrap_or_else(|e| panic!("{e}"))
}

/// A PD (or PID) controller for [`symmetric_rigid_rig`], the same gains on all axes,
/// derivative filter at its shortest (τ = T/2: a backward difference).
fn symmetric_controller(kp: f64, kd: f64) -> ControllerConfig {
    let axis = format!(
        "kp_a_per_m = {kp:e}\nkd_a_s_per_m = {kd:e}\nderivative_filter_s = {tau:e}\nmax_current_a = 2.5\nbias_current_a = 2.5\n",
        tau = 0.5 / FAST_RATE_HZ
    );
    let mut t = format!("[controller]\nloop_rate_hz = {FAST_RATE_HZ:e}\n");
    for z in [0.05, 0.35] {
        t += &format!("[[controller.sensor_planes]]\nposition_m = {z}\n");
    }
    for z in [0.05, 0.35] {
        t += &format!("[[controller.ambs]]\nposition_m = {z}\n[controller.ambs.x]\n{axis}[controller.ambs.y]\n{axis}");
    }
    t += "[controller.supervisor]\nlift_off_rate_m_s = 1e-3\nmax_lift_off_speed_rad_s = 10.0\nmax_speed_rad_s = 1000.0\nlanded_speed_rad_s = 1.0\nposition_alarm_limit_m = 2e-4\n";
    controller_from(&t)
}

/// Roots of a s² + b s + c = 0 as (re, im) with im ≥ 0 first.
fn quadratic_roots(a: f64, b: f64, c: f64) -> [(f64, f64); 2] {
    let disc = b * b - 4.0 * a * c;
    if disc >= 0.0 {
        let r = disc.sqrt();
        [((-b + r) / (2.0 * a), 0.0), ((-b - r) / (2.0 * a), 0.0)]
    } else {
        let w = (-disc).sqrt() / (2.0 * a);
        [(-b / (2.0 * a), w), (-b / (2.0 * a), -w)]
    }
}

fn distance(m: &ClosedLoopMode, s: (f64, f64)) -> f64 {
    (m.s_re - s.0).hypot(m.s_im - s.1)
}

/// The modes of `part` nearest to the continuous root `s` (one per plane).
fn nearest(rep: &StabilityReport, part: Part, s: (f64, f64)) -> Vec<&ClosedLoopMode> {
    let mut v: Vec<&ClosedLoopMode> = rep.modes.iter().filter(|m| m.part == part).collect();
    v.sort_by(|a, b| distance(a, s).total_cmp(&distance(b, s)));
    v
}

#[test]
fn one_dof_pd_poles_match_the_continuous_characteristic_equation() {
    let cfg = symmetric_rigid_rig();
    let plant = Plant::new(&cfg).unwrap();
    let act = plant.actuator(0).unwrap();
    let (ki, ks) = (act.ki_n_a(), act.ks_n_m());
    assert!((ki - 400.0).abs() < 1e-9 && (ks - 1.25e6).abs() < 1e-3);
    let md = plant.modal();
    let mass = plant.properties().mass_kg;
    assert!((md.mass[0] - mass).abs() < 1e-9 * mass);
    // Tilt: the model's own modal mass and shape at the AMB nodes (±0.15 m).
    let phi: Vec<f64> = cfg
        .ambs
        .iter()
        .map(|a| md.translation_row(a.node)[1])
        .collect();
    assert!((phi[0] + phi[1]).abs() < 1e-9, "symmetric: {phi:?}");
    let phi2: f64 = phi.iter().map(|p| p * p).sum();
    for (kp, kd) in [(6250.0, 4.7), (8000.0, 12.0), (4500.0, 2.0)] {
        let rep = check(&cfg, &symmetric_controller(kp, kd), 0.0)
            .unwrap_or_else(|e| panic!("kp {kp}, kd {kd}: {e}"));
        let mb = 0.5 * mass;
        let trans = quadratic_roots(mb, kd * ki, kp * ki - ks)[0];
        let tilt = quadratic_roots(md.mass[1], phi2 * kd * ki, phi2 * (kp * ki - ks))[0];
        for (what, part, s) in [
            ("translation", Part::Rotor { coordinate: 0 }, trans),
            ("tilt", Part::Rotor { coordinate: 1 }, tilt),
        ] {
            let found = nearest(&rep, part, s);
            assert!(found.len() >= 2, "{what}: {found:?}\n{rep}");
            let s_abs = s.0.hypot(s.1);
            let zeta = -s.0 / s_abs;
            for m in &found[..2] {
                let err = distance(m, s) / s_abs;
                eprintln!(
                    "kp {kp} kd {kd} {what}: discrete s = {:.3} {:+.3}j, continuous {:.3} {:+.3}j ({:.3} %), f_n {:.3} vs {:.3} Hz, zeta {:.4} vs {:.4}",
                    m.s_re, m.s_im, s.0, s.1, 100.0 * err, m.natural_frequency_hz, s_abs / (2.0 * PI), m.damping_ratio, zeta
                );
                assert!(err < 0.02, "{what}: {err} off\n{rep}");
                assert!(
                    (m.natural_frequency_hz - s_abs / (2.0 * PI)).abs() < 0.02 * s_abs / (2.0 * PI)
                );
                // What is left is the coil lag and the half sample of the ZOH: an
                // effective delay of ~13 µs that takes kp ki τ of the damping.
                assert!((m.damping_ratio - zeta).abs() < 0.01, "{what} zeta");
            }
        }
        // Nothing else in this loop is slow or lightly damped: the coils and the
        // controller's own states are fast.
        let least = rep.min_damping().unwrap();
        assert!(least.damping_ratio > 0.05, "{rep}");
    }
}

#[test]
fn too_low_kp_is_refused_naming_the_real_divergent_mode() {
    let cfg = symmetric_rigid_rig();
    let plant = Plant::new(&cfg).unwrap();
    let act = plant.actuator(0).unwrap();
    let (ki, ks) = (act.ki_n_a(), act.ks_n_m());
    let mass = plant.properties().mass_kg;
    // kp ki = 0.8 ks: the net stiffness is negative.
    let (kp, kd) = (0.8 * ks / ki, 4.7);
    let err =
        check(&cfg, &symmetric_controller(kp, kd), 0.0).expect_err("kp ki < ks must be refused");
    let StabilityError::Unstable(rep) = &err else {
        panic!("not a stability refusal: {err}");
    };
    let text = err.to_string();
    eprintln!("{text}");
    assert!(!rep.is_stable());
    assert!(rep.max_abs_z > 1.0);
    // The divergent root of (m/2) s² + kd ki s + (kp ki − ks) = 0.
    let s_plus = quadratic_roots(0.5 * mass, kd * ki, kp * ki - ks)[0];
    assert!(s_plus.1 == 0.0 && s_plus.0 > 0.0);
    let unstable: Vec<&ClosedLoopMode> = rep.unstable().collect();
    // Translation in both planes, and the tilt (its stiffness is negative too).
    assert!(unstable.len() >= 2, "{rep}");
    let trans: Vec<&&ClosedLoopMode> = unstable
        .iter()
        .filter(|m| m.part == Part::Rotor { coordinate: 0 })
        .collect();
    assert_eq!(trans.len(), 2, "{rep}");
    for m in trans {
        assert!(m.is_real() && m.z_re > 1.0, "{m:?}");
        assert!(m.s_re > 0.0);
        assert!(
            (m.s_re - s_plus.0).abs() < 0.02 * s_plus.0,
            "s = {} vs {}",
            m.s_re,
            s_plus.0
        );
        assert!(
            m.describe().starts_with("real, divergent"),
            "{}",
            m.describe()
        );
    }
    for needle in [
        "refused",
        "UNSTABLE",
        "real, divergent",
        "rotor rigid translation",
    ] {
        assert!(text.contains(needle), "`{needle}` not in\n{text}");
    }
}

#[test]
fn negative_kp_is_refused_by_the_controller_configuration() {
    let cfg = symmetric_rigid_rig();
    let err = check(&cfg, &symmetric_controller(-6250.0, 4.7), 0.0)
        .expect_err("a negative kp must be refused");
    match &err {
        StabilityError::Controller(e) => {
            assert_eq!(e.key, "controller.ambs[0].x.kp_a_per_m", "{e}")
        }
        other => panic!("not a configuration error: {other}"),
    }
}

// ---- The rigs --------------------------------------------------------------------

/// Check at rest and at `top_rpm`; returns the two reports. Panics with the report
/// when refused or too slow.
fn check_rig(cfg: &RigConfig, ctrl: &ControllerConfig, top_rpm: f64) -> [StabilityReport; 2] {
    [0.0, top_rpm].map(|rpm| {
        let t0 = Instant::now();
        let rep = check(cfg, ctrl, rpm_to_rad_s(rpm))
            .unwrap_or_else(|e| panic!("{} at {rpm} rpm: {e}", cfg.rig.name));
        let dt = t0.elapsed();
        eprintln!("{rep}(check took {dt:?})\n");
        assert!(
            dt < time_limit(),
            "{} at {rpm} rpm: the check took {dt:?}",
            cfg.rig.name
        );
        assert!(rep.is_stable() && rep.max_abs_z < 1.0);
        let least = rep.min_damping().expect("modes");
        assert!(least.damping_ratio > 0.0, "{rep}");
        // The rigid-body modes are the controller's: well damped.
        for m in rep
            .modes
            .iter()
            .filter(|m| matches!(m.part, Part::Rotor { coordinate: 0 | 1 }))
        {
            assert!(
                m.damping_ratio >= 0.1,
                "{} at {rpm} rpm: rigid-body mode at {:.1} Hz, zeta {:.3}\n{rep}",
                cfg.rig.name,
                m.natural_frequency_hz,
                m.damping_ratio
            );
        }
        rep
    })
}

#[test]
fn expander_controller_is_stable_at_rest_and_full_speed() {
    let (cfg, own) = load_rig(&workspace_config("rigs/expander.toml"));
    let data = std::fs::read_to_string(workspace_config(
        "../controller/tests/data/expander-controller.toml",
    ))
    .unwrap();
    let mut ctrls = vec![("controller/tests/data", controller_from(&data))];
    if let Some(c) = own {
        ctrls.push(("configs/rigs/expander.toml", c));
    }
    for (src, ctrl) in &ctrls {
        eprintln!("== expander, controller from {src}");
        let reps = check_rig(&cfg, ctrl, 30_000.0);
        for rep in &reps {
            // The 0.5 % … 1 % structural modes and the notch are the least damped;
            // the rotor as a whole is held: all four rigid-body pairs are there.
            let rigid = rep
                .modes
                .iter()
                .filter(|m| matches!(m.part, Part::Rotor { coordinate: 0 | 1 }) && !m.is_real())
                .count();
            assert!(rigid >= 2, "{rep}");
        }
    }
}

#[test]
fn every_rig_with_a_controller_is_stable_at_rest_and_top_speed() {
    let dir = workspace_config("rigs");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let mut checked = Vec::new();
    for path in files {
        let (cfg, ctrl) = load_rig(&path);
        let Some(ctrl) = ctrl else {
            eprintln!("{}: no [controller] section", path.display());
            continue;
        };
        eprintln!("== {}", path.display());
        let reps = check_rig(&cfg, &ctrl, cfg.rig.top_speed_rpm);
        // The rigs whose gains were tuned with this check: everything but the bending
        // modes (structural damping, partly beyond control) and the decoupled
        // pedestals at zeta >= 0.1, and no bending mode below half its structural
        // damping.
        if ["motor-9t", "flywheel-rig", "eta290"].contains(&cfg.rig.name.as_str()) {
            let structural = cfg.rotor.modal_damping;
            for rep in &reps {
                let controlled = rep
                    .min_damping_where(|m| {
                        !matches!(
                            m.part,
                            Part::Pedestal { .. } | Part::Rotor { coordinate: 2.. }
                        )
                    })
                    .unwrap();
                assert!(
                    controlled.damping_ratio >= 0.1,
                    "{}: {:.1} Hz ({}) at zeta {:.4}\n{rep}",
                    cfg.rig.name,
                    controlled.natural_frequency_hz,
                    controlled.part,
                    controlled.damping_ratio
                );
                if let Some(b) =
                    rep.min_damping_where(|m| matches!(m.part, Part::Rotor { coordinate: 2.. }))
                {
                    assert!(
                        b.damping_ratio >= 0.5 * structural,
                        "{}: {} at {:.1} Hz, zeta {:.4} (structural {structural})\n{rep}",
                        cfg.rig.name,
                        b.part,
                        b.natural_frequency_hz,
                        b.damping_ratio
                    );
                }
                eprintln!(
                    "{} at {:.0} rpm: least damped of all zeta {:.4} ({} at {:.1} Hz), of the controlled modes {:.4} ({} at {:.1} Hz)",
                    cfg.rig.name,
                    rad_s_to_rpm(rep.speed_rad_s),
                    rep.min_damping().unwrap().damping_ratio,
                    rep.min_damping().unwrap().part,
                    rep.min_damping().unwrap().natural_frequency_hz,
                    controlled.damping_ratio,
                    controlled.part,
                    controlled.natural_frequency_hz
                );
            }
        }
        checked.push(cfg.rig.name.clone());
    }
    for rig in ["motor-9t", "flywheel-rig", "eta290"] {
        assert!(
            checked.iter().any(|c| c == rig),
            "{rig} has no [controller] section (checked: {checked:?})"
        );
    }
}

#[test]
fn pedestals_are_modelled_and_decoupled_from_the_levitated_rotor() {
    let (cfg, ctrl) = load_rig(&workspace_config("rigs/motor-9t.toml"));
    let rep = check(&cfg, &ctrl.expect("motor-9t [controller]"), 0.0).unwrap();
    let p = cfg.backup_bearings[0].pedestal.as_ref().unwrap();
    for (k, c) in [
        (p.stiffness_x_n_m, p.damping_x_n_s_m),
        (p.stiffness_y_n_m, p.damping_y_n_s_m),
    ] {
        let wn = (k / p.mass_kg).sqrt();
        let zeta = c / (2.0 * (k * p.mass_kg).sqrt());
        let m = rep
            .modes
            .iter()
            .filter(|m| matches!(m.part, Part::Pedestal { .. }))
            .min_by(|a, b| {
                (a.natural_frequency_hz - wn / (2.0 * PI))
                    .abs()
                    .total_cmp(&(b.natural_frequency_hz - wn / (2.0 * PI)).abs())
            })
            .expect("pedestal modes");
        assert!(
            (m.natural_frequency_hz - wn / (2.0 * PI)).abs() < 1e-6 * wn,
            "{m:?}"
        );
        assert!((m.damping_ratio - zeta).abs() < 1e-6, "{m:?}");
        assert!(m.share > 0.999, "{m:?}");
    }
}

/// The predicted sensitivity (ISO 14839-3, excitation at the controller's output) of
/// one AMB axis of the symmetric rigid rotor against its closed form: the loop
/// decouples into translation and tilt, each AMB axis taking part in both, so with the
/// excitation w at AMB 0 alone, `V_out / w = 1 − C ki Σ_k φ_k0² / (M_k s² − Φ_k (ks −
/// ki C))`, C = kp + kd s, M_k and φ the model's modal masses and shapes, Φ_k = Σ_i φ_ki².
/// The peak over 1 Hz … 2 kHz agrees within 0.5 dB and 2 % in frequency (the discrete
/// loop at 100 kHz adds the ZOH's half sample and the coil lag; measured: 0.06–0.11 dB
/// higher, 8.7 / 1.5 / 16.3 dB at 65 / 101 / 41 Hz).
#[test]
fn predicted_sensitivity_matches_the_closed_form_of_a_pd_loop() {
    use amb_tools::stability::{predicted_sensitivity, CheckOptions};
    let cfg = symmetric_rigid_rig();
    let plant = Plant::new(&cfg).unwrap();
    let act = plant.actuator(0).unwrap();
    let (ki, ks) = (act.ki_n_a(), act.ks_n_m());
    let md = plant.modal();
    let phi: Vec<f64> = cfg
        .ambs
        .iter()
        .map(|a| md.translation_row(a.node)[1])
        .collect();
    let phi2: f64 = phi.iter().map(|p| p * p).sum();
    let freqs: Vec<f64> = (0..2000)
        .map(|k| 10f64.powf(k as f64 * 3.3 / 2000.0))
        .collect();
    for (kp, kd) in [(6250.0, 4.7), (8000.0, 12.0), (4500.0, 2.0)] {
        let ctrl = symmetric_controller(kp, kd);
        let s = predicted_sensitivity(&cfg, &ctrl, CheckOptions::at_speed(0.0), 0, &freqs)
            .unwrap_or_else(|e| panic!("{e}"));
        let closed = |f: f64| {
            let w = 2.0 * PI * f;
            // complex arithmetic on (re, im)
            let c = (kp, kd * w);
            let s2 = -w * w;
            let mut sum = (0.0, 0.0);
            for (mk, phik0, big_phi) in [(md.mass[0], 1.0, 2.0), (md.mass[1], phi[0], phi2)] {
                // den = M s² − Φ (ks − ki C)
                let den = (
                    mk * s2 - big_phi * ks + big_phi * ki * c.0,
                    big_phi * ki * c.1,
                );
                let n2 = den.0 * den.0 + den.1 * den.1;
                let q = (phik0 * phik0 * den.0 / n2, -phik0 * phik0 * den.1 / n2);
                sum = (sum.0 + q.0, sum.1 + q.1);
            }
            let cs = (
                ki * (c.0 * sum.0 - c.1 * sum.1),
                ki * (c.0 * sum.1 + c.1 * sum.0),
            );
            (1.0 - cs.0, -cs.1)
        };
        let db = |z: (f64, f64)| 20.0 * z.0.hypot(z.1).log10();
        let (mut pk, mut pf) = (f64::NEG_INFINITY, 0.0);
        let (mut ck, mut cf) = (f64::NEG_INFINITY, 0.0);
        for (f, z) in freqs.iter().zip(&s) {
            if db(*z) > pk {
                (pk, pf) = (db(*z), *f);
            }
            let c = db(closed(*f));
            if c > ck {
                (ck, cf) = (c, *f);
            }
        }
        eprintln!("kp {kp} kd {kd}: predicted peak {pk:.3} dB at {pf:.1} Hz, closed form {ck:.3} dB at {cf:.1} Hz");
        assert!((pk - ck).abs() < 0.5, "kp {kp} kd {kd}: {pk} vs {ck} dB");
        assert!(
            (pf - cf).abs() < 0.02 * cf,
            "kp {kp} kd {kd}: {pf} vs {cf} Hz"
        );
        // Above the loop's crossover the controller no longer answers: S → 1.
        let last = db(*s.last().unwrap());
        assert!(last.abs() < 1.0, "S at 2 kHz: {last} dB");
    }
}
