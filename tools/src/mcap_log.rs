//! MCAP output of the plant's channels, JSON-encoded with JSON Schemas so that
//! Foxglove and the Python `mcap` package decode it without project code. The format
//! is documented in docs/mcap-format.md. Every value is a scalar field (one per axis,
//! no arrays), as Foxglove plots scalars; the controller's events also go out as
//! Foxglove's `foxglove.Log`. The file holds only simulated time: the same config and
//! inputs give the same bytes.

use amb_controller::Command;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use plant_model::PlantOutput;
use rig_io::recorder::mcap_out::{LogMsg, LOG_SCHEMA_JSON};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

const BEARING_SCHEMA: &str = r#"{
  "title": "amb_hil.BearingTruth",
  "description": "Truth channels of one backup bearing from the co-simulated plant (SI units)",
  "type": "object",
  "properties": {
    "t_s": {"type": "number", "description": "simulated time since the drop, s"},
    "x_m": {"type": "number", "description": "rotor displacement relative to the bearing centre, plant x, m"},
    "y_m": {"type": "number", "description": "rotor displacement relative to the bearing centre, plant y (up), m"},
    "penetration_m": {"type": "number", "description": "radial displacement minus clearance (contact when > 0), m"},
    "normal_force_n": {"type": "number", "description": "contact normal force, N"},
    "peak_normal_force_n": {"type": "number", "description": "largest normal force since the previous sample (the plant's internal steps), N"},
    "tangential_force_n": {"type": "number", "description": "friction force on the rotor, N"},
    "race_speed_rad_s": {"type": "number", "description": "inner-race spin speed, rad/s"}
  },
  "required": ["t_s", "x_m", "y_m", "penetration_m", "normal_force_n", "tangential_force_n", "race_speed_rad_s"]
}"#;

const ROTOR_SCHEMA: &str = r#"{
  "title": "amb_hil.RotorState",
  "description": "Rotor spin state from the co-simulated plant",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "speed_rad_s": {"type": "number"},
    "speed_rpm": {"type": "number"},
    "angle_rad": {"type": "number"},
    "drive_torque_n_m": {"type": "number"},
    "brake_torque_n_m": {"type": "number"}
  },
  "required": ["t_s", "speed_rad_s", "speed_rpm", "angle_rad", "drive_torque_n_m", "brake_torque_n_m"]
}"#;

const UNIT_SCHEMA: &str = r#"{
  "title": "amb_hil.UnitTruth",
  "description": "Truth channels of one unit (roller) of a planetary backup bearing (SI units)",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "penetration_m": {"type": "number", "description": "contact penetration of this unit (contact when > 0), m"},
    "normal_force_n": {"type": "number", "description": "unit normal force, N"},
    "tangential_force_n": {"type": "number", "description": "friction force on the rotor at this unit, N"},
    "roller_speed_rad_s": {"type": "number", "description": "roller spin speed, rad/s (sign: its own axis, +z)"}
  },
  "required": ["t_s", "penetration_m", "normal_force_n", "tangential_force_n", "roller_speed_rad_s"]
}"#;

const SENSOR_SCHEMA: &str = r#"{
  "title": "amb_hil.SensorPlane",
  "description": "Rotor displacement at a sensor plane in the sensor's own axes (a, b), m",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "a_m": {"type": "number"},
    "b_m": {"type": "number"}
  },
  "required": ["t_s", "a_m", "b_m"]
}"#;

