//! Between the controller's types and the wire messages: what a sample, a command, an
//! operator command and a refusal look like on the bus. Numbering of states, commands,
//! patterns and refusal reasons is part of the protocol (docs/can-protocol.md).

use crate::bus_health::ChannelsHealth;
use crate::message::{
    BusChannelMsg, BusHealthMsg, CommandMsg, OperatorAckMsg, OperatorCmdMsg, SensorMsg, StatusMsg,
    AXES, PLANES,
};
use amb_controller::layout::{MAX_AXES, MAX_SENSOR_PLANES};
use amb_controller::supervisor::RefusalReason;
use amb_controller::{
    BearingAxis, Command, DropPattern, OperatorCommand, Refusal, SensorSample, State,
};

const _: () = assert!(MAX_AXES == AXES && MAX_SENSOR_PLANES == PLANES);

pub fn state_code(s: State) -> u8 {
    match s {
        State::Landed => 0,
        State::Levitating => 1,
        State::Levitated => 2,
        State::Spinning => 3,
        State::Dropped => 4,
        State::CoastDown => 5,
        State::EStop => 6,
    }
}

/// The name of a state code as logs, records, the console and the DBC write it
/// (`coast-down`, `e-stop`…): [`crate::layout::STATE_VALUES`].
pub fn state_name(c: u8) -> &'static str {
    crate::layout::value_name(crate::layout::STATE_VALUES, c).unwrap_or("unknown")
}

/// The display name of a state.
pub fn state_display(s: State) -> &'static str {
    state_name(state_code(s))
}

pub fn state_from_code(c: u8) -> Option<State> {
    Some(match c {
        0 => State::Landed,
        1 => State::Levitating,
        2 => State::Levitated,
        3 => State::Spinning,
        4 => State::Dropped,
        5 => State::CoastDown,
        6 => State::EStop,
        _ => return None,
    })
}

/// The sample the controller sees from a wire message; `time_s` from the caller's
/// clock (cycle / loop rate in lockstep).
pub fn sample_from_msg(m: &SensorMsg, time_s: f64, s: &mut SensorSample) {
    *s = SensorSample::new(m.cycle, time_s);
    for j in 0..PLANES {
        s.radial_m[j] = m.radial_m[j];
        s.radial_valid[j] = m.radial_valid[j];
    }
    s.axial_m = m.axial_m;
    s.axial_valid = m.axial_valid;
    s.speed_rad_s = m.speed_rad_s;
    s.speed_valid = m.speed_valid;
}

/// The wire command of a controller command.
pub fn command_msg(c: &Command) -> CommandMsg {
    CommandMsg {
        cycle: c.cycle,
        current_a: c.current_a,
        enable_mask: c.enable_mask.0,
        drive_enabled: c.drive_enabled,
        brake_engaged: c.brake_engaged,
        brake_torque_n_m: c.brake_torque_n_m,
        speed_setpoint_rad_s: c.speed_setpoint_rad_s,
        run_end: false,
    }
}

/// The heartbeat of a controller command.
pub fn status_msg(c: &Command, speed_rad_s: f64, drop_counter: u8) -> StatusMsg {
    StatusMsg {
        state: state_code(c.state),
        armed: c.armed,
        drive_enabled: c.drive_enabled,
        brake_engaged: c.brake_engaged,
        speed_rad_s,
        cycle: c.cycle,
        alarms: c.alarms.0,
        enable_mask: c.enable_mask.0,
        position_m: c.position_m,
        saturated: c.saturated.0,
        drop_counter,
        recorder_fault: false,
    }
}

