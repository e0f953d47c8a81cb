//! Protobuf encoding of drop records (the default; `--record-encoding json` writes the
//! JSON-Schema form). Each channel's schema record holds a `FileDescriptorSet` of
//! `amb_hil.proto` (proto2), so that Foxglove and the Python `mcap` package (with
//! `mcap-protobuf-support`) decode the messages without project code.
//!
//! Why protobuf: a 10 kHz loop with every channel recorded is ~50 numbers per cycle;
//! formatting them as JSON text cost more than half of the writer's time. Here a double
//! is its 8 bytes. The writer encodes straight into its reused buffer with prost's wire
//! primitives (no message structs, no allocation); the reader takes the scalar messages
//! field by tag ([`wire_fields`]) and decodes the others with structs that prost
//! derives. Field numbers are the same for both, checked by the round-trip tests.
//!
//! Every per-axis, per-plane and per-bearing value is a scalar field of its own
//! (`amb0_x_m`, `plane1_y_m`, `bearing0_normal_force_n`, …): Foxglove plots scalar
//! fields. The tags of the per-axis arrays of earlier files (3, and 3–10 of the truth)
//! are not reused. The controller's events also go out as Foxglove's `foxglove.Log`
//! ([`log_descriptor_set`]).

use prost::encoding::{encode_key, encode_varint, encoded_len_varint, key_len, WireType};
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// The messages of `amb_hil.proto`, by schema name.
pub const AXIS_POSITIONS: &str = "amb_hil.AxisPositions";
pub const AXIS_CURRENTS: &str = "amb_hil.AxisCurrents";
pub const SENSOR_SAMPLE: &str = "amb_hil.SensorSample";
pub const SPEED: &str = "amb_hil.Speed";
pub const CONTROLLER_STATE: &str = "amb_hil.ControllerState";
pub const EVENT: &str = "amb_hil.Event";
pub const OPERATOR_COMMAND: &str = "amb_hil.OperatorCommand";
pub const BEARING_TRUTH: &str = "amb_hil.BearingTruth";
pub const BUS_HEALTH: &str = "amb_hil.BusHealth";
/// Foxglove's well-known log message (its own `foxglove/Log.proto`, [`log_descriptor_set`]).
pub const FOXGLOVE_LOG: &str = "foxglove.Log";

// ---- scalar fields: Foxglove plots scalars, so every per-axis, per-plane and
// per-bearing value is a field of its own (no arrays).

/// Per control axis i (as `amb_controller::layout`: radial AMB a has 2a, its x axis, and
/// 2a + 1, y; 4 is the axial axis): the position field of `AxisPositions`.
pub const POSITION_FIELDS: [&str; 5] = ["amb0_x_m", "amb0_y_m", "amb1_x_m", "amb1_y_m", "axial_m"];
/// The current field of `AxisCurrents`, per control axis.
pub const CURRENT_FIELDS: [&str; 5] = ["amb0_x_a", "amb0_y_a", "amb1_x_a", "amb1_y_a", "axial_a"];
/// Tag of the first per-axis field (`amb0_x_*`); axis i has `AXIS_TAG + i`.
pub const AXIS_TAG: u32 = 6;
/// Sensor plane j axis k (the plane's own axes) of `SensorSample`, at `PLANE_TAG + 2j + k`.
pub const PLANE_FIELDS: [&str; 4] = ["plane0_x_m", "plane0_y_m", "plane1_x_m", "plane1_y_m"];
pub const PLANE_TAG: u32 = 6;
/// `BearingTruth`: per backup bearing b (rig order) the fields `bearing<b>_<q>` for q in
/// [`TRUTH_QUANTITIES`], then per planetary unit k `bearing<b>_unit<k>_force_n` and
/// `bearing<b>_unit<k>_roller_speed_rad_s`; bearing b's fields start at tag
/// `TRUTH_TAG + b · TRUTH_FIELDS`.
pub const TRUTH_QUANTITIES: [&str; 7] = [
    "normal_force_n",
    "tangential_force_n",
    "penetration_m",
    "race_speed_rad_s",
    "x_m",
    "y_m",
    "peak_force_n",
];
pub const TRUTH_TAG: u32 = 11;
pub const TRUTH_FIELDS: usize = TRUTH_QUANTITIES.len() + 2 * super::sample::TRUTH_UNITS;

