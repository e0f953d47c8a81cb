//! The protocol's frame layouts as data: every message, its identifiers, its length and
//! every signal (byte offset, width, sign, scale, unit). The codec packs and unpacks
//! through these tables and the DBC file (`configs/can/amb-hil.dbc`) is generated from
//! them (`amb bus dbc`), so the code and the DBC cannot drift apart without the
//! `dbc_matches_layout` test failing.
//!
//! ## Frame shapes
//!
//! - **CAN FD** (default): one frame per message. Bytes 0–1 CRC-16 (E2E profile 5
//!   style, over bytes 2.. and the 16-bit data ID = the frame's CAN id), byte 2 a
//!   rolling counter 0–255, bytes 3.. the *payload*.
//! - **Classic CAN**: the payload split into 6-byte parts, one 8-byte frame each. Byte 0
//!   CRC-8 (E2E profile 1 style, over the data ID and bytes 1–7), byte 1 the rolling
//!   counter 0–15 (low nibble) and the part index (high nibble), bytes 2–7 payload
//!   bytes 6k … 6k + 5. All parts of one message carry the same counter; the receiver
//!   reassembles them and drops an incomplete message. Part k has id `classic_id + k`.
//!
//! Signals are little-endian (Intel) integers at a byte offset in the payload, never
//! across a 6-byte part boundary (a unit test checks), so one table serves both shapes.

/// How a signal's raw integer maps to its physical value: `phys = raw · factor`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signal {
    pub name: &'static str,
    /// Byte offset in the payload.
    pub offset: usize,
    /// Width in bits: 8, 16, 24 or 32 (whole bytes), or 1 for a flag at `bit`.
    pub bits: u32,
    /// Bit within the byte for 1-bit flags (0 otherwise).
    pub bit: u32,
    pub signed: bool,
    pub factor: f64,
    pub unit: &'static str,
    pub comment: &'static str,
    /// A coded signal's values and their names (the DBC's `VAL_` table); empty for a
    /// number.
    pub values: Values,
}

/// Codes of a coded signal and their names.
pub type Values = &'static [(u8, &'static str)];

/// The controller's states: the one definition of their codes and display names
/// (logs, records, the console, `amb operator`, the DBC).
pub const STATE_VALUES: Values = &[
    (0, "landed"),
    (1, "levitating"),
    (2, "levitated"),
    (3, "spinning"),
    (4, "dropped"),
    (5, "coast-down"),
    (6, "e-stop"),
];

/// Operator command codes, named as `amb operator` scripts write them.
pub const COMMAND_VALUES: Values = &[
    (1, "arm"),
    (2, "levitate"),
    (3, "spin"),
    (4, "drop"),
    (5, "brake"),
    (6, "coast"),
    (7, "estop"),
    (8, "reset"),
    (9, "status"),
];

/// Drop pattern codes.
pub const PATTERN_VALUES: Values = &[
    (0, "all-axes"),
    (1, "one-axis-both-ambs"),
    (2, "one-amb"),
    (3, "one-axis-one-amb"),
];

/// Axis codes of a drop pattern.
pub const AXIS_VALUES: Values = &[(0, "x"), (1, "y")];

/// Results of an operator command.
pub const RESULT_VALUES: Values = &[
    (0, "accepted"),
    (1, "refused"),
    (2, "not-operator-node"),
    (3, "malformed"),
];

/// Refusal reason codes (`rig_io::convert::reason_code` maps the supervisor's
/// reasons to them, `reason_text` gives the sentence with its numbers).
pub const REASON_VALUES: Values = &[
    (0, "none"),
    (1, "not-armed"),
    (2, "already-armed"),
    (3, "not-landed"),
    (4, "not-levitated"),
    (5, "lift-off-in-progress"),
    (6, "already-levitated"),
    (7, "already-dropped"),
    (8, "speed-too-high-for-lift-off"),
    (9, "speed-out-of-range"),
    (10, "still-turning"),
    (11, "alarm-latched"),
    (12, "e-stop-active"),
    (13, "not-stopped"),
    (14, "no-such-amb"),
    (15, "invalid-argument"),
    (16, "no-polar-inertia"),
    (17, "no-sensor-data"),
];

