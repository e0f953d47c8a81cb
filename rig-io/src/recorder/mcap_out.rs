//! A record as an MCAP file (docs/mcap-format.md, "drop records"): protobuf or
//! JSON-Schema channels of scalar fields (Foxglove plots scalars: one field per axis,
//! plane and bearing), the events also as Foxglove's `foxglove.Log` on `/amb/log`, all
//! decoded by Foxglove and the Python `mcap` package without project code, a metadata
//! record `amb_hil.record` (trigger cause and time, pretrigger and posttrigger length,
//! sample rate, rig, drop counter, software version, config hash), the rig config as an
//! attachment.
//!
//! Log time of every message is the sample's rig time in ns; time zero of the record is
//! `trigger_time_s` in the metadata (the trigger sample). Chunks are small (64 KiB) so
//! that a file whose writer was killed is readable up to its last chunk.

use super::inputs::{CommandRecord, TuneRecord, COMMAND_SCHEMA, TUNE_SCHEMA};
use super::proto;
use super::sample::{RecordSample, TRUTH_BEARINGS, TRUTH_UNITS};
use super::window::{RecordSink, TriggerCause};
use crate::bus_health::MAX_CHANNELS;
use crate::convert::{bus_state_name, state_name};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// JSON Schema of a message of `t_s`, `cycle` and the number fields `names`.
fn scalar_schema<S: AsRef<str>>(title: &str, names: &[S], more: &str) -> String {
    let mut p = String::from(r#""t_s":{"type":"number"},"cycle":{"type":"integer"}"#);
    for n in names {
        p.push_str(&format!(r#","{}":{{"type":"number"}}"#, n.as_ref()));
    }
    p.push_str(more);
    format!(
        r#"{{"title":"{title}","type":"object","properties":{{{p}}},"required":["t_s","cycle"]}}"#
    )
}
const SPEED_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"speed_rad_s":{"type":"number"}},"required":["t_s","cycle","speed_rad_s"]}"#;
const STATE_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"state":{"type":"string"},"armed":{"type":"boolean"},"enable_mask":{"type":"integer"},"amp_enabled":{"type":"integer"},"alarms":{"type":"integer"}},"required":["t_s","cycle","state","enable_mask","amp_enabled","alarms"]}"#;
const EVENT_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"kind":{"type":"string"},"text":{"type":"string"}},"required":["t_s","cycle","kind","text"]}"#;

/// Foxglove's `foxglove.Log` JSON Schema (as foxglove-sdk's `schemas/jsonschema/Log.json`
/// has it, without its optional `message_id` and `lineage`): the log channel of both
/// kinds of file, `/amb/log` here, `/controller/log` in `amb sim` files.
pub const LOG_SCHEMA_JSON: &str = r#"{"title":"foxglove.Log","description":"A log message","type":"object","properties":{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"description":"Timestamp of log message"},"level":{"title":"foxglove.LogLevel","description":"Log level","oneOf":[{"title":"UNKNOWN","const":0},{"title":"DEBUG","const":1},{"title":"INFO","const":2},{"title":"WARNING","const":3},{"title":"ERROR","const":4},{"title":"FATAL","const":5}]},"message":{"type":"string","description":"Log message"},"name":{"type":"string","description":"Process or node name"},"file":{"type":"string","description":"Filename"},"line":{"type":"integer","minimum":0,"description":"Line number in the file"}},"required":["timestamp","level","message","name","file","line"]}"#;

/// `foxglove.Log` levels.
pub const LOG_INFO: u8 = 2;
pub const LOG_WARNING: u8 = 3;
pub const LOG_ERROR: u8 = 4;

/// The one table of how an event kind (of a record's `/amb/events` or an `amb sim`
/// file's `/controller/events`) is logged: its `foxglove.Log` level and the `name` of
/// what raised it (`controller`, `scenario` or `recorder`).
pub fn log_level_and_name(kind: &str) -> (u8, &'static str) {
    let name = if kind.starts_with("scenario-") {
        "scenario"
    } else if matches!(kind, "trigger" | "trigger-ignored" | "commands-lost") {
        "recorder"
    } else {
        "controller"
    };
    let level = match kind {
        "alarm" | "scenario-refused" => LOG_ERROR,
        "tuning-refused" => LOG_WARNING,
        "drop"
        | "trigger"
        | "trigger-ignored"
        | "commands-lost"
        | "events-lost"
        | "samples-missed"
        | "lift-off-saturation"
        | "drive-disabled"
        | "bus" => LOG_WARNING,
        _ => LOG_INFO,
    };
    (level, name)
}

/// A `foxglove.Log` message of an event: timestamp the rig time `t_ns`, message
/// `<kind>: <text>` (just `<kind>` without text), level and name by
/// [`log_level_and_name`], no source file (`file` empty, `line` 0).
pub struct LogMsg<'a> {
    pub t_ns: u64,
    pub kind: &'a str,
    pub text: &'a str,
}

impl Serialize for LogMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        #[derive(Serialize)]
        struct Time {
            sec: u64,
            nsec: u64,
        }
        let (level, name) = log_level_and_name(self.kind);
        let mut m = s.serialize_map(Some(6))?;
        m.serialize_entry(
            "timestamp",
            &Time {
                sec: self.t_ns / 1_000_000_000,
                nsec: self.t_ns % 1_000_000_000,
            },
        )?;
        m.serialize_entry("level", &level)?;
        m.serialize_entry("message", &LogText(self))?;
        m.serialize_entry("name", name)?;
        m.serialize_entry("file", "")?;
        m.serialize_entry("line", &0u32)?;
        m.end()
    }
}

/// `<kind>: <text>` without building the string.
struct LogText<'a>(&'a LogMsg<'a>);

impl std::fmt::Display for LogText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.text.is_empty() {
            write!(f, "{}", self.0.kind)
        } else {
            write!(f, "{}: {}", self.0.kind, self.0.text)
        }
    }
}

