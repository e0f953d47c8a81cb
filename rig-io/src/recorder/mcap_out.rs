//! A record as an MCAP file (docs/mcap-format.md, "drop records"): JSON-Schema channels
//! that Foxglove and the Python `mcap` package decode without project code, a metadata
//! record `amb_hil.record` (trigger cause and time, pretrigger and posttrigger length,
//! sample rate, rig, drop counter, software version, config hash), the rig config as an
//! attachment.
//!
//! Log time of every message is the sample's rig time in ns; time zero of the record is
//! `trigger_time_s` in the metadata (the trigger sample). Chunks are small (64 KiB) so
//! that a file whose writer was killed is readable up to its last chunk.

use super::inputs::{CommandRecord, COMMAND_SCHEMA};
use super::proto;
use super::sample::{RecordSample, TRUTH_BEARINGS, TRUTH_UNITS};
use super::window::{RecordSink, TriggerCause};
use crate::convert::state_name;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

const AXES_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"values":{"type":"array","items":{"type":"number"}}},"required":["t_s","cycle","values"]}"#;
const SENSOR_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"values":{"type":"array","items":{"type":"number"}},"axial_m":{"type":"number"},"valid":{"type":"integer"}},"required":["t_s","cycle","values"]}"#;
const TRUTH_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"normal_force_n":{"type":"array","items":{"type":"number"}},"tangential_force_n":{"type":"array","items":{"type":"number"}},"penetration_m":{"type":"array","items":{"type":"number"}},"race_speed_rad_s":{"type":"array","items":{"type":"number"}},"unit_force_n":{"type":"array","items":{"type":"array","items":{"type":"number"}}},"roller_speed_rad_s":{"type":"array","items":{"type":"array","items":{"type":"number"}}},"x_m":{"type":"array","items":{"type":"number"}},"y_m":{"type":"array","items":{"type":"number"}}},"required":["t_s","cycle","normal_force_n","race_speed_rad_s","x_m","y_m"]}"#;
const SPEED_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"speed_rad_s":{"type":"number"}},"required":["t_s","cycle","speed_rad_s"]}"#;
const STATE_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"state":{"type":"string"},"armed":{"type":"boolean"},"enable_mask":{"type":"integer"},"amp_enabled":{"type":"integer"},"alarms":{"type":"integer"}},"required":["t_s","cycle","state","enable_mask","amp_enabled","alarms"]}"#;
const EVENT_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"kind":{"type":"string"},"text":{"type":"string"}},"required":["t_s","cycle","kind","text"]}"#;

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

impl ToProto for Axes<'_> {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        proto::f64s_field(3, self.values, b);
    }
}

impl ToProto for Sensor<'_> {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        proto::f64s_field(3, self.values, b);
        proto::f64_field(4, self.axial_m, b);
        proto::u64_field(5, self.valid as u64, b);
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

impl ToProto for Truth<'_> {
    fn to_proto(&self, b: &mut Vec<u8>) {
        head(b, self.t_s, self.cycle);
        proto::f64s_field(3, self.normal_force_n, b);
        proto::f64s_field(4, self.tangential_force_n, b);
        proto::f64s_field(5, self.penetration_m, b);
        proto::f64s_field(6, self.race_speed_rad_s, b);
        for u in self.unit_force_n {
            proto::unit_values_field(7, u, b);
        }
        for u in self.roller_speed_rad_s {
            proto::unit_values_field(8, u, b);
        }
        proto::f64s_field(9, self.x_m, b);
        proto::f64s_field(10, self.y_m, b);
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

#[derive(Serialize)]
struct Axes<'a> {
    t_s: f64,
    cycle: u64,
    values: &'a [f64],
}

#[derive(Serialize)]
struct Sensor<'a> {
    t_s: f64,
    cycle: u64,
    values: &'a [f64],
    axial_m: f64,
    valid: u8,
}

#[derive(Serialize)]
struct Truth<'a> {
    t_s: f64,
    cycle: u64,
    normal_force_n: &'a [f64],
    tangential_force_n: &'a [f64],
    penetration_m: &'a [f64],
    race_speed_rad_s: &'a [f64],
    unit_force_n: &'a [&'a [f64]],
    roller_speed_rad_s: &'a [&'a [f64]],
    x_m: &'a [f64],
    y_m: &'a [f64],
}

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
/// commands, plant truth.
const CHANNELS: usize = 9;

struct Open {
    w: Writer<BufWriter<File>>,
    path: PathBuf,
    ch: [u16; CHANNELS],
    seq: u32,
    last_state: Option<(u8, u8)>,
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
        let Some(o) = self.open.as_mut() else {
            return Ok(());
        };
        self.buf.clear();
        match self.info.encoding {
            RecordEncoding::Protobuf => m.to_proto(&mut self.buf),
            RecordEncoding::Json => {
                serde_json::to_writer(&mut self.buf, m).map_err(|e| e.to_string())?
            }
        }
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