/// Results of a live tuning request (`rig_io::convert::TUNE_*`).
pub const TUNE_RESULT_VALUES: Values = &[
    (0, "accepted"),
    (1, "bad-change"),
    (2, "unstable"),
    (3, "zone-d"),
    (4, "check-failed"),
    (5, "no-model"),
    (6, "busy"),
    (7, "not-operator-node"),
    (8, "malformed"),
];

/// What a live tuning request sets.
pub const TUNE_KIND_VALUES: Values = &[(0, "gain"), (1, "filter")];

/// Fault-confinement states of a CAN channel (`rig_io::bus_health::BusState::code`).
pub const BUS_STATE_VALUES: Values = &[
    (0, "error-active"),
    (1, "warning"),
    (2, "error-passive"),
    (3, "bus-off"),
];

/// The name of `code` in `values`.
pub fn value_name(values: Values, code: u8) -> Option<&'static str> {
    values.iter().find(|(c, _)| *c == code).map(|(_, n)| *n)
}

impl Signal {
    /// Raw range of the signal.
    pub fn raw_range(&self) -> (i64, i64) {
        if self.signed {
            (-(1i64 << (self.bits - 1)), (1i64 << (self.bits - 1)) - 1)
        } else {
            (0, (1i64 << self.bits) - 1)
        }
    }

    /// Physical range.
    pub fn range(&self) -> (f64, f64) {
        let (a, b) = self.raw_range();
        (a as f64 * self.factor, b as f64 * self.factor)
    }
}

/// Which node sends a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sender {
    /// The rig: sensor electronics and amplifiers (or the co-simulated plant).
    Rig,
    /// The AMB controller.
    Controller,
    /// An operator console or campaign runner.
    Operator,
}

impl Sender {
    pub fn dbc_name(self) -> &'static str {
        match self {
            Sender::Rig => "RIG",
            Sender::Controller => "CONTROLLER",
            Sender::Operator => "OPERATOR",
        }
    }
}

/// One message of the protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageLayout {
    pub name: &'static str,
    /// CAN id of the FD frame.
    pub fd_id: u32,
    /// CAN id of classic part 0 (part k: `classic_id + k`).
    pub classic_id: u32,
    /// Payload bytes (the FD frame is 3 bytes longer, rounded up to a DLC length).
    pub payload_len: usize,
    pub sender: Sender,
    pub comment: &'static str,
    pub signals: &'static [Signal],
}

/// Header bytes of an FD frame (CRC-16, counter).
pub const FD_HEADER: usize = 3;
/// Header bytes of a classic frame (CRC-8, counter | part).
pub const CLASSIC_HEADER: usize = 2;
/// Payload bytes per classic part.
pub const CLASSIC_PART: usize = 6;

impl MessageLayout {
    /// FD frame length: header + payload rounded up to the next DLC length.
    pub fn fd_len(&self) -> usize {
        let n = FD_HEADER + self.payload_len;
        crate::frame::FD_LENGTHS
            .iter()
            .copied()
            .find(|&l| l >= n)
            .unwrap_or(crate::frame::MAX_DATA)
    }

    /// Classic parts per message.
    pub fn classic_parts(&self) -> usize {
        self.payload_len.div_ceil(CLASSIC_PART)
    }

    pub fn signal(&self, name: &str) -> Option<&'static Signal> {
        self.signals.iter().find(|s| s.name == name)
    }

    /// The signal called `name` and its index, searched from index `from` on
    /// (wrapping). The codec reads and writes a message's signals nearly in layout
    /// order, so with the last index + 1 as `from` the search ends at the first
    /// compare: a message packs in one pass over its signals instead of one search each.
    pub fn signal_near(&self, name: &str, from: usize) -> Option<(usize, &'static Signal)> {
        let sigs: &'static [Signal] = self.signals;
        let n = sigs.len();
        (0..n)
            .map(|k| (from + k) % n)
            .find(|&i| sigs[i].name == name)
            .map(|i| (i, &sigs[i]))
    }
}

const fn int(
    name: &'static str,
    offset: usize,
    bits: u32,
    signed: bool,
    factor: f64,
    unit: &'static str,
    comment: &'static str,
) -> Signal {
    Signal {
        name,
        offset,
        bits,
        bit: 0,
        signed,
        factor,
        unit,
        comment,
        values: &[],
    }
}