/// `BusHealth` (`/bus/health`): `fault` (tag 3, 0/1: the controller's bus-fault input of
/// the step), `channels` (4), then per CAN channel c the fields `ch<c>_<q>` for q in
/// [`BUS_QUANTITIES`] (unsigned integers; `state` is the code of
/// `rig_io::layout::BUS_STATE_VALUES`) from tag `BUS_TAG + c · BUS_QUANTITIES.len()`.
pub const BUS_QUANTITIES: [&str; 10] = [
    "state",
    "tx_errors",
    "rx_errors",
    "error_frames",
    "bus_errors",
    "bus_offs",
    "restarts",
    "tx_queue_full",
    "rx_overruns",
    "controller_overflows",
];
pub const BUS_TAG: u32 = 5;

/// The names of the per-channel `BusHealth` fields, in tag order (from [`BUS_TAG`]).
pub fn bus_field_names() -> &'static [String] {
    static NAMES: std::sync::LazyLock<Vec<String>> = std::sync::LazyLock::new(|| {
        (0..crate::bus_health::MAX_CHANNELS)
            .flat_map(|c| BUS_QUANTITIES.iter().map(move |q| format!("ch{c}_{q}")))
            .collect()
    });
    &NAMES
}

/// The names of the `BearingTruth` fields, in tag order (bearing 0 from [`TRUTH_TAG`]).
pub fn truth_field_names() -> &'static [String] {
    use super::sample::{TRUTH_BEARINGS, TRUTH_UNITS};
    static NAMES: std::sync::LazyLock<Vec<String>> = std::sync::LazyLock::new(|| {
        let mut v = Vec::new();
        for b in 0..TRUTH_BEARINGS {
            for q in TRUTH_QUANTITIES {
                v.push(format!("bearing{b}_{q}"));
            }
            for k in 0..TRUTH_UNITS {
                v.push(format!("bearing{b}_unit{k}_force_n"));
            }
            for k in 0..TRUTH_UNITS {
                v.push(format!("bearing{b}_unit{k}_roller_speed_rad_s"));
            }
        }
        v
    });
    &NAMES
}

// ---- writing: wire primitives into a reused buffer

pub fn f64_field(tag: u32, v: f64, b: &mut Vec<u8>) {
    encode_key(tag, WireType::SixtyFourBit, b);
    b.extend_from_slice(&v.to_le_bytes());
}

pub fn u64_field(tag: u32, v: u64, b: &mut Vec<u8>) {
    encode_key(tag, WireType::Varint, b);
    encode_varint(v, b);
}

pub fn bool_field(tag: u32, v: bool, b: &mut Vec<u8>) {
    u64_field(tag, v as u64, b);
}

pub fn str_field(tag: u32, v: &str, b: &mut Vec<u8>) {
    encode_key(tag, WireType::LengthDelimited, b);
    encode_varint(v.len() as u64, b);
    b.extend_from_slice(v.as_bytes());
}

/// A proto3 `fixed32` field.
pub fn fixed32_field(tag: u32, v: u32, b: &mut Vec<u8>) {
    encode_key(tag, WireType::ThirtyTwoBit, b);
    b.extend_from_slice(&v.to_le_bytes());
}

