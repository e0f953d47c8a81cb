//! The whole controller: the documented `[controller]` TOML, configuration errors with
//! their key paths, and closed-loop runs against a test-local rigid-body stand-in
//! (one mass per bearing axis, PM negative stiffness, gravity on 45° axes, a stiff
//! backup-bearing stop). The stand-in is not the plant model: the controller may not
//! depend on it, and these tests check the controller, not the rotor dynamics.

mod common;

use amb_controller::layout::MAX_AXES;
use amb_controller::supervisor::{AlarmFlags, DropCause, Event};
use amb_controller::{
    AxisMask, BearingAxis, Controller, ControllerConfig, DropPattern, OperatorCommand as Cmd,
    SensorSample, State,
};
use common::{fixture, fixture_text, RigFile};

const FS: f64 = 10_000.0;

fn parse(text: &str) -> Result<ControllerConfig, String> {
    toml::from_str::<RigFile>(text)
        .map(|r| r.controller)
        .map_err(|e| e.to_string())
}

#[test]
fn the_documented_toml_builds_a_five_axis_controller() {
    let cfg = fixture();
    assert_eq!(cfg.loop_rate_hz, 10_000.0);
    assert_eq!(cfg.ambs.len(), 2);
    let c = Controller::new(&cfg).unwrap();
    assert_eq!(c.layout().all(), AxisMask(0b11111));
    for i in 0..MAX_AXES {
        let axis = c.axis(i).unwrap();
        assert_eq!(
            axis.sections().len(),
            if i == 4 { 1 } else { 2 },
            "axis {i}"
        );
    }
    assert_eq!(c.axis(4).unwrap().max_current_a(), 2.0);
    // The TOML first-order biquad (τ = 63.66 µs) is the 2.5 kHz first-order low-pass.
    let (b, a) = c.axis(3).unwrap().sections()[1].coefficients();
    assert_eq!(a[2], 0.0);
    let dc = b.iter().sum::<f64>() / a.iter().sum::<f64>();
    assert!((dc - 1.0).abs() < 1e-12);
}

#[test]
fn configuration_errors_name_the_key_and_the_problem() {
    let base = fixture_text();
    let with = |from: &str, to: &str, nth: usize| {
        let at = base
            .match_indices(from)
            .nth(nth)
            .unwrap_or_else(|| panic!("{from}"))
            .0;
        let mut t = base.clone();
        t.replace_range(at..at + from.len(), to);
        t
    };
    let cases: Vec<(String, &str, &str)> = vec![
        (with("kp_a_per_m = 20000.0", "kp_a_per_m = -1.0", 0), "controller.ambs[0].x.kp_a_per_m", "≥ 0"),
        (
            with("frequency_hz = 926.0", "frequency_hz = 6000.0", 3),
            "controller.ambs[1].y.filters[0]",
            "Nyquist",
        ),
        (with("bias_current_a = 2.5", "bias_current_a = 1.5", 0), "controller.axial.max_current_a", "bias"),
        (with("position_m = 0.512", "position_m = 0.11", 0), "controller.sensor_planes[1].position_m", "same position"),
        (
            with("lift_off_rate_m_s = 1.0e-3", "lift_off_rate_m_s = 0.0", 0),
            "controller.supervisor.lift_off_rate_m_s",
            "> 0",
        ),
        (
            with("pattern = { kind = \"all-axes\" }", "pattern = { kind = \"one-amb\", amb = 2 }", 0),
            "controller.scenario.pattern.amb",
            "not configured",
        ),
        (with("loop_rate_hz = 10000.0", "loop_rate_hz = 0.0", 0), "controller.loop_rate_hz", "> 0"),
        (
            with("loop_rate_hz = 10000.0", "loop_rate_hz = 5000.0", 0),
            "controller.ambs[0].x.filters[1]",
            "Nyquist",
        ),
        (
            with("derivative_filter_s = 1.0e-4", "derivative_filter_s = 1.0e-5", 0),
            "controller.ambs[0].x.derivative_filter_s",
            "rings at Nyquist",
        ),
        (
            with("tracking_time_s = 2.0e-3", "tracking_time_s = 1.0e-5", 0),
            "controller.ambs[1].x.anti_windup.tracking_time_s",
            "over-corrects",
        ),
        (
            with(
                "filters = [{ type = \"low-pass\", frequency_hz = 2000.0, damping = 0.7 }]",
                "filters = [{ type = \"low-pass\", frequency_hz = 2000.0, damping = 0.7 }, { type = \"low-pass\", frequency_hz = 2000.0, damping = 0.7 }, { type = \"low-pass\", frequency_hz = 2000.0, damping = 0.7 }, { type = \"low-pass\", frequency_hz = 2000.0, damping = 0.7 }, { type = \"low-pass\", frequency_hz = 2000.0, damping = 0.7 }]",
                0,
            ),
            "controller.axial.filters",
            "at most 4",
        ),
        (
            with("max_speed_rad_s = 3141.6", "max_speed_rad_s = 3000.0", 0),
            "controller.scenario.drop_at.speed_rad_s",
            "never reached",
        ),
    ];
    for (text, key, problem) in &cases {
        let cfg = parse(text).unwrap();
        let e = Controller::new(&cfg)
            .err()
            .unwrap_or_else(|| panic!("{key}: accepted"));
        assert_eq!(e.key, *key, "{e}");
        assert!(e.message.contains(problem), "{key}: {e}");
    }
    // Misspelt keys are parse errors, not silently defaulted.
    let e = parse(&with("kd_a_s_per_m = 27.0", "kd_a_per_m = 27.0", 0)).unwrap_err();
    assert!(e.contains("unknown field `kd_a_per_m`"), "{e}");
    let e = parse(&with("type = \"notch\"", "type = \"notchh\"", 0)).unwrap_err();
    assert!(e.contains("notchh"), "{e}");
}