const CONTROLLER_STATE_SCHEMA: &str = r#"{
  "title": "amb_hil.ControllerState",
  "description": "Supervisor state and drive/brake commands of the AMB controller (closed-loop runs)",
  "type": "object",
  "properties": {
    "t_s": {"type": "number", "description": "time of the sample the command answers, s"},
    "cycle": {"type": "integer", "description": "sample counter"},
    "state": {"type": "string", "enum": ["landed", "levitating", "levitated", "spinning", "dropped", "coast-down", "e-stop"], "description": "as in drop records (rig_io::convert::state_name)"},
    "armed": {"type": "boolean"},
    "alarms": {"type": "integer", "description": "latched alarms: bit 0 position, bit 1 sensor fault, bit 2 watchdog, bit 3 bus fault"},
    "drive_enabled": {"type": "boolean"},
    "speed_setpoint_rad_s": {"type": "number"},
    "measured_speed_rad_s": {"type": "number", "description": "speed as the controller read it"},
    "brake_engaged": {"type": "boolean"},
    "brake_torque_n_m": {"type": "number", "description": "brake torque the controller requests, N m"}
  },
  "required": ["t_s", "cycle", "state", "armed", "alarms", "drive_enabled", "speed_setpoint_rad_s", "measured_speed_rad_s", "brake_engaged", "brake_torque_n_m"]
}"#;

const ENABLE_SCHEMA: &str = r#"{
  "title": "amb_hil.EnableMask",
  "description": "Amplifier enables commanded by the controller; bit i / field of control axis i (radial AMB a: 2a x, 2a+1 y; 4 axial)",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "mask": {"type": "integer", "description": "bit i set = axis i enabled"},
    "amb0_x": {"type": "boolean"},
    "amb0_y": {"type": "boolean"},
    "amb1_x": {"type": "boolean"},
    "amb1_y": {"type": "boolean"},
    "axial": {"type": "boolean"},
    "saturated_mask": {"type": "integer", "description": "bit i set = axis i at its current limit this cycle"}
  },
  "required": ["t_s", "mask", "amb0_x", "amb0_y", "amb1_x", "amb1_y", "axial", "saturated_mask"]
}"#;

const AXIS_CURRENTS_SCHEMA: &str = r#"{
  "title": "amb_hil.AxisCurrents",
  "description": "Control-current command per control axis, A (radial AMB a: amb<a>_x, amb<a>_y in its own axes; axial; 0 where not configured or disabled)",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "amb0_x_a": {"type": "number"},
    "amb0_y_a": {"type": "number"},
    "amb1_x_a": {"type": "number"},
    "amb1_y_a": {"type": "number"},
    "axial_a": {"type": "number"}
  },
  "required": ["t_s", "amb0_x_a", "amb0_y_a", "amb1_x_a", "amb1_y_a", "axial_a"]
}"#;

const CONTROLLER_POSITION_SCHEMA: &str = r#"{
  "title": "amb_hil.ControllerPosition",
  "description": "Rotor position as the controller computes it at the AMB planes in bearing axes, and its setpoint, per control axis, m",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "amb0_x_m": {"type": "number"},
    "amb0_y_m": {"type": "number"},
    "amb1_x_m": {"type": "number"},
    "amb1_y_m": {"type": "number"},
    "axial_m": {"type": "number"},
    "amb0_x_setpoint_m": {"type": "number"},
    "amb0_y_setpoint_m": {"type": "number"},
    "amb1_x_setpoint_m": {"type": "number"},
    "amb1_y_setpoint_m": {"type": "number"},
    "axial_setpoint_m": {"type": "number"}
  },
  "required": ["t_s", "amb0_x_m", "amb0_y_m", "amb1_x_m", "amb1_y_m", "axial_m", "amb0_x_setpoint_m", "amb0_y_setpoint_m", "amb1_x_setpoint_m", "amb1_y_setpoint_m", "axial_setpoint_m"]
}"#;