/// A `foxglove.Log` message: timestamp (`google.protobuf.Timestamp` of the rig time in
/// ns), level (`foxglove.Log.Level`), message (the concatenation of `message`), name,
/// file, line.
pub fn log_message(
    t_ns: u64,
    level: u8,
    message: &[&str],
    name: &str,
    file: &str,
    line: u32,
    b: &mut Vec<u8>,
) {
    let (sec, nsec) = (t_ns / 1_000_000_000, t_ns % 1_000_000_000);
    let inner = key_len(1) + encoded_len_varint(sec) + key_len(2) + encoded_len_varint(nsec);
    encode_key(1, WireType::LengthDelimited, b);
    encode_varint(inner as u64, b);
    u64_field(1, sec, b);
    u64_field(2, nsec, b);
    u64_field(2, u64::from(level), b);
    encode_key(3, WireType::LengthDelimited, b);
    encode_varint(message.iter().map(|m| m.len()).sum::<usize>() as u64, b);
    for m in message {
        b.extend_from_slice(m.as_bytes());
    }
    str_field(4, name, b);
    str_field(5, file, b);
    fixed32_field(6, line, b);
}

// ---- reading: any message as its fields by tag (the scalar messages), and derived
// decoders for the others

/// One field of a protobuf message as the wire has it.
#[derive(Debug, Clone, PartialEq)]
pub enum Wire {
    Varint(u64),
    Fixed64(u64),
    Fixed32(u32),
    Bytes(Vec<u8>),
}

impl Wire {
    pub fn f64(&self) -> Option<f64> {
        match *self {
            Wire::Fixed64(v) => Some(f64::from_bits(v)),
            _ => None,
        }
    }
    pub fn u64(&self) -> Option<u64> {
        match *self {
            Wire::Varint(v) => Some(v),
            _ => None,
        }
    }
}

/// The fields of a protobuf message by tag (the last one of a tag, as protobuf merges
/// scalars); an error for a message that is not protobuf.
pub fn wire_fields(data: &[u8]) -> Result<std::collections::BTreeMap<u32, Wire>, String> {
    use prost::encoding::{decode_key, decode_varint};
    let mut buf = data;
    let mut out = std::collections::BTreeMap::new();
    let short = || "message ends inside a field".to_string();
    while !buf.is_empty() {
        let (tag, wt) = decode_key(&mut buf).map_err(|e| e.to_string())?;
        let v = match wt {
            WireType::Varint => Wire::Varint(decode_varint(&mut buf).map_err(|e| e.to_string())?),
            WireType::SixtyFourBit => {
                let (x, rest) = buf.split_first_chunk::<8>().ok_or_else(short)?;
                buf = rest;
                Wire::Fixed64(u64::from_le_bytes(*x))
            }
            WireType::ThirtyTwoBit => {
                let (x, rest) = buf.split_first_chunk::<4>().ok_or_else(short)?;
                buf = rest;
                Wire::Fixed32(u32::from_le_bytes(*x))
            }
            WireType::LengthDelimited => {
                let n = decode_varint(&mut buf).map_err(|e| e.to_string())?;
                let n = usize::try_from(n)
                    .ok()
                    .filter(|&n| n <= buf.len())
                    .ok_or_else(short)?;
                let (x, rest) = buf.split_at(n);
                buf = rest;
                Wire::Bytes(x.to_vec())
            }
            other => return Err(format!("field {tag}: wire type {other:?} not used here")),
        };
        out.insert(tag, v);
    }
    Ok(out)
}

// ---- reading: derived decoders (proto2: every scalar optional)