/// An 8-bit unsigned code with named values.
const fn coded(name: &'static str, offset: usize, values: Values, comment: &'static str) -> Signal {
    Signal {
        name,
        offset,
        bits: 8,
        bit: 0,
        signed: false,
        factor: 1.0,
        unit: "",
        comment,
        values,
    }
}

const fn flag(name: &'static str, offset: usize, bit: u32, comment: &'static str) -> Signal {
    Signal {
        name,
        offset,
        bits: 1,
        bit,
        signed: false,
        factor: 1.0,
        unit: "",
        comment,
        values: &[],
    }
}

/// Position LSB, m (10 nm; ±83.9 mm in 24 bits). Finer than every shipped sensor's
/// quantisation (0.1–0.2 µm).
pub const POSITION_LSB_M: f64 = 1e-8;
/// Current LSB, A (10 µA; ±83.9 A in 24 bits).
pub const CURRENT_LSB_A: f64 = 1e-5;
/// Speed LSB, rad/s (±2.1e6 rad/s in 32 bits).
pub const SPEED_LSB_RAD_S: f64 = 1e-3;
/// Brake torque LSB, N·m (0–167 kN·m in 24 bits).
pub const TORQUE_LSB_N_M: f64 = 0.01;
/// Operator value LSB (rad/s or s).
pub const VALUE_LSB: f64 = 1e-3;

pub const SENSOR: MessageLayout = MessageLayout {
    name: "SensorSample",
    fd_id: 0x100,
    classic_id: 0x500,
    payload_len: 27,
    sender: Sender::Rig,
    comment: "One sensor sample per control cycle: radial planes in sensor axes, axial, speed.",
    signals: &[
        flag("RadialValid0X", 0, 0, "plane 0 first axis reading good"),
        flag("RadialValid0Y", 0, 1, "plane 0 second axis reading good"),
        flag("RadialValid1X", 0, 2, "plane 1 first axis reading good"),
        flag("RadialValid1Y", 0, 3, "plane 1 second axis reading good"),
        flag("AxialValid", 0, 4, "axial reading good"),
        flag("SpeedValid", 0, 5, "speed reading good"),
        int(
            "Cycle",
            1,
            32,
            false,
            1.0,
            "",
            "sample sequence number (watchdog input)",
        ),
        int(
            "AmpEnabled",
            5,
            8,
            false,
            1.0,
            "",
            "amplifier enable mask as the amplifiers apply it, bit per control axis",
        ),
        int(
            "Radial0X",
            6,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "plane 0 displacement, first sensor axis",
        ),
        int(
            "Radial0Y",
            9,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "plane 0 displacement, second sensor axis",
        ),
        int(
            "Radial1X",
            12,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "plane 1 displacement, first sensor axis",
        ),
        int(
            "Radial1Y",
            15,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "plane 1 displacement, second sensor axis",
        ),
        int(
            "Speed",
            18,
            32,
            true,
            SPEED_LSB_RAD_S,
            "rad/s",
            "measured spin speed",
        ),
        int(
            "Axial",
            24,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "axial displacement",
        ),
    ],
};

pub const COMMAND: MessageLayout = MessageLayout {
    name: "AmpCommand",
    fd_id: 0x110,
    classic_id: 0x510,
    payload_len: 28,
    sender: Sender::Controller,
    comment: "One amplifier/drive command per control cycle, answering sample Cycle.",
    signals: &[
        int(
            "EnableMask",
            0,
            8,
            false,
            1.0,
            "",
            "amplifier enable, bit per control axis",
        ),
        flag("DriveEnable", 1, 0, "drive enabled"),
        flag("BrakeEngaged", 1, 1, "brake engaged"),
        flag(
            "RunEnd",
            1,
            2,
            "co-simulation only: the run ends after this command",
        ),
        int(
            "Cycle",
            2,
            32,
            false,
            1.0,
            "",
            "cycle of the sample this command answers",
        ),
        int(
            "Current0",
            6,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "control current, axis 0 (AMB 0 x)",
        ),
        int(
            "Current1",
            9,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "control current, axis 1 (AMB 0 y)",
        ),
        int(
            "Current2",
            12,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "control current, axis 2 (AMB 1 x)",
        ),
        int(
            "Current3",
            15,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "control current, axis 3 (AMB 1 y)",
        ),
        int(
            "Current4",
            18,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "control current, axis 4 (axial)",
        ),
        int(
            "BrakeTorque",
            21,
            24,
            false,
            TORQUE_LSB_N_M,
            "N.m",
            "requested brake torque; 0 = the rig's own setting",
        ),
        int(
            "SpeedSetpoint",
            24,
            32,
            true,
            SPEED_LSB_RAD_S,
            "rad/s",
            "drive speed setpoint",
        ),
    ],
};

