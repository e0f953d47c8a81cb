//! Supervisor: every command in every state (table), the drop patterns' masks, the
//! drive-enable delay, braking, scenario triggers and alarms.

use amb_controller::layout::{AxisLayout, AxisMask, BearingAxis, MAX_AXES};
use amb_controller::supervisor::{
    AlarmAction, AlarmFlags, CoastDownPlan, DropAt, DropCause, DropPattern, Event, EventLog,
    OperatorCommand as Cmd, RefusalReason as R, ScenarioConfig, State, Supervisor,
    SupervisorConfig, SupervisorInput, SupervisorOutput,
};

const FS: f64 = 10_000.0;
const LAYOUT: AxisLayout = AxisLayout {
    radial_ambs: 2,
    axial: true,
};
/// Resting position per axis (m): on the backup bearing, 45° axes.
const REST: [f64; MAX_AXES] = [-6.4e-5, -6.4e-5, -6.4e-5, -6.4e-5, -2.0e-4];

fn config() -> SupervisorConfig {
    SupervisorConfig {
        lift_off_rate_m_s: 1.0e-3,
        lift_off_timeout_s: 0.05,
        max_lift_off_speed_rad_s: 10.0,
        max_speed_rad_s: 3141.6,
        landed_speed_rad_s: 1.0,
        drive_enable_delay_s: 0.01,
        position_alarm_limit_m: 0.06e-3,
        axial_position_alarm_limit_m: Some(0.2e-3),
        alarm_action: AlarmAction::DropAll,
        coast_down: CoastDownPlan::Coast,
        brake_torque_max_n_m: 20.0,
        polar_inertia_kg_m2: Some(0.039),
    }
}

/// A supervisor with the rotor following its setpoint exactly (no alarms).
struct Rig {
    sup: Supervisor,
    speed: f64,
    cycles: u64,
    time: f64,
    alarms: AlarmFlags,
    /// Position offset from the setpoint (to provoke the position alarm).
    offset: [f64; MAX_AXES],
    last: SupervisorOutput,
    log: EventLog,
}

impl Rig {
    fn new(cfg: SupervisorConfig, scenario: Option<ScenarioConfig>) -> Rig {
        let mut rig = Rig {
            sup: Supervisor::new(cfg, scenario, LAYOUT, FS).unwrap(),
            speed: 0.0,
            cycles: 0,
            time: 0.0,
            alarms: AlarmFlags::NONE,
            offset: [0.0; MAX_AXES],
            last: SupervisorOutput::default(),
            log: EventLog::default(),
        };
        rig.step();
        rig
    }

    fn step(&mut self) -> SupervisorOutput {
        let mut position_m =
            if self.last.state == State::Levitating || self.last.enable_mask != AxisMask::NONE {
                self.last.setpoint_m
            } else {
                REST
            };
        for (p, o) in position_m.iter_mut().zip(self.offset) {
            *p += o;
        }
        self.log.clear();
        self.last = self.sup.update(
            &SupervisorInput {
                time_s: self.time,
                speed_rad_s: self.speed,
                position_m,
                alarms: self.alarms,
            },
            &mut self.log,
        );
        self.cycles += 1;
        self.time = self.cycles as f64 / FS;
        self.last
    }

    fn steps(&mut self, n: usize) -> SupervisorOutput {
        for _ in 0..n {
            self.step();
        }
        self.last
    }

    fn until(&mut self, state: State, max: usize) -> usize {
        for k in 1..=max {
            if self.step().state == state {
                return k;
            }
        }
        panic!(
            "{state:?} not reached in {max} cycles (in {:?})",
            self.last.state
        );
    }

    fn ok(&mut self, c: Cmd) {
        self.sup.command(c).unwrap_or_else(|r| panic!("{r}"));
    }
}

/// The states a command can meet; `Armed` is Landed with the permission given.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Start {
    Landed,
    Armed,
    Levitating,
    Levitated,
    Spinning,
    Dropped,
    CoastDown,
    EStop,
}

