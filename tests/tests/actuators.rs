//! AMB actuators in the plant: the nonlinear force law and its linearisation, flux
//! saturation, the PM-bias passive stiffness of 003_… Table 1, the coil/amplifier
//! dynamics (bandwidth, slew, current limit, enable and decay) and the switched-off
//! plant being what it was before actuators were modelled.

use plant_model::analysis::{modes, Supports};
use plant_model::config::{workspace_config, ActuatorKind};
use plant_model::{AmbActuator, InitialCondition, Plant, RigConfig};

fn load(rel: &str) -> RigConfig {
    RigConfig::load(&workspace_config(rel)).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn at_rest(p: &mut Plant, position_m: [f64; 2]) {
    p.set_initial(InitialCondition {
        speed_rad_s: 0.0,
        position_m,
        velocity_m_s: [0.0; 2],
    });
}

fn expander_actuator() -> AmbActuator {
    let cfg = load("rigs/expander.toml");
    AmbActuator::from_config(&cfg.ambs[0]).expect("expander AMB has an actuator")
}

#[test]
fn force_follows_the_differential_law() {
    let a = expander_actuator();
    assert_eq!(a.kind, ActuatorKind::PmBias);
    let (k, i0, g0) = (a.k, a.i0, a.g0);
    let mut checked = 0;
    for x in [-0.2e-3, -0.05e-3, 0.0, 0.01e-3, 0.09e-3, 0.15e-3] {
        for i in [-2.0, -0.5, 0.0, 0.3, 1.5] {
            let fp = k * (i0 + i).powi(2) / (g0 - x).powi(2);
            let fm = k * (i0 - i).powi(2) / (g0 + x).powi(2);
            if fp >= a.f_sat || fm >= a.f_sat {
                continue;
            }
            let want = fp - fm;
            let got = a.force_n(x, i);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "x {x}, i {i}: {got} vs {want}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 25, "{checked} unsaturated points");
    // Centred, no control current: the bias forces cancel.
    assert_eq!(a.force_n(0.0, 0.0), 0.0);
}

#[test]
fn ki_and_ks_match_finite_differences() {
    let a = expander_actuator();
    // 003_… Table 1: 1.93e6 N/m per bearing; ki from k, i0, g0.
    let ki = 4.0 * a.k * a.i0 / a.g0.powi(2);
    let ks = 4.0 * a.k * a.i0.powi(2) / a.g0.powi(3);
    assert_eq!(a.ki_n_a(), ki);
    assert_eq!(a.ks_n_m(), ks);
    eprintln!("expander ki {ki:.2} N/A, ks {ks:.5e} N/m");
    assert!(rel(ks, 1.93e6) < 1e-3, "ks {ks}");
    assert!(rel(ki, 198.4) < 1e-3, "ki {ki}");
    let (hx, hi) = (1e-8, 1e-5);
    let fd_ki = (a.force_n(0.0, hi) - a.force_n(0.0, -hi)) / (2.0 * hi);
    let fd_ks = (a.force_n(hx, 0.0) - a.force_n(-hx, 0.0)) / (2.0 * hx);
    assert!(rel(fd_ki, ki) < 1e-3, "ki {fd_ki} vs {ki}");
    assert!(rel(fd_ks, ks) < 1e-3, "ks {fd_ks} vs {ks}");
    // Off-centre operating point (rotor 60 µm off, carrying 1.2 A).
    let (x, i) = (60e-6, 1.2);
    let lin = a.linearise(x, i);
    let fd_ki = (a.force_n(x, i + hi) - a.force_n(x, i - hi)) / (2.0 * hi);
    let fd_ks = (a.force_n(x + hx, i) - a.force_n(x - hx, i)) / (2.0 * hx);
    assert!(rel(fd_ki, lin.ki_n_a) < 1e-3, "{fd_ki} vs {}", lin.ki_n_a);
    assert!(rel(fd_ks, lin.ks_n_m) < 1e-3, "{fd_ks} vs {}", lin.ks_n_m);
    assert!(lin.ki_n_a > ki && lin.ks_n_m > ks);
    // The em-bias rigs: ki and ks at their bias.
    for (rig, ki_want, ks_want) in [
        ("rigs/motor-9t.toml", 8000.0, 8.0e7),
        ("rigs/flywheel-rig.toml", 400.0, 1.25e6),
        ("rigs/eta290.toml", 1000.0, 5.0e6),
    ] {
        let cfg = load(rig);
        for amb in &cfg.ambs {
            let a = AmbActuator::from_config(amb).unwrap();
            assert_eq!(a.kind, ActuatorKind::EmBias, "{rig}");
            assert!(rel(a.ki_n_a(), ki_want) < 1e-9, "{rig} ki {}", a.ki_n_a());
            assert!(rel(a.ks_n_m(), ks_want) < 1e-9, "{rig} ks {}", a.ks_n_m());
            assert_eq!(a.passive_stiffness_n_m(), 0.0);
            let fd = (a.force_n(1e-8, 0.0) - a.force_n(-1e-8, 0.0)) / 2e-8;
            assert!(rel(fd, ks_want) < 1e-3, "{rig} fd ks {fd}");
        }
    }
}

#[test]
fn each_magnet_saturates_at_its_cap() {
    let a = expander_actuator();
    assert_eq!(a.f_sat, 992.0);
    // 200 µm towards the + magnet with 4 A: unsaturated it would pull 2.2 kN.
    let (x, i) = (0.2e-3, 4.0);
    let fp = a.k * (a.i0 + i).powi(2) / (a.g0 - x).powi(2);
    let fm = a.k * (a.i0 - i).powi(2) / (a.g0 + x).powi(2);
    assert!(fp > 2.0 * a.f_sat, "{fp}");
    assert_eq!(a.force_n(x, i), a.f_sat - fm);
    // No current or displacement takes a magnet beyond the cap.
    let mut worst: f64 = 0.0;
    for xi in -40..=40 {
        let x = xi as f64 * 0.4e-3 / 40.0;
        for ii in -50..=50 {
            let i = ii as f64 * 0.1;
            worst = worst.max(a.force_n(x, i).abs());
        }
    }
    assert!(worst <= a.f_sat, "{worst}");
    assert_eq!(worst, a.f_sat);
    // Saturated, the + magnet adds nothing to ki and ks.
    let lin = a.linearise(x, i);
    let want_ki = 2.0 * a.k * (a.i0 - i) / (a.g0 + x).powi(2);
    assert!(rel(lin.ki_n_a, want_ki) < 1e-12);
    let fd = (a.force_n(x, i + 1e-5) - a.force_n(x, i - 1e-5)) / 2e-5;
    assert!(rel(fd, lin.ki_n_a) < 1e-3, "{fd} vs {}", lin.ki_n_a);
}

#[test]
fn pm_bias_passive_stiffness_is_the_configured_one() {
    let cfg = load("rigs/expander.toml");
    let mut p = Plant::new(&cfg).unwrap();
    for (j, amb) in cfg.ambs.iter().enumerate() {
        let a = p.actuator(j).unwrap().clone();
        assert!(
            rel(
                a.passive_stiffness_n_m(),
                amb.passive_negative_stiffness_n_m
            ) < 0.01
        );
        // Through the plant, amplifiers off: the force along each axis for the rotor
        // displaced by ±1 µm along it.
        for ax in 0..2 {
            let dir = a.from_axes(if ax == 0 { [1.0, 0.0] } else { [0.0, 1.0] });
            let h = 1e-6;
            let (mut f, mut x) = ([0.0; 2], [0.0; 2]);
            for (k, s) in [h, -h].iter().enumerate() {
                at_rest(&mut p, [s * dir[0], s * dir[1]]);
                let o = &p.output().amb_axes[j][ax];
                assert!(!o.enabled);
                assert_eq!(o.current_a, 0.0);
                (f[k], x[k]) = (o.force_n, o.displacement_m);
            }
            // Relative to the bearing centres, which sit a few µm low on their mounts.
            assert!(rel(x[0] - x[1], 2.0 * h) < 1e-9, "{x:?}");
            let ks = (f[0] - f[1]) / (x[0] - x[1]);
            eprintln!("{} axis {ax}: passive ks {ks:.5e} N/m", amb.name);
            assert!(rel(ks, 1.93e6) < 0.01, "{ks}");
        }
    }
    // The linear port is not applied on top: `amb modes` with the AMBs off is the same
    // with the actuator model as with the linear negative stiffness alone.
    let mut linear = cfg.clone();
    for a in linear.ambs.iter_mut() {
        a.actuator = None;
    }
    let with = modes(&cfg, 0.0, Supports::PassiveOnly).unwrap();
    let without = modes(&linear, 0.0, Supports::PassiveOnly).unwrap();
    assert_eq!(with.modes.len(), without.modes.len());
    let sorted = |r: &plant_model::analysis::ModesReport| {
        let mut f: Vec<(f64, f64)> = r
            .modes
            .iter()
            .map(|m| (m.natural_frequency_hz, m.eigenvalue_re))
            .collect();
        f.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        f
    };
    // Including the statically unstable pair at ±381 s⁻¹ (negative stiffness).
    assert!(with.modes.iter().any(|m| m.damping_ratio < -0.99));
    for (m1, m2) in sorted(&with).iter().zip(&sorted(&without)) {
        // k is given to 5 digits: 4 k i0²/g0³ is 4e-6 above 1.93e6 N/m.
        assert!(rel(m1.0, m2.0) < 1e-4, "{m1:?} vs {m2:?}");
        assert!((m1.1 - m2.1).abs() < 1e-4 * m2.0 * 6.3, "{m1:?} vs {m2:?}");
    }
}

#[test]
fn pm_bias_drop_moves_like_the_linear_negative_stiffness_for_small_motion() {
    // Same start 5 µm off centre, inside the 90 µm clearance: with the actuator model
    // or with the old linear port alone, the rotor must fall away identically to the
    // order of the nonlinearity (x/g0)² ≈ 1e-4 (a doubled stiffness would be 100 %).
    let cfg = load("rigs/expander.toml");
    let mut linear = cfg.clone();
    for a in linear.ambs.iter_mut() {
        a.actuator = None;
    }
    let run = |cfg: &RigConfig| {
        let mut p = Plant::new(cfg).unwrap();
        at_rest(&mut p, [5e-6, 3e-6]);
        let input = p.idle_input();
        for _ in 0..20 {
            p.step(1e-4, &input).unwrap();
        }
        let o = p.output();
        assert!(o.bearings.iter().all(|b| b.normal_force_n == 0.0));
        o.amb_displacement_m.clone()
    };
    let (a, b) = (run(&cfg), run(&linear));
    for (da, db) in a.iter().zip(&b) {
        for k in 0..2 {
            let moved = db[k] - [5e-6, 3e-6][k];
            assert!(moved.abs() > 1e-7, "the rotor must move: {moved}");
            assert!(
                (da[k] - db[k]).abs() < 2e-3 * moved.abs(),
                "{da:?} vs {db:?}"
            );
        }
    }
}

/// Expander plant, rotor centred at rest, amplifier 0 enabled with `cmd` on axis 0.
fn step_response(rig: &str, cmd: f64, dt: f64, steps: usize) -> (Plant, Vec<[f64; 2]>) {
    let cfg = load(rig);
    let mut p = Plant::new(&cfg).unwrap();
    at_rest(&mut p, [0.0; 2]);
    let mut input = p.idle_input();
    input.amb_enabled[0] = [true, true];
    input.amb_current_cmd_a[0] = [cmd, 0.0];
    let mut trace = Vec::with_capacity(steps);
    for _ in 0..steps {
        let o = p.step(dt, &input).unwrap();
        let ax = &o.amb_axes[0][0];
        trace.push([ax.current_a, ax.coil_current_a[1]]);
    }
    (p, trace)
}

#[test]
fn coil_current_is_first_order_at_the_bandwidth() {
    // PM bias: a 0.1 A step (slope 1.3 kA/s, far below the 30 kA/s slew limit).
    let tau = 1.0 / (2.0 * std::f64::consts::PI * 2000.0);
    let (_, tr) = step_response("rigs/expander.toml", 0.1, tau / 10.0, 50);
    let at_tau = tr[9][0] / 0.1;
    eprintln!("pm-bias current at τ: {:.4} of the step", at_tau);
    assert!(rel(at_tau, 1.0 - (-1.0f64).exp()) < 0.005, "{at_tau}");
    let at_3tau = tr[29][0] / 0.1;
    assert!(rel(at_3tau, 1.0 - (-3.0f64).exp()) < 0.005, "{at_3tau}");
    // EM bias (9 t motor): coils start at the bias; a 0.5 A control step moves each coil
    // by ±0.5 A with the 1 kHz bandwidth.
    let cfg = load("rigs/motor-9t.toml");
    let mut p = Plant::new(&cfg).unwrap();
    at_rest(&mut p, [0.0; 2]);
    assert!(p.set_amb_currents(0, [0.0, 0.0]));
    assert_eq!(p.output().amb_axes[0][0].coil_current_a, [10.0, 10.0]);
    let mut input = p.idle_input();
    input.amb_enabled[0] = [true; 2];
    input.amb_current_cmd_a[0] = [0.5, 0.0];
    let tau = 1.0 / (2.0 * std::f64::consts::PI * 1000.0);
    for _ in 0..10 {
        p.step(tau / 10.0, &input).unwrap();
    }
    let ax = p.output().amb_axes[0][0];
    let want = 0.5 * (1.0 - (-1.0f64).exp());
    assert!(rel(ax.current_a, want) < 0.005, "{}", ax.current_a);
    assert!(rel(ax.coil_current_a[0] - 10.0, want) < 0.005);
    assert!(rel(10.0 - ax.coil_current_a[1], want) < 0.005);
}

#[test]
fn slew_limit_is_v_over_l() {
    // PM bias: a 5 A step wants 63 kA/s at first; V/L = 150 V / 5 mH = 30 kA/s.
    let (_, tr) = step_response("rigs/expander.toml", 5.0, 10e-6, 5);
    for (k, c) in tr.iter().enumerate() {
        let want = 30_000.0 * 10e-6 * (k + 1) as f64;
        assert!((c[0] - want).abs() < 1e-9, "step {k}: {} vs {want}", c[0]);
    }
    // EM bias (9 t motor), switched on from zero: both coils ramp to the bias at
    // V/L = 600 V / 40 mH = 15 kA/s.
    let (_, tr) = step_response("rigs/motor-9t.toml", 0.0, 50e-6, 8);
    for (k, c) in tr.iter().enumerate() {
        let want = 15_000.0 * 50e-6 * (k + 1) as f64;
        assert!((c[1] - want).abs() < 1e-9, "step {k}: {} vs {want}", c[1]);
    }
}

#[test]
fn current_limit_holds() {
    // PM bias: 40 A commanded, the amplifier stops at 5 A.
    let (p, tr) = step_response("rigs/expander.toml", 40.0, 1e-4, 30);
    let last = tr.last().unwrap()[0];
    assert!((last - 5.0).abs() < 1e-6, "{last}");
    assert!(tr.iter().all(|c| c[0] <= 5.0 + 1e-6));
    assert_eq!(p.actuator(0).unwrap().i_max, 5.0);
    // EM bias: −40 A: the − coil at i0 + i_max = 20 A, the + coil at zero.
    let (p, _) = step_response("rigs/motor-9t.toml", -40.0, 1e-4, 60);
    let ax = p.output().amb_axes[0][0];
    assert!(
        (ax.coil_current_a[0] - 0.0).abs() < 1e-6,
        "{:?}",
        ax.coil_current_a
    );
    assert!(
        (ax.coil_current_a[1] - 20.0).abs() < 1e-6,
        "{:?}",
        ax.coil_current_a
    );
    assert!((ax.current_a + 10.0).abs() < 1e-6);
}

#[test]
fn disabling_an_amplifier_lets_its_currents_decay() {
    // EM bias: levitation-like currents, then the amplifiers of AMB 0 are disabled.
    let cfg = load("rigs/motor-9t.toml");
    let mut p = Plant::new(&cfg).unwrap();
    at_rest(&mut p, [0.0; 2]);
    p.set_amb_currents(0, [4.0, -3.0]);
    p.set_amb_currents(1, [4.0, 4.0]);
    let o = p.output().clone();
    assert_eq!(o.amb_axes[0][0].coil_current_a, [14.0, 6.0]);
    assert_eq!(o.amb_axes[0][1].coil_current_a, [7.0, 13.0]);
    let (f0, x0) = (o.amb_axes[0][0].force_n, o.amb_axes[0][0].displacement_m);
    let a = p.actuator(0).unwrap().clone();
    assert!(rel(f0, a.force_n(x0, 4.0)) < 1e-12 && f0 > 25_000.0, "{f0}");
    let mut input = p.idle_input();
    input.amb_enabled[1] = [true; 2];
    input.amb_current_cmd_a[1] = [4.0, 4.0];
    let mut prev = [14.0, 6.0, 7.0, 13.0];
    let dt = 1e-4;
    for k in 0..50 {
        let o = p.step(dt, &input).unwrap();
        let c = [
            o.amb_axes[0][0].coil_current_a[0],
            o.amb_axes[0][0].coil_current_a[1],
            o.amb_axes[0][1].coil_current_a[0],
            o.amb_axes[0][1].coil_current_a[1],
        ];
        for j in 0..4 {
            // Monotone, never faster than V/L, never below zero.
            assert!(c[j] <= prev[j] + 1e-12 && c[j] >= -1e-12, "step {k}: {c:?}");
            assert!(prev[j] - c[j] <= 15_000.0 * dt + 1e-9, "step {k}: {c:?}");
        }
        prev = c;
        // The other AMB keeps its currents.
        assert!((o.amb_axes[1][0].coil_current_a[0] - 14.0).abs() < 1e-9);
    }
    // After 5 ms (the slew ramp from 14 A takes 0.93 ms) nothing is left.
    let o = p.output();
    for ax in &o.amb_axes[0] {
        assert!(!ax.enabled);
        assert!(
            ax.coil_current_a.iter().all(|c| c.abs() < 1e-6),
            "{:?}",
            ax.coil_current_a
        );
        assert!(ax.force_n.abs() < 1e-6, "{}", ax.force_n);
    }
    // PM bias: the control current decays and the passive force remains.
    let cfg = load("rigs/expander.toml");
    let mut p = Plant::new(&cfg).unwrap();
    at_rest(&mut p, [30e-6, 10e-6]);
    p.set_amb_currents(0, [2.0, -1.0]);
    let input = p.idle_input();
    for _ in 0..30 {
        p.step(1e-4, &input).unwrap();
    }
    let a = p.actuator(0).unwrap().clone();
    for ax in &p.output().amb_axes[0] {
        assert!(ax.current_a.abs() < 1e-6, "{}", ax.current_a);
        let passive = a.passive_force_n(ax.displacement_m);
        assert!(passive.abs() > 1.0);
        assert!(
            (ax.force_n - passive).abs() < 1e-3,
            "{} vs {passive}",
            ax.force_n
        );
    }
}

#[test]
fn idle_input_keeps_an_em_bias_drop_force_free() {
    // 9 t motor (em-bias): amplifiers off from t = 0, no coil current, no AMB force, at
    // any time of the drop.
    let cfg = load("rigs/motor-9t.toml");
    let mut p = Plant::new(&cfg).unwrap();
    p.set_initial(InitialCondition {
        speed_rad_s: 672.0,
        position_m: [0.0; 2],
        velocity_m_s: [0.0; 2],
    });
    let input = p.idle_input();
    assert!(input.amb_enabled.iter().all(|e| *e == [false; 2]));
    let mut peak: f64 = 0.0;
    for _ in 0..1000 {
        let o = p.step(1e-4, &input).unwrap();
        for ax in o.amb_axes.iter().flatten() {
            assert_eq!(ax.force_n, 0.0);
            assert_eq!(ax.coil_current_a, [0.0, 0.0]);
        }
        peak = peak.max(o.bearings[0].normal_force_n);
    }
    assert!(peak > 1e4, "the rotor lands ({peak} N)");
}

#[test]
fn a_pd_loop_on_the_sensor_readings_levitates_the_expander() {
    // The whole chain with its signs: delayed, noisy, quantised 45° readings in, current
    // commands in the AMB axes out. A textbook PD with gravity feed-forward holds the
    // rotor near the centre (the real controller is amb-controller's; this one only
    // checks the plant's conventions).
    let cfg = load("rigs/expander.toml");
    let mut p = Plant::new(&cfg).unwrap();
    at_rest(&mut p, [0.0; 2]);
    let a = p.actuator(0).unwrap().clone();
    let (ki, ks) = (a.ki_n_a(), a.ks_n_m());
    let m = p.properties().mass_kg;
    let w = (2.0 * ks / (0.5 * m)).sqrt();
    let kp = 2.0 * ks / ki;
    let kd = 2.0 * 0.5 * 0.5 * m * w / ki;
    // Gravity (−y) along the 45° axes: −mg/√2 on both; half the rotor per AMB (roughly).
    let f_ff = 0.5 * m * 9.81 / 2f64.sqrt();
    let i_ff = a.current_for_force_a(f_ff);
    for j in 0..2 {
        p.set_amb_currents(j, [i_ff, i_ff]);
    }
    let mut input = p.idle_input();
    input.set_all_amplifiers(true);
    let dt = 1e-4;
    let ki_int = kp / 0.05;
    let mut prev = p.output().sensor_readings.clone();
    let mut int = [[0.0f64; 2]; 2];
    let mut worst: f64 = 0.0;
    for k in 0..3000 {
        let o = p.step(dt, &input).unwrap();
        for j in 0..2 {
            for ax in 0..2 {
                let x = o.sensor_readings[j][ax];
                let v = (x - prev[j][ax]) / dt;
                int[j][ax] += ki_int * x * dt;
                input.amb_current_cmd_a[j][ax] = i_ff - kp * x - kd * v - int[j][ax];
            }
        }
        prev.clone_from(&o.sensor_readings);
        if k > 1000 {
            // Truth at the AMB planes (the stator frame the sensors measure in).
            for d in &o.amb_displacement_m {
                worst = worst.max(d[0].hypot(d[1]));
            }
        }
        assert!(
            o.bearings.iter().all(|b| b.normal_force_n == 0.0),
            "touched down at step {k}"
        );
    }
    eprintln!(
        "levitated: largest excursion {:.2} µm; at the end {:?} µm",
        worst * 1e6,
        p.output()
            .amb_displacement_m
            .iter()
            .map(|d| [d[0] * 1e6, d[1] * 1e6])
            .collect::<Vec<_>>()
    );
    // Within 5 % of the 90 µm backup clearance at the AMB planes after 0.1 s (the
    // integral holds the sensor planes at zero; the rest is the rotor's static sag).
    assert!(worst < 4.5e-6, "{worst}");
}

#[test]
fn actuator_config_is_checked_against_the_passive_stiffness() {
    let text = std::fs::read_to_string(workspace_config("rigs/expander.toml")).unwrap();
    let k_line = "force_constant_n_m2_a2 = 2.6209e-6";
    assert!(text.contains(k_line));
    let parse = |t: &str| RigConfig::from_toml_str(t, "expander.toml");
    // k 3 % off the 1.93e6 N/m of 003_… Table 1: refused, naming the key.
    let e = parse(&text.replacen(k_line, "force_constant_n_m2_a2 = 2.70e-6", 1)).unwrap_err();
    assert_eq!(e.key, "ambs[0].actuator.force_constant_n_m2_a2");
    assert!(e.message.contains("+3.02 %"), "{e}");
    // 0.5 % off: accepted.
    parse(&text.replacen(k_line, "force_constant_n_m2_a2 = 2.634e-6", 1)).unwrap();
    // Left out: derived from the passive stiffness, k = ks g0³/(4 i0²).
    let cfg = parse(&text.replacen(k_line, "", 1)).unwrap();
    let a = AmbActuator::from_config(&cfg.ambs[0]).unwrap();
    assert!(rel(a.ks_n_m(), 1.93e6) < 1e-12, "{}", a.ks_n_m());
    assert!(rel(a.k, 2.6209e-6) < 1e-4, "{}", a.k);
    // EM bias has no passive stiffness to keep.
    let e = parse(&text.replacen("kind = \"pm-bias\"", "kind = \"em-bias\"", 1)).unwrap_err();
    assert_eq!(e.key, "ambs[0].actuator.kind");
    // Saturated by the bias alone (bias force 248 N).
    let e = parse(&text.replacen(
        "max_magnet_force_n = 992.0",
        "max_magnet_force_n = 200.0",
        1,
    ))
    .unwrap_err();
    assert_eq!(e.key, "ambs[0].actuator.max_magnet_force_n");
    assert!(e.message.contains("saturated"), "{e}");
    let e = parse(&text.replacen("bandwidth_hz = 2000.0", "bandwidth_hz = -1.0", 1)).unwrap_err();
    assert_eq!(e.key, "ambs[0].actuator.bandwidth_hz");
    // A misspelt key is an error, not a default.
    let e = parse(&text.replacen("inductance_h", "inductance_mh", 1)).unwrap_err();
    assert!(e.message.contains("unknown field `inductance_mh`"), "{e}");
}
