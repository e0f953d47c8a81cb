//! The protocol's messages as typed values, packed into and out of payloads through the
//! tables of [`crate::layout`].

use crate::layout::{self, get_raw, put_raw, to_phys, to_raw, MessageLayout, Signal};

/// Control axes on the wire (2 radial AMBs × 2 + axial), as in `amb_controller::layout`.
pub const AXES: usize = 5;
/// Radial sensor planes on the wire.
pub const PLANES: usize = 2;

/// One sensor sample (rig → controller).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorMsg {
    pub cycle: u32,
    pub radial_m: [[f64; 2]; PLANES],
    pub axial_m: f64,
    pub speed_rad_s: f64,
    pub radial_valid: [[bool; 2]; PLANES],
    pub axial_valid: bool,
    pub speed_valid: bool,
    /// Enable mask as the amplifiers apply it.
    pub amp_enabled: u8,
}

/// One amplifier / drive command (controller → rig).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CommandMsg {
    pub cycle: u32,
    pub current_a: [f64; AXES],
    pub enable_mask: u8,
    pub drive_enabled: bool,
    pub brake_engaged: bool,
    /// 0: the rig's own brake setting.
    pub brake_torque_n_m: f64,
    pub speed_setpoint_rad_s: f64,
    /// Co-simulation only: the run ends after this command.
    pub run_end: bool,
}

/// Amplifier feedback (rig → controller).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AmpStatusMsg {
    pub cycle: u32,
    pub amp_enabled: u8,
    pub command_timeout: bool,
    /// Co-simulation only: the plant has stopped.
    pub rig_stopped: bool,
    pub measured_a: [f64; AXES],
}

/// Heartbeat (controller → all).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StatusMsg {
    pub state: u8,
    pub armed: bool,
    pub drive_enabled: bool,
    pub brake_engaged: bool,
    pub speed_rad_s: f64,
    pub cycle: u32,
    pub alarms: u8,
    pub enable_mask: u8,
    pub position_m: [f64; AXES],
    pub saturated: u8,
    pub drop_counter: u8,
    /// The drop recorder lost samples or cannot write.
    pub recorder_fault: bool,
}

/// One CAN channel's health on the wire ([`layout::BUS_HEALTH`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusChannelMsg {
    /// `BusState::code`: 0 error-active 1 warning 2 error-passive 3 bus-off.
    pub state: u8,
    pub tx_errors: u8,
    pub rx_errors: u8,
    /// Saturating counts since the start.
    pub bus_offs: u8,
    pub error_frames: u16,
    pub tx_queue_full: u16,
    pub rx_overruns: u16,
}

/// Channels of [`BusHealthMsg`].
pub const BUS_CHANNELS: usize = 2;

/// The controller's bus health (controller → all), with the heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusHealthMsg {
    /// The link reports health (set in every message sent).
    pub present: bool,
    /// The bus is faulty for the controller now (the bus alarm's condition).
    pub fault: bool,
    /// Channels reported (1 or 2).
    pub channels: u8,
    pub channel: [BusChannelMsg; BUS_CHANNELS],
}

/// An alarm raised (controller → all).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AlarmMsg {
    pub raised: u8,
    pub latched: u8,
    pub cycle: u32,
    pub state: u8,
}

/// An operator command (operator → controller).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OperatorCmdMsg {
    pub source_node: u8,
    pub sequence: u8,
    /// 1 Arm 2 Levitate 3 Spin 4 Drop 5 Brake 6 Coast 7 EStop 8 Reset 9 Status.
    pub command: u8,
    pub pattern: u8,
    pub amb: u8,
    pub axis: u8,
    pub value: Option<f64>,
}

/// The controller's answer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OperatorAckMsg {
    pub dest_node: u8,
    pub sequence: u8,
    pub command: u8,
    /// 0 accepted, 1 refused, 2 not the operator node, 3 malformed.
    pub result: u8,
    pub reason: u8,
    pub state: u8,
    pub value_a: f64,
    pub value_b: f64,
}

/// A live tuning change as it travels (operator → controller in `TuneRequest`, back
/// in `TuneAnswer`): kind 0 gain / 1 filter, the axis, the section, the name's code,
/// the value's exact bits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TuneChangeMsg {
    pub kind: u8,
    pub axis: u8,
    pub section: u8,
    pub name: u8,
    pub value: f64,
}

