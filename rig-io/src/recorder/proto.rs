//! Protobuf encoding of drop records (the default; `--record-encoding json` writes the
//! JSON-Schema form). Each channel's schema record holds a `FileDescriptorSet` of
//! `amb_hil.proto` (proto2), so that Foxglove and the Python `mcap` package (with
//! `mcap-protobuf-support`) decode the messages without project code.
//!
//! Why protobuf: a 10 kHz loop with every channel recorded is ~50 numbers per cycle;
//! formatting them as JSON text cost more than half of the writer's time. Here a double
//! is its 8 bytes. The writer encodes straight into its reused buffer with prost's wire
//! primitives (no message structs, no allocation); the reader decodes with structs that
//! prost derives. Field numbers are the same for both, checked by the round-trip tests.

use prost::encoding::{encode_key, encode_varint, encoded_len_varint, key_len, WireType};
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{
    DescriptorProto, FieldDescriptorProto, FieldOptions, FileDescriptorProto, FileDescriptorSet,
};

/// The messages of `amb_hil.proto`, by schema name.
pub const AXIS_VALUES: &str = "amb_hil.AxisValues";
pub const SENSOR_SAMPLE: &str = "amb_hil.SensorSample";
pub const SPEED: &str = "amb_hil.Speed";
pub const CONTROLLER_STATE: &str = "amb_hil.ControllerState";
pub const EVENT: &str = "amb_hil.Event";
pub const OPERATOR_COMMAND: &str = "amb_hil.OperatorCommand";
pub const BEARING_TRUTH: &str = "amb_hil.BearingTruth";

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

fn packed_len(v: &[f64]) -> usize {
    8 * v.len()
}

/// A packed repeated double (nothing for an empty slice, as protobuf writes it).
pub fn f64s_field(tag: u32, v: &[f64], b: &mut Vec<u8>) {
    if v.is_empty() {
        return;
    }
    encode_key(tag, WireType::LengthDelimited, b);
    encode_varint(packed_len(v) as u64, b);
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
}

/// A `UnitValues { repeated double values = 1; }` element of a repeated field.
pub fn unit_values_field(tag: u32, v: &[f64], b: &mut Vec<u8>) {
    let inner = if v.is_empty() {
        0
    } else {
        key_len(1) + encoded_len_varint(packed_len(v) as u64) + packed_len(v)
    };
    encode_key(tag, WireType::LengthDelimited, b);
    encode_varint(inner as u64, b);
    f64s_field(1, v, b);
}

// ---- reading: derived decoders (proto2: every scalar optional)

#[derive(Clone, PartialEq, prost::Message)]
pub struct AxisValuesMsg {
    #[prost(double, optional, tag = "1")]
    pub t_s: Option<f64>,
    #[prost(uint64, optional, tag = "2")]
    pub cycle: Option<u64>,
    #[prost(double, repeated, packed = "true", tag = "3")]
    pub values: Vec<f64>,
    /// SensorSample only.
    #[prost(double, optional, tag = "4")]
    pub axial_m: Option<f64>,
    #[prost(uint32, optional, tag = "5")]
    pub valid: Option<u32>,
}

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