const AMB_SCHEMA: &str = r#"{
  "title": "amb_hil.AmbAxes",
  "description": "One radial AMB of the co-simulated plant in its own two axes (x at axis_angle_deg, y 90 deg ahead): measured currents, amplifier enables and the truth",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "x_current_a": {"type": "number", "description": "measured control current, A (em-bias (i+ - i-)/2, pm-bias the control coil)"},
    "y_current_a": {"type": "number"},
    "x_coil_plus_a": {"type": "number", "description": "measured coil current, A: em-bias i+, pm-bias the control coil"},
    "x_coil_minus_a": {"type": "number", "description": "measured coil current, A: em-bias i-, pm-bias 0"},
    "y_coil_plus_a": {"type": "number"},
    "y_coil_minus_a": {"type": "number"},
    "x_enabled": {"type": "boolean", "description": "amplifier enabled (as the plant holds it)"},
    "y_enabled": {"type": "boolean"},
    "x_displacement_m": {"type": "number", "description": "truth: rotor displacement along the axis, m"},
    "y_displacement_m": {"type": "number"},
    "x_force_n": {"type": "number", "description": "truth: actuator force along the axis, N"},
    "y_force_n": {"type": "number"}
  },
  "required": ["t_s", "x_current_a", "y_current_a", "x_coil_plus_a", "x_coil_minus_a", "y_coil_plus_a", "y_coil_minus_a", "x_enabled", "y_enabled", "x_displacement_m", "y_displacement_m", "x_force_n", "y_force_n"]
}"#;

const EVENT_SCHEMA: &str = r#"{
  "title": "amb_hil.ControllerEvent",
  "description": "Something that happened: a supervisor event or a scenario step (one message each, not periodic)",
  "type": "object",
  "properties": {
    "t_s": {"type": "number"},
    "cycle": {"type": "integer"},
    "kind": {"type": "string", "description": "state, drop, alarm, drive-disabled, brake-applied, brake-released, samples-missed, lift-off-saturation, events-lost, scenario-step, scenario-refused, scenario-end"},
    "text": {"type": "string"}
  },
  "required": ["t_s", "cycle", "kind", "text"]
}"#;

#[derive(Serialize)]
struct ControllerStateMsg<'a> {
    t_s: f64,
    cycle: u32,
    state: &'a str,
    armed: bool,
    alarms: u8,
    drive_enabled: bool,
    speed_setpoint_rad_s: f64,
    measured_speed_rad_s: f64,
    brake_engaged: bool,
    brake_torque_n_m: f64,
}

#[derive(Serialize)]
struct EnableMsg {
    t_s: f64,
    mask: u8,
    amb0_x: bool,
    amb0_y: bool,
    amb1_x: bool,
    amb1_y: bool,
    axial: bool,
    saturated_mask: u8,
}

#[derive(Serialize)]
struct AxisCurrentsMsg {
    t_s: f64,
    amb0_x_a: f64,
    amb0_y_a: f64,
    amb1_x_a: f64,
    amb1_y_a: f64,
    axial_a: f64,
}

#[derive(Serialize)]
struct ControllerPositionMsg {
    t_s: f64,
    amb0_x_m: f64,
    amb0_y_m: f64,
    amb1_x_m: f64,
    amb1_y_m: f64,
    axial_m: f64,
    amb0_x_setpoint_m: f64,
    amb0_y_setpoint_m: f64,
    amb1_x_setpoint_m: f64,
    amb1_y_setpoint_m: f64,
    axial_setpoint_m: f64,
}

#[derive(Serialize)]
struct AmbMsg {
    t_s: f64,
    x_current_a: f64,
    y_current_a: f64,
    x_coil_plus_a: f64,
    x_coil_minus_a: f64,
    y_coil_plus_a: f64,
    y_coil_minus_a: f64,
    x_enabled: bool,
    y_enabled: bool,
    x_displacement_m: f64,
    y_displacement_m: f64,
    x_force_n: f64,
    y_force_n: f64,
}

#[derive(Serialize)]
struct EventMsg<'a> {
    t_s: f64,
    cycle: u32,
    kind: &'a str,
    text: &'a str,
}

/// Channel ids of the closed-loop channels.
struct ControllerChannels {
    state: u16,
    enable: u16,
    current: u16,
    position: u16,
    events: u16,
    log: u16,
    amb: Vec<u16>,
    reading: Vec<u16>,
}

#[derive(Serialize)]
struct BearingMsg {
    t_s: f64,
    x_m: f64,
    y_m: f64,
    penetration_m: f64,
    normal_force_n: f64,
    peak_normal_force_n: f64,
    tangential_force_n: f64,
    race_speed_rad_s: f64,
}