/// Rigid-body stand-in: per bearing axis `m x'' = k_i i + k_s x + F_g + F_stop`.
struct StandIn {
    x: [f64; MAX_AXES],
    v: [f64; MAX_AXES],
    speed: f64,
    cycle: u32,
}

const MASS_KG: [f64; MAX_AXES] = [14.5, 14.5, 14.5, 14.5, 29.0];
const KI_N_A: f64 = 200.0;
const KS_N_M: [f64; MAX_AXES] = [1.93e6, 1.93e6, 1.93e6, 1.93e6, 0.0];
/// Gravity on the 45° axes: −g/√2 on both.
const G_AXIS: [f64; MAX_AXES] = [-6.9367, -6.9367, -6.9367, -6.9367, 0.0];
const STOP_M: [f64; MAX_AXES] = [6.4e-5, 6.4e-5, 6.4e-5, 6.4e-5, 2.0e-4];
const SENSOR_Z: [f64; 2] = [0.11, 0.512];
const AMB_Z: [f64; 2] = [0.14, 0.452];

impl StandIn {
    fn resting() -> StandIn {
        StandIn {
            x: [-STOP_M[0], -STOP_M[1], -STOP_M[2], -STOP_M[3], 0.0],
            v: [0.0; MAX_AXES],
            speed: 0.0,
            cycle: 0,
        }
    }

    fn sample(&mut self) -> SensorSample {
        let mut s = SensorSample::new(self.cycle, self.cycle as f64 / FS);
        self.cycle += 1;
        // The rotor is rigid: the sensor planes see the line through both AMB planes
        // (sensor and bearing axes are both at 45°, so no rotation).
        for (p, zs) in SENSOR_Z.iter().enumerate() {
            let w = (zs - AMB_Z[0]) / (AMB_Z[1] - AMB_Z[0]);
            for k in 0..2 {
                s.radial_m[p][k] = self.x[k] + (self.x[2 + k] - self.x[k]) * w;
            }
        }
        s.axial_m = self.x[4];
        s.speed_rad_s = self.speed;
        s
    }