impl Serialize for LogText<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl ToProto for LogMsg<'_> {
    fn to_proto(&self, b: &mut Vec<u8>) {
        let (level, name) = log_level_and_name(self.kind);
        let message: &[&str] = if self.text.is_empty() {
            &[self.kind]
        } else {
            &[self.kind, ": ", self.text]
        };
        proto::log_message(self.t_ns, level, message, name, "", 0, b);
    }
}

/// How a record's messages are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RecordEncoding {
    /// Protobuf with the schema as a FileDescriptorSet ([`super::proto`]); the default:
    /// several times faster to write than JSON and a third of the size.
    #[default]
    Protobuf,
    /// JSON with JSON Schema: text a person can read.
    Json,
}

impl RecordEncoding {
    pub fn parse(s: &str) -> Result<RecordEncoding, String> {
        match s {
            "protobuf" | "proto" => Ok(RecordEncoding::Protobuf),
            "json" => Ok(RecordEncoding::Json),
            other => Err(format!("record encoding `{other}`: protobuf or json")),
        }
    }
}

/// Chunk compression of a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RecordCompression {
    #[default]
    None,
    Lz4,
    Zstd,
}

impl RecordCompression {
    pub fn parse(s: &str) -> Result<RecordCompression, String> {
        match s {
            "none" => Ok(RecordCompression::None),
            "lz4" => Ok(RecordCompression::Lz4),
            "zstd" => Ok(RecordCompression::Zstd),
            other => Err(format!("record compression `{other}`: none, lz4 or zstd")),
        }
    }

    fn mcap(self) -> Option<mcap::Compression> {
        match self {
            RecordCompression::None => None,
            RecordCompression::Lz4 => Some(mcap::Compression::Lz4),
            RecordCompression::Zstd => Some(mcap::Compression::Zstd),
        }
    }
}

/// The protobuf form of a message (field numbers of `amb_hil.proto`).
trait ToProto {
    fn to_proto(&self, b: &mut Vec<u8>);
}

fn head(b: &mut Vec<u8>, t_s: f64, cycle: u64) {
    proto::f64_field(1, t_s, b);
    proto::u64_field(2, cycle, b);
}

impl ToProto for Scalars<'_> {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        for &(_, tag, v) in self.f {
            proto::f64_field(tag, v, b);
        }
        for &(_, tag, v) in self.u {
            proto::u64_field(tag, v, b);
        }
    }
}

impl ToProto for Speed {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        proto::f64_field(3, self.speed_rad_s, b);
    }
}

impl ToProto for StateMsg {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        proto::str_field(3, self.state, b);
        proto::bool_field(4, self.armed, b);
        proto::u64_field(5, self.enable_mask as u64, b);
        proto::u64_field(6, self.amp_enabled as u64, b);
        proto::u64_field(7, self.alarms as u64, b);
    }
}

impl ToProto for EventMsg<'_> {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        proto::str_field(3, self.kind, b);
        proto::str_field(4, self.text, b);
    }
}

impl ToProto for CommandRecord {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        proto::str_field(3, &self.command, b);
        if let Some(v) = self.value {
            proto::f64_field(4, v, b);
        }
        if let Some(p) = &self.pattern {
            proto::str_field(5, p, b);
        }
        if let Some(a) = self.amb {
            proto::u64_field(6, a, b);
        }
        if let Some(a) = &self.axis {
            proto::str_field(7, a, b);
        }
        proto::bool_field(8, self.accepted, b);
    }
}

/// What every record of a run shares.
#[derive(Debug, Clone)]
pub struct RecordInfo {
    pub rig: String,
    pub rig_text: String,
    pub loop_rate_hz: f64,
    pub sample_rate_hz: f64,
    pub pretrigger_s: f64,
    pub record_s: f64,
    /// Names of the control axes in use (`amb0-x`, …) and of the sensor planes.
    pub axis_names: Vec<String>,
    pub plane_names: Vec<String>,
    pub encoding: RecordEncoding,
    pub compression: RecordCompression,
}

/// A message of scalar fields: `t_s`, `cycle`, then each field present, by name
/// (JSON) or tag (protobuf); the per-axis, per-plane and per-bearing messages.
struct Scalars<'a> {
    t_s: f64,
    cycle: u64,
    f: &'a [(&'a str, u32, f64)],
    u: &'a [(&'a str, u32, u64)],
}

impl Serialize for Scalars<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(2 + self.f.len() + self.u.len()))?;
        m.serialize_entry("t_s", &self.t_s)?;
        m.serialize_entry("cycle", &self.cycle)?;
        for (k, _, v) in self.f {
            m.serialize_entry(k, v)?;
        }
        for (k, _, v) in self.u {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// Room for the fields of the largest scalar message (the truth of two bearings).
const MAX_FIELDS: usize = TRUTH_BEARINGS * proto::TRUTH_FIELDS;

#[derive(Serialize)]
struct Speed {
    t_s: f64,
    cycle: u64,
    speed_rad_s: f64,
}

#[derive(Serialize)]
struct StateMsg {
    t_s: f64,
    cycle: u64,
    state: &'static str,
    armed: bool,
    enable_mask: u8,
    amp_enabled: u8,
    alarms: u8,
}

#[derive(Serialize)]
struct EventMsg<'a> {
    t_s: f64,
    cycle: u64,
    kind: &'a str,
    text: &'a str,
}

/// position, sensor, current command, current measured, speed, state, events,
/// commands, plant truth, log, bus health, tuning, excitation.
const CHANNELS: usize = 13;
/// The tuning channel's index: JSON in either encoding (a change is rare and is read
/// back exactly from its words).
const TUNING: usize = 11;
/// The excitation channel's index (JSON in either encoding).
const EXCITATION: usize = 12;