/// A live tuning request (operator → controller).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TuneRequestMsg {
    pub source_node: u8,
    pub sequence: u8,
    pub change: TuneChangeMsg,
}

/// The controller's verdict on a tuning request.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TuneAnswerMsg {
    pub dest_node: u8,
    pub sequence: u8,
    /// `convert::TUNE_*`.
    pub result: u8,
    pub change: TuneChangeMsg,
}

/// One backup bearing's truth (co-simulated plant → recorder), see
/// [`layout::PLANT_TRUTH`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthMsg {
    pub bearing: u8,
    pub units: u8,
    /// The sample's cycle (its low 16 bits travel).
    pub cycle: u32,
    /// Largest normal force since the previous sample, N.
    pub peak_force_n: f64,
    pub normal_force_n: f64,
    pub tangential_force_n: f64,
    pub penetration_m: f64,
    pub race_speed_rad_s: f64,
    pub unit_force_n: [f64; TRUTH_UNITS],
    pub roller_speed_rad_s: [f64; TRUTH_UNITS],
    /// Rotor centre relative to the bearing centre, plant frame (y up), m.
    pub x_m: f64,
    pub y_m: f64,
}

/// Planetary units per bearing on the wire (the 6-unit bearings of 000_…/001_…).
pub const TRUTH_UNITS: usize = 6;
const UNIT_FORCES: [&str; TRUTH_UNITS] = [
    "UnitForce0",
    "UnitForce1",
    "UnitForce2",
    "UnitForce3",
    "UnitForce4",
    "UnitForce5",
];
const ROLLER_SPEEDS: [&str; TRUTH_UNITS] = [
    "RollerSpeed0",
    "RollerSpeed1",
    "RollerSpeed2",
    "RollerSpeed3",
    "RollerSpeed4",
    "RollerSpeed5",
];

/// Any message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    Sensor(SensorMsg),
    Command(CommandMsg),
    AmpStatus(AmpStatusMsg),
    Status(StatusMsg),
    Alarm(AlarmMsg),
    OperatorCommand(OperatorCmdMsg),
    OperatorAck(OperatorAckMsg),
    TuneRequest(TuneRequestMsg),
    TuneAnswer(TuneAnswerMsg),
    BusHealth(BusHealthMsg),
    Truth(TruthMsg),
}

/// Index of each message kind (for per-kind counters).
pub const KINDS: usize = layout::MESSAGES.len();