    /// One loop period with the command held (zero-order hold), 20 substeps.
    fn advance(&mut self, current_a: &[f64; MAX_AXES]) {
        let h = 1.0 / FS / 20.0;
        for _ in 0..20 {
            for i in 0..MAX_AXES {
                let pen = self.x[i].abs() - STOP_M[i];
                let stop = if pen > 0.0 {
                    -self.x[i].signum() * (1.0e8 * pen) - 2.0e3 * self.v[i]
                } else {
                    0.0
                };
                let f =
                    KI_N_A * current_a[i] + KS_N_M[i] * self.x[i] + MASS_KG[i] * G_AXIS[i] + stop;
                self.v[i] += h * f / MASS_KG[i];
                self.x[i] += h * self.v[i];
            }
        }
    }
}

struct Run {
    c: Controller,
    rig: StandIn,
    events: Vec<Event>,
    saturated: u32,
}

impl Run {
    fn new(cfg: &ControllerConfig) -> Run {
        let mut run = Run {
            c: Controller::new(cfg).unwrap(),
            rig: StandIn::resting(),
            events: Vec::new(),
            saturated: 0,
        };
        run.cycles(10);
        run
    }

    fn cycles(&mut self, n: usize) -> &amb_controller::Command {
        for _ in 0..n {
            let s = self.rig.sample();
            let out = self.c.step(&s);
            self.events.extend(out.events.events.iter().copied());
            self.saturated += out.saturated.count();
            let i = out.current_a;
            self.rig.advance(&i);
        }
        self.c.last_command()
    }

    fn until(&mut self, state: State, max: usize) -> usize {
        for k in 1..=max {
            if self.cycles(1).state == state {
                return k;
            }
        }
        panic!(
            "{state:?} not reached (in {:?}): {:?}",
            self.c.state(),
            self.events
        );
    }
}

#[test]
fn closed_loop_lift_off_levitates_without_saturating_and_drops_per_pattern() {
    let mut cfg = fixture();
    cfg.scenario = None;
    let mut run = Run::new(&cfg);
    assert_eq!(run.c.last_command().enable_mask, AxisMask::NONE);
    run.c.command(Cmd::Arm).unwrap();
    run.c.command(Cmd::Levitate).unwrap();
    // 0.064 mm at 1 mm/s: 640 cycles of ramp on the radial axes, then the rotor (which
    // left its stop late, at about 1.1 A) settles to within 30 µm of the centre.
    let k = run.until(State::Levitated, 10_000);
    println!("lift-off: {k} cycles");
    assert!((641..=740).contains(&k), "lift-off took {k} cycles");
    assert!(
        !run.events
            .iter()
            .any(|e| matches!(e, Event::LiftOffSaturation { .. })),
        "{:?}",
        run.events
    );
    assert_eq!(run.saturated, 0);
    // Settled at the centre: the integrators carry gravity (0.49 A per radial axis).
    let out = run.cycles(3000).clone();
    for i in 0..MAX_AXES {
        assert!(
            out.position_m[i].abs() < 1.0e-6,
            "axis {i} at {} m",
            out.position_m[i]
        );
        assert!(out.current_a[i].abs() < 3.0);
    }
    let i_gravity = 14.5 * 6.9367 / KI_N_A;
    assert!(
        (out.current_a[0] - i_gravity).abs() < 0.01,
        "{} A",
        out.current_a[0]
    );
    assert!(out.alarms.is_empty());
    // Spin, then drop the x axis of the generator-end AMB only.
    run.c
        .command(Cmd::Spin {
            speed_rad_s: 3000.0,
        })
        .unwrap();
    run.rig.speed = 3000.0;
    run.cycles(10);
    run.c
        .command(Cmd::Drop {
            pattern: DropPattern::OneAxisOneAmb {
                amb: 1,
                axis: BearingAxis::X,
            },
        })
        .unwrap();
    let out = run.cycles(2000).clone();
    assert_eq!(out.state, State::Dropped);
    assert_eq!(out.enable_mask, AxisMask(0b11011));
    assert_eq!(out.current_a[2], 0.0);
    // The dropped axis lies on its stop; the others still hold the centre.
    assert!(
        (out.position_m[2] + STOP_M[2]).abs() < 5.0e-6,
        "{}",
        out.position_m[2]
    );
    for i in [0, 1, 3, 4] {
        assert!(
            out.position_m[i].abs() < 2.0e-6,
            "axis {i} at {}",
            out.position_m[i]
        );
    }
    // Still carrying gravity (the axial axis has none to carry).
    for i in [0, 1, 3] {
        assert!(out.current_a[i] > 0.3, "axis {i}: {} A", out.current_a[i]);
    }
    assert!(out.drive_enabled, "drive held during the 1.0 s delay");
    // 1.0 s after the drop: drive off, brake at I_p Ω / 10 s.
    // 10 000 commands in Dropped (1.0 s), the 10 001st after the drop is CoastDown.
    let k = run.until(State::CoastDown, 10_000);
    assert_eq!(2000 + k, 10_001);
    let out = run.c.last_command().clone();
    assert!(!out.drive_enabled && out.brake_engaged);
    assert!((out.brake_torque_n_m - 0.039 * 3000.0 / 10.0).abs() < 1e-12);
    run.rig.speed = 0.5;
    run.cycles(1);
    assert_eq!(run.c.state(), State::Landed);
    assert_eq!(run.c.last_command().current_a, [0.0; MAX_AXES]);
}