/// The wire form of the bus health the link reports, `fault` the controller's judgement
/// of it (the bus alarm's condition). Counts saturate to their signal's width (a
/// counter's saturation is not a value error, so it is not counted as one).
pub fn bus_health_msg(h: &ChannelsHealth, fault: bool) -> BusHealthMsg {
    let mut m = BusHealthMsg {
        present: true,
        fault,
        channels: h.channels().len() as u8,
        ..BusHealthMsg::default()
    };
    let u16_of = |v: u64| v.min(u64::from(u16::MAX)) as u16;
    for (c, b) in m.channel.iter_mut().zip(h.channels()) {
        *c = BusChannelMsg {
            state: b.state.code(),
            tx_errors: b.tx_errors,
            rx_errors: b.rx_errors,
            bus_offs: b.bus_off_count.min(u32::from(u8::MAX)) as u8,
            error_frames: u16_of(b.error_frames),
            tx_queue_full: u16_of(b.tx_queue_full),
            rx_overruns: u16_of(b.rx_overruns),
        };
    }
    m
}

/// The name of a bus state code (`error-active`, `warning`, `error-passive`,
/// `bus-off`): [`crate::layout::BUS_STATE_VALUES`].
pub fn bus_state_name(c: u8) -> &'static str {
    crate::layout::value_name(crate::layout::BUS_STATE_VALUES, c).unwrap_or("unknown")
}

/// The bus health as the console's header and `amb operator`'s `status` write it:
/// `vcan0 error-active TX 0 RX 0 | vcan1 bus-off TX 255 RX 0 | error frames 3
/// overruns 0 txq-full 0 bus-offs 1`, with `| FAULT` while the bus alarm's condition
/// holds. Channel k is named by the k-th interface of `bus` (`vcan0+vcan1`), else
/// `ch<k>`.
pub fn bus_health_text(m: &BusHealthMsg, bus: &str) -> String {
    use std::fmt::Write;
    let mut names = bus.split('+');
    let mut o = String::new();
    let n = (m.channels as usize).min(m.channel.len());
    let (mut frames, mut over, mut txq, mut offs) = (0u64, 0u64, 0u64, 0u64);
    for (k, c) in m.channel[..n].iter().enumerate() {
        let name = names.next().filter(|_| bus.contains('+') || n == 1);
        let _ = match name {
            Some(i) => write!(o, "{i} "),
            None => write!(o, "ch{k} "),
        };
        let _ = write!(
            o,
            "{} TX {} RX {} | ",
            bus_state_name(c.state),
            c.tx_errors,
            c.rx_errors
        );
        frames += u64::from(c.error_frames);
        over += u64::from(c.rx_overruns);
        txq += u64::from(c.tx_queue_full);
        offs += u64::from(c.bus_offs);
    }
    let _ = write!(
        o,
        "error frames {frames} overruns {over} txq-full {txq} bus-offs {offs}"
    );
    if m.fault {
        o.push_str(" | FAULT");
    }
    o
}

/// Whether the bus health is worth the operator's eye: a channel not error-active,
/// or the fault.
pub fn bus_health_alarming(m: &BusHealthMsg) -> bool {
    let n = (m.channels as usize).min(m.channel.len());
    m.fault || m.channel[..n].iter().any(|c| c.state != 0)
}

pub const OP_ARM: u8 = 1;
pub const OP_LEVITATE: u8 = 2;
pub const OP_SPIN: u8 = 3;
pub const OP_DROP: u8 = 4;
pub const OP_BRAKE: u8 = 5;
pub const OP_COAST: u8 = 6;
pub const OP_ESTOP: u8 = 7;
pub const OP_RESET: u8 = 8;
/// Ask for an immediate status frame (not a supervisor command).
pub const OP_STATUS: u8 = 9;