pub const AMP_STATUS: MessageLayout = MessageLayout {
    name: "AmpStatus",
    fd_id: 0x120,
    classic_id: 0x520,
    payload_len: 21,
    sender: Sender::Rig,
    comment: "Amplifier feedback: measured control currents, enables, command timeout.",
    signals: &[
        int("AmpEnabled", 0, 8, false, 1.0, "", "enable mask as applied"),
        flag(
            "CommandTimeout",
            1,
            0,
            "commands stopped: amplifiers switched off",
        ),
        flag(
            "RigStopped",
            1,
            1,
            "co-simulation only: the plant has stopped",
        ),
        int(
            "Cycle",
            2,
            32,
            false,
            1.0,
            "",
            "sample cycle the currents belong to",
        ),
        int(
            "Measured0",
            6,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "measured control current, axis 0",
        ),
        int(
            "Measured1",
            9,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "measured control current, axis 1",
        ),
        int(
            "Measured2",
            12,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "measured control current, axis 2",
        ),
        int(
            "Measured3",
            15,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "measured control current, axis 3",
        ),
        int(
            "Measured4",
            18,
            24,
            true,
            CURRENT_LSB_A,
            "A",
            "measured control current, axis 4",
        ),
    ],
};

pub const STATUS: MessageLayout = MessageLayout {
    name: "ControllerStatus",
    fd_id: 0x300,
    classic_id: 0x700,
    payload_len: 29,
    sender: Sender::Controller,
    comment: "Heartbeat at the status rate: state, alarms, speed, positions in bearing axes.",
    signals: &[
        coded(
            "State",
            0,
            STATE_VALUES,
            "controller state: 0 landed 1 levitating 2 levitated 3 spinning 4 dropped 5 coast-down 6 e-stop",
        ),
        flag("Armed", 1, 0, "armed"),
        flag("DriveEnable", 1, 1, "drive enabled"),
        flag("BrakeEngaged", 1, 2, "brake engaged"),
        flag(
            "RecorderFault",
            1,
            3,
            "the drop recorder lost samples (writer behind) or cannot write (disk full)",
        ),
        int(
            "Speed",
            2,
            32,
            true,
            SPEED_LSB_RAD_S,
            "rad/s",
            "measured speed",
        ),
        int("Cycle", 6, 32, false, 1.0, "", "controller cycle"),
        int(
            "Alarms",
            10,
            8,
            false,
            1.0,
            "",
            "latched alarms: 1 position 2 sensor fault 4 watchdog 8 bus fault",
        ),
        int("EnableMask", 11, 8, false, 1.0, "", "amplifier enable mask"),
        int(
            "Position0",
            12,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "position, control axis 0",
        ),
        int(
            "Position1",
            15,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "position, control axis 1",
        ),
        int(
            "Position2",
            18,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "position, control axis 2",
        ),
        int(
            "Position3",
            21,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "position, control axis 3",
        ),
        int(
            "Position4",
            24,
            24,
            true,
            POSITION_LSB_M,
            "m",
            "position, control axis 4",
        ),
        int(
            "Saturated",
            27,
            8,
            false,
            1.0,
            "",
            "axes at their current limit",
        ),
        int(
            "DropCounter",
            28,
            8,
            false,
            1.0,
            "",
            "drops since start (mod 256)",
        ),
    ],
};

pub const ALARM: MessageLayout = MessageLayout {
    name: "Alarm",
    fd_id: 0x080,
    classic_id: 0x480,
    payload_len: 7,
    sender: Sender::Controller,
    comment: "Sent in the cycle an alarm is raised (highest priority id).",
    signals: &[
        int("Raised", 0, 8, false, 1.0, "", "alarm(s) raised this cycle"),
        int("Latched", 1, 8, false, 1.0, "", "all latched alarms"),
        int("Cycle", 2, 32, false, 1.0, "", "controller cycle"),
        coded("State", 6, STATE_VALUES, "state after the alarm's action"),
    ],
};