#[derive(Serialize)]
struct RotorMsg {
    t_s: f64,
    speed_rad_s: f64,
    speed_rpm: f64,
    angle_rad: f64,
    drive_torque_n_m: f64,
    brake_torque_n_m: f64,
}

#[derive(Serialize)]
struct UnitMsg {
    t_s: f64,
    penetration_m: f64,
    normal_force_n: f64,
    tangential_force_n: f64,
    roller_speed_rad_s: f64,
}

#[derive(Serialize)]
struct SensorMsg {
    t_s: f64,
    a_m: f64,
    b_m: f64,
}

/// Writes plant outputs to an MCAP file.
pub struct PlantLog<W: Write + Seek> {
    w: Writer<W>,
    bearing_ch: Vec<u16>,
    unit_ch: Vec<Vec<u16>>,
    sensor_ch: Vec<u16>,
    rotor_ch: u16,
    ctl: Option<ControllerChannels>,
    seq: u32,
    buf: Vec<u8>,
    /// Largest per-step peak force per bearing since the last written sample.
    peak_n: Vec<f64>,
}

pub type FileLog = PlantLog<BufWriter<File>>;

/// Description of the run, written as the `amb_hil.run` metadata record.
pub struct RunInfo<'a> {
    pub rig: &'a str,
    pub config_path: &'a str,
    pub config_text: &'a str,
    pub bearings: Vec<BearingInfo>,
    pub sensor_names: Vec<String>,
    pub extra: BTreeMap<String, String>,
}

/// What the severity analysis needs to know about a backup bearing; written as the
/// metadata record `amb_hil.bearing.<name>` so that recorded drops carry it too.
#[derive(Debug, Clone, PartialEq)]
pub struct BearingInfo {
    pub name: String,
    /// `rolling`, `bushing` or `planetary`.
    pub kind: String,
    pub clearance_m: f64,
    /// Contact radius on the rotor.
    pub contact_radius_m: f64,
    /// Radius of the race bore or of a roller (surface speed = speed × radius).
    pub spin_radius_m: f64,
    /// Planetary units (0 for a rolling bearing or bushing).
    pub units: usize,
    /// C0 and C of one bearing (of one of the two ball bearings of a unit).
    pub static_load_rating_n: Option<f64>,
    pub dynamic_load_rating_n: Option<f64>,
    /// Ball bearings that share a contact's load (2 per planetary unit, 001_… eq. 12).
    pub bearings_per_contact: u32,
    pub allowed_displacement_m: Option<f64>,
}

impl BearingInfo {
    pub fn from_plant(b: &plant_model::bearing::BackupBearing) -> BearingInfo {
        use plant_model::config::BearingKind;
        BearingInfo {
            name: b.name.clone(),
            kind: match b.kind {
                BearingKind::Rolling => "rolling",
                BearingKind::Bushing => "bushing",
                BearingKind::Planetary => "planetary",
            }
            .into(),
            clearance_m: b.clearance_m,
            contact_radius_m: b.sleeve_radius_m,
            spin_radius_m: b.spin_radius_m(),
            units: if b.planetary.is_some() {
                b.contacts()
            } else {
                0
            },
            static_load_rating_n: b.static_load_rating_n,
            dynamic_load_rating_n: b.dynamic_load_rating_n,
            bearings_per_contact: if b.planetary.is_some() { 2 } else { 1 },
            allowed_displacement_m: b.allowed_displacement_m,
        }
    }

    fn metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
        m.insert("kind".into(), self.kind.clone());
        m.insert("clearance_m".into(), format!("{}", self.clearance_m));
        m.insert(
            "contact_radius_m".into(),
            format!("{}", self.contact_radius_m),
        );
        m.insert("spin_radius_m".into(), format!("{}", self.spin_radius_m));
        m.insert("units".into(), format!("{}", self.units));
        m.insert(
            "static_load_rating_n".into(),
            opt(self.static_load_rating_n),
        );
        m.insert(
            "dynamic_load_rating_n".into(),
            opt(self.dynamic_load_rating_n),
        );
        m.insert(
            "bearings_per_contact".into(),
            format!("{}", self.bearings_per_contact),
        );
        m.insert(
            "allowed_displacement_m".into(),
            opt(self.allowed_displacement_m),
        );
        m
    }
}