/// The wire form of an operator command (`source_node`, `sequence` filled by caller).
pub fn operator_msg(c: &OperatorCommand, source_node: u8, sequence: u8) -> OperatorCmdMsg {
    let mut m = OperatorCmdMsg {
        source_node,
        sequence,
        ..OperatorCmdMsg::default()
    };
    let axis_code = |a: BearingAxis| match a {
        BearingAxis::X => 0,
        BearingAxis::Y => 1,
    };
    match *c {
        OperatorCommand::Arm => m.command = OP_ARM,
        OperatorCommand::Levitate => m.command = OP_LEVITATE,
        OperatorCommand::Spin { speed_rad_s } => {
            m.command = OP_SPIN;
            m.value = Some(speed_rad_s);
        }
        OperatorCommand::Drop { pattern } => {
            m.command = OP_DROP;
            match pattern {
                DropPattern::AllAxes => m.pattern = 0,
                DropPattern::OneAxisBothAmbs { axis } => {
                    m.pattern = 1;
                    m.axis = axis_code(axis);
                }
                DropPattern::OneAmb { amb } => {
                    m.pattern = 2;
                    m.amb = amb.min(255) as u8;
                }
                DropPattern::OneAxisOneAmb { amb, axis } => {
                    m.pattern = 3;
                    m.amb = amb.min(255) as u8;
                    m.axis = axis_code(axis);
                }
            }
        }
        OperatorCommand::Brake { seconds_to_rest } => {
            m.command = OP_BRAKE;
            m.value = seconds_to_rest;
        }
        OperatorCommand::Coast => m.command = OP_COAST,
        OperatorCommand::EStop => m.command = OP_ESTOP,
        OperatorCommand::Reset => m.command = OP_RESET,
    }
    m
}

/// What a received operator frame asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OperatorRequest {
    Command(OperatorCommand),
    Status,
}

/// Decode an operator command; `Err` names the malformed field.
pub fn operator_request(m: &OperatorCmdMsg) -> Result<OperatorRequest, &'static str> {
    let axis = match m.axis {
        0 => BearingAxis::X,
        1 => BearingAxis::Y,
        _ => return Err("axis code (0 x, 1 y)"),
    };
    Ok(OperatorRequest::Command(match m.command {
        OP_ARM => OperatorCommand::Arm,
        OP_LEVITATE => OperatorCommand::Levitate,
        OP_SPIN => OperatorCommand::Spin {
            speed_rad_s: m.value.ok_or("spin without a speed")?,
        },
        OP_DROP => OperatorCommand::Drop {
            pattern: match m.pattern {
                0 => DropPattern::AllAxes,
                1 => DropPattern::OneAxisBothAmbs { axis },
                2 => DropPattern::OneAmb {
                    amb: m.amb as usize,
                },
                3 => DropPattern::OneAxisOneAmb {
                    amb: m.amb as usize,
                    axis,
                },
                _ => return Err("drop pattern code (0–3)"),
            },
        },
        OP_BRAKE => OperatorCommand::Brake {
            seconds_to_rest: m.value,
        },
        OP_COAST => OperatorCommand::Coast,
        OP_ESTOP => OperatorCommand::EStop,
        OP_RESET => OperatorCommand::Reset,
        OP_STATUS => return Ok(OperatorRequest::Status),
        _ => return Err("command code (1–9)"),
    }))
}

pub const RESULT_ACCEPTED: u8 = 0;
pub const RESULT_REFUSED: u8 = 1;
pub const RESULT_NOT_OPERATOR: u8 = 2;

/// Results of a live tuning request (`TuneAnswer.result`; docs/can-protocol.md).
pub const TUNE_ACCEPTED: u8 = 0;
pub const TUNE_BAD_CHANGE: u8 = 1;
pub const TUNE_UNSTABLE: u8 = 2;
pub const TUNE_ZONE_D: u8 = 3;
pub const TUNE_CHECK_FAILED: u8 = 4;
pub const TUNE_NO_MODEL: u8 = 5;
pub const TUNE_BUSY: u8 = 6;
pub const TUNE_NOT_OPERATOR: u8 = 7;
pub const TUNE_MALFORMED: u8 = 8;