pub const OPERATOR_COMMAND: MessageLayout = MessageLayout {
    name: "OperatorCommand",
    fd_id: 0x200,
    classic_id: 0x600,
    payload_len: 11,
    sender: Sender::Operator,
    comment: "An operator command; answered by OperatorAck with the same node and sequence.",
    signals: &[
        int(
            "SourceNode",
            0,
            8,
            false,
            1.0,
            "",
            "sending node (the controller accepts only its operator node)",
        ),
        int("Sequence", 1, 8, false, 1.0, "", "sender's sequence number"),
        coded(
            "Command",
            2,
            COMMAND_VALUES,
            "1 arm 2 levitate 3 spin 4 drop 5 brake 6 coast 7 estop 8 reset 9 status",
        ),
        coded(
            "Pattern",
            3,
            PATTERN_VALUES,
            "Drop: 0 all axes 1 one axis at both AMBs 2 one AMB 3 one axis of one AMB",
        ),
        int("Amb", 4, 8, false, 1.0, "", "Drop: radial AMB index"),
        coded("Axis", 5, AXIS_VALUES, "Drop: 0 x 1 y"),
        flag("HasValue", 6, 0, "Value is given"),
        int(
            "Value",
            7,
            32,
            true,
            VALUE_LSB,
            "",
            "Spin: speed rad/s; Brake: seconds to rest",
        ),
    ],
};

pub const OPERATOR_ACK: MessageLayout = MessageLayout {
    name: "OperatorAck",
    fd_id: 0x210,
    classic_id: 0x610,
    payload_len: 16,
    sender: Sender::Controller,
    comment: "The controller's answer to an OperatorCommand: accepted or refused and why.",
    signals: &[
        int("DestNode", 0, 8, false, 1.0, "", "node the answer is for"),
        int(
            "Sequence",
            1,
            8,
            false,
            1.0,
            "",
            "sequence number of the command",
        ),
        coded("Command", 2, COMMAND_VALUES, "command code answered"),
        coded(
            "Result",
            3,
            RESULT_VALUES,
            "0 accepted 1 refused 2 not the operator node 3 malformed",
        ),
        coded(
            "Reason",
            4,
            REASON_VALUES,
            "refusal reason code (see docs/can-protocol.md)",
        ),
        coded("State", 5, STATE_VALUES, "controller state"),
        int(
            "ValueA",
            6,
            32,
            true,
            VALUE_LSB,
            "",
            "first number of the reason",
        ),
        int(
            "ValueB",
            12,
            32,
            true,
            VALUE_LSB,
            "",
            "second number of the reason",
        ),
    ],
};

/// The change's signals of a tuning request and its answer, from `offset` on.
/// (Kind, Axis, Section and Name at `$o`…`$o + 3`, the value's halves at 7 and 12, so
/// that no signal straddles a classic part.)
macro_rules! tune_signals {
    ($o:expr) => {
        [
            coded("Kind", $o, TUNE_KIND_VALUES, "0 gain 1 filter section parameter"),
            int("Axis", $o + 1, 8, false, 1.0, "", "control axis (radial AMB a: 2a x, 2a+1 y; axial 4)"),
            int("Section", $o + 2, 8, false, 1.0, "", "Filter: section index of the axis"),
            int("Name", $o + 3, 8, false, 1.0, "", "Gain: 0 kp 1 ki 2 kd 3 derivative_filter_s 4 setpoint_weight_p 5 setpoint_weight_d; Filter: 0 frequency_hz 1 damping 2 width_hz 3 depth_db 4 zero_hz 5 pole_hz"),
            int("ValueLo", 7, 32, false, 1.0, "", "the value (SI) as an IEEE 754 double: low 32 bits of its bit pattern"),
            int("ValueHi", 12, 32, false, 1.0, "", "the value (SI) as an IEEE 754 double: high 32 bits of its bit pattern"),
        ]
    };
}

const TUNE_REQUEST_SIGNALS: [Signal; 8] = {
    let c = tune_signals!(2);
    [
        int(
            "SourceNode",
            0,
            8,
            false,
            1.0,
            "",
            "sending node (the controller accepts only its operator node)",
        ),
        int("Sequence", 1, 8, false, 1.0, "", "sender's sequence number"),
        c[0],
        c[1],
        c[2],
        c[3],
        c[4],
        c[5],
    ]
};