pub fn config_hash(text: &str) -> String {
    use sha2::{Digest, Sha256};
    let d = Sha256::digest(text.as_bytes());
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// Bytes on disk per message of a record, measured on the seed rigs' records (JSON
/// messages in zstd level 1 chunks, with their record headers and chunk index entries):
/// 57–63 for rotor, bearing, sensor and controller messages, 34–36 for the shorter
/// messages of a planetary unit. Test `record_size_estimate` holds the estimate below
/// within ±35 % of real records.
pub const RECORD_BYTES_PER_MESSAGE: f64 = 60.0;
/// See [`RECORD_BYTES_PER_MESSAGE`].
pub const RECORD_BYTES_PER_UNIT_MESSAGE: f64 = 35.0;

/// About how many bytes a record of `samples` samples of `info`'s channels takes on
/// disk; `controller`: the closed-loop channels of that many AMBs and sensor planes.
pub fn record_bytes_estimate(
    info: &RunInfo,
    controller: Option<(usize, usize)>,
    samples: u64,
) -> u64 {
    let plant = 1 + info.bearings.len() + info.sensor_names.len();
    let units: usize = info.bearings.iter().map(|b| b.units).sum();
    let ctl = controller.map_or(0, |(ambs, sensors)| 4 + ambs + sensors);
    let per_sample = (plant + ctl) as f64 * RECORD_BYTES_PER_MESSAGE
        + units as f64 * RECORD_BYTES_PER_UNIT_MESSAGE;
    (per_sample * samples as f64) as u64 + info.config_text.len() as u64 + (64 << 10)
}

impl FileLog {
    pub fn create(path: &Path, info: &RunInfo) -> Result<FileLog, String> {
        // Never over an existing file (a record is not clobbered; choose another path).
        let f = File::options()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| format!("{}: cannot create: {e}", path.display()))?;
        PlantLog::new(BufWriter::new(f), info).map_err(|e| format!("{}: {e}", path.display()))
    }
}