#[test]
fn too_fast_a_lift_off_saturates_and_says_so() {
    let mut cfg = fixture();
    cfg.scenario = None;
    // With the derivative acting on the setpoint too (c = 1) the ramp itself costs
    // K_d · rate: 27 A·s/m × 0.5 m/s = 13.5 A, far beyond the 3 A limit (at the
    // fixture's 1 mm/s it is 0.027 A).
    cfg.supervisor.lift_off_rate_m_s = 0.5;
    for amb in cfg.ambs.iter_mut() {
        amb.x.setpoint_weight_d = 1.0;
        amb.y.setpoint_weight_d = 1.0;
    }
    let mut run = Run::new(&cfg);
    run.c.command(Cmd::Arm).unwrap();
    run.c.command(Cmd::Levitate).unwrap();
    run.cycles(50);
    let axes: Vec<usize> = run
        .events
        .iter()
        .filter_map(|e| match e {
            Event::LiftOffSaturation { axis } => Some(*axis),
            _ => None,
        })
        .collect();
    assert!(axes.contains(&0) && axes.contains(&3), "{axes:?}");
    // Reported once per axis.
    let mut unique = axes.clone();
    unique.dedup();
    assert_eq!(unique.len(), axes.len());
}

#[test]
fn scenario_speed_trigger_and_sensor_fault_drop_all_axes() {
    let cfg = fixture(); // drop_at speed 3141.6 rad/s, all axes
    let mut run = Run::new(&cfg);
    run.c.command(Cmd::Arm).unwrap();
    run.c.command(Cmd::Levitate).unwrap();
    run.until(State::Levitated, 10_000);
    run.c
        .command(Cmd::Spin {
            speed_rad_s: 3141.6,
        })
        .unwrap();
    run.rig.speed = 3141.0;
    assert_eq!(run.cycles(5).state, State::Spinning);
    run.rig.speed = 3141.6;
    let out = run.cycles(1).clone();
    assert_eq!(out.state, State::Dropped);
    assert_eq!(out.enable_mask, AxisMask::NONE);
    assert_eq!(out.current_a, [0.0; MAX_AXES]);
    assert!(out.events.events.contains(&Event::DropTriggered {
        pattern: DropPattern::AllAxes,
        cause: DropCause::ScenarioSpeed
    }));

    // A sensor channel flagged bad while levitated.
    let mut cfg = fixture();
    cfg.scenario = None;
    let mut c = Controller::new(&cfg).unwrap();
    let mut rig = StandIn::resting();
    for _ in 0..5 {
        let s = rig.sample();
        c.step(&s);
    }
    c.command(Cmd::Arm).unwrap();
    c.command(Cmd::Levitate).unwrap();
    let mut s = rig.sample();
    s.radial_valid[1][0] = false;
    let out = c.step(&s);
    assert!(out.alarms.contains(AlarmFlags::SENSOR_FAULT));
    assert_eq!(out.state, State::Dropped);
    assert_eq!(out.enable_mask, AxisMask::NONE);

    // The watchdog: a frame counter that stops for 4 periods.
    let mut c = Controller::new(&cfg).unwrap();
    let s = SensorSample::new(7, 0.0);
    for _ in 0..4 {
        assert!(c.step(&s).alarms.is_empty());
    }
    let out = c.step(&s);
    assert!(
        out.alarms.contains(AlarmFlags::WATCHDOG),
        "{:?}",
        out.alarms
    );
    assert!(out
        .events
        .events
        .contains(&Event::SamplesMissed { count: 1 }));
}