const TUNE_ANSWER_SIGNALS: [Signal; 9] = {
    let c = tune_signals!(3);
    [
        int("DestNode", 0, 8, false, 1.0, "", "node the answer is for"),
        int("Sequence", 1, 8, false, 1.0, "", "sequence number of the request"),
        coded("Result", 2, TUNE_RESULT_VALUES, "0 accepted 1 bad change 2 unstable 3 zone D 4 check failed 5 no model 6 busy 7 not the operator node 8 malformed"),
        c[0],
        c[1],
        c[2],
        c[3],
        c[4],
        c[5],
    ]
};

/// A live change of one axis's PID gain or filter-section parameter (issue 18):
/// judged by the controller's linear closed loop off its cycle, answered by
/// TuneAnswer with the same node and sequence once judged.
pub const TUNE_REQUEST: MessageLayout = MessageLayout {
    name: "TuneRequest",
    fd_id: 0x220,
    classic_id: 0x620,
    payload_len: 16,
    sender: Sender::Operator,
    comment: "A live gain or filter change; answered by TuneAnswer with the same node and sequence once judged.",
    signals: &TUNE_REQUEST_SIGNALS,
};

pub const TUNE_ANSWER: MessageLayout = MessageLayout {
    name: "TuneAnswer",
    fd_id: 0x230,
    classic_id: 0x630,
    payload_len: 16,
    sender: Sender::Controller,
    comment: "The controller's verdict on a TuneRequest: accepted (applied at a cycle boundary) or refused and why.",
    signals: &TUNE_ANSWER_SIGNALS,
};

/// Contact-force LSB, N (0.1 N; 1.68 MN in 24 bits unsigned).
pub const FORCE_LSB_N: f64 = 0.1;
/// LSB of the per-period peak contact force, N (4 N; 262 kN in 16 bits unsigned, above
/// every shipped rig's peaks; the verdicts compare it with C0, tens of kN).
pub const PEAK_FORCE_LSB_N: f64 = 4.0;
/// Penetration LSB, m (1 nm; ±8.4 mm in 24 bits).
pub const PENETRATION_LSB_M: f64 = 1e-9;
/// Truth speed LSB, rad/s (±83 900 rad/s in 24 bits: planetary rollers spin several
/// times faster than the rotor).
pub const TRUTH_SPEED_LSB_RAD_S: f64 = 0.01;

/// Co-simulation only: a real rig has no truth channels, so this message is not in
/// the bus-load check of a rig's bus profile.
pub const PLANT_TRUTH: MessageLayout = MessageLayout {
    name: "PlantTruth",
    fd_id: 0x380,
    classic_id: 0x780,
    payload_len: 60,
    sender: Sender::Rig,
    comment: "Co-simulated plant only: one backup bearing's contact truth per cycle, for the drop recorder.",
    signals: &[
        int("Bearing", 0, 8, false, 1.0, "", "backup bearing index"),
        int("Units", 1, 8, false, 1.0, "", "planetary units reported (0 for rolling bearings and bushings)"),
        int("Cycle", 2, 16, false, 1.0, "", "cycle of the sensor sample this truth belongs to (low 16 bits: the truth comes just before its sample)"),
        int("PeakForce", 4, 16, false, PEAK_FORCE_LSB_N, "N", "largest normal force since the previous sample (over the plant's internal steps)"),
        int("NormalForce", 6, 24, false, FORCE_LSB_N, "N", "resultant normal contact force"),
        int("TangentialForce", 9, 24, false, FORCE_LSB_N, "N", "resultant friction force"),
        int("Penetration", 12, 24, true, PENETRATION_LSB_M, "m", "penetration into the bearing (0 out of contact)"),
        int("RaceSpeed", 15, 24, true, TRUTH_SPEED_LSB_RAD_S, "rad/s", "inner race (sleeve) speed"),
        int("UnitForce0", 18, 24, false, FORCE_LSB_N, "N", "planetary unit 0 normal force"),
        int("UnitForce1", 21, 24, false, FORCE_LSB_N, "N", "planetary unit 1 normal force"),
        int("UnitForce2", 24, 24, false, FORCE_LSB_N, "N", "planetary unit 2 normal force"),
        int("UnitForce3", 27, 24, false, FORCE_LSB_N, "N", "planetary unit 3 normal force"),
        int("RollerSpeed0", 30, 24, true, TRUTH_SPEED_LSB_RAD_S, "rad/s", "planetary unit 0 roller speed"),
        int("RollerSpeed1", 33, 24, true, TRUTH_SPEED_LSB_RAD_S, "rad/s", "planetary unit 1 roller speed"),
        int("RollerSpeed2", 36, 24, true, TRUTH_SPEED_LSB_RAD_S, "rad/s", "planetary unit 2 roller speed"),
        int("RollerSpeed3", 39, 24, true, TRUTH_SPEED_LSB_RAD_S, "rad/s", "planetary unit 3 roller speed"),
        int("X", 42, 24, true, POSITION_LSB_M, "m", "rotor centre relative to the bearing centre, plant frame"),
        int("Y", 45, 24, true, POSITION_LSB_M, "m", "rotor centre relative to the bearing centre, plant frame (y up)"),
        int("UnitForce4", 48, 24, false, FORCE_LSB_N, "N", "planetary unit 4 normal force"),
        int("UnitForce5", 51, 24, false, FORCE_LSB_N, "N", "planetary unit 5 normal force"),
        int("RollerSpeed4", 54, 24, true, TRUTH_SPEED_LSB_RAD_S, "rad/s", "planetary unit 4 roller speed"),
        int("RollerSpeed5", 57, 24, true, TRUTH_SPEED_LSB_RAD_S, "rad/s", "planetary unit 5 roller speed"),
    ],
};