/// Fields of the largest `/bus/health` message: fault, channels, every channel's.
const BUS_MSG_FIELDS: usize = 2 + MAX_CHANNELS * proto::BUS_QUANTITIES.len();

struct Open {
    w: Writer<BufWriter<File>>,
    path: PathBuf,
    ch: [u16; CHANNELS],
    seq: u32,
    last_state: Option<(u8, u8)>,
    /// Each channel's state code and the fault flag of the last sample with bus health.
    last_bus: Option<([u8; MAX_CHANNELS], bool)>,
    samples: u64,
}

/// Writes records; one file per `start` … `finish`.
pub struct McapRecorder {
    info: RecordInfo,
    open: Option<Open>,
    next: Option<(u64, PathBuf)>,
    buf: Vec<u8>,
    /// Files finished: (drop number, path, samples, end reason).
    pub finished: Vec<(u64, PathBuf, u64, String)>,
    drop_number: u64,
}

impl McapRecorder {
    pub fn new(info: RecordInfo) -> McapRecorder {
        McapRecorder {
            info,
            open: None,
            next: None,
            buf: Vec::with_capacity(512),
            finished: Vec::new(),
            drop_number: 0,
        }
    }

    /// The file (and drop number) the next `start` writes.
    pub fn set_next(&mut self, number: u64, path: &Path) {
        self.next = Some((number, path.to_path_buf()));
    }

    fn put<T: Serialize + ToProto>(&mut self, k: usize, t_s: f64, m: &T) -> Result<(), String> {
        if self.open.is_none() {
            return Ok(());
        }
        self.buf.clear();
        match self.info.encoding {
            RecordEncoding::Protobuf => m.to_proto(&mut self.buf),
            RecordEncoding::Json => {
                serde_json::to_writer(&mut self.buf, m).map_err(|e| e.to_string())?
            }
        }
        self.write_buf(k, t_s)
    }