/// A live change as it travels.
pub fn tune_change_msg(c: &amb_controller::tuning::Change) -> crate::message::TuneChangeMsg {
    use amb_controller::tuning::{FilterParam, Gain, Target};
    let (kind, section, name) = match c.target {
        Target::Gain(g) => (0, 0, Gain::ALL.iter().position(|x| *x == g).unwrap_or(0)),
        Target::Filter { section, param } => (
            1,
            section.min(255),
            FilterParam::ALL
                .iter()
                .position(|x| *x == param)
                .unwrap_or(0),
        ),
    };
    crate::message::TuneChangeMsg {
        kind,
        axis: c.axis.min(255) as u8,
        section: section as u8,
        name: name as u8,
        value: c.value,
    }
}

/// The change a message carries; the error names what is malformed.
pub fn tune_change(
    m: &crate::message::TuneChangeMsg,
) -> Result<amb_controller::tuning::Change, &'static str> {
    use amb_controller::tuning::{Change, FilterParam, Gain, Target};
    let target = match m.kind {
        0 => Target::Gain(*Gain::ALL.get(m.name as usize).ok_or("unknown gain code")?),
        1 => Target::Filter {
            section: m.section as usize,
            param: *FilterParam::ALL
                .get(m.name as usize)
                .ok_or("unknown filter parameter code")?,
        },
        _ => return Err("unknown kind (0 gain, 1 filter)"),
    };
    if !m.value.is_finite() {
        return Err("value not finite");
    }
    Ok(Change {
        axis: m.axis as usize,
        target,
        value: m.value,
    })
}

/// The operator's words for a tuning result code.
pub fn tune_result_name(code: u8) -> &'static str {
    match code {
        TUNE_ACCEPTED => "accepted",
        TUNE_BAD_CHANGE => {
            "refused: the change does not fit the configuration (axis, section, parameter or value)"
        }
        TUNE_UNSTABLE => "refused: the linear closed loop with the new set is unstable",
        TUNE_ZONE_D => {
            "refused: the predicted sensitivity of a radial axis is zone D (14 dB or more)"
        }
        TUNE_CHECK_FAILED => "refused: the linear check could not run",
        TUNE_NO_MODEL => "refused: the controller has no rig model to judge by",
        TUNE_BUSY => "refused: another change is being judged",
        TUNE_NOT_OPERATOR => "refused: not the operator node",
        TUNE_MALFORMED => "refused: malformed request",
        _ => "refused: unknown reason",
    }
}
pub const RESULT_MALFORMED: u8 = 3;

/// Code and the two numbers of a refusal reason.
pub fn reason_code(r: &RefusalReason) -> (u8, f64, f64) {
    match *r {
        RefusalReason::NotArmed => (1, 0.0, 0.0),
        RefusalReason::AlreadyArmed => (2, 0.0, 0.0),
        RefusalReason::NotLanded => (3, 0.0, 0.0),
        RefusalReason::NotLevitated => (4, 0.0, 0.0),
        RefusalReason::LiftOffInProgress => (5, 0.0, 0.0),
        RefusalReason::AlreadyLevitated => (6, 0.0, 0.0),
        RefusalReason::AlreadyDropped => (7, 0.0, 0.0),
        RefusalReason::SpeedTooHighForLiftOff {
            speed_rad_s,
            max_rad_s,
        } => (8, speed_rad_s, max_rad_s),
        RefusalReason::SpeedOutOfRange {
            requested_rad_s,
            max_rad_s,
        } => (9, requested_rad_s, max_rad_s),
        RefusalReason::StillTurning {
            speed_rad_s,
            threshold_rad_s,
        } => (10, speed_rad_s, threshold_rad_s),
        RefusalReason::AlarmLatched { alarms } => (11, alarms.0 as f64, 0.0),
        RefusalReason::EStopActive => (12, 0.0, 0.0),
        RefusalReason::NotStopped => (13, 0.0, 0.0),
        RefusalReason::NoSuchAmb { amb, count } => (14, amb as f64, count as f64),
        RefusalReason::InvalidArgument { .. } => (15, 0.0, 0.0),
        RefusalReason::NoPolarInertia => (16, 0.0, 0.0),
        RefusalReason::NoSensorData => (17, 0.0, 0.0),
    }
}