    fn sample(&mut self, s: &RecordSample) -> Result<(), String> {
        let na = self.info.axis_names.len().min(s.position_m.len());
        let np = self.info.plane_names.len().min(s.sensor_m.len());
        let mut sensors = [0.0; 4];
        for j in 0..np {
            sensors[2 * j] = s.sensor_m[j][0];
            sensors[2 * j + 1] = s.sensor_m[j][1];
        }
        let (t, c) = (s.time_s, s.cycle);
        self.put(
            0,
            t,
            &Axes {
                t_s: t,
                cycle: c,
                values: &s.position_m[..na],
            },
        )?;
        self.put(
            1,
            t,
            &Sensor {
                t_s: t,
                cycle: c,
                values: &sensors[..2 * np],
                axial_m: s.axial_m,
                valid: s.valid,
            },
        )?;
        for (cmd, ok) in s.commands.iter().flatten() {
            self.put(7, t, &CommandRecord::new(t, c, *cmd, *ok))?;
        }
        if s.commands_lost > 0 {
            let text = format!("{} operator commands not recorded", s.commands_lost);
            self.event(s, "commands-lost", &text)?;
        }
        if let Some(truth) = &s.truth {
            let nb = (s.truth_bearings as usize).min(truth.len());
            let mut f = [[0.0; TRUTH_BEARINGS]; 6];
            for (b, tr) in truth[..nb].iter().enumerate() {
                f[0][b] = tr.normal_force_n;
                f[1][b] = tr.tangential_force_n;
                f[2][b] = tr.penetration_m;
                f[3][b] = tr.race_speed_rad_s;
                f[4][b] = tr.x_m;
                f[5][b] = tr.y_m;
            }
            // Units as the bearing has them (none for rolling bearings and bushings).
            let u = |b: usize| (truth[b].units as usize).min(TRUTH_UNITS);
            let uf: [&[f64]; TRUTH_BEARINGS] = [
                &truth[0].unit_force_n[..u(0)],
                &truth[1].unit_force_n[..u(1)],
            ];
            let ur: [&[f64]; TRUTH_BEARINGS] = [
                &truth[0].roller_speed_rad_s[..u(0)],
                &truth[1].roller_speed_rad_s[..u(1)],
            ];
            self.put(
                8,
                t,
                &Truth {
                    t_s: t,
                    cycle: c,
                    normal_force_n: &f[0][..nb],
                    tangential_force_n: &f[1][..nb],
                    penetration_m: &f[2][..nb],
                    race_speed_rad_s: &f[3][..nb],
                    unit_force_n: &uf[..nb],
                    roller_speed_rad_s: &ur[..nb],
                    x_m: &f[4][..nb],
                    y_m: &f[5][..nb],
                },
            )?;
        }
        self.put(
            2,
            t,
            &Axes {
                t_s: t,
                cycle: c,
                values: &s.current_cmd_a[..na],
            },
        )?;
        self.put(
            3,
            t,
            &Axes {
                t_s: t,
                cycle: c,
                values: &s.current_meas_a[..na],
            },
        )?;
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
        if let Some(o) = self.open.as_mut() {
            o.last_state = Some(st);
            o.samples += 1;
        }
        Ok(())
    }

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
        )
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
        let mut schema = |name: &str, json: &'static str| {
            let data: &[u8] = match self.info.encoding {
                RecordEncoding::Protobuf => &desc,
                RecordEncoding::Json => json.as_bytes(),
            };
            w.add_schema(name, enc, data).map_err(e)
        };
        let sa = schema(proto::AXIS_VALUES, AXES_SCHEMA)?;
        let sv = schema(proto::SPEED, SPEED_SCHEMA)?;
        let ss = schema(proto::CONTROLLER_STATE, STATE_SCHEMA)?;
        let se = schema(proto::EVENT, EVENT_SCHEMA)?;
        let sn = schema(proto::SENSOR_SAMPLE, SENSOR_SCHEMA)?;
        let sc = schema(proto::OPERATOR_COMMAND, COMMAND_SCHEMA)?;
        let st = schema(proto::BEARING_TRUTH, TRUTH_SCHEMA)?;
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
            w.add_channel(sa, "/amb/current_command", msg_enc, &axes_meta)
                .map_err(e)?,
            w.add_channel(sa, "/amb/current_measured", msg_enc, &axes_meta)
                .map_err(e)?,
            w.add_channel(sv, "/amb/speed", msg_enc, &none).map_err(e)?,
            w.add_channel(ss, "/amb/state", msg_enc, &none).map_err(e)?,
            w.add_channel(se, "/amb/events", msg_enc, &none)
                .map_err(e)?,
            w.add_channel(sc, "/amb/commands", msg_enc, &none)
                .map_err(e)?,
            w.add_channel(st, "/plant/bearing_truth", msg_enc, &none)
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