impl<W: Write + Seek> PlantLog<W> {
    pub fn new(out: W, info: &RunInfo) -> Result<PlantLog<W>, mcap::McapError> {
        let mut w = WriteOptions::new()
            .profile("")
            .library(format!("amb-hil {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            // Level 1: about half the CPU of the default for a few percent more bytes.
            .compression_level(1)
            .create(out)?;
        let js = "jsonschema";
        let sb = w.add_schema("amb_hil.BearingTruth", js, BEARING_SCHEMA.as_bytes())?;
        let sr = w.add_schema("amb_hil.RotorState", js, ROTOR_SCHEMA.as_bytes())?;
        let ss = w.add_schema("amb_hil.SensorPlane", js, SENSOR_SCHEMA.as_bytes())?;
        let su = w.add_schema("amb_hil.UnitTruth", js, UNIT_SCHEMA.as_bytes())?;
        let none = BTreeMap::new();
        let rotor_ch = w.add_channel(sr, "/plant/rotor", "json", &none)?;
        let mut bearing_ch = Vec::new();
        let mut unit_ch = Vec::new();
        for b in &info.bearings {
            let n = &b.name;
            bearing_ch.push(w.add_channel(sb, &format!("/plant/bearing/{n}"), "json", &none)?);
            let mut units = Vec::new();
            for k in 0..b.units {
                units.push(w.add_channel(
                    su,
                    &format!("/plant/bearing/{n}/unit/{k}"),
                    "json",
                    &none,
                )?);
            }
            unit_ch.push(units);
        }
        let mut sensor_ch = Vec::new();
        for n in &info.sensor_names {
            sensor_ch.push(w.add_channel(ss, &format!("/plant/sensor/{n}"), "json", &none)?);
        }
        let mut meta = info.extra.clone();
        meta.insert("rig".into(), info.rig.into());
        meta.insert("config_path".into(), info.config_path.into());
        meta.insert("config_sha256".into(), config_hash(info.config_text));
        meta.insert("software_version".into(), env!("CARGO_PKG_VERSION").into());
        w.write_metadata(&Metadata {
            name: "amb_hil.run".into(),
            metadata: meta,
        })?;
        for b in &info.bearings {
            w.write_metadata(&Metadata {
                name: format!("amb_hil.bearing.{}", b.name),
                metadata: b.metadata(),
            })?;
        }
        w.attach(&Attachment {
            log_time: 0,
            create_time: 0,
            name: "rig.toml".into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Borrowed(info.config_text.as_bytes()),
        })?;
        Ok(PlantLog {
            w,
            bearing_ch,
            unit_ch,
            sensor_ch,
            rotor_ch,
            ctl: None,
            seq: 0,
            buf: Vec::with_capacity(512),
            peak_n: vec![0.0; info.bearings.len()],
        })
    }

    fn put<T: Serialize>(&mut self, ch: u16, t_ns: u64, msg: &T) -> Result<(), String> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).map_err(|e| e.to_string())?;
        self.seq = self.seq.wrapping_add(1);
        self.w
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: ch,
                    sequence: self.seq,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                &self.buf,
            )
            .map_err(|e| e.to_string())
    }

    /// Append one sample of every channel.
    /// A plant step that is not written: its peak contact forces go into the next
    /// written sample's `peak_normal_force_n`.
    pub fn note(&mut self, o: &PlantOutput) {
        for (p, b) in self.peak_n.iter_mut().zip(&o.bearings) {
            *p = p.max(b.step_peak_normal_force_n);
        }
    }

    pub fn write(&mut self, o: &PlantOutput) -> Result<(), String> {
        self.note(o);
        let t_ns = (o.time_s * 1e9).round() as u64;
        self.put(
            self.rotor_ch,
            t_ns,
            &RotorMsg {
                t_s: o.time_s,
                speed_rad_s: o.speed_rad_s,
                speed_rpm: amb_units::rad_s_to_rpm(o.speed_rad_s),
                angle_rad: o.angle_rad,
                drive_torque_n_m: o.drive_torque_n_m,
                brake_torque_n_m: o.brake_torque_n_m,
            },
        )?;
        for i in 0..self.bearing_ch.len().min(o.bearings.len()) {
            let b = &o.bearings[i];
            let msg = BearingMsg {
                t_s: o.time_s,
                x_m: b.x_m,
                y_m: b.y_m,
                penetration_m: b.penetration_m,
                normal_force_n: b.normal_force_n,
                peak_normal_force_n: self.peak_n.get(i).copied().unwrap_or(b.normal_force_n),
                tangential_force_n: b.tangential_force_n,
                race_speed_rad_s: b.race_speed_rad_s,
            };
            if let Some(p) = self.peak_n.get_mut(i) {
                *p = 0.0;
            }
            self.put(self.bearing_ch[i], t_ns, &msg)?;
            let units = o.units.get(i).map_or(&[][..], |u| &u[..]);
            let n_units = self.unit_ch[i].len();
            for (k, u) in units.iter().enumerate().take(n_units) {
                let ch = self.unit_ch[i][k];
                let msg = UnitMsg {
                    t_s: o.time_s,
                    penetration_m: u.penetration_m,
                    normal_force_n: u.normal_force_n,
                    tangential_force_n: u.tangential_force_n,
                    roller_speed_rad_s: u.roller_speed_rad_s,
                };
                self.put(ch, t_ns, &msg)?;
            }
        }
        for i in 0..self.sensor_ch.len().min(o.sensors.len()) {
            let s = o.sensors[i];
            self.put(
                self.sensor_ch[i],
                t_ns,
                &SensorMsg {
                    t_s: o.time_s,
                    a_m: s[0],
                    b_m: s[1],
                },
            )?;
        }
        Ok(())
    }

    /// Add the closed-loop channels (controller state, enables, current commands,
    /// positions, events; per AMB its measured currents; per sensor plane the readings
    /// the controller sees). `amb_names` and `sensor_names` in rig order.
    pub fn add_controller_channels(
        &mut self,
        amb_names: &[String],
        sensor_names: &[String],
    ) -> Result<(), mcap::McapError> {
        let js = "jsonschema";
        let w = &mut self.w;
        let none = BTreeMap::new();
        let s_state = w.add_schema(
            "amb_hil.ControllerState",
            js,
            CONTROLLER_STATE_SCHEMA.as_bytes(),
        )?;
        let s_en = w.add_schema("amb_hil.EnableMask", js, ENABLE_SCHEMA.as_bytes())?;
        let s_vec = w.add_schema("amb_hil.AxisCurrents", js, AXIS_CURRENTS_SCHEMA.as_bytes())?;
        let s_pos = w.add_schema(
            "amb_hil.ControllerPosition",
            js,
            CONTROLLER_POSITION_SCHEMA.as_bytes(),
        )?;
        let s_amb = w.add_schema("amb_hil.AmbAxes", js, AMB_SCHEMA.as_bytes())?;
        let s_ev = w.add_schema("amb_hil.ControllerEvent", js, EVENT_SCHEMA.as_bytes())?;
        let s_sens = w.add_schema("amb_hil.SensorPlane", js, SENSOR_SCHEMA.as_bytes())?;
        let s_log = w.add_schema("foxglove.Log", js, LOG_SCHEMA_JSON.as_bytes())?;
        let state = w.add_channel(s_state, "/controller/state", "json", &none)?;
        let enable = w.add_channel(s_en, "/controller/enable_mask", "json", &none)?;
        let current = w.add_channel(s_vec, "/controller/current_command", "json", &none)?;
        let position = w.add_channel(s_pos, "/controller/position", "json", &none)?;
        let events = w.add_channel(s_ev, "/controller/events", "json", &none)?;
        let log = w.add_channel(s_log, "/controller/log", "json", &none)?;
        let mut amb = Vec::new();
        for n in amb_names {
            amb.push(w.add_channel(s_amb, &format!("/plant/amb/{n}"), "json", &none)?);
        }
        let mut reading = Vec::new();
        for n in sensor_names {
            reading.push(w.add_channel(
                s_sens,
                &format!("/plant/sensor_reading/{n}"),
                "json",
                &none,
            )?);
        }
        self.ctl = Some(ControllerChannels {
            state,
            enable,
            current,
            position,
            events,
            log,
            amb,
            reading,
        });
        Ok(())
    }

    /// One sample of the periodic closed-loop channels: the command and the plant output
    /// it answers (measured coil currents, enables, sensor readings).
    pub fn write_controller(&mut self, o: &PlantOutput, c: &Command) -> Result<(), String> {
        let Some(ch) = self.ctl.as_ref() else {
            return Err("controller channels not added".into());
        };
        let (st, en, cu, po) = (ch.state, ch.enable, ch.current, ch.position);
        let (n_amb, n_rd) = (ch.amb.len(), ch.reading.len());
        let t_ns = (o.time_s * 1e9).round() as u64;
        let t_s = o.time_s;
        // The one table of state names, shared with the drop recorder.
        let state = rig_io::convert::state_name(rig_io::convert::state_code(c.state));
        self.put(
            st,
            t_ns,
            &ControllerStateMsg {
                t_s,
                cycle: c.cycle,
                state,
                armed: c.armed,
                alarms: c.alarms.0,
                drive_enabled: c.drive_enabled,
                speed_setpoint_rad_s: c.speed_setpoint_rad_s,
                measured_speed_rad_s: o.measured_speed_rad_s,
                brake_engaged: c.brake_engaged,
                brake_torque_n_m: c.brake_torque_n_m,
            },
        )?;
        let en_axis = |i: usize| c.enable_mask.contains(i);
        self.put(
            en,
            t_ns,
            &EnableMsg {
                t_s,
                mask: c.enable_mask.0,
                amb0_x: en_axis(0),
                amb0_y: en_axis(1),
                amb1_x: en_axis(2),
                amb1_y: en_axis(3),
                axial: en_axis(4),
                saturated_mask: c.saturated.0,
            },
        )?;
        let i = &c.current_a;
        self.put(
            cu,
            t_ns,
            &AxisCurrentsMsg {
                t_s,
                amb0_x_a: i[0],
                amb0_y_a: i[1],
                amb1_x_a: i[2],
                amb1_y_a: i[3],
                axial_a: i[4],
            },
        )?;
        let (p, sp) = (&c.position_m, &c.setpoint_m);
        self.put(
            po,
            t_ns,
            &ControllerPositionMsg {
                t_s,
                amb0_x_m: p[0],
                amb0_y_m: p[1],
                amb1_x_m: p[2],
                amb1_y_m: p[3],
                axial_m: p[4],
                amb0_x_setpoint_m: sp[0],
                amb0_y_setpoint_m: sp[1],
                amb1_x_setpoint_m: sp[2],
                amb1_y_setpoint_m: sp[3],
                axial_setpoint_m: sp[4],
            },
        )?;
        for a in 0..n_amb.min(o.amb_axes.len()) {
            let ax = &o.amb_axes[a];
            let ch = self.ctl.as_ref().map_or(0, |c| c.amb[a]);
            self.put(
                ch,
                t_ns,
                &AmbMsg {
                    t_s,
                    x_current_a: ax[0].current_a,
                    y_current_a: ax[1].current_a,
                    x_coil_plus_a: ax[0].coil_current_a[0],
                    x_coil_minus_a: ax[0].coil_current_a[1],
                    y_coil_plus_a: ax[1].coil_current_a[0],
                    y_coil_minus_a: ax[1].coil_current_a[1],
                    x_enabled: ax[0].enabled,
                    y_enabled: ax[1].enabled,
                    x_displacement_m: ax[0].displacement_m,
                    y_displacement_m: ax[1].displacement_m,
                    x_force_n: ax[0].force_n,
                    y_force_n: ax[1].force_n,
                },
            )?;
        }
        for j in 0..n_rd.min(o.sensor_readings.len()) {
            let r = o.sensor_readings[j];
            let ch = self.ctl.as_ref().map_or(0, |c| c.reading[j]);
            self.put(
                ch,
                t_ns,
                &SensorMsg {
                    t_s,
                    a_m: r[0],
                    b_m: r[1],
                },
            )?;
        }
        Ok(())
    }

    /// One event message on `/controller/events`, and the same as Foxglove's
    /// `foxglove.Log` on `/controller/log` (level and name by
    /// `rig_io::recorder::mcap_out::log_level_and_name`, as in drop records).
    pub fn write_event(
        &mut self,
        t_s: f64,
        cycle: u32,
        kind: &str,
        text: &str,
    ) -> Result<(), String> {
        let Some((ch, log)) = self.ctl.as_ref().map(|c| (c.events, c.log)) else {
            return Err("controller channels not added".into());
        };
        let t_ns = (t_s * 1e9).round() as u64;
        self.put(
            ch,
            t_ns,
            &EventMsg {
                t_s,
                cycle,
                kind,
                text,
            },
        )?;
        self.put(log, t_ns, &LogMsg { t_ns, kind, text })
    }

    /// Attach a file (e.g. the scenario) as it was loaded.
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<(), String> {
        self.w
            .attach(&Attachment {
                log_time: 0,
                create_time: 0,
                name: name.into(),
                media_type: media_type.into(),
                data: std::borrow::Cow::Borrowed(data),
            })
            .map_err(|e| e.to_string())
    }

    /// Write the summary section and flush.
    pub fn finish(mut self) -> Result<W, String> {
        self.w.finish().map_err(|e| e.to_string())?;
        Ok(self.w.into_inner())
    }
}