/// The text of a refusal as the console shows it, from the ack alone.
pub fn reason_text(code: u8, a: f64, b: f64) -> String {
    let rpm = amb_units::rad_s_to_rpm;
    match code {
        0 => "accepted".into(),
        1 => "not armed: send arm while landed first".into(),
        2 => "already armed".into(),
        3 => "not landed: arm only with the rotor at rest on its backup bearings".into(),
        4 => "not levitated: lift the rotor off first".into(),
        5 => "lift-off in progress: wait until the rotor is levitated".into(),
        6 => "already levitated".into(),
        7 => "already dropped: wait until the coast-down has ended".into(),
        8 => format!(
            "speed {:.0} rpm too high to lift off (at most {:.0} rpm)",
            rpm(a),
            rpm(b)
        ),
        9 => format!(
            "speed setpoint {:.0} rpm outside ±{:.0} rpm",
            rpm(a),
            rpm(b)
        ),
        10 => format!(
            "rotor still turning at {:.0} rpm (at rest below {:.0} rpm)",
            rpm(a),
            rpm(b)
        ),
        11 => format!(
            "alarm latched ({}): reset while landed to clear it",
            amb_controller::AlarmFlags(a as u8)
        ),
        12 => "e-stop active: reset first".into(),
        13 => "reset only in e-stop or landed".into(),
        14 => format!("no radial AMB {a:.0}: the controller has {b:.0}"),
        15 => "invalid argument".into(),
        16 => "a time to rest needs supervisor.polar_inertia_kg_m2".into(),
        17 => "no sensor sample yet: the speed is unknown".into(),
        _ => format!("unknown reason code {code}"),
    }
}