impl Message {
    pub fn layout(&self) -> &'static MessageLayout {
        match self {
            Message::Sensor(_) => &layout::SENSOR,
            Message::Command(_) => &layout::COMMAND,
            Message::AmpStatus(_) => &layout::AMP_STATUS,
            Message::Status(_) => &layout::STATUS,
            Message::Alarm(_) => &layout::ALARM,
            Message::OperatorCommand(_) => &layout::OPERATOR_COMMAND,
            Message::OperatorAck(_) => &layout::OPERATOR_ACK,
            Message::TuneRequest(_) => &layout::TUNE_REQUEST,
            Message::TuneAnswer(_) => &layout::TUNE_ANSWER,
            Message::BusHealth(_) => &layout::BUS_HEALTH,
            Message::Truth(_) => &layout::PLANT_TRUTH,
        }
    }

    /// Position in [`layout::MESSAGES`].
    pub fn kind(&self) -> usize {
        kind_of(self.layout())
    }

    /// Pack into `payload` (at least the layout's payload length; zeroed first).
    /// Returns how many values had to be saturated to their signal's range.
    pub fn pack(&self, payload: &mut [u8]) -> u32 {
        let l = self.layout();
        for b in payload.iter_mut() {
            *b = 0;
        }
        let mut w = Writer {
            p: payload,
            l,
            sat: 0,
            hint: 0,
        };
        match self {
            Message::Sensor(m) => {
                let names = [
                    ["RadialValid0X", "RadialValid0Y"],
                    ["RadialValid1X", "RadialValid1Y"],
                ];
                let vals = [["Radial0X", "Radial0Y"], ["Radial1X", "Radial1Y"]];
                // In layout order (the signal search then ends at once).
                for (n, v) in names.iter().zip(&m.radial_valid) {
                    for (name, valid) in n.iter().zip(v) {
                        w.flag(name, *valid);
                    }
                }
                w.flag("AxialValid", m.axial_valid);
                w.flag("SpeedValid", m.speed_valid);
                w.int("Cycle", m.cycle as i64);
                w.int("AmpEnabled", m.amp_enabled as i64);
                for (n, v) in vals.iter().zip(&m.radial_m) {
                    for (name, x) in n.iter().zip(v) {
                        w.put(name, *x);
                    }
                }
                w.put("Speed", m.speed_rad_s);
                w.put("Axial", m.axial_m);
            }
            Message::Command(m) => {
                w.int("EnableMask", m.enable_mask as i64);
                w.flag("DriveEnable", m.drive_enabled);
                w.flag("BrakeEngaged", m.brake_engaged);
                w.flag("RunEnd", m.run_end);
                w.int("Cycle", m.cycle as i64);
                for (k, name) in CURRENTS.iter().enumerate() {
                    w.put(name, m.current_a[k]);
                }
                w.put("BrakeTorque", m.brake_torque_n_m);
                w.put("SpeedSetpoint", m.speed_setpoint_rad_s);
            }
            Message::AmpStatus(m) => {
                w.int("AmpEnabled", m.amp_enabled as i64);
                w.flag("CommandTimeout", m.command_timeout);
                w.flag("RigStopped", m.rig_stopped);
                w.int("Cycle", m.cycle as i64);
                for (k, name) in MEASURED.iter().enumerate() {
                    w.put(name, m.measured_a[k]);
                }
            }
            Message::Status(m) => {
                w.int("State", m.state as i64);
                w.flag("Armed", m.armed);
                w.flag("DriveEnable", m.drive_enabled);
                w.flag("BrakeEngaged", m.brake_engaged);
                w.flag("RecorderFault", m.recorder_fault);
                w.put("Speed", m.speed_rad_s);
                w.int("Cycle", m.cycle as i64);
                w.int("Alarms", m.alarms as i64);
                w.int("EnableMask", m.enable_mask as i64);
                for (k, name) in POSITIONS.iter().enumerate() {
                    w.put(name, m.position_m[k]);
                }
                w.int("Saturated", m.saturated as i64);
                w.int("DropCounter", m.drop_counter as i64);
            }
            Message::Alarm(m) => {
                w.int("Raised", m.raised as i64);
                w.int("Latched", m.latched as i64);
                w.int("Cycle", m.cycle as i64);
                w.int("State", m.state as i64);
            }
            Message::OperatorCommand(m) => {
                w.int("SourceNode", m.source_node as i64);
                w.int("Sequence", m.sequence as i64);
                w.int("Command", m.command as i64);
                w.int("Pattern", m.pattern as i64);
                w.int("Amb", m.amb as i64);
                w.int("Axis", m.axis as i64);
                w.flag("HasValue", m.value.is_some());
                w.put("Value", m.value.unwrap_or(0.0));
            }
            Message::OperatorAck(m) => {
                w.int("DestNode", m.dest_node as i64);
                w.int("Sequence", m.sequence as i64);
                w.int("Command", m.command as i64);
                w.int("Result", m.result as i64);
                w.int("Reason", m.reason as i64);
                w.int("State", m.state as i64);
                w.put("ValueA", m.value_a);
                w.put("ValueB", m.value_b);
            }
            Message::TuneRequest(m) => {
                w.int("SourceNode", m.source_node as i64);
                w.int("Sequence", m.sequence as i64);
                w.tune(&m.change);
            }
            Message::TuneAnswer(m) => {
                w.int("DestNode", m.dest_node as i64);
                w.int("Sequence", m.sequence as i64);
                w.int("Result", m.result as i64);
                w.tune(&m.change);
            }
            Message::BusHealth(m) => {
                w.flag("Present", m.present);
                w.flag("Fault", m.fault);
                w.int("Channels", m.channels as i64);
                for (names, c) in BUS_CHANNEL_SIGNALS.iter().zip(&m.channel) {
                    w.int(names[0], c.state as i64);
                    w.int(names[1], c.tx_errors as i64);
                    w.int(names[2], c.rx_errors as i64);
                    w.int(names[3], c.bus_offs as i64);
                    w.int(names[4], c.error_frames as i64);
                    w.int(names[5], c.tx_queue_full as i64);
                    w.int(names[6], c.rx_overruns as i64);
                }
            }
            Message::Truth(m) => {
                w.int("Bearing", m.bearing as i64);
                w.int("Units", m.units as i64);
                w.int("Cycle", (m.cycle & 0xFFFF) as i64);
                w.put("PeakForce", m.peak_force_n);
                w.put("NormalForce", m.normal_force_n);
                w.put("TangentialForce", m.tangential_force_n);
                w.put("Penetration", m.penetration_m);
                w.put("RaceSpeed", m.race_speed_rad_s);
                // In layout order: units 0–3, the position, units 4–5 (added later).
                for (a, b) in [(0, 4), (4, 6)] {
                    for (name, f) in UNIT_FORCES[a..b].iter().zip(&m.unit_force_n[a..b]) {
                        w.put(name, *f);
                    }
                    for (name, v) in ROLLER_SPEEDS[a..b].iter().zip(&m.roller_speed_rad_s[a..b]) {
                        w.put(name, *v);
                    }
                    if a == 0 {
                        w.put("X", m.x_m);
                        w.put("Y", m.y_m);
                    }
                }
            }
        }
        w.sat
    }

    /// Unpack a payload of message kind `kind` (index in [`layout::MESSAGES`]).
    pub fn unpack(kind: usize, payload: &[u8]) -> Option<Message> {
        let l = *layout::MESSAGES.get(kind)?;
        let r = Reader {
            p: payload,
            l,
            hint: core::cell::Cell::new(0),
        };
        Some(match l.fd_id {
            id if id == layout::SENSOR.fd_id => {
                let names = [
                    ["RadialValid0X", "RadialValid0Y"],
                    ["RadialValid1X", "RadialValid1Y"],
                ];
                let vals = [["Radial0X", "Radial0Y"], ["Radial1X", "Radial1Y"]];
                let mut m = SensorMsg::default();
                // In layout order (the signal search then ends at once).
                for (v, n) in m.radial_valid.iter_mut().zip(&names) {
                    for (valid, name) in v.iter_mut().zip(n) {
                        *valid = r.flag(name);
                    }
                }
                m.axial_valid = r.flag("AxialValid");
                m.speed_valid = r.flag("SpeedValid");
                m.cycle = r.int("Cycle") as u32;
                m.amp_enabled = r.int("AmpEnabled") as u8;
                for (v, n) in m.radial_m.iter_mut().zip(&vals) {
                    for (x, name) in v.iter_mut().zip(n) {
                        *x = r.get(name);
                    }
                }
                m.speed_rad_s = r.get("Speed");
                m.axial_m = r.get("Axial");
                Message::Sensor(m)
            }
            id if id == layout::COMMAND.fd_id => {
                let mut m = CommandMsg {
                    enable_mask: r.int("EnableMask") as u8,
                    drive_enabled: r.flag("DriveEnable"),
                    brake_engaged: r.flag("BrakeEngaged"),
                    run_end: r.flag("RunEnd"),
                    cycle: r.int("Cycle") as u32,
                    brake_torque_n_m: r.get("BrakeTorque"),
                    speed_setpoint_rad_s: r.get("SpeedSetpoint"),
                    ..CommandMsg::default()
                };
                for (k, name) in CURRENTS.iter().enumerate() {
                    m.current_a[k] = r.get(name);
                }
                Message::Command(m)
            }
            id if id == layout::AMP_STATUS.fd_id => {
                let mut m = AmpStatusMsg {
                    amp_enabled: r.int("AmpEnabled") as u8,
                    command_timeout: r.flag("CommandTimeout"),
                    rig_stopped: r.flag("RigStopped"),
                    cycle: r.int("Cycle") as u32,
                    ..AmpStatusMsg::default()
                };
                for (k, name) in MEASURED.iter().enumerate() {
                    m.measured_a[k] = r.get(name);
                }
                Message::AmpStatus(m)
            }
            id if id == layout::STATUS.fd_id => {
                let mut m = StatusMsg {
                    state: r.int("State") as u8,
                    armed: r.flag("Armed"),
                    drive_enabled: r.flag("DriveEnable"),
                    brake_engaged: r.flag("BrakeEngaged"),
                    recorder_fault: r.flag("RecorderFault"),
                    speed_rad_s: r.get("Speed"),
                    cycle: r.int("Cycle") as u32,
                    alarms: r.int("Alarms") as u8,
                    enable_mask: r.int("EnableMask") as u8,
                    saturated: r.int("Saturated") as u8,
                    drop_counter: r.int("DropCounter") as u8,
                    ..StatusMsg::default()
                };
                for (k, name) in POSITIONS.iter().enumerate() {
                    m.position_m[k] = r.get(name);
                }
                Message::Status(m)
            }
            id if id == layout::ALARM.fd_id => Message::Alarm(AlarmMsg {
                raised: r.int("Raised") as u8,
                latched: r.int("Latched") as u8,
                cycle: r.int("Cycle") as u32,
                state: r.int("State") as u8,
            }),
            id if id == layout::OPERATOR_COMMAND.fd_id => {
                Message::OperatorCommand(OperatorCmdMsg {
                    source_node: r.int("SourceNode") as u8,
                    sequence: r.int("Sequence") as u8,
                    command: r.int("Command") as u8,
                    pattern: r.int("Pattern") as u8,
                    amb: r.int("Amb") as u8,
                    axis: r.int("Axis") as u8,
                    value: r.flag("HasValue").then(|| r.get("Value")),
                })
            }
            id if id == layout::TUNE_REQUEST.fd_id => Message::TuneRequest(TuneRequestMsg {
                source_node: r.int("SourceNode") as u8,
                sequence: r.int("Sequence") as u8,
                change: r.tune(),
            }),
            id if id == layout::TUNE_ANSWER.fd_id => Message::TuneAnswer(TuneAnswerMsg {
                dest_node: r.int("DestNode") as u8,
                sequence: r.int("Sequence") as u8,
                result: r.int("Result") as u8,
                change: r.tune(),
            }),
            id if id == layout::BUS_HEALTH.fd_id => {
                let mut m = BusHealthMsg {
                    present: r.flag("Present"),
                    fault: r.flag("Fault"),
                    channels: r.int("Channels") as u8,
                    ..BusHealthMsg::default()
                };
                for (c, names) in m.channel.iter_mut().zip(&BUS_CHANNEL_SIGNALS) {
                    *c = BusChannelMsg {
                        state: r.int(names[0]) as u8,
                        tx_errors: r.int(names[1]) as u8,
                        rx_errors: r.int(names[2]) as u8,
                        bus_offs: r.int(names[3]) as u8,
                        error_frames: r.int(names[4]) as u16,
                        tx_queue_full: r.int(names[5]) as u16,
                        rx_overruns: r.int(names[6]) as u16,
                    };
                }
                Message::BusHealth(m)
            }
            id if id == layout::PLANT_TRUTH.fd_id => {
                let mut m = TruthMsg {
                    bearing: r.int("Bearing") as u8,
                    units: r.int("Units") as u8,
                    cycle: r.int("Cycle") as u32,
                    peak_force_n: r.get("PeakForce"),
                    normal_force_n: r.get("NormalForce"),
                    tangential_force_n: r.get("TangentialForce"),
                    penetration_m: r.get("Penetration"),
                    race_speed_rad_s: r.get("RaceSpeed"),
                    x_m: r.get("X"),
                    y_m: r.get("Y"),
                    ..TruthMsg::default()
                };
                for (f, name) in m.unit_force_n.iter_mut().zip(&UNIT_FORCES) {
                    *f = r.get(name);
                }
                for (v, name) in m.roller_speed_rad_s.iter_mut().zip(&ROLLER_SPEEDS) {
                    *v = r.get(name);
                }
                Message::Truth(m)
            }
            _ => Message::OperatorAck(OperatorAckMsg {
                dest_node: r.int("DestNode") as u8,
                sequence: r.int("Sequence") as u8,
                command: r.int("Command") as u8,
                result: r.int("Result") as u8,
                reason: r.int("Reason") as u8,
                state: r.int("State") as u8,
                value_a: r.get("ValueA"),
                value_b: r.get("ValueB"),
            }),
        })
    }
}