/// The bus health the controller sees, per channel (issue 17): sent with every heartbeat
/// while the link reports health (SocketCAN), never on links without a CAN controller
/// (shared memory, in-memory). Counts saturate at 65535 (bus-offs at 255).
pub const BUS_HEALTH: MessageLayout = MessageLayout {
    name: "ControllerBusHealth",
    fd_id: 0x310,
    classic_id: 0x710,
    payload_len: 22,
    sender: Sender::Controller,
    comment: "With the heartbeat: the controller's CAN channels' fault-confinement state, error counters and losses.",
    signals: &[
        flag("Present", 0, 0, "the link reports bus health (always set when the message is sent)"),
        flag("Fault", 0, 1, "the bus is faulty for the controller now ([bus.faults]: bus-off, error-passive too long): the bus alarm"),
        int("Channels", 1, 8, false, 1.0, "", "channels reported (1 or 2; with two, rig frames on channel 0)"),
        coded("State0", 2, BUS_STATE_VALUES, "channel 0 state: 0 error-active 1 warning 2 error-passive 3 bus-off"),
        int("TxErrors0", 3, 8, false, 1.0, "", "channel 0 transmit error counter (last reported)"),
        int("RxErrors0", 4, 8, false, 1.0, "", "channel 0 receive error counter (last reported)"),
        int("BusOffs0", 5, 8, false, 1.0, "", "channel 0 bus-offs since start (saturating)"),
        int("ErrorFrames0", 6, 16, false, 1.0, "", "channel 0 error frames received since start (saturating)"),
        int("TxQueueFull0", 8, 16, false, 1.0, "", "channel 0 frames not sent, transmit queue full (saturating)"),
        int("RxOverruns0", 10, 16, false, 1.0, "", "channel 0 frames the receive queue dropped (saturating)"),
        coded("State1", 12, BUS_STATE_VALUES, "channel 1 state: 0 error-active 1 warning 2 error-passive 3 bus-off"),
        int("TxErrors1", 13, 8, false, 1.0, "", "channel 1 transmit error counter (last reported)"),
        int("RxErrors1", 14, 8, false, 1.0, "", "channel 1 receive error counter (last reported)"),
        int("BusOffs1", 15, 8, false, 1.0, "", "channel 1 bus-offs since start (saturating)"),
        int("ErrorFrames1", 16, 16, false, 1.0, "", "channel 1 error frames received since start (saturating)"),
        int("TxQueueFull1", 18, 16, false, 1.0, "", "channel 1 frames not sent, transmit queue full (saturating)"),
        int("RxOverruns1", 20, 16, false, 1.0, "", "channel 1 frames the receive queue dropped (saturating)"),
    ],
};

/// Every message, in id order.
pub const MESSAGES: [&MessageLayout; 11] = [
    &ALARM,
    &SENSOR,
    &COMMAND,
    &AMP_STATUS,
    &OPERATOR_COMMAND,
    &OPERATOR_ACK,
    &TUNE_REQUEST,
    &TUNE_ANSWER,
    &STATUS,
    &BUS_HEALTH,
    &PLANT_TRUTH,
];