    /// One JSON message on channel `k`, whatever the file's encoding.
    fn put_json<T: Serialize>(&mut self, k: usize, t_s: f64, m: &T) -> Result<(), String> {
        if self.open.is_none() {
            return Ok(());
        }
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, m).map_err(|e| e.to_string())?;
        self.write_buf(k, t_s)
    }

    /// The encoded message in `buf` on channel `k` at `t_s`, the next sequence number.
    fn write_buf(&mut self, k: usize, t_s: f64) -> Result<(), String> {
        let Some(o) = self.open.as_mut() else {
            return Ok(());
        };
        o.seq = o.seq.wrapping_add(1);
        let t_ns = (t_s.max(0.0) * 1e9).round() as u64;
        o.w.write_to_known_channel(
            &MessageHeader {
                channel_id: o.ch[k],
                sequence: o.seq,
                log_time: t_ns,
                publish_time: t_ns,
            },
            &self.buf,
        )
        .map_err(|e| format!("{}: {e}", o.path.display()))
    }

    /// One per-axis message on channel `k`: `values[i]` as the field `names[i]`.
    fn axes(
        &mut self,
        k: usize,
        s: &RecordSample,
        names: &[&'static str; 5],
        values: &[f64],
    ) -> Result<(), String> {
        let mut f = [("", 0u32, 0.0f64); 5];
        let n = values.len().min(5);
        for (i, slot) in f.iter_mut().enumerate().take(n) {
            *slot = (names[i], proto::AXIS_TAG + i as u32, values[i]);
        }
        let m = Scalars {
            t_s: s.time_s,
            cycle: s.cycle,
            f: &f[..n],
            u: &[],
        };
        self.put(k, s.time_s, &m)
    }

    fn sample(&mut self, s: &RecordSample) -> Result<(), String> {
        let na = self.info.axis_names.len().min(s.position_m.len());
        let np = self
            .info
            .plane_names
            .len()
            .min(s.sensor_m.len())
            .min(proto::PLANE_FIELDS.len() / 2);
        let (t, c) = (s.time_s, s.cycle);
        self.axes(0, s, &proto::POSITION_FIELDS, &s.position_m[..na])?;
        let mut f = [("", 0u32, 0.0f64); 5];
        for j in 0..np {
            for k in 0..2 {
                let i = 2 * j + k;
                f[i] = (
                    proto::PLANE_FIELDS[i],
                    proto::PLANE_TAG + i as u32,
                    s.sensor_m[j][k],
                );
            }
        }
        f[2 * np] = ("axial_m", 4, s.axial_m);
        self.put(
            1,
            t,
            &Scalars {
                t_s: t,
                cycle: c,
                f: &f[..2 * np + 1],
                u: &[("valid", 5, s.valid as u64)],
            },
        )?;
        for (cmd, ok) in s.commands.iter().flatten() {
            self.put(7, t, &CommandRecord::new(t, c, *cmd, *ok))?;
        }
        if s.commands_lost > 0 {
            let text = format!("{} operator commands not recorded", s.commands_lost);
            self.event(s, "commands-lost", &text)?;
        }
        for e in s.tunes.iter().flatten() {
            let r = TuneRecord::new(t, c, e);
            self.put_json(TUNING, t, &r)?;
            let kind = if e.accepted {
                "tuning"
            } else {
                "tuning-refused"
            };
            let text = format!("{}: {}", r.change, r.result);
            self.event(s, kind, &text)?;
        }
        if s.excitation.is_some() || s.excitation_start.is_some() {
            let axis = s
                .excitation_start
                .map(|x| x.axis as u8)
                .or(s.excitation.map(|x| x.0))
                .unwrap_or(0);
            let r = super::inputs::ExcitationRecord {
                t_s: t,
                cycle: c,
                axis,
                excitation_a: s.excitation.map(|x| x.1),
                output_a: s
                    .excitation
                    .and_then(|x| s.current_cmd_a.get(x.0 as usize).copied()),
                start: s.excitation_start,
            };
            self.put_json(EXCITATION, t, &r)?;
            if let Some(x) = &s.excitation_start {
                let text = format!(
                    "excitation on axis {}: {} A peak, {:?}",
                    x.axis, x.amplitude_a, x.shape
                );
                self.event(s, "excitation", &text)?;
            }
        }
        if s.tunes_lost > 0 {
            let text = format!("{} tuning changes not recorded", s.tunes_lost);
            self.event(s, "commands-lost", &text)?;
        }
        if let Some(truth) = &s.truth {
            let nb = (s.truth_bearings as usize).min(truth.len());
            let names = proto::truth_field_names();
            let mut f = [("", 0u32, 0.0f64); MAX_FIELDS];
            let mut n = 0;
            for (b, tr) in truth[..nb].iter().enumerate() {
                let base = b * proto::TRUTH_FIELDS;
                let mut put = |j: usize, v: f64| {
                    f[n] = (
                        names[base + j].as_str(),
                        proto::TRUTH_TAG + (base + j) as u32,
                        v,
                    );
                    n += 1;
                };
                let q = [
                    tr.normal_force_n,
                    tr.tangential_force_n,
                    tr.penetration_m,
                    tr.race_speed_rad_s,
                    tr.x_m,
                    tr.y_m,
                    tr.peak_force_n,
                ];
                for (j, v) in q.into_iter().enumerate() {
                    put(j, v);
                }
                // Units as the bearing has them (none for rolling bearings and bushings).
                let units = (tr.units as usize).min(TRUTH_UNITS);
                let nq = proto::TRUTH_QUANTITIES.len();
                for k in 0..units {
                    put(nq + k, tr.unit_force_n[k]);
                }
                for k in 0..units {
                    put(nq + TRUTH_UNITS + k, tr.roller_speed_rad_s[k]);
                }
            }
            self.put(
                8,
                t,
                &Scalars {
                    t_s: t,
                    cycle: c,
                    f: &f[..n],
                    u: &[],
                },
            )?;
        }
        self.axes(2, s, &proto::CURRENT_FIELDS, &s.current_cmd_a[..na])?;
        self.axes(3, s, &proto::CURRENT_FIELDS, &s.current_meas_a[..na])?;
        self.put(
            4,
            t,
            &Speed {
                t_s: t,
                cycle: c,
                speed_rad_s: s.speed_rad_s,
            },
        )?;
        let st = (s.state, s.alarms);
        let changed = self.open.as_ref().is_none_or(|o| o.last_state != Some(st));
        // state every sample would double the file; on change and every 0.1 s
        let every = (self.info.sample_rate_hz / 10.0).max(1.0) as u64;
        let periodic = self
            .open
            .as_ref()
            .is_some_and(|o| o.samples.is_multiple_of(every));
        if changed || periodic {
            self.put(
                5,
                t,
                &StateMsg {
                    t_s: t,
                    cycle: c,
                    state: state_name(s.state),
                    armed: s.armed,
                    enable_mask: s.enable_mask,
                    amp_enabled: s.amp_enabled,
                    alarms: s.alarms,
                },
            )?;
        }
        if changed {
            if let Some((old_state, old_alarms)) = self.open.as_ref().and_then(|o| o.last_state) {
                if old_state != s.state {
                    let text = format!("{} -> {}", state_name(old_state), state_name(s.state));
                    self.event(s, "state", &text)?;
                }
                if s.alarms & !old_alarms != 0 {
                    let text = format!("{}", amb_controller::AlarmFlags(s.alarms & !old_alarms));
                    self.event(s, "alarm", &text)?;
                }
            }
        }
        self.bus(s)?;
        if let Some(o) = self.open.as_mut() {
            o.last_state = Some(st);
            o.samples += 1;
        }
        Ok(())
    }

    /// The sample's bus health on `/bus/health` (when the link reported it), and a
    /// `bus` event when a channel's state or the fault changes (or is not healthy at
    /// the record's first sample).
    fn bus(&mut self, s: &RecordSample) -> Result<(), String> {
        if s.bus.is_none() && !s.bus_fault {
            return Ok(());
        }
        let chans = s.bus.as_ref().map_or(&[][..], |b| b.channels());
        let names = proto::bus_field_names();
        let nq = proto::BUS_QUANTITIES.len();
        let mut u = [("", 0u32, 0u64); BUS_MSG_FIELDS];
        u[0] = ("fault", 3, s.bus_fault as u64);
        u[1] = ("channels", 4, chans.len() as u64);
        let mut n = 2;
        let mut states = [0u8; MAX_CHANNELS];
        for (c, h) in chans.iter().enumerate() {
            states[c] = h.state.code();
            let q = [
                u64::from(h.state.code()),
                u64::from(h.tx_errors),
                u64::from(h.rx_errors),
                h.error_frames,
                h.bus_errors,
                u64::from(h.bus_off_count),
                u64::from(h.restarts),
                h.tx_queue_full,
                h.rx_overruns,
                h.controller_overflows,
            ];
            for (j, v) in q.into_iter().enumerate() {
                let i = c * nq + j;
                u[n] = (names[i].as_str(), proto::BUS_TAG + i as u32, v);
                n += 1;
            }
        }
        let (t, cy) = (s.time_s, s.cycle);
        self.put(
            10,
            t,
            &Scalars {
                t_s: t,
                cycle: cy,
                f: &[],
                u: &u[..n],
            },
        )?;
        let prev = self.open.as_ref().and_then(|o| o.last_bus);
        let counters = |c: usize| {
            chans
                .get(c)
                .map(|h| format!(" (TX errors {}, RX errors {})", h.tx_errors, h.rx_errors))
                .unwrap_or_default()
        };
        for c in 0..chans.len() {
            let text = match prev {
                Some((p, _)) if p[c] != states[c] => format!(
                    "channel {c} {} -> {}{}",
                    bus_state_name(p[c]),
                    bus_state_name(states[c]),
                    counters(c)
                ),
                None if states[c] != 0 => format!(
                    "channel {c} {} at the record's start{}",
                    bus_state_name(states[c]),
                    counters(c)
                ),
                _ => continue,
            };
            self.event(s, "bus", &text)?;
        }
        let was_fault = prev.is_some_and(|(_, f)| f);
        if s.bus_fault != was_fault {
            let text = if s.bus_fault {
                "fault: the bus alarm's condition ([bus.faults])"
            } else {
                "fault over (the bus alarm stays latched until reset)"
            };
            self.event(s, "bus", text)?;
        }
        if let Some(o) = self.open.as_mut() {
            o.last_bus = Some((states, s.bus_fault));
        }
        Ok(())
    }

    /// An event on `/amb/events` and, for Foxglove's Log panel, on `/amb/log`.
    fn event(&mut self, s: &RecordSample, kind: &str, text: &str) -> Result<(), String> {
        self.put(
            6,
            s.time_s,
            &EventMsg {
                t_s: s.time_s,
                cycle: s.cycle,
                kind,
                text,
            },
        )?;
        let t_ns = (s.time_s.max(0.0) * 1e9).round() as u64;
        self.put(9, s.time_s, &LogMsg { t_ns, kind, text })
    }

    fn open_file(
        &mut self,
        cause: TriggerCause,
        trigger: &RecordSample,
        pre: usize,
    ) -> Result<(), String> {
        let (number, path) = self
            .next
            .take()
            .ok_or("recorder: no file chosen for the record")?;
        let f =
            File::create(&path).map_err(|e| format!("{}: cannot create: {e}", path.display()))?;
        let mut w = WriteOptions::new()
            .profile("")
            .library(format!("amb-hil {}", env!("CARGO_PKG_VERSION")))
            // Uncompressed by default: the writer then takes ~2.5× less CPU than with
            // LZ4 (whose per-write frame overhead and content checksum dominate), and on
            // a two-core rig PC that is CPU the control loop keeps.
            .compression(self.info.compression.mcap())
            .chunk_size(Some(64 * 1024))
            .create(BufWriter::new(f))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let e = |e: mcap::McapError| format!("{}: {e}", path.display());
        let desc = proto::descriptor_set();
        let (enc, msg_enc) = match self.info.encoding {
            RecordEncoding::Protobuf => ("protobuf", "protobuf"),
            RecordEncoding::Json => ("jsonschema", "json"),
        };
        let mut schema = |name: &str, json: &str| {
            let data: &[u8] = match self.info.encoding {
                RecordEncoding::Protobuf => &desc,
                RecordEncoding::Json => json.as_bytes(),
            };
            w.add_schema(name, enc, data).map_err(e)
        };
        let sa = schema(
            proto::AXIS_POSITIONS,
            &scalar_schema(proto::AXIS_POSITIONS, &proto::POSITION_FIELDS, ""),
        )?;
        let si = schema(
            proto::AXIS_CURRENTS,
            &scalar_schema(proto::AXIS_CURRENTS, &proto::CURRENT_FIELDS, ""),
        )?;
        let sv = schema(proto::SPEED, SPEED_SCHEMA)?;
        let ss = schema(proto::CONTROLLER_STATE, STATE_SCHEMA)?;
        let se = schema(proto::EVENT, EVENT_SCHEMA)?;
        let sn = schema(
            proto::SENSOR_SAMPLE,
            &scalar_schema(
                proto::SENSOR_SAMPLE,
                &proto::PLANE_FIELDS,
                r#","axial_m":{"type":"number"},"valid":{"type":"integer"}"#,
            ),
        )?;
        let sc = schema(proto::OPERATOR_COMMAND, COMMAND_SCHEMA)?;
        let st = schema(
            proto::BEARING_TRUTH,
            &scalar_schema(proto::BEARING_TRUTH, proto::truth_field_names(), ""),
        )?;
        let bus_names: Vec<&str> = ["fault", "channels"]
            .into_iter()
            .chain(proto::bus_field_names().iter().map(String::as_str))
            .collect();
        let sb = schema(
            proto::BUS_HEALTH,
            &scalar_schema(proto::BUS_HEALTH, &bus_names, ""),
        )?;
        let stu = w
            .add_schema("amb_hil.TuneChange", "jsonschema", TUNE_SCHEMA.as_bytes())
            .map_err(e)?;
        let sx = w
            .add_schema(
                "amb_hil.Excitation",
                "jsonschema",
                super::inputs::EXCITATION_SCHEMA.as_bytes(),
            )
            .map_err(e)?;
        let log_desc = proto::log_descriptor_set();
        let sl = w
            .add_schema(
                proto::FOXGLOVE_LOG,
                enc,
                match self.info.encoding {
                    RecordEncoding::Protobuf => &log_desc,
                    RecordEncoding::Json => LOG_SCHEMA_JSON.as_bytes(),
                },
            )
            .map_err(e)?;
        let mut axes_meta = BTreeMap::new();
        axes_meta.insert("axes".to_string(), self.info.axis_names.join(","));
        let mut plane_meta = BTreeMap::new();
        let planes: Vec<String> = self
            .info
            .plane_names
            .iter()
            .flat_map(|p| [format!("{p}-x"), format!("{p}-y")])
            .collect();
        plane_meta.insert("axes".to_string(), planes.join(","));
        let none = BTreeMap::new();
        let ch = [
            w.add_channel(sa, "/amb/position", msg_enc, &axes_meta)
                .map_err(e)?,
            w.add_channel(sn, "/amb/sensor", msg_enc, &plane_meta)
                .map_err(e)?,
            w.add_channel(si, "/amb/current_command", msg_enc, &axes_meta)
                .map_err(e)?,
            w.add_channel(si, "/amb/current_measured", msg_enc, &axes_meta)
                .map_err(e)?,
            w.add_channel(sv, "/amb/speed", msg_enc, &none).map_err(e)?,
            w.add_channel(ss, "/amb/state", msg_enc, &none).map_err(e)?,
            w.add_channel(se, "/amb/events", msg_enc, &none)
                .map_err(e)?,
            w.add_channel(sc, "/amb/commands", msg_enc, &none)
                .map_err(e)?,
            w.add_channel(st, "/plant/bearing_truth", msg_enc, &none)
                .map_err(e)?,
            w.add_channel(sl, "/amb/log", msg_enc, &none).map_err(e)?,
            w.add_channel(sb, "/bus/health", msg_enc, &none)
                .map_err(e)?,
            w.add_channel(stu, "/amb/tuning", "json", &none)
                .map_err(e)?,
            w.add_channel(sx, "/amb/excitation", "json", &none)
                .map_err(e)?,
        ];
        let mut meta = BTreeMap::new();
        let i = &self.info;
        meta.insert("trigger_cause".into(), cause.name());
        meta.insert("trigger_time_s".into(), format!("{:?}", trigger.time_s));
        meta.insert("trigger_cycle".into(), format!("{}", trigger.cycle));
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        meta.insert("trigger_wall_time_unix_ns".into(), format!("{wall}"));
        meta.insert("pretrigger_s".into(), format!("{}", i.pretrigger_s));
        meta.insert(
            "posttrigger_s".into(),
            format!("{}", i.record_s - i.pretrigger_s),
        );
        meta.insert("pretrigger_samples".into(), format!("{pre}"));
        meta.insert("sample_rate_hz".into(), format!("{}", i.sample_rate_hz));
        meta.insert("loop_rate_hz".into(), format!("{}", i.loop_rate_hz));
        meta.insert("rig".into(), i.rig.clone());
        meta.insert("drop_counter".into(), format!("{number}"));
        meta.insert("software_version".into(), env!("CARGO_PKG_VERSION").into());
        meta.insert("config_sha256".into(), sha256_hex(i.rig_text.as_bytes()));
        w.write_metadata(&Metadata {
            name: "amb_hil.record".into(),
            metadata: meta,
        })
        .map_err(e)?;
        w.attach(&Attachment {
            log_time: 0,
            create_time: 0,
            name: "rig.toml".into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Borrowed(i.rig_text.as_bytes()),
        })
        .map_err(e)?;
        self.drop_number = number;
        self.open = Some(Open {
            w,
            path,
            ch,
            seq: 0,
            last_state: None,
            last_bus: None,
            samples: 0,
        });
        Ok(())
    }
}