/// The signals of each channel of [`layout::BUS_HEALTH`], in layout order.
const BUS_CHANNEL_SIGNALS: [[&str; 7]; BUS_CHANNELS] = [
    [
        "State0",
        "TxErrors0",
        "RxErrors0",
        "BusOffs0",
        "ErrorFrames0",
        "TxQueueFull0",
        "RxOverruns0",
    ],
    [
        "State1",
        "TxErrors1",
        "RxErrors1",
        "BusOffs1",
        "ErrorFrames1",
        "TxQueueFull1",
        "RxOverruns1",
    ],
];

const CURRENTS: [&str; AXES] = ["Current0", "Current1", "Current2", "Current3", "Current4"];
const MEASURED: [&str; AXES] = [
    "Measured0",
    "Measured1",
    "Measured2",
    "Measured3",
    "Measured4",
];
const POSITIONS: [&str; AXES] = [
    "Position0",
    "Position1",
    "Position2",
    "Position3",
    "Position4",
];

/// Index of a layout in [`layout::MESSAGES`].
pub fn kind_of(l: &MessageLayout) -> usize {
    layout::MESSAGES
        .iter()
        .position(|m| m.fd_id == l.fd_id)
        .unwrap_or(0)
}

struct Writer<'a> {
    p: &'a mut [u8],
    l: &'static MessageLayout,
    sat: u32,
    /// Where the next signal's search starts (see `MessageLayout::signal_near`).
    hint: usize,
}