/// A bus fault (the link's judgement: bus-off, error-passive too long) raises the bus
/// alarm once, drops the levitated rotor with the configured action, stays latched
/// after the bus has come back, and arming waits for the operator's reset.
#[test]
fn a_bus_fault_drops_and_levitation_waits_for_reset() {
    let mut cfg = fixture();
    cfg.scenario = None;
    let mut run = Run::new(&cfg);
    run.c.command(Cmd::Arm).unwrap();
    run.c.command(Cmd::Levitate).unwrap();
    run.until(State::Levitated, 10_000);
    let before = run.events.len();
    run.c.set_bus_fault(true);
    let out = run.cycles(1).clone();
    assert!(out.alarms.contains(AlarmFlags::BUS), "{:?}", out.alarms);
    assert_eq!(out.state, State::Dropped);
    assert_eq!(out.enable_mask, AxisMask::NONE);
    assert_eq!(format!("{}", AlarmFlags::BUS), "bus fault");
    // Raised once, however long the fault lasts.
    run.cycles(50);
    let raised = run.events[before..]
        .iter()
        .filter(|e| matches!(e, Event::AlarmRaised { alarm } if *alarm == AlarmFlags::BUS))
        .count();
    assert_eq!(raised, 1, "{:?}", &run.events[before..]);
    // The bus comes back (the kernel's restart-ms): still latched, no levitation.
    run.c.set_bus_fault(false);
    run.until(State::Landed, 200_000);
    assert!(run.c.last_command().alarms.contains(AlarmFlags::BUS));
    assert!(
        run.c.command(Cmd::Arm).is_err(),
        "armed with the bus alarm latched"
    );
    run.c.command(Cmd::Reset).unwrap();
    run.cycles(1);
    run.c.command(Cmd::Arm).unwrap();
    run.c.command(Cmd::Levitate).unwrap();
    run.until(State::Levitated, 10_000);
    // A fault still there at the reset is latched again at the next step.
    run.c.set_bus_fault(true);
    run.cycles(1);
    run.c.set_bus_fault(true);
    run.until(State::Landed, 200_000);
    run.c.command(Cmd::Reset).unwrap();
    run.cycles(1);
    assert!(run.c.last_command().alarms.contains(AlarmFlags::BUS));
    assert!(run.c.command(Cmd::Arm).is_err());
}