/// The ack of an operator command's outcome.
pub fn ack_msg(
    req: &OperatorCmdMsg,
    outcome: Result<(), &Refusal>,
    state: State,
) -> OperatorAckMsg {
    let mut a = OperatorAckMsg {
        dest_node: req.source_node,
        sequence: req.sequence,
        command: req.command,
        state: state_code(state),
        ..OperatorAckMsg::default()
    };
    if let Err(r) = outcome {
        let (c, x, y) = reason_code(&r.reason);
        a.result = RESULT_REFUSED;
        a.reason = c;
        a.value_a = x;
        a.value_b = y;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tuning_change_crosses_the_wire_to_the_bit() {
        use crate::message::{Message, TuneAnswerMsg, TuneRequestMsg};
        use amb_controller::tuning::Change;
        for text in [
            "gain 2 kp 12000.000000000002",
            "filter 3 1 damping 0.7071067811865476",
        ] {
            let c = Change::parse(text).unwrap();
            let m = Message::TuneRequest(TuneRequestMsg {
                source_node: 16,
                sequence: 7,
                change: tune_change_msg(&c),
            });
            let mut p = [0u8; 64];
            assert_eq!(m.pack(&mut p), 0);
            let back = Message::unpack(crate::message::kind_of(m.layout()), &p).unwrap();
            let Message::TuneRequest(r) = back else {
                panic!("{back:?}")
            };
            assert_eq!(tune_change(&r.change).unwrap(), c);
            assert_eq!(
                tune_change(&r.change).unwrap().value.to_bits(),
                c.value.to_bits()
            );
            let a = Message::TuneAnswer(TuneAnswerMsg {
                dest_node: 16,
                sequence: 7,
                result: TUNE_ZONE_D,
                change: r.change,
            });
            let mut p = [0u8; 64];
            a.pack(&mut p);
            assert_eq!(
                Message::unpack(crate::message::kind_of(a.layout()), &p),
                Some(a)
            );
        }
        let bad = crate::message::TuneChangeMsg {
            kind: 0,
            name: 9,
            ..Default::default()
        };
        assert_eq!(tune_change(&bad), Err("unknown gain code"));
    }

    #[test]
    fn bus_health_goes_on_the_wire_saturated_and_reads_as_one_line() {
        use crate::bus_health::{BusHealth, BusState};
        for s in [
            BusState::ErrorActive,
            BusState::Warning,
            BusState::ErrorPassive,
            BusState::BusOff,
        ] {
            assert_eq!(bus_state_name(s.code()), s.name());
        }
        let h = ChannelsHealth::of(&[
            BusHealth {
                tx_errors: 3,
                error_frames: 70_000,
                rx_overruns: 2,
                ..BusHealth::default()
            },
            BusHealth {
                state: BusState::BusOff,
                tx_errors: 255,
                bus_off_count: 300,
                tx_queue_full: 5,
                ..BusHealth::default()
            },
        ]);
        let m = bus_health_msg(&h, true);
        assert!(m.present && m.fault);
        assert_eq!(m.channels, 2);
        assert_eq!(m.channel[0].error_frames, u16::MAX);
        assert_eq!(m.channel[1].bus_offs, u8::MAX);
        assert_eq!(
            bus_health_text(&m, "can0+can1"),
            "can0 error-active TX 3 RX 0 | can1 bus-off TX 255 RX 0 | error frames 65535 overruns 2 txq-full 5 bus-offs 255 | FAULT"
        );
        assert!(bus_health_alarming(&m));
        let one = bus_health_msg(&ChannelsHealth::of(&[BusHealth::default()]), false);
        assert_eq!(
            bus_health_text(&one, "vcan0"),
            "vcan0 error-active TX 0 RX 0 | error frames 0 overruns 0 txq-full 0 bus-offs 0"
        );
        assert!(!bus_health_alarming(&one));
    }

    #[test]
    fn every_code_has_its_one_name_in_the_layout() {
        use crate::layout::{value_name, COMMAND_VALUES, REASON_VALUES, STATE_VALUES};
        for c in 0..=6u8 {
            let s = state_from_code(c).expect("state");
            assert_eq!(state_code(s), c);
            assert!(value_name(STATE_VALUES, c).is_some());
        }
        assert_eq!(STATE_VALUES.len(), 7);
        for c in OP_ARM..=OP_STATUS {
            assert!(value_name(COMMAND_VALUES, c).is_some(), "command {c}");
        }
        // Every reason code the supervisor's reasons map to is named, and every named
        // code has a sentence.
        for (c, _) in REASON_VALUES {
            assert!(!reason_text(*c, 0.0, 0.0).starts_with("unknown"), "{c}");
        }
        assert!(reason_text(REASON_VALUES.len() as u8, 0.0, 0.0).starts_with("unknown"));
    }

    #[test]
    fn operator_commands_round_trip() {
        let all = [
            OperatorCommand::Arm,
            OperatorCommand::Levitate,
            OperatorCommand::Spin {
                speed_rad_s: 3141.5,
            },
            OperatorCommand::Drop {
                pattern: DropPattern::OneAxisOneAmb {
                    amb: 1,
                    axis: BearingAxis::Y,
                },
            },
            OperatorCommand::Drop {
                pattern: DropPattern::OneAxisBothAmbs {
                    axis: BearingAxis::X,
                },
            },
            OperatorCommand::Drop {
                pattern: DropPattern::OneAmb { amb: 0 },
            },
            OperatorCommand::Drop {
                pattern: DropPattern::AllAxes,
            },
            OperatorCommand::Brake {
                seconds_to_rest: Some(19.0),
            },
            OperatorCommand::Brake {
                seconds_to_rest: None,
            },
            OperatorCommand::Coast,
            OperatorCommand::EStop,
            OperatorCommand::Reset,
        ];
        for c in all {
            let m = operator_msg(&c, 7, 3);
            assert_eq!(operator_request(&m), Ok(OperatorRequest::Command(c)));
        }
        let bad = OperatorCmdMsg {
            command: 42,
            ..OperatorCmdMsg::default()
        };
        assert!(operator_request(&bad).is_err());
        for c in 0..7 {
            assert_eq!(state_from_code(c).map(state_code), Some(c));
        }
    }
}