impl Writer<'_> {
    fn sig(&mut self, name: &str) -> Option<&'static Signal> {
        let (i, s) = self.l.signal_near(name, self.hint)?;
        self.hint = i + 1;
        Some(s)
    }
    fn put(&mut self, name: &str, v: f64) {
        if let Some(s) = self.sig(name) {
            let (raw, sat) = to_raw(s, v);
            self.sat += sat as u32;
            put_raw(self.p, s, raw);
        }
    }
    fn int(&mut self, name: &str, v: i64) {
        if let Some(s) = self.sig(name) {
            let (lo, hi) = s.raw_range();
            self.sat += (v < lo || v > hi) as u32;
            put_raw(self.p, s, v.clamp(lo, hi));
        }
    }
    fn flag(&mut self, name: &str, v: bool) {
        if let Some(s) = self.sig(name) {
            put_raw(self.p, s, v as i64);
        }
    }
    fn tune(&mut self, c: &TuneChangeMsg) {
        self.int("Kind", c.kind as i64);
        self.int("Axis", c.axis as i64);
        self.int("Section", c.section as i64);
        self.int("Name", c.name as i64);
        let bits = c.value.to_bits();
        self.int("ValueLo", (bits & 0xFFFF_FFFF) as i64);
        self.int("ValueHi", (bits >> 32) as i64);
    }
}