/// A live kp change is applied whole at the next cycle boundary: the step after the
/// request is the first with the new gain, and its output differs from an unchanged
/// twin's by exactly Δkp times the error (the PID's state is kept, so nothing else
/// moves); an invalid set is refused and changes nothing.
#[test]
fn a_live_kp_change_takes_effect_at_the_next_cycle_boundary() {
    let mut cfg = fixture();
    cfg.scenario = None;
    let mut run = Run::new(&cfg);
    run.c.command(Cmd::Arm).unwrap();
    run.c.command(Cmd::Levitate).unwrap();
    run.until(State::Levitated, 20_000);
    run.cycles(2000);
    let mut twin = run.c.clone();
    let g0 = run.c.gains(0).unwrap();
    let g1 = amb_controller::pid::PidGains {
        kp_a_per_m: 1.2 * g0.kp_a_per_m,
        ..g0
    };
    run.c.request_gains(0, g1).unwrap();
    // Not yet: the request waits for the boundary.
    assert_eq!(run.c.gains(0).unwrap().kp_a_per_m, g0.kp_a_per_m);
    let s = run.rig.sample();
    let changed = run.c.step(&s).current_a;
    let same = twin.step(&s).current_a;
    assert_eq!(run.c.gains(0).unwrap().kp_a_per_m, g1.kp_a_per_m);
    // The proportional path's change, b·r − y with the setpoint weight b, goes through
    // the filter sections' direct feedthrough (their b0) within this one step.
    let cmd = run.c.last_command();
    let e = g0.setpoint_weight_p * cmd.setpoint_m[0] - cmd.position_m[0];
    let b0: f64 = run
        .c
        .axis(0)
        .unwrap()
        .sections()
        .iter()
        .map(|s| s.coefficients().0[0])
        .product();
    let want = (g1.kp_a_per_m - g0.kp_a_per_m) * e * b0;
    assert!(
        (changed[0] - same[0] - want).abs() < 1e-9 + 1e-6 * want.abs(),
        "{} − {} vs {want}",
        changed[0],
        same[0]
    );
    for a in 1..4 {
        assert_eq!(changed[a], same[a], "axis {a} unchanged");
    }
    // Invalid gains are refused and change nothing.
    let bad = amb_controller::pid::PidGains {
        kp_a_per_m: -1.0,
        ..g0
    };
    assert!(run.c.request_gains(0, bad).is_err());
    assert!(run.c.request_gains(9, g0).is_err());
    run.cycles(1);
    assert_eq!(run.c.gains(0).unwrap().kp_a_per_m, g1.kp_a_per_m);
}

/// A live filter change (`filter 2 0 frequency_hz 900`: the notch of axis 2 moved from
/// 926 to 900 Hz) is applied whole at the next cycle boundary: the step after the
/// request is the first with the new section, whose coefficients are exactly the ones
/// `Biquad::notch` designs for 900 Hz. With the sections' states kept, the axis's
/// output over the following cycles is the PID's output through the new notch started
/// from the old notch's state, then the low-pass, then the limit (stepped here on
/// clones, to the bit); the unchanged twin's output differs.
#[test]
fn a_live_filter_change_takes_effect_at_the_next_cycle_boundary() {
    use amb_controller::filters::Biquad;
    use amb_controller::tuning::{AxisSet, Change};
    let mut cfg = fixture();
    cfg.scenario = None;
    let mut run = Run::new(&cfg);
    run.c.command(Cmd::Arm).unwrap();
    run.c.command(Cmd::Levitate).unwrap();
    run.until(State::Levitated, 20_000);
    run.cycles(2000);
    let change = Change::parse("filter 2 0 frequency_hz 900").unwrap();
    let new_cfg = change.apply(&cfg).unwrap();
    let set = AxisSet::of(&new_cfg, 2).unwrap();
    let notch = Biquad::notch(900.0, 150.0, 20.0, FS).unwrap();
    assert_eq!(set.sections[0].coefficients(), notch.coefficients());
    let mut twin = run.c.clone();
    run.c.request_axis_set(2, set).unwrap();
    // Not yet.
    let old = run.c.axis(2).unwrap().sections()[0].coefficients();
    assert_ne!(old, notch.coefficients());
    // The axis's pieces before the boundary, stepped by hand: the PID, the old notch's
    // state under the new coefficients, the low-pass.
    let ax = run.c.axis(2).unwrap();
    let mut pid = ax.pid().clone();
    let mut n0 = ax.sections()[0];
    n0.set_coefficients(&notch);
    let mut lp = ax.sections()[1];
    let limit = ax.max_current_a();
    let mut moved = false;
    for k in 0..20 {
        let s = run.rig.sample();
        let changed = run.c.step(&s).current_a;
        let same = twin.step(&s).current_a;
        if k == 0 {
            assert_eq!(
                run.c.axis(2).unwrap().sections()[0].coefficients(),
                notch.coefficients()
            );
        }
        let cmd = run.c.last_command();
        let x = pid.update(cmd.setpoint_m[2], cmd.position_m[2]);
        let want = lp.step(n0.step(x)).clamp(-limit, limit);
        assert_eq!(
            changed[2].to_bits(),
            want.to_bits(),
            "cycle {k}: {} vs {want}",
            changed[2]
        );
        moved |= changed[2] != same[2];
        for a in [0, 1, 3, 4] {
            assert_eq!(changed[a], same[a], "axis {a} unchanged");
        }
        // Both controllers see the same samples: the stand-in follows the changed one.
        run.rig.advance(&changed);
    }
    assert!(moved, "the twin's output must differ");
    // The gains are untouched by a filter change.
    assert_eq!(run.c.gains(2), twin.gains(2));
}