#[derive(Clone, PartialEq, prost::Message)]
pub struct SpeedMsg {
    #[prost(double, optional, tag = "1")]
    pub t_s: Option<f64>,
    #[prost(uint64, optional, tag = "2")]
    pub cycle: Option<u64>,
    #[prost(double, optional, tag = "3")]
    pub speed_rad_s: Option<f64>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ControllerStateMsg {
    #[prost(double, optional, tag = "1")]
    pub t_s: Option<f64>,
    #[prost(uint64, optional, tag = "2")]
    pub cycle: Option<u64>,
    #[prost(string, optional, tag = "3")]
    pub state: Option<String>,
    #[prost(bool, optional, tag = "4")]
    pub armed: Option<bool>,
    #[prost(uint32, optional, tag = "5")]
    pub enable_mask: Option<u32>,
    #[prost(uint32, optional, tag = "6")]
    pub amp_enabled: Option<u32>,
    #[prost(uint32, optional, tag = "7")]
    pub alarms: Option<u32>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct OperatorCommandMsg {
    #[prost(double, optional, tag = "1")]
    pub t_s: Option<f64>,
    #[prost(uint64, optional, tag = "2")]
    pub cycle: Option<u64>,
    #[prost(string, optional, tag = "3")]
    pub command: Option<String>,
    #[prost(double, optional, tag = "4")]
    pub value: Option<f64>,
    #[prost(string, optional, tag = "5")]
    pub pattern: Option<String>,
    #[prost(uint64, optional, tag = "6")]
    pub amb: Option<u64>,
    #[prost(string, optional, tag = "7")]
    pub axis: Option<String>,
    #[prost(bool, optional, tag = "8")]
    pub accepted: Option<bool>,
}

// ---- the schema

enum F {
    Double,
    U64,
    U32,
    Bool,
    Str,
    /// proto3 (foxglove.Log): these without a label of their own.
    I64,
    I32,
    Fixed32,
    Enum(&'static str),
    Message(&'static str),
}

fn field(name: &str, number: i32, f: F) -> FieldDescriptorProto {
    let (ty, type_name) = match f {
        F::Double => (Type::Double, None),
        F::U64 => (Type::Uint64, None),
        F::U32 => (Type::Uint32, None),
        F::Bool => (Type::Bool, None),
        F::Str => (Type::String, None),
        F::I64 => (Type::Int64, None),
        F::I32 => (Type::Int32, None),
        F::Fixed32 => (Type::Fixed32, None),
        F::Enum(t) => (Type::Enum, Some(t.to_string())),
        F::Message(t) => (Type::Message, Some(t.to_string())),
    };
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(Label::Optional as i32),
        r#type: Some(ty as i32),
        type_name,
        ..Default::default()
    }
}

fn message(name: &str, fields: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.into()),
        field: fields,
        ..Default::default()
    }
}

/// Doubles named `names` from tag `first` on.
fn doubles<S: AsRef<str>>(names: &[S], first: u32) -> Vec<FieldDescriptorProto> {
    names
        .iter()
        .zip(first..)
        .map(|(n, t)| field(n.as_ref(), t as i32, F::Double))
        .collect()
}

/// `amb_hil.proto` as a serialized `FileDescriptorSet` (the schema data of every
/// protobuf channel but the log).
pub fn descriptor_set() -> Vec<u8> {
    use prost::Message;
    let head = || vec![field("t_s", 1, F::Double), field("cycle", 2, F::U64)];
    let with = |mut v: Vec<FieldDescriptorProto>, more: Vec<FieldDescriptorProto>| {
        v.extend(more);
        v
    };
    let mut sensor = head();
    sensor.push(field("axial_m", 4, F::Double));
    sensor.push(field("valid", 5, F::U32));
    sensor.extend(doubles(&PLANE_FIELDS, PLANE_TAG));
    let messages = vec![
        message(
            "AxisPositions",
            with(head(), doubles(&POSITION_FIELDS, AXIS_TAG)),
        ),
        message(
            "AxisCurrents",
            with(head(), doubles(&CURRENT_FIELDS, AXIS_TAG)),
        ),
        message("SensorSample", sensor),
        message(
            "Speed",
            with(head(), vec![field("speed_rad_s", 3, F::Double)]),
        ),
        message(
            "ControllerState",
            with(
                head(),
                vec![
                    field("state", 3, F::Str),
                    field("armed", 4, F::Bool),
                    field("enable_mask", 5, F::U32),
                    field("amp_enabled", 6, F::U32),
                    field("alarms", 7, F::U32),
                ],
            ),
        ),
        message(
            "Event",
            with(
                head(),
                vec![field("kind", 3, F::Str), field("text", 4, F::Str)],
            ),
        ),
        message(
            "OperatorCommand",
            with(
                head(),
                vec![
                    field("command", 3, F::Str),
                    field("value", 4, F::Double),
                    field("pattern", 5, F::Str),
                    field("amb", 6, F::U64),
                    field("axis", 7, F::Str),
                    field("accepted", 8, F::Bool),
                ],
            ),
        ),
        message(
            "BearingTruth",
            with(head(), doubles(truth_field_names(), TRUTH_TAG)),
        ),
        message("BusHealth", {
            let mut v = head();
            v.push(field("fault", 3, F::U32));
            v.push(field("channels", 4, F::U32));
            v.extend(
                bus_field_names()
                    .iter()
                    .zip(BUS_TAG..)
                    .map(|(n, t)| field(n, t as i32, F::U64)),
            );
            v
        }),
    ];
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some("amb_hil.proto".into()),
            package: Some("amb_hil".into()),
            message_type: messages,
            syntax: Some("proto2".into()),
            ..Default::default()
        }],
    }
    .encode_to_vec()
}