struct Reader<'a> {
    p: &'a [u8],
    l: &'static MessageLayout,
    /// Where the next signal's search starts (see `MessageLayout::signal_near`).
    hint: core::cell::Cell<usize>,
}

impl Reader<'_> {
    fn sig(&self, name: &str) -> Option<&'static Signal> {
        let (i, s) = self.l.signal_near(name, self.hint.get())?;
        self.hint.set(i + 1);
        Some(s)
    }
    fn get(&self, name: &str) -> f64 {
        self.sig(name)
            .map_or(0.0, |s| to_phys(s, get_raw(self.p, s)))
    }
    fn int(&self, name: &str) -> i64 {
        self.sig(name).map_or(0, |s| get_raw(self.p, s))
    }
    fn flag(&self, name: &str) -> bool {
        self.int(name) != 0
    }
    fn tune(&self) -> TuneChangeMsg {
        let kind = self.int("Kind") as u8;
        let axis = self.int("Axis") as u8;
        let section = self.int("Section") as u8;
        let name = self.int("Name") as u8;
        let lo = self.int("ValueLo") as u64 & 0xFFFF_FFFF;
        let hi = self.int("ValueHi") as u64 & 0xFFFF_FFFF;
        TuneChangeMsg {
            kind,
            axis,
            section,
            name,
            value: f64::from_bits(hi << 32 | lo),
        }
    }
}