fn reach(from: Start) -> Rig {
    let mut r = Rig::new(config(), None);
    if from == Start::Landed {
        return r;
    }
    if from == Start::EStop {
        r.ok(Cmd::EStop);
        r.step();
        return r;
    }
    r.ok(Cmd::Arm);
    if from == Start::Armed {
        return r;
    }
    r.ok(Cmd::Levitate);
    r.step();
    if from == Start::Levitating {
        return r;
    }
    r.until(State::Levitated, 10_000);
    if from == Start::Levitated {
        return r;
    }
    r.ok(Cmd::Spin { speed_rad_s: 500.0 });
    r.speed = 500.0;
    r.step();
    if from == Start::Spinning {
        return r;
    }
    r.ok(Cmd::Drop {
        pattern: DropPattern::AllAxes,
    });
    r.step();
    if from == Start::Dropped {
        return r;
    }
    r.until(State::CoastDown, 200);
    r
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Want {
    /// Accepted; state (and armed flag) right after the command.
    Ok(State, bool),
    No(R),
}

#[test]
fn every_command_in_every_state() {
    use Start as F;
    use State as S;
    use Want::{No, Ok};
    let spin = Cmd::Spin {
        speed_rad_s: 1000.0,
    };
    let drop = Cmd::Drop {
        pattern: DropPattern::AllAxes,
    };
    let brake = Cmd::Brake {
        seconds_to_rest: Some(5.0),
    };
    #[rustfmt::skip]
    let table: &[(F, Cmd, Want)] = &[
        (F::Landed, Cmd::Arm, Ok(S::Landed, true)),
        (F::Armed, Cmd::Arm, No(R::AlreadyArmed)),
        (F::Levitating, Cmd::Arm, No(R::NotLanded)),
        (F::Levitated, Cmd::Arm, No(R::NotLanded)),
        (F::Spinning, Cmd::Arm, No(R::NotLanded)),
        (F::Dropped, Cmd::Arm, No(R::NotLanded)),
        (F::CoastDown, Cmd::Arm, No(R::NotLanded)),
        (F::EStop, Cmd::Arm, No(R::EStopActive)),

        (F::Landed, Cmd::Levitate, No(R::NotArmed)),
        (F::Armed, Cmd::Levitate, Ok(S::Levitating, true)),
        (F::Levitating, Cmd::Levitate, No(R::AlreadyLevitated)),
        (F::Levitated, Cmd::Levitate, No(R::AlreadyLevitated)),
        (F::Spinning, Cmd::Levitate, No(R::AlreadyLevitated)),
        (F::Dropped, Cmd::Levitate, No(R::AlreadyDropped)),
        (F::CoastDown, Cmd::Levitate, No(R::AlreadyDropped)),
        (F::EStop, Cmd::Levitate, No(R::EStopActive)),

        (F::Landed, spin, No(R::NotLevitated)),
        (F::Armed, spin, No(R::NotLevitated)),
        (F::Levitating, spin, No(R::LiftOffInProgress)),
        (F::Levitated, spin, Ok(S::Spinning, true)),
        (F::Spinning, spin, Ok(S::Spinning, true)),
        (F::Dropped, spin, No(R::AlreadyDropped)),
        (F::CoastDown, spin, No(R::AlreadyDropped)),
        (F::EStop, spin, No(R::EStopActive)),

        (F::Landed, drop, No(R::NotLevitated)),
        (F::Armed, drop, No(R::NotLevitated)),
        (F::Levitating, drop, No(R::LiftOffInProgress)),
        (F::Levitated, drop, Ok(S::Dropped, true)),
        (F::Spinning, drop, Ok(S::Dropped, true)),
        (F::Dropped, drop, No(R::AlreadyDropped)),
        (F::CoastDown, drop, No(R::AlreadyDropped)),
        (F::EStop, drop, No(R::EStopActive)),

        (F::Landed, brake, No(R::NotLevitated)),
        (F::Armed, brake, No(R::NotLevitated)),
        (F::Levitating, brake, Ok(S::Levitating, true)),
        (F::Levitated, brake, Ok(S::Levitated, true)),
        (F::Spinning, brake, Ok(S::Spinning, true)),
        (F::Dropped, brake, Ok(S::Dropped, true)),
        (F::CoastDown, brake, Ok(S::CoastDown, true)),
        (F::EStop, brake, No(R::EStopActive)),

        (F::Landed, Cmd::Coast, No(R::NotLevitated)),
        (F::Armed, Cmd::Coast, No(R::NotLevitated)),
        (F::Levitating, Cmd::Coast, Ok(S::Levitating, true)),
        (F::Levitated, Cmd::Coast, Ok(S::Levitated, true)),
        (F::Spinning, Cmd::Coast, Ok(S::Spinning, true)),
        (F::Dropped, Cmd::Coast, Ok(S::Dropped, true)),
        (F::CoastDown, Cmd::Coast, Ok(S::CoastDown, true)),
        (F::EStop, Cmd::Coast, No(R::EStopActive)),

        (F::Landed, Cmd::EStop, Ok(S::EStop, false)),
        (F::Armed, Cmd::EStop, Ok(S::EStop, false)),
        (F::Levitating, Cmd::EStop, Ok(S::EStop, false)),
        (F::Levitated, Cmd::EStop, Ok(S::EStop, false)),
        (F::Spinning, Cmd::EStop, Ok(S::EStop, false)),
        (F::Dropped, Cmd::EStop, Ok(S::EStop, false)),
        (F::CoastDown, Cmd::EStop, Ok(S::EStop, false)),
        (F::EStop, Cmd::EStop, Ok(S::EStop, false)),

        (F::Landed, Cmd::Reset, Ok(S::Landed, false)),
        (F::Armed, Cmd::Reset, Ok(S::Landed, false)),
        (F::Levitating, Cmd::Reset, No(R::NotStopped)),
        (F::Levitated, Cmd::Reset, No(R::NotStopped)),
        (F::Spinning, Cmd::Reset, No(R::NotStopped)),
        (F::Dropped, Cmd::Reset, No(R::NotStopped)),
        (F::CoastDown, Cmd::Reset, No(R::NotStopped)),
        (F::EStop, Cmd::Reset, Ok(S::Landed, false)),
    ];
    assert_eq!(table.len(), 64);
    for &(from, command, want) in table {
        let mut rig = reach(from);
        let before = rig.sup.state();
        let got = match rig.sup.command(command) {
            Result::Ok(()) => Ok(rig.sup.state(), rig.sup.armed()),
            Err(refusal) => {
                assert_eq!(refusal.state, before);
                assert_eq!(refusal.command, command);
                // Refused: nothing changed.
                assert_eq!(rig.sup.state(), before, "{from:?} {command:?}");
                No(refusal.reason)
            }
        };
        assert_eq!(got, want, "{from:?} + {command:?}");
    }
}

#[test]
fn refusals_with_arguments_carry_the_numbers() {
    // Levitate while the rotor still turns.
    let mut r = reach(Start::Armed);
    r.speed = 50.0;
    r.step();
    let e = r.sup.command(Cmd::Levitate).unwrap_err();
    assert_eq!(
        e.reason,
        R::SpeedTooHighForLiftOff {
            speed_rad_s: 50.0,
            max_rad_s: 10.0
        }
    );
    assert_eq!(
        e.to_string(),
        "Levitate refused in Landed: speed 50 rad/s too high to lift off (at most 10 rad/s)"
    );
    // Speed setpoints beyond the limit or not finite.
    let mut r = reach(Start::Levitated);
    for bad in [4000.0, -4000.0, f64::NAN] {
        let e = r.sup.command(Cmd::Spin { speed_rad_s: bad }).unwrap_err();
        assert!(matches!(e.reason, R::SpeedOutOfRange { .. }), "{bad}");
    }
    // A pattern naming a missing AMB.
    let e = r
        .sup
        .command(Cmd::Drop {
            pattern: DropPattern::OneAmb { amb: 2 },
        })
        .unwrap_err();
    assert_eq!(e.reason, R::NoSuchAmb { amb: 2, count: 2 });
    assert!(matches!(
        r.sup
            .command(Cmd::Brake {
                seconds_to_rest: Some(-1.0)
            })
            .unwrap_err()
            .reason,
        R::InvalidArgument { .. }
    ));
    // A time to rest without the polar inertia.
    let mut cfg = config();
    cfg.polar_inertia_kg_m2 = None;
    let mut r = Rig::new(cfg, None);
    r.ok(Cmd::Arm);
    r.ok(Cmd::Levitate);
    assert_eq!(
        r.sup
            .command(Cmd::Brake {
                seconds_to_rest: Some(5.0)
            })
            .unwrap_err()
            .reason,
        R::NoPolarInertia
    );
    // Reset from e-stop while the rotor still turns.
    let mut r = reach(Start::Spinning);
    r.ok(Cmd::EStop);
    r.step();
    assert_eq!(
        r.sup.command(Cmd::Reset).unwrap_err().reason,
        R::StillTurning {
            speed_rad_s: 500.0,
            threshold_rad_s: 1.0
        }
    );
    // Levitate before any sample.
    let mut sup = Supervisor::new(config(), None, LAYOUT, FS).unwrap();
    sup.command(Cmd::Arm).unwrap();
    assert_eq!(
        sup.command(Cmd::Levitate).unwrap_err().reason,
        R::NoSensorData
    );
    // Arm with an alarm latched, Reset while landed clears it.
    let mut r = reach(Start::Landed);
    r.alarms = AlarmFlags::WATCHDOG;
    r.step();
    r.alarms = AlarmFlags::NONE;
    assert_eq!(
        r.sup.command(Cmd::Arm).unwrap_err().reason,
        R::AlarmLatched {
            alarms: AlarmFlags::WATCHDOG
        }
    );
    r.ok(Cmd::Reset);
    r.ok(Cmd::Arm);
}

#[test]
fn each_drop_pattern_disables_exactly_its_axes() {
    use BearingAxis::{X, Y};
    let table: &[(DropPattern, u8)] = &[
        (DropPattern::AllAxes, 0b11111),
        (DropPattern::OneAxisBothAmbs { axis: X }, 0b00101),
        (DropPattern::OneAxisBothAmbs { axis: Y }, 0b01010),
        (DropPattern::OneAmb { amb: 0 }, 0b00011),
        (DropPattern::OneAmb { amb: 1 }, 0b01100),
        (DropPattern::OneAxisOneAmb { amb: 0, axis: X }, 0b00001),
        (DropPattern::OneAxisOneAmb { amb: 0, axis: Y }, 0b00010),
        (DropPattern::OneAxisOneAmb { amb: 1, axis: X }, 0b00100),
        (DropPattern::OneAxisOneAmb { amb: 1, axis: Y }, 0b01000),
    ];
    for &(pattern, disabled) in table {
        assert_eq!(
            pattern.disabled_axes(LAYOUT),
            Ok(AxisMask(disabled)),
            "{pattern:?}"
        );
        let mut r = reach(Start::Spinning);
        assert_eq!(r.last.enable_mask, AxisMask(0b11111));
        r.ok(Cmd::Drop { pattern });
        let out = r.step();
        assert_eq!(
            out.enable_mask,
            AxisMask(0b11111 & !disabled),
            "{pattern:?}"
        );
        // The mask holds through the coast-down, until landed.
        let out = r.until(State::CoastDown, 200);
        assert!(out > 0);
        assert_eq!(r.last.enable_mask, AxisMask(0b11111 & !disabled));
        r.speed = 0.5;
        assert_eq!(r.step().state, State::Landed);
        assert_eq!(r.last.enable_mask, AxisMask::NONE);
    }
    // On a rig with one radial AMB and no axial one, "both AMBs" is the one there is.
    let one = AxisLayout {
        radial_ambs: 1,
        axial: false,
    };
    assert_eq!(DropPattern::AllAxes.disabled_axes(one), Ok(AxisMask(0b11)));
    assert_eq!(
        DropPattern::OneAxisBothAmbs { axis: Y }.disabled_axes(one),
        Ok(AxisMask(0b10))
    );
    assert!(DropPattern::OneAmb { amb: 1 }.disabled_axes(one).is_err());
}

#[test]
fn lift_off_ramps_from_rest_to_centre_at_the_configured_rate() {
    let mut r = reach(Start::Armed);
    r.ok(Cmd::Levitate);
    let first = r.step();
    assert_eq!(first.state, State::Levitating);
    assert_eq!(first.enable_mask, AxisMask(0b11111));
    // The ramp starts where the rotor rests (one step of 0.1 µm in already).
    assert!((first.setpoint_m[0] - (REST[0] + 1.0e-7)).abs() < 1e-15);
    let cycles = 1 + r.until(State::Levitated, 10_000);
    // The axial axis has the longest way: 0.2 mm at 1 mm/s = 200 ms = 2000 cycles.
    assert!((2000..=2001).contains(&cycles), "{cycles} cycles");
    assert_eq!(r.last.setpoint_m, [0.0; MAX_AXES]);
    assert!(r.log.events.contains(&Event::StateChanged {
        from: State::Levitating,
        to: State::Levitated
    }));
}

#[test]
fn drop_holds_the_drive_for_the_delay_then_brakes_to_rest_in_the_asked_time() {
    let mut cfg = config();
    cfg.drive_enable_delay_s = 1.0; // 003_…
    let mut r = Rig::new(cfg, None);
    r.ok(Cmd::Arm);
    r.ok(Cmd::Levitate);
    r.until(State::Levitated, 10_000);
    r.ok(Cmd::Spin {
        speed_rad_s: 3141.6,
    });
    r.speed = 3141.6;
    r.step();
    r.ok(Cmd::Brake {
        seconds_to_rest: Some(10.0),
    });
    r.ok(Cmd::Drop {
        pattern: DropPattern::AllAxes,
    });
    let mut driven = 0;
    loop {
        let out = r.step();
        if out.state != State::Dropped {
            break;
        }
        assert!(out.drive_enabled && out.speed_setpoint_rad_s == 3141.6);
        assert!(!out.brake_engaged);
        driven += 1;
    }
    // Exactly 1.0 s at 10 kHz between amplifiers off and drive off / brake on.
    assert_eq!(driven, 10_000);
    let out = r.last;
    assert_eq!(out.state, State::CoastDown);
    assert!(!out.drive_enabled && out.brake_engaged);
    // 002_…/003_…: constant torque I_p Ω / t = 0.039 × 3141.6 / 10 = 12.252 N·m.
    assert!((out.brake_torque_n_m - 0.039 * 3141.6 / 10.0).abs() < 1e-12);
    assert!(r.log.events.contains(&Event::DriveDisabled));
    // Switching to a free coast releases the brake at once.
    r.ok(Cmd::Coast);
    assert!(!r.step().brake_engaged);
    // A 1 s brake would need 122.5 N·m: limited to the brake's 20 N·m.
    r.ok(Cmd::Brake {
        seconds_to_rest: Some(1.0),
    });
    let out = r.step();
    assert_eq!(out.brake_torque_n_m, 20.0);
    assert!(r.log.events.contains(&Event::BrakeApplied {
        torque_n_m: 20.0,
        limited: true
    }));
    // Landed below the threshold: everything off, permission gone.
    r.speed = 0.99;
    let out = r.step();
    assert_eq!(out.state, State::Landed);
    assert!(!out.armed && !out.brake_engaged && out.enable_mask == AxisMask::NONE);
}

#[test]
fn scenario_drops_at_its_time_or_speed() {
    let pattern = DropPattern::OneAxisOneAmb {
        amb: 1,
        axis: BearingAxis::Y,
    };
    // Speed: fires on the first cycle at or above 2000 rad/s.
    let mut r = Rig::new(
        config(),
        Some(ScenarioConfig {
            drop_at: DropAt::SpeedRadS(2000.0),
            pattern,
        }),
    );
    r.ok(Cmd::Arm);
    r.ok(Cmd::Levitate);
    r.until(State::Levitated, 10_000);
    r.ok(Cmd::Spin {
        speed_rad_s: 3000.0,
    });
    for w in [1000.0, 1999.9] {
        r.speed = w;
        assert_eq!(r.step().state, State::Spinning);
    }
    r.speed = 2000.0;
    let out = r.step();
    assert_eq!(out.state, State::Dropped);
    assert_eq!(out.enable_mask, AxisMask(0b10111));
    assert!(r.log.events.contains(&Event::DropTriggered {
        pattern,
        cause: DropCause::ScenarioSpeed
    }));
    // Time: fires at t ≥ 0.5 s, and only while levitated.
    let mut r = Rig::new(
        config(),
        Some(ScenarioConfig {
            drop_at: DropAt::TimeS(0.5),
            pattern: DropPattern::AllAxes,
        }),
    );
    r.ok(Cmd::Arm);
    r.ok(Cmd::Levitate);
    r.until(State::Levitated, 10_000);
    let k = r.until(State::Dropped, 10_000);
    let t_drop = (r.cycles - 1) as f64 / FS; // time of the cycle that dropped
    assert!(
        (t_drop - 0.5).abs() < 1e-12,
        "dropped at {t_drop} s after {k} cycles"
    );
}

#[test]
fn alarms_take_the_safe_action() {
    // Position error beyond 0.06 mm at one AMB while levitated: drop all.
    let mut r = reach(Start::Levitated);
    r.offset = [0.0, 0.0, 0.05e-3, 0.05e-3, 0.0]; // |e| = 0.0707 mm at AMB 1
    let out = r.step();
    assert_eq!(out.state, State::Dropped);
    assert_eq!(out.enable_mask, AxisMask::NONE);
    assert!(out.alarms.contains(AlarmFlags::POSITION));
    assert!(r.log.events.contains(&Event::AlarmRaised {
        alarm: AlarmFlags::POSITION
    }));
    assert!(r.log.events.contains(&Event::DropTriggered {
        pattern: DropPattern::AllAxes,
        cause: DropCause::Alarm(AlarmFlags::POSITION)
    }));
    // A rotor that stays on its bearing: no alarm during the ramp, the position alarm
    // 0.05 s (500 cycles) after it.
    let mut r = reach(Start::Armed);
    r.ok(Cmd::Levitate);
    r.offset = [-1.0e-4, -1.0e-4, 0.0, 0.0, 0.0];
    let ramp = r.until(State::Dropped, 10_000);
    assert_eq!(ramp, 2000 + 500, "alarm after {ramp} cycles");
    assert!(r.last.alarms.contains(AlarmFlags::POSITION));
    // 0.04 mm on each axis (0.0566 mm radial) is inside the limit.
    let mut r = reach(Start::Levitated);
    r.offset = [0.04e-3, 0.04e-3, 0.0, 0.0, 0.19e-3];
    assert_eq!(r.steps(10).state, State::Levitated);
    // Configured to e-stop instead.
    let mut cfg = config();
    cfg.alarm_action = AlarmAction::EStop;
    let mut r = Rig::new(cfg, None);
    r.ok(Cmd::Arm);
    r.ok(Cmd::Levitate);
    r.step();
    r.alarms = AlarmFlags::SENSOR_FAULT;
    let out = r.step();
    assert_eq!(out.state, State::EStop);
    assert!(out.brake_engaged && out.brake_torque_n_m == 20.0 && out.enable_mask == AxisMask::NONE);
    // A sensor fault during a one-axis drop drops the remaining axes too.
    let mut r = reach(Start::Spinning);
    r.ok(Cmd::Drop {
        pattern: DropPattern::OneAxisBothAmbs {
            axis: BearingAxis::X,
        },
    });
    assert_eq!(r.step().enable_mask, AxisMask(0b11010));
    r.alarms = AlarmFlags::WATCHDOG;
    assert_eq!(r.step().enable_mask, AxisMask::NONE);
    // Alarms stay latched after landing until Reset.
    r.alarms = AlarmFlags::NONE;
    r.until(State::CoastDown, 200);
    r.speed = 0.0;
    r.step();
    assert_eq!(r.last.state, State::Landed);
    assert!(r.last.alarms.contains(AlarmFlags::WATCHDOG));
    r.ok(Cmd::Reset);
    assert_eq!(r.step().alarms, AlarmFlags::NONE);
}

#[test]
fn bad_supervisor_parameters_are_named() {
    type Mutation = fn(&mut SupervisorConfig);
    let cases: &[(Mutation, &str)] = &[
        (
            |c| c.lift_off_rate_m_s = 0.0,
            "supervisor.lift_off_rate_m_s",
        ),
        (
            |c| c.landed_speed_rad_s = f64::NAN,
            "supervisor.landed_speed_rad_s",
        ),
        (
            |c| c.drive_enable_delay_s = -1.0,
            "supervisor.drive_enable_delay_s",
        ),
        (
            |c| c.position_alarm_limit_m = -1e-3,
            "supervisor.position_alarm_limit_m",
        ),
        (
            |c| c.polar_inertia_kg_m2 = Some(0.0),
            "supervisor.polar_inertia_kg_m2",
        ),
        (
            |c| {
                c.polar_inertia_kg_m2 = None;
                c.coast_down = CoastDownPlan::Brake {
                    seconds_to_rest: Some(10.0),
                };
            },
            "supervisor.polar_inertia_kg_m2",
        ),
    ];
    for (mutate, key) in cases {
        let mut cfg = config();
        mutate(&mut cfg);
        let e = Supervisor::new(cfg, None, LAYOUT, FS).unwrap_err();
        assert_eq!(e.key, *key);
    }
    let e = Supervisor::new(
        config(),
        Some(ScenarioConfig {
            drop_at: DropAt::SpeedRadS(5000.0),
            pattern: DropPattern::AllAxes,
        }),
        LAYOUT,
        FS,
    )
    .unwrap_err();
    assert_eq!(e.key, "scenario.drop_at.speed_rad_s");
}