/// SHA-256 of bytes, hex.
pub fn sha256_hex(b: &[u8]) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(b);
    d.iter().map(|x| format!("{x:02x}")).collect()
}

impl RecordSink<RecordSample> for McapRecorder {
    fn start(
        &mut self,
        cause: TriggerCause,
        pre: &[RecordSample],
        trigger: &RecordSample,
    ) -> Result<(), String> {
        self.open_file(cause, trigger, pre.len())?;
        for s in pre {
            self.sample(s)?;
        }
        self.sample(trigger)?;
        self.event(trigger, "trigger", &cause.name())
    }

    fn append(&mut self, s: &RecordSample) -> Result<(), String> {
        self.sample(s)
    }

    fn note_trigger(&mut self, cause: TriggerCause, at: &RecordSample) -> Result<(), String> {
        self.event(
            at,
            "trigger-ignored",
            &format!("{} (a record is running)", cause.name()),
        )
    }

    fn finish(&mut self, reason: &str) -> Result<(), String> {
        let Some(mut o) = self.open.take() else {
            return Ok(());
        };
        let samples = o.samples;
        let path = o.path.clone();
        let mut meta = BTreeMap::new();
        meta.insert("end_reason".to_string(), reason.to_string());
        meta.insert("samples".to_string(), format!("{samples}"));
        o.w.write_metadata(&Metadata {
            name: "amb_hil.record_end".into(),
            metadata: meta,
        })
        .map_err(|e| format!("{}: {e}", path.display()))?;
        o.w.finish()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        self.finished
            .push((self.drop_number, path, samples, reason.to_string()));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::replay;
    use crate::recorder::sample::BearingTruth;

    /// Samples whose every value is a different odd float (not round in decimal), a
    /// planetary bearing with 6 units beside a rolling one, commands and a state change.
    pub(super) fn samples() -> Vec<RecordSample> {
        let v = |i: usize, k: usize| (i as f64 + 1.0) * 1.000_000_1e-5 * (k as f64 + 0.3).powi(3);
        (0..40)
            .map(|i| {
                let mut s = RecordSample {
                    cycle: 1000 + i as u64,
                    time_s: (1000 + i) as f64 * 1e-4,
                    axial_m: -v(i, 99),
                    valid: 0x3F & !(i as u8 % 3),
                    speed_rad_s: 3_141.592_653_589_793 - v(i, 7),
                    enable_mask: 0x0F,
                    amp_enabled: 0x0F,
                    state: if i < 20 { 3 } else { 4 },
                    armed: true,
                    ..RecordSample::default()
                };
                for j in 0..2 {
                    s.sensor_m[j] = [v(i, 2 * j), -v(i, 2 * j + 1)];
                }
                for k in 0..5 {
                    s.position_m[k] = v(i, 10 + k) - 1e-6;
                    s.current_cmd_a[k] = -v(i, 20 + k) * 1e5;
                    s.current_meas_a[k] = v(i, 30 + k) * 1e5;
                }
                if i == 3 {
                    s.add_command(
                        amb_controller::OperatorCommand::Spin {
                            speed_rad_s: 2_094.395_102_393_195_4,
                        },
                        true,
                    );
                }
                let mut rolling = BearingTruth {
                    normal_force_n: v(i, 40) * 1e7,
                    tangential_force_n: v(i, 41) * 1e6,
                    penetration_m: v(i, 42) * 1e-3,
                    race_speed_rad_s: v(i, 43) * 1e5,
                    x_m: -v(i, 44),
                    y_m: v(i, 45),
                    peak_force_n: v(i, 46) * 1e7,
                    ..BearingTruth::default()
                };
                let mut planetary = rolling;
                rolling.units = 0;
                planetary.units = 6;
                for k in 0..6 {
                    planetary.unit_force_n[k] = v(i, 50 + k) * 1e6;
                    planetary.roller_speed_rad_s[k] = -v(i, 60 + k) * 1e6;
                }
                s.truth = Some([rolling, planetary]);
                s.truth_bearings = 2;
                // Two CAN channels from sample 5 on; channel 1 goes bus-off at 20
                // (the fault with it), back at 30.
                if i >= 5 {
                    use crate::bus_health::{BusHealth, BusState, ChannelsHealth};
                    let off = (20..30).contains(&i);
                    let ch0 = BusHealth {
                        tx_errors: i as u8,
                        error_frames: 70_000 + i as u64,
                        rx_overruns: 3,
                        ..BusHealth::default()
                    };
                    let ch1 = BusHealth {
                        state: if off {
                            BusState::BusOff
                        } else {
                            BusState::ErrorActive
                        },
                        tx_errors: if off { 255 } else { 0 },
                        rx_errors: 7,
                        bus_off_count: (i >= 20) as u32,
                        restarts: (i >= 30) as u32,
                        tx_queue_full: 1 << 40,
                        bus_errors: 12,
                        controller_overflows: 2,
                        ..BusHealth::default()
                    };
                    s.bus = Some(ChannelsHealth::of(&[ch0, ch1]));
                    s.bus_fault = off;
                }
                s
            })
            .collect()
    }

    pub(super) fn write(encoding: RecordEncoding, path: &Path, samples: &[RecordSample]) {
        let mut r = McapRecorder::new(RecordInfo {
            rig: "test".into(),
            rig_text: "[rig]\nname = \"test\"\n".into(),
            loop_rate_hz: 10_000.0,
            sample_rate_hz: 10_000.0,
            pretrigger_s: 0.001,
            record_s: 0.004,
            axis_names: ["a-x", "a-y", "b-x", "b-y", "axial"]
                .map(String::from)
                .to_vec(),
            plane_names: vec!["p".into(), "q".into()],
            encoding,
            compression: RecordCompression::None,
        });
        r.set_next(1, path);
        r.start(TriggerCause::Drop, &samples[..10], &samples[10])
            .unwrap();
        for s in &samples[11..] {
            r.append(s).unwrap();
        }
        r.finish("test").unwrap();
    }

    #[test]
    fn every_value_reads_back_bit_identical_in_both_encodings() {
        let samples = samples();
        for encoding in [RecordEncoding::Protobuf, RecordEncoding::Json] {
            let path = std::env::temp_dir().join(format!(
                "amb-mcap-out-{}-{encoding:?}.mcap",
                std::process::id()
            ));
            write(encoding, &path, &samples);
            let buf = std::fs::read(&path).unwrap();
            let _ = std::fs::remove_file(&path);
            let rep = replay::read(&buf).unwrap();
            assert_eq!(rep.incomplete_cycles, 0);
            assert_eq!(rep.samples.len(), samples.len());
            assert_eq!(rep.truth.len(), samples.len());
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for ((s, r), t) in samples.iter().zip(&rep.samples).zip(&rep.truth) {
                assert_eq!(r.cycle, s.cycle);
                assert_eq!(r.time_s.to_bits(), s.time_s.to_bits());
                assert_eq!(r.planes, 2);
                let sensor: Vec<f64> = s.sensor_m.iter().flatten().copied().collect();
                assert_eq!(bits(&r.sensor_m), bits(&sensor), "{encoding:?}");
                assert_eq!(r.axial_m.to_bits(), s.axial_m.to_bits());
                assert_eq!(r.valid, s.valid);
                assert_eq!(r.speed_rad_s.to_bits(), s.speed_rad_s.to_bits());
                assert_eq!(bits(&r.position_m), bits(&s.position_m), "{encoding:?}");
                assert_eq!(bits(&r.current_cmd_a), bits(&s.current_cmd_a));
                assert_eq!(bits(&r.current_meas_a), bits(&s.current_meas_a));
                let tr = s.truth.unwrap();
                assert_eq!(t.cycle, s.cycle);
                for (b, tr) in tr.iter().enumerate() {
                    assert_eq!(t.normal_force_n[b].to_bits(), tr.normal_force_n.to_bits());
                    assert_eq!(t.peak_force_n[b].to_bits(), tr.peak_force_n.to_bits());
                    assert_eq!(
                        t.tangential_force_n[b].to_bits(),
                        tr.tangential_force_n.to_bits()
                    );
                    assert_eq!(t.penetration_m[b].to_bits(), tr.penetration_m.to_bits());
                    assert_eq!(
                        t.race_speed_rad_s[b].to_bits(),
                        tr.race_speed_rad_s.to_bits()
                    );
                    assert_eq!(t.x_m[b].to_bits(), tr.x_m.to_bits());
                    assert_eq!(t.y_m[b].to_bits(), tr.y_m.to_bits());
                    let u = tr.units as usize;
                    assert_eq!(bits(&t.unit_force_n[b]), bits(&tr.unit_force_n[..u]));
                    assert_eq!(
                        bits(&t.roller_speed_rad_s[b]),
                        bits(&tr.roller_speed_rad_s[..u])
                    );
                }
            }
            for (s, r) in samples.iter().zip(&rep.samples) {
                assert_eq!(r.bus, s.bus, "{encoding:?} cycle {}", s.cycle);
                assert_eq!(r.bus_fault, s.bus_fault);
            }
            let c = &rep.samples[3].commands;
            assert_eq!(c.len(), 1);
            assert_eq!(
                c[0].value.map(f64::to_bits),
                Some(2_094.395_102_393_195_4_f64.to_bits())
            );
            // The events also on the foxglove.Log channel, one message each.
            let ins = crate::recorder::recover::inspect(&buf).unwrap();
            assert!(ins.topics["/amb/log"] >= 2, "{:?}", ins.topics);
            assert_eq!(ins.topics["/amb/log"], ins.topics["/amb/events"]);
        }
    }

    #[test]
    fn the_log_channel_is_foxglove_log_in_both_encodings() {
        let samples = samples();
        for encoding in [RecordEncoding::Protobuf, RecordEncoding::Json] {
            let path = std::env::temp_dir().join(format!(
                "amb-mcap-log-{}-{encoding:?}.mcap",
                std::process::id()
            ));
            write(encoding, &path, &samples);
            let buf = std::fs::read(&path).unwrap();
            let _ = std::fs::remove_file(&path);
            let mut logs = Vec::new();
            for m in mcap::MessageStream::new(&buf).unwrap() {
                let m = m.unwrap();
                if m.channel.topic != "/amb/log" {
                    continue;
                }
                let schema = m.channel.schema.as_ref().unwrap();
                assert_eq!(schema.name, "foxglove.Log");
                let (sec, nsec, level, message, name) = match encoding {
                    RecordEncoding::Json => {
                        assert_eq!(schema.encoding, "jsonschema");
                        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                        for k in ["timestamp", "level", "message", "name", "file", "line"] {
                            assert!(v.get(k).is_some(), "{k}: {v}");
                        }
                        (
                            v["timestamp"]["sec"].as_u64().unwrap(),
                            v["timestamp"]["nsec"].as_u64().unwrap(),
                            v["level"].as_u64().unwrap(),
                            v["message"].as_str().unwrap().to_string(),
                            v["name"].as_str().unwrap().to_string(),
                        )
                    }
                    RecordEncoding::Protobuf => {
                        assert_eq!(schema.encoding, "protobuf");
                        assert_eq!(&schema.data[..], &proto::log_descriptor_set()[..]);
                        let f = proto::wire_fields(&m.data).unwrap();
                        let proto::Wire::Bytes(ts) = &f[&1] else {
                            panic!()
                        };
                        let ts = proto::wire_fields(ts).unwrap();
                        let s = |t: u32| match &f[&t] {
                            proto::Wire::Bytes(b) => String::from_utf8(b.clone()).unwrap(),
                            w => panic!("{w:?}"),
                        };
                        (
                            ts[&1].u64().unwrap(),
                            ts[&2].u64().unwrap(),
                            f[&2].u64().unwrap(),
                            s(3),
                            s(4),
                        )
                    }
                };
                assert_eq!(sec * 1_000_000_000 + nsec, m.log_time);
                logs.push((level, message, name));
            }
            assert!(
                logs.contains(&(
                    LOG_WARNING as u64,
                    "trigger: drop".into(),
                    "recorder".into()
                )),
                "{logs:?}"
            );
            assert!(
                logs.contains(&(
                    LOG_INFO as u64,
                    "state: spinning -> dropped".into(),
                    "controller".into()
                )),
                "{logs:?}"
            );
            for bus in [
                "bus: channel 1 error-active -> bus-off (TX errors 255, RX errors 7)",
                "bus: fault: the bus alarm's condition ([bus.faults])",
                "bus: channel 1 bus-off -> error-active (TX errors 0, RX errors 7)",
                "bus: fault over (the bus alarm stays latched until reset)",
            ] {
                assert!(
                    logs.contains(&(LOG_WARNING as u64, bus.into(), "controller".into())),
                    "{bus}: {logs:?}"
                );
            }
        }
    }
}

#[cfg(test)]
mod layout_tests {
    use super::*;