/// Foxglove's `foxglove/Log.proto` (proto3, with the `google/protobuf/timestamp.proto`
/// it imports) as a serialized `FileDescriptorSet`: the schema of the log channel, so
/// that Foxglove's Log panel shows the controller's events.
pub fn log_descriptor_set() -> Vec<u8> {
    use prost::Message;
    use prost_types::{EnumDescriptorProto, EnumValueDescriptorProto};
    let timestamp = FileDescriptorProto {
        name: Some("google/protobuf/timestamp.proto".into()),
        package: Some("google.protobuf".into()),
        message_type: vec![message(
            "Timestamp",
            vec![field("seconds", 1, F::I64), field("nanos", 2, F::I32)],
        )],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    let levels = ["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"];
    let mut log = message(
        "Log",
        vec![
            field("timestamp", 1, F::Message(".google.protobuf.Timestamp")),
            field("level", 2, F::Enum(".foxglove.Log.Level")),
            field("message", 3, F::Str),
            field("name", 4, F::Str),
            field("file", 5, F::Str),
            field("line", 6, F::Fixed32),
        ],
    );
    log.enum_type = vec![EnumDescriptorProto {
        name: Some("Level".into()),
        value: levels
            .iter()
            .zip(0..)
            .map(|(n, v)| EnumValueDescriptorProto {
                name: Some((*n).into()),
                number: Some(v),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    }];
    let foxglove = FileDescriptorProto {
        name: Some("foxglove/Log.proto".into()),
        package: Some("foxglove".into()),
        dependency: vec!["google/protobuf/timestamp.proto".into()],
        message_type: vec![log],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![timestamp, foxglove],
    }
    .encode_to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn hand_encoded_messages_decode() {
        let mut b = Vec::new();
        f64_field(1, 0.123_456_789, &mut b);
        u64_field(2, 1 << 40, &mut b);
        f64_field(AXIS_TAG, 1e-8, &mut b);
        f64_field(AXIS_TAG + 4, f64::MAX, &mut b);
        f64_field(4, -3e-5, &mut b);
        u64_field(5, 0x3F, &mut b);
        let m = wire_fields(&b).unwrap();
        assert_eq!(m[&1].f64(), Some(0.123_456_789));
        assert_eq!(m[&2].u64(), Some(1 << 40));
        assert_eq!(m[&AXIS_TAG].f64(), Some(1e-8));
        assert_eq!(m[&(AXIS_TAG + 4)].f64(), Some(f64::MAX));
        assert_eq!(m[&4].f64(), Some(-3e-5));
        assert_eq!(m[&5].u64(), Some(0x3F));
        assert!(!m.contains_key(&(AXIS_TAG + 1)));
        // Cut inside a double.
        assert!(wire_fields(&b[..b.len() - 12]).is_err());

        b.clear();
        str_field(3, "drop", &mut b);
        f64_field(4, 12.5, &mut b);
        bool_field(8, true, &mut b);
        let c = OperatorCommandMsg::decode(b.as_slice()).unwrap();
        assert_eq!(c.command.as_deref(), Some("drop"));
        assert_eq!(c.value, Some(12.5));
        assert_eq!(c.accepted, Some(true));
        assert_eq!(c.pattern, None);

        // foxglove.Log: a timestamp message, the level, strings, a fixed32 line.
        b.clear();
        log_message(
            1_500_000_007,
            3,
            &["state", ": ", "dropped -> coast-down"],
            "controller",
            "",
            0,
            &mut b,
        );
        let m = wire_fields(&b).unwrap();
        let Wire::Bytes(ts) = &m[&1] else {
            panic!("{m:?}")
        };
        let ts = wire_fields(ts).unwrap();
        assert_eq!(ts[&1].u64(), Some(1));
        assert_eq!(ts[&2].u64(), Some(500_000_007));
        assert_eq!(m[&2].u64(), Some(3));
        assert_eq!(m[&3], Wire::Bytes(b"state: dropped -> coast-down".to_vec()));
        assert_eq!(m[&6], Wire::Fixed32(0));
    }

    #[test]
    fn the_descriptor_sets_name_every_message_and_field() {
        let d = FileDescriptorSet::decode(descriptor_set().as_slice()).unwrap();
        let names: Vec<String> = d.file[0]
            .message_type
            .iter()
            .map(|m| format!("amb_hil.{}", m.name()))
            .collect();
        for n in [
            AXIS_POSITIONS,
            AXIS_CURRENTS,
            SENSOR_SAMPLE,
            SPEED,
            CONTROLLER_STATE,
            EVENT,
            OPERATOR_COMMAND,
            BEARING_TRUTH,
            BUS_HEALTH,
        ] {
            assert!(names.iter().any(|x| x == n), "{n}: {names:?}");
        }
        // No repeated field anywhere: every value is a scalar Foxglove can plot.
        for m in &d.file[0].message_type {
            for f in &m.field {
                assert_eq!(f.label(), Label::Optional, "{}.{}", m.name(), f.name());
            }
            let mut tags: Vec<i32> = m.field.iter().map(|f| f.number()).collect();
            tags.sort();
            tags.dedup();
            assert_eq!(tags.len(), m.field.len(), "{}: a tag twice", m.name());
        }
        let truth = d.file[0]
            .message_type
            .iter()
            .find(|m| m.name() == "BearingTruth")
            .unwrap();
        let f = |n: &str| {
            truth
                .field
                .iter()
                .find(|f| f.name() == n)
                .map(|f| f.number())
        };
        assert_eq!(f("bearing0_normal_force_n"), Some(TRUTH_TAG as i32));
        assert_eq!(
            f("bearing1_unit5_roller_speed_rad_s"),
            Some((TRUTH_TAG as usize + 2 * TRUTH_FIELDS - 1) as i32)
        );

        let l = FileDescriptorSet::decode(log_descriptor_set().as_slice()).unwrap();
        assert_eq!(l.file[1].package(), "foxglove");
        let log = &l.file[1].message_type[0];
        assert_eq!(log.name(), "Log");
        let fields: Vec<(&str, i32)> = log.field.iter().map(|f| (f.name(), f.number())).collect();
        assert_eq!(
            fields,
            [
                ("timestamp", 1),
                ("level", 2),
                ("message", 3),
                ("name", 4),
                ("file", 5),
                ("line", 6)
            ]
        );
    }
}