#[derive(Clone, PartialEq, prost::Message)]
pub struct UnitValuesMsg {
    #[prost(double, repeated, packed = "true", tag = "1")]
    pub values: Vec<f64>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct BearingTruthMsg {
    #[prost(double, optional, tag = "1")]
    pub t_s: Option<f64>,
    #[prost(uint64, optional, tag = "2")]
    pub cycle: Option<u64>,
    #[prost(double, repeated, packed = "true", tag = "3")]
    pub normal_force_n: Vec<f64>,
    #[prost(double, repeated, packed = "true", tag = "4")]
    pub tangential_force_n: Vec<f64>,
    #[prost(double, repeated, packed = "true", tag = "5")]
    pub penetration_m: Vec<f64>,
    #[prost(double, repeated, packed = "true", tag = "6")]
    pub race_speed_rad_s: Vec<f64>,
    #[prost(message, repeated, tag = "7")]
    pub unit_force_n: Vec<UnitValuesMsg>,
    #[prost(message, repeated, tag = "8")]
    pub roller_speed_rad_s: Vec<UnitValuesMsg>,
    #[prost(double, repeated, packed = "true", tag = "9")]
    pub x_m: Vec<f64>,
    #[prost(double, repeated, packed = "true", tag = "10")]
    pub y_m: Vec<f64>,
}

// ---- the schema

enum F {
    Double,
    Doubles,
    U64,
    U32,
    Bool,
    Str,
    Units,
}

fn field(name: &str, number: i32, f: F) -> FieldDescriptorProto {
    let (label, ty, packed) = match f {
        F::Double => (Label::Optional, Type::Double, false),
        F::Doubles => (Label::Repeated, Type::Double, true),
        F::U64 => (Label::Optional, Type::Uint64, false),
        F::U32 => (Label::Optional, Type::Uint32, false),
        F::Bool => (Label::Optional, Type::Bool, false),
        F::Str => (Label::Optional, Type::String, false),
        F::Units => (Label::Repeated, Type::Message, false),
    };
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(label as i32),
        r#type: Some(ty as i32),
        type_name: matches!(f, F::Units).then(|| ".amb_hil.UnitValues".into()),
        options: packed.then(|| FieldOptions {
            packed: Some(true),
            ..Default::default()
        }),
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

/// `amb_hil.proto` as a serialized `FileDescriptorSet` (the schema data of every
/// protobuf channel).
pub fn descriptor_set() -> Vec<u8> {
    use prost::Message;
    let head = || vec![field("t_s", 1, F::Double), field("cycle", 2, F::U64)];
    let with = |mut v: Vec<FieldDescriptorProto>, more: Vec<FieldDescriptorProto>| {
        v.extend(more);
        v
    };
    let messages = vec![
        message(
            "AxisValues",
            with(head(), vec![field("values", 3, F::Doubles)]),
        ),
        message(
            "SensorSample",
            with(
                head(),
                vec![
                    field("values", 3, F::Doubles),
                    field("axial_m", 4, F::Double),
                    field("valid", 5, F::U32),
                ],
            ),
        ),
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
        message("UnitValues", vec![field("values", 1, F::Doubles)]),
        message(
            "BearingTruth",
            with(
                head(),
                vec![
                    field("normal_force_n", 3, F::Doubles),
                    field("tangential_force_n", 4, F::Doubles),
                    field("penetration_m", 5, F::Doubles),
                    field("race_speed_rad_s", 6, F::Doubles),
                    field("unit_force_n", 7, F::Units),
                    field("roller_speed_rad_s", 8, F::Units),
                    field("x_m", 9, F::Doubles),
                    field("y_m", 10, F::Doubles),
                ],
            ),
        ),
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

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn hand_encoded_messages_decode_with_the_derived_structs() {
        let mut b = Vec::new();
        f64_field(1, 0.123_456_789, &mut b);
        u64_field(2, 1 << 40, &mut b);
        f64s_field(3, &[1e-8, -2.5, f64::MAX], &mut b);
        f64_field(4, -3e-5, &mut b);
        u64_field(5, 0x3F, &mut b);
        let m = AxisValuesMsg::decode(b.as_slice()).unwrap();
        assert_eq!(m.t_s, Some(0.123_456_789));
        assert_eq!(m.cycle, Some(1 << 40));
        assert_eq!(m.values, vec![1e-8, -2.5, f64::MAX]);
        assert_eq!(m.axial_m, Some(-3e-5));
        assert_eq!(m.valid, Some(0x3F));

        b.clear();
        f64_field(1, 2.0, &mut b);
        u64_field(2, 7, &mut b);
        f64s_field(3, &[10.0, 20.0], &mut b);
        unit_values_field(7, &[1.0, 2.0, 3.0], &mut b);
        unit_values_field(7, &[], &mut b);
        unit_values_field(8, &[4.0], &mut b);
        f64s_field(9, &[1e-5], &mut b);
        let t = BearingTruthMsg::decode(b.as_slice()).unwrap();
        assert_eq!(t.normal_force_n, vec![10.0, 20.0]);
        assert_eq!(t.unit_force_n.len(), 2);
        assert_eq!(t.unit_force_n[0].values, vec![1.0, 2.0, 3.0]);
        assert!(t.unit_force_n[1].values.is_empty());
        assert_eq!(t.roller_speed_rad_s[0].values, vec![4.0]);
        assert_eq!(t.x_m, vec![1e-5]);

        b.clear();
        str_field(3, "drop", &mut b);
        f64_field(4, 12.5, &mut b);
        bool_field(8, true, &mut b);
        let c = OperatorCommandMsg::decode(b.as_slice()).unwrap();
        assert_eq!(c.command.as_deref(), Some("drop"));
        assert_eq!(c.value, Some(12.5));
        assert_eq!(c.accepted, Some(true));
        assert_eq!(c.pattern, None);
    }

    #[test]
    fn the_descriptor_set_names_every_message() {
        let d = FileDescriptorSet::decode(descriptor_set().as_slice()).unwrap();
        let names: Vec<String> = d.file[0]
            .message_type
            .iter()
            .map(|m| format!("amb_hil.{}", m.name()))
            .collect();
        for n in [
            AXIS_VALUES,
            SENSOR_SAMPLE,
            SPEED,
            CONTROLLER_STATE,
            EVENT,
            OPERATOR_COMMAND,
            BEARING_TRUTH,
        ] {
            assert!(names.iter().any(|x| x == n), "{n}: {names:?}");
        }
    }
}