    /// Every plot path of the shipped Foxglove layout (`/topic.field`) names a scalar
    /// field a record has, and its Log panel shows the `foxglove.Log` channel.
    #[test]
    fn the_foxglove_layout_plots_fields_a_record_has() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/foxglove/drop-record.json"
        ))
        .unwrap();
        let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
        let samples = super::tests::samples();
        let path = std::env::temp_dir().join(format!("amb-layout-{}.mcap", std::process::id()));
        super::tests::write(RecordEncoding::Json, &path, &samples);
        let buf = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let mut seen: BTreeMap<String, (String, serde_json::Value)> = BTreeMap::new();
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap().name.clone();
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            seen.entry(m.channel.topic.clone()).or_insert((schema, v));
        }
        let mut plotted = 0;
        let mut logs = 0;
        for (id, cfg) in layout["configById"].as_object().unwrap() {
            for p in cfg["paths"].as_array().into_iter().flatten() {
                let v = p["value"].as_str().unwrap();
                let (topic, field) = v.split_once('.').unwrap();
                let (_, msg) = seen
                    .get(topic)
                    .unwrap_or_else(|| panic!("{id}: no {topic}"));
                let x = msg
                    .get(field)
                    .unwrap_or_else(|| panic!("{id}: {v} not in {msg}"));
                assert!(x.is_number() || x.is_string(), "{id}: {v} is not a scalar");
                plotted += 1;
            }
            if id.starts_with("RosOut!") {
                let t = cfg["topicToRender"].as_str().unwrap();
                assert_eq!(seen[t].0, proto::FOXGLOVE_LOG, "{id}");
                logs += 1;
            }
        }
        assert!(
            plotted >= 10 && logs == 1,
            "{plotted} paths, {logs} log panels"
        );
    }
}