/// Changes of two axes requested before one step both take effect with it (one
/// buffer per axis); a second request for the same axis replaces the first.
#[test]
fn changes_of_two_axes_before_one_step_both_take_effect() {
    use amb_controller::tuning::{AxisSet, Change};
    let mut cfg = fixture();
    cfg.scenario = None;
    let mut run = Run::new(&cfg);
    let mut c1 = cfg.clone();
    for t in ["gain 1 kp 21000", "filter 3 0 frequency_hz 900"] {
        c1 = Change::parse(t).unwrap().apply(&c1).unwrap();
    }
    let c2 = Change::parse("gain 1 kp 22000")
        .unwrap()
        .apply(&c1)
        .unwrap();
    run.c
        .request_axis_set(1, AxisSet::of(&c1, 1).unwrap())
        .unwrap();
    run.c
        .request_axis_set(3, AxisSet::of(&c1, 3).unwrap())
        .unwrap();
    run.c
        .request_axis_set(1, AxisSet::of(&c2, 1).unwrap())
        .unwrap();
    run.cycles(1);
    assert_eq!(run.c.gains(1).unwrap().kp_a_per_m, 22_000.0);
    let notch = AxisSet::of(&c1, 3).unwrap().sections[0];
    assert_eq!(
        run.c.axis(3).unwrap().sections()[0].coefficients(),
        notch.coefficients()
    );
}

/// Changes that do not fit the configuration name what is wrong: an axis that is not
/// there, a section out of range, a parameter the section type does not have, a
/// value the design refuses (above Nyquist, a negative gain).
#[test]
fn a_change_that_does_not_fit_the_configuration_is_refused_by_name() {
    use amb_controller::tuning::{Change, ChangeError};
    let mut cfg = fixture();
    cfg.axial = None;
    let e = |t: &str| Change::parse(t).unwrap().apply(&cfg).unwrap_err();
    assert_eq!(e("gain 4 kp 1e4"), ChangeError::NoAxis(4));
    assert_eq!(
        e("filter 2 2 frequency_hz 900"),
        ChangeError::SectionOutOfRange {
            axis: 2,
            section: 2,
            sections: 2
        }
    );
    let not = e("filter 2 0 damping 0.5");
    assert!(
        matches!(
            not,
            ChangeError::NotOfSection {
                kind: "notch",
                param: "damping",
                ..
            }
        ),
        "{not}"
    );
    assert!(
        not.to_string().contains("frequency_hz, width_hz, depth_db"),
        "{not}"
    );
    assert!(matches!(
        e("filter 1 1 frequency_hz 6000"),
        ChangeError::Filter {
            axis: 1,
            section: 1,
            ..
        }
    ));
    assert!(e("filter 1 1 frequency_hz 6000")
        .to_string()
        .contains("Nyquist"));
    assert!(matches!(
        e("gain 0 kp -5"),
        ChangeError::Pid { axis: 0, .. }
    ));
    // A good one changes that one value and nothing else.
    let c = Change::parse("gain 3 kd 30").unwrap().apply(&cfg).unwrap();
    let mut want = cfg.clone();
    want.ambs[1].y.kd_a_s_per_m = 30.0;
    assert_eq!(c, want);
}