/// Write `raw` into the payload (two's complement, little-endian).
pub fn put_raw(payload: &mut [u8], s: &Signal, raw: i64) {
    if s.bits == 1 {
        if let Some(b) = payload.get_mut(s.offset) {
            if raw != 0 {
                *b |= 1 << s.bit;
            } else {
                *b &= !(1 << s.bit);
            }
        }
        return;
    }
    let n = (s.bits / 8) as usize;
    let v = raw as u64;
    for k in 0..n {
        if let Some(b) = payload.get_mut(s.offset + k) {
            *b = (v >> (8 * k)) as u8;
        }
    }
}

/// Read a signal's raw value (sign-extended).
pub fn get_raw(payload: &[u8], s: &Signal) -> i64 {
    if s.bits == 1 {
        return payload
            .get(s.offset)
            .map_or(0, |b| ((b >> s.bit) & 1) as i64);
    }
    let n = (s.bits / 8) as usize;
    let mut v: u64 = 0;
    for k in 0..n {
        v |= (payload.get(s.offset + k).copied().unwrap_or(0) as u64) << (8 * k);
    }
    if s.signed && s.bits < 64 && v >> (s.bits - 1) & 1 == 1 {
        v |= !0u64 << s.bits;
    }
    v as i64
}

/// Physical → raw: rounded to the LSB and saturated to the signal's range; NaN → 0.
/// Returns the raw value and whether it had to be saturated.
pub fn to_raw(s: &Signal, phys: f64) -> (i64, bool) {
    let (lo, hi) = s.raw_range();
    if phys.is_nan() {
        return (0, true);
    }
    let r = (phys / s.factor).round();
    if r < lo as f64 {
        (lo, true)
    } else if r > hi as f64 {
        (hi, true)
    } else {
        (r as i64, false)
    }
}

/// Raw → physical.
pub fn to_phys(s: &Signal, raw: i64) -> f64 {
    raw as f64 * s.factor
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_consistent() {
        let mut ids = Vec::new();
        for m in MESSAGES {
            ids.push(m.fd_id);
            for k in 0..m.classic_parts() {
                ids.push(m.classic_id + k as u32);
            }
            assert!(m.fd_len() >= FD_HEADER + m.payload_len, "{}", m.name);
            let mut used = vec![0u8; m.payload_len];
            for s in m.signals {
                assert!(
                    matches!(s.bits, 1 | 8 | 16 | 24 | 32),
                    "{}.{}",
                    m.name,
                    s.name
                );
                let nbytes = if s.bits == 1 { 1 } else { s.bits as usize / 8 };
                assert!(
                    s.offset + nbytes <= m.payload_len,
                    "{}.{} beyond payload",
                    m.name,
                    s.name
                );
                // never across a classic part
                assert_eq!(
                    s.offset / CLASSIC_PART,
                    (s.offset + nbytes - 1) / CLASSIC_PART,
                    "{}.{} straddles a classic part",
                    m.name,
                    s.name
                );
                for k in 0..nbytes {
                    let mask = if s.bits == 1 { 1u8 << s.bit } else { 0xFF };
                    assert_eq!(
                        used[s.offset + k] & mask,
                        0,
                        "{}.{} overlaps",
                        m.name,
                        s.name
                    );
                    used[s.offset + k] |= mask;
                }
            }
        }
        for id in &ids {
            assert!(*id < 0x800);
        }
        let mut sorted = ids.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), ids.len(), "identifiers collide");
        assert_eq!(SENSOR.fd_len(), 32);
        assert_eq!(COMMAND.fd_len(), 32);
    }

    #[test]
    fn raw_round_trip_and_sign() {
        let s = SENSOR.signal("Radial0X").unwrap();
        let mut p = [0u8; 27];
        put_raw(&mut p, s, -5);
        assert_eq!(get_raw(&p, s), -5);
        assert_eq!(to_raw(s, 1.0), ((1 << 23) - 1, true));
        assert_eq!(to_raw(s, -12.34e-6), (-1234, false));
        let f = SENSOR.signal("SpeedValid").unwrap();
        put_raw(&mut p, f, 1);
        assert_eq!(get_raw(&p, f), 1);
        assert_eq!(p[0], 0x20);
    }
}
