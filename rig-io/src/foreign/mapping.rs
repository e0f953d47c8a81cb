//! A rig's own frame layout as the controller and the plant speak it: a foreign DBC
//! plus a mapping file (`configs/can/mappings/*.toml`) that says which signal is which
//! sensor plane and axis, the speed, the amplifier command and enable per axis, the
//! drive, and the amplifier status; optionally each message's rolling counter, CRC
//! and cycle time.
//!
//! Resolved once ([`Mapping::load`], [`Mapping::resolve`]), then the loop encodes and
//! decodes through precomputed [`SignalRef`]s with no lookup and no allocation
//! ([`MappedTx`], [`MappedRx`]).
//!
//! - **Groups.** A group is the set of foreign messages one of our messages becomes:
//!   the sensor sample (rig → controller), the command (controller → rig) and the
//!   amplifier status (rig → controller). A message that is multiplexed counts once per
//!   multiplexor value it carries a mapped signal in (a *slot*). A group's message is
//!   complete when every slot has arrived since the last one; a slot arriving twice
//!   before that means another slot's frame was lost (counted as lost).
//! - **Cycles.** With a counter signal, the cycle is the counter extended to the cycle
//!   nearest the reference (the receiver's own cycle, or the last one decoded), so a
//!   4-bit alive counter still numbers the plant's cycles; a repeated counter is
//!   refused, a gap counted as lost. Without one, messages are numbered as they come.
//! - **Where frames carry no E2E** (no CRC, no counter), plausibility takes its place:
//!   every sensor value is checked against its range (the mapping's `min`/`max`, else
//!   the DBC's `[min|max]`) and its rate of change (`max_rate`, SI units per second);
//!   an implausible value is passed on as *invalid* (the controller's sensor-fault
//!   logic acts on it) and counted. Timeouts are the loop's own: the controller's
//!   sample timeout and the amplifiers' command timeout.
//! - **What stays ours.** The heartbeat, alarms, operator commands and answers and the
//!   plant's truth are the controller's own messages and keep amb-hil's protocol; an
//!   unmapped status group too. The co-simulation's end-of-run command and rig-stopped
//!   status have no foreign signal: they travel as one native frame (a real rig's
//!   amplifiers miss that one last command and hold the one before). The resolver
//!   refuses a foreign id that any of those native frames use.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::dbc::{Dbc, DbcFileError, LookupError, Mux};
use super::signal::{BitField, Fit, SignalRef};
use crate::codec::Shape;
use crate::crc;
use crate::frame::{Frame, MAX_DATA};
use crate::layout;
use crate::message::{AmpStatusMsg, CommandMsg, SensorMsg, AXES, PLANES};

/// Slots (message × multiplexor value) of one group, at most.
pub const MAX_SLOTS: usize = 10;
/// Roles of one group, at most (the command's: 5 currents, 5 enables, 4 drive).
const MAX_ROLES: usize = 14;

// ------------------------------------------------------------------ the file

/// One signal of the mapping: `"Msg.Sig"`, or a table with its conversion and limits.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum SignalSpec {
    /// `"Msg.Sig"` (an empty string: not mapped).
    Name(String),
    Full(SignalTable),
}

/// `{ signal = "Msg.Sig", to_si = …, min = …, max = …, max_rate = … }`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalTable {
    pub signal: String,
    /// Multiplies the DBC's physical value into SI (default: from the DBC's unit).
    pub to_si: Option<f64>,
    /// Plausible range in SI (default: the DBC's `[min|max]`, when it gives one).
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// Largest plausible rate of change, SI units per second.
    pub max_rate: Option<f64>,
}

/// `[sensor]`: the sample the controller steps on.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Per sensor plane `[x, y]` (the sensor's own axes), up to 2 planes.
    pub radial: Vec<Vec<SignalSpec>>,
    pub axial: Option<SignalSpec>,
    pub speed: Option<SignalSpec>,
}

/// `[command]`: what the controller sends the amplifiers and the drive.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandSpec {
    /// Control current per axis in wire order (AMB 0 x, y, AMB 1 x, y, axial).
    pub current: Vec<SignalSpec>,
    /// Enable per axis (1 on, 0 off), same order.
    #[serde(default)]
    pub enable: Vec<SignalSpec>,
    pub drive_enable: Option<SignalSpec>,
    pub brake: Option<SignalSpec>,
    pub brake_torque: Option<SignalSpec>,
    pub speed_setpoint: Option<SignalSpec>,
}

/// `[status]`: the amplifiers' feedback.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatusSpec {
    #[serde(default)]
    pub measured: Vec<SignalSpec>,
    #[serde(default)]
    pub enabled: Vec<SignalSpec>,
    pub command_timeout: Option<SignalSpec>,
}

/// `[messages.<Name>]`: a message's end-to-end protection and cycle time.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MessageSpec {
    /// Rolling counter signal of the message.
    pub counter: Option<String>,
    /// CRC-8 SAE J1850 signal (8 bits, byte aligned) over the other payload bytes,
    /// preceded by `data_id` (low byte, high byte) as in AUTOSAR E2E profile 1.
    pub crc: Option<String>,
    #[serde(default)]
    pub data_id: u16,
    /// Overrides the DBC's `GenMsgCycleTime`, s.
    pub cycle_time_s: Option<f64>,
}

/// A mapping file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MappingFile {
    /// The rig's DBC, relative to the mapping file.
    pub dbc: PathBuf,
    pub sensor: SensorSpec,
    pub command: CommandSpec,
    pub status: Option<StatusSpec>,
    #[serde(default)]
    pub messages: BTreeMap<String, MessageSpec>,
}

/// Why a mapping cannot be used; each names the key or signal.
#[derive(Debug, thiserror::Error)]
pub enum MappingError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Toml { path: PathBuf, message: String },
    #[error(transparent)]
    Dbc(#[from] DbcFileError),
    #[error("{key}: {source}")]
    Lookup { key: String, source: LookupError },
    #[error("{key}: {what}")]
    Invalid { key: String, what: String },
}

fn invalid(key: &str, what: impl Into<String>) -> MappingError {
    MappingError::Invalid {
        key: key.to_string(),
        what: what.into(),
    }
}

// ------------------------------------------------------------------ resolved

/// A mapped signal, resolved.
#[derive(Debug, Clone, Copy)]
struct Role {
    slot: usize,
    /// A plain signal of a multiplexed message: in every slot of `message`.
    any_slot: bool,
    message: usize,
    sig: SignalRef,
    to_si: f64,
    min: f64,
    max: f64,
    max_rate: f64,
}

impl Role {
    /// Whether the signal is in the frames of slot `si`.
    fn in_slot(&self, si: usize, s: &Slot) -> bool {
        self.slot == si || (self.any_slot && s.message == self.message)
    }
}

/// CRC of a slot.
#[derive(Debug, Clone, Copy)]
struct Crc {
    byte: usize,
    data_id: u16,
}

/// One frame of a group: a message, or one multiplexor value of it.
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// Index in the DBC's messages.
    message: usize,
    id: u32,
    extended: bool,
    fd: bool,
    length: usize,
    mux: Option<(BitField, u64)>,
    counter: Option<SignalRef>,
    crc: Option<Crc>,
    cycle_time_s: Option<f64>,
}

impl Slot {
    fn matches(&self, f: &Frame) -> bool {
        if f.id != self.id || f.extended != self.extended {
            return false;
        }
        match self.mux {
            None => true,
            Some((sel, v)) => sel.get(f.data()) == Some(v),
        }
    }
}

/// One of our messages as foreign frames.
#[derive(Debug, Clone)]
struct Group {
    slots: heapless::Vec<Slot, MAX_SLOTS>,
    roles: [Option<Role>; MAX_ROLES],
    /// The slot whose counter numbers the group's cycles.
    counter_slot: Option<usize>,
}

impl Group {
    fn new() -> Group {
        Group {
            slots: heapless::Vec::new(),
            roles: [None; MAX_ROLES],
            counter_slot: None,
        }
    }
}

const SENSOR_RADIAL: usize = 0; // + plane * 2 + axis
const SENSOR_AXIAL: usize = 4;
const SENSOR_SPEED: usize = 5;
const CMD_CURRENT: usize = 0; // + axis
const CMD_ENABLE: usize = 5; // + axis
const CMD_DRIVE: usize = 10;
const CMD_BRAKE: usize = 11;
const CMD_BRAKE_TORQUE: usize = 12;
const CMD_SPEED: usize = 13;
const ST_MEASURED: usize = 0; // + axis
const ST_ENABLED: usize = 5; // + axis
const ST_TIMEOUT: usize = 10;

/// Which of our messages a group stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroupKind {
    Sensor,
    Command,
    Status,
}

impl GroupKind {
    fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            GroupKind::Sensor => "sensor",
            GroupKind::Command => "command",
            GroupKind::Status => "status",
        }
    }
}

/// One foreign frame a group uses (a multiplexed message once per page), for the bus
/// load and for documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedFrame {
    pub group: GroupKind,
    /// `Message`, or `Message[k]` for page k of a multiplexed one.
    pub name: String,
    pub id: u32,
    pub extended: bool,
    pub fd: bool,
    /// Payload bytes (the DBC's length).
    pub length: usize,
}

/// A rig's layout, resolved against its DBC.
#[derive(Debug, Clone)]
pub struct Mapping {
    groups: [Option<Group>; 3],
    /// Every frame of every group.
    pub frames: Vec<MappedFrame>,
    /// Where it came from (for messages).
    pub source: PathBuf,
    pub dbc_path: PathBuf,
    /// Period of the loop it was resolved for, s.
    pub period_s: f64,
}

/// The SI factor of a DBC unit, when the unit is one we know.
pub fn unit_to_si(unit: &str) -> Option<f64> {
    Some(match unit.trim() {
        "m" => 1.0,
        "mm" => 1e-3,
        "um" | "µm" | "μm" | "micron" => 1e-6,
        "nm" => 1e-9,
        "A" => 1.0,
        "mA" => 1e-3,
        "rad/s" => 1.0,
        "rpm" | "1/min" | "min-1" => amb_units::RAD_S_PER_RPM,
        "Hz" | "rps" => 2.0 * std::f64::consts::PI,
        "N m" | "Nm" | "N·m" => 1.0,
        "" => 1.0,
        _ => return None,
    })
}

struct Builder<'a> {
    dbc: &'a Dbc,
    file: &'a MappingFile,
    period_s: f64,
}

impl Builder<'_> {
    fn role(
        &self,
        g: &mut Group,
        index: usize,
        key: &str,
        spec: &SignalSpec,
        si_unit: &str,
    ) -> Result<(), MappingError> {
        let (name, table) = match spec {
            SignalSpec::Name(n) if n.is_empty() => return Ok(()),
            SignalSpec::Name(n) => (n.as_str(), None),
            SignalSpec::Full(t) => (t.signal.as_str(), Some(t)),
        };
        let sig = self
            .dbc
            .signal(name)
            .map_err(|source| MappingError::Lookup {
                key: key.to_string(),
                source,
            })?;
        let m = &self.dbc.messages[sig.message];
        let s = &m.signals[sig.signal];
        let to_si = match table.and_then(|t| t.to_si) {
            Some(f) if f.is_finite() && f != 0.0 => f,
            Some(f) => return Err(invalid(key, format!("to_si {f} is not a finite non-zero factor"))),
            None => unit_to_si(&s.unit).ok_or_else(|| {
                invalid(
                    key,
                    format!(
                        "{name} is in {:?}, a unit without a known SI factor: give to_si (the factor to {si_unit})",
                        s.unit
                    ),
                )
            })?,
        };
        let dbc_range = (s.max > s.min).then(|| {
            let (a, b) = (s.min * to_si, s.max * to_si);
            (a.min(b), a.max(b))
        });
        let min = table
            .and_then(|t| t.min)
            .or(dbc_range.map(|r| r.0))
            .unwrap_or(f64::NEG_INFINITY);
        let max = table
            .and_then(|t| t.max)
            .or(dbc_range.map(|r| r.1))
            .unwrap_or(f64::INFINITY);
        if min.is_nan() || max.is_nan() || min > max {
            return Err(invalid(key, format!("range [{min}, {max}] is empty")));
        }
        let max_rate = table.and_then(|t| t.max_rate).unwrap_or(f64::INFINITY);
        if max_rate.is_nan() || max_rate <= 0.0 {
            return Err(invalid(
                key,
                format!("max_rate {max_rate} must be positive"),
            ));
        }
        let mux = match s.mux {
            Mux::Multiplexed(v) => sig.mux.map(|c| (c.selector, v)),
            _ => None,
        };
        let multiplexed = m.signals.iter().any(|x| x.mux == Mux::Multiplexor);
        // A plain signal of a multiplexed message is in each of its frames: its slot is
        // settled once the group's multiplexed signals are (`Builder::settle`).
        let any_slot = multiplexed && mux.is_none();
        let slot = if any_slot {
            usize::MAX
        } else {
            self.slot(g, sig.message, mux, key)?
        };
        if g.roles[index].is_some() {
            return Err(invalid(key, "mapped twice"));
        }
        // Two roles in the same bits would overwrite each other.
        for r in g.roles.iter().flatten() {
            if r.sig.message == sig.message && r.sig.signal == sig.signal {
                return Err(invalid(
                    key,
                    format!("{name} is already mapped to another role"),
                ));
            }
        }
        g.roles[index] = Some(Role {
            slot,
            any_slot,
            message: sig.message,
            sig,
            to_si,
            min,
            max,
            max_rate,
        });
        Ok(())
    }

    fn slot(
        &self,
        g: &mut Group,
        message: usize,
        mux: Option<(BitField, u64)>,
        key: &str,
    ) -> Result<usize, MappingError> {
        let m = &self.dbc.messages[message];
        if let Some(k) = g.slots.iter().position(|s| {
            s.id == m.id && s.extended == m.extended && s.mux.map(|x| x.1) == mux.map(|x| x.1)
        }) {
            return Ok(k);
        }
        let opts = self.file.messages.get(&m.name).cloned().unwrap_or_default();
        let counter = match &opts.counter {
            None => None,
            Some(c) => {
                let r = self
                    .dbc
                    .signal_of(&m.name, c)
                    .map_err(|source| MappingError::Lookup {
                        key: format!("messages.{}.counter", m.name),
                        source,
                    })?;
                if r.codec.field.length() > 32 || r.codec.signed {
                    return Err(invalid(
                        &format!("messages.{}.counter", m.name),
                        "a counter is an unsigned signal of at most 32 bits",
                    ));
                }
                Some(r)
            }
        };
        let crc = match &opts.crc {
            None => None,
            Some(c) => {
                let ckey = format!("messages.{}.crc", m.name);
                let s = m.signals.iter().find(|s| &s.name == c).ok_or_else(|| {
                    MappingError::Lookup {
                        key: ckey.clone(),
                        source: LookupError::NoSignal {
                            message: m.name.clone(),
                            signal: c.clone(),
                        },
                    }
                })?;
                let intel = s.byte_order == super::signal::ByteOrder::Intel;
                let byte = s.start_bit / 8;
                let aligned = s.length == 8
                    && if intel {
                        s.start_bit % 8 == 0
                    } else {
                        s.start_bit % 8 == 7
                    };
                if !aligned {
                    return Err(invalid(&ckey, "a CRC-8 signal is 8 bits in one byte"));
                }
                Some(Crc {
                    byte: byte as usize,
                    data_id: opts.data_id,
                })
            }
        };
        let cycle_time_s = opts.cycle_time_s.or(m.cycle_time_s);
        if let Some(t) = cycle_time_s {
            if t.is_nan() || t < 0.0 {
                return Err(invalid(
                    &format!("messages.{}.cycle_time_s", m.name),
                    "negative",
                ));
            }
        }
        g.slots
            .push(Slot {
                message,
                id: m.id,
                extended: m.extended,
                fd: m.fd,
                length: m.length,
                mux,
                counter,
                crc,
                cycle_time_s,
            })
            .map_err(|_| invalid(key, format!("more than {MAX_SLOTS} frames in one group")))?;
        let k = g.slots.len() - 1;
        if g.counter_slot.is_none() && counter.is_some() {
            g.counter_slot = Some(k);
        }
        Ok(k)
    }

    fn list(
        &self,
        g: &mut Group,
        base: usize,
        key: &str,
        specs: &[SignalSpec],
        unit: &str,
    ) -> Result<(), MappingError> {
        if specs.len() > AXES {
            return Err(invalid(
                key,
                format!("{} entries, the wire has {AXES} axes", specs.len()),
            ));
        }
        for (k, s) in specs.iter().enumerate() {
            self.role(g, base + k, &format!("{key}[{k}]"), s, unit)?;
        }
        Ok(())
    }
}

impl Mapping {
    /// Read a mapping file and its DBC (relative to it) for a loop at `loop_rate_hz`
    /// on a bus of `shape` (whose native ids the foreign ones must not use).
    pub fn load(path: &Path, shape: Shape, loop_rate_hz: f64) -> Result<Mapping, MappingError> {
        let text = std::fs::read_to_string(path).map_err(|source| MappingError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let file: MappingFile = toml::from_str(&text).map_err(|e| MappingError::Toml {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let dbc_path = path.parent().unwrap_or(Path::new(".")).join(&file.dbc);
        let dbc = Dbc::read(&dbc_path)?;
        let mut m = Mapping::resolve(&file, &dbc, shape, loop_rate_hz)?;
        m.source = path.to_path_buf();
        m.dbc_path = dbc_path;
        Ok(m)
    }

    /// Resolve a parsed mapping against a parsed DBC.
    pub fn resolve(
        file: &MappingFile,
        dbc: &Dbc,
        shape: Shape,
        loop_rate_hz: f64,
    ) -> Result<Mapping, MappingError> {
        if !(loop_rate_hz.is_finite() && loop_rate_hz > 0.0) {
            return Err(invalid(
                "loop_rate_hz",
                format!("{loop_rate_hz} is not a rate"),
            ));
        }
        let b = Builder {
            dbc,
            file,
            period_s: 1.0 / loop_rate_hz,
        };
        for name in file.messages.keys() {
            if dbc.message(name).is_none() {
                return Err(MappingError::Lookup {
                    key: format!("messages.{name}"),
                    source: LookupError::NoMessage(name.clone()),
                });
            }
        }
        // Sensor.
        let mut s = Group::new();
        if file.sensor.radial.is_empty() || file.sensor.radial.len() > PLANES {
            return Err(invalid(
                "sensor.radial",
                format!(
                    "{} planes: give 1 or {PLANES} [x, y] pairs",
                    file.sensor.radial.len()
                ),
            ));
        }
        for (p, xy) in file.sensor.radial.iter().enumerate() {
            if xy.len() != 2 {
                return Err(invalid(&format!("sensor.radial[{p}]"), "a plane is [x, y]"));
            }
            for (a, spec) in xy.iter().enumerate() {
                b.role(
                    &mut s,
                    SENSOR_RADIAL + 2 * p + a,
                    &format!("sensor.radial[{p}][{a}]"),
                    spec,
                    "m",
                )?;
            }
        }
        if let Some(x) = &file.sensor.axial {
            b.role(&mut s, SENSOR_AXIAL, "sensor.axial", x, "m")?;
        }
        if let Some(x) = &file.sensor.speed {
            b.role(&mut s, SENSOR_SPEED, "sensor.speed", x, "rad/s")?;
        }
        b.settle(&mut s, "sensor")?;
        b.check_rx_cycle(&s, "sensor")?;
        // Command.
        let mut c = Group::new();
        if file.command.current.is_empty() {
            return Err(invalid("command.current", "no current command mapped"));
        }
        b.list(
            &mut c,
            CMD_CURRENT,
            "command.current",
            &file.command.current,
            "A",
        )?;
        b.list(
            &mut c,
            CMD_ENABLE,
            "command.enable",
            &file.command.enable,
            "1",
        )?;
        for (k, key, spec, unit) in [
            (
                CMD_DRIVE,
                "command.drive_enable",
                &file.command.drive_enable,
                "1",
            ),
            (CMD_BRAKE, "command.brake", &file.command.brake, "1"),
            (
                CMD_BRAKE_TORQUE,
                "command.brake_torque",
                &file.command.brake_torque,
                "N m",
            ),
            (
                CMD_SPEED,
                "command.speed_setpoint",
                &file.command.speed_setpoint,
                "rad/s",
            ),
        ] {
            if let Some(x) = spec {
                b.role(&mut c, k, key, x, unit)?;
            }
        }
        b.settle(&mut c, "command")?;
        // Status.
        let st = match &file.status {
            None => None,
            Some(sp) => {
                let mut g = Group::new();
                b.list(&mut g, ST_MEASURED, "status.measured", &sp.measured, "A")?;
                b.list(&mut g, ST_ENABLED, "status.enabled", &sp.enabled, "1")?;
                if let Some(x) = &sp.command_timeout {
                    b.role(&mut g, ST_TIMEOUT, "status.command_timeout", x, "1")?;
                }
                b.settle(&mut g, "status")?;
                if g.slots.is_empty() {
                    return Err(invalid("status", "maps no signal (leave the table out)"));
                }
                Some(g)
            }
        };
        let groups = [Some(s), Some(c), st];
        check_native_ids(dbc, shape)?;
        let mut frames = Vec::new();
        for (g, kind) in
            groups
                .iter()
                .zip([GroupKind::Sensor, GroupKind::Command, GroupKind::Status])
        {
            for sl in g.iter().flat_map(|g| g.slots.iter()) {
                let m = &dbc.messages[sl.message];
                frames.push(MappedFrame {
                    group: kind,
                    name: match sl.mux {
                        Some((_, v)) => format!("{}[{v}]", m.name),
                        None => m.name.clone(),
                    },
                    id: sl.id,
                    extended: sl.extended,
                    fd: sl.fd,
                    length: sl.length,
                });
            }
        }
        Ok(Mapping {
            groups,
            frames,
            source: PathBuf::new(),
            dbc_path: PathBuf::new(),
            period_s: b.period_s,
        })
    }

    /// Whether our message kind travels as foreign frames.
    pub fn maps(&self, kind: GroupKind) -> bool {
        self.groups[kind.index()].is_some()
    }

    /// Whether a frame is one of the mapped foreign messages.
    pub fn is_foreign(&self, f: &Frame) -> bool {
        self.groups.iter().flatten().any(|g| {
            g.slots
                .iter()
                .any(|s| s.id == f.id && s.extended == f.extended)
        })
    }
}

impl Builder<'_> {
    /// Plain signals of multiplexed messages: in every slot of their message, or in a
    /// slot of their own when no multiplexed signal of it is mapped.
    fn settle(&self, g: &mut Group, key: &str) -> Result<(), MappingError> {
        for k in 0..MAX_ROLES {
            let Some(r) = g.roles[k] else { continue };
            if !r.any_slot {
                continue;
            }
            let slot = match g.slots.iter().position(|s| s.message == r.message) {
                Some(i) => i,
                None => {
                    let i = self.slot(g, r.message, None, key)?;
                    if let Some(x) = g.roles[k].as_mut() {
                        x.any_slot = false;
                    }
                    i
                }
            };
            if let Some(x) = g.roles[k].as_mut() {
                x.slot = slot;
            }
        }
        Ok(())
    }

    /// A sample cannot arrive faster than its frames' cycle times say.
    fn check_rx_cycle(&self, g: &Group, what: &str) -> Result<(), MappingError> {
        for s in &g.slots {
            if let Some(t) = s.cycle_time_s {
                if t > 0.0 && t > self.period_s * 1.01 {
                    let name = self
                        .dbc
                        .message_by_id(s.id, s.extended)
                        .map(|m| m.name.as_str())
                        .unwrap_or("?");
                    return Err(invalid(
                        &format!("messages.{name}"),
                        format!(
                            "the {what} frame {name} comes every {:.3} ms (its cycle time), the loop needs one every {:.3} ms",
                            t * 1e3,
                            self.period_s * 1e3
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Every foreign message of the DBC against the native ids that still travel.
fn check_native_ids(dbc: &Dbc, shape: Shape) -> Result<(), MappingError> {
    for m in &dbc.messages {
        if m.extended {
            continue;
        }
        for l in layout::MESSAGES {
            let clash = match shape {
                Shape::Fd => m.id == l.fd_id,
                Shape::Classic => {
                    m.id >= l.classic_id && m.id < l.classic_id + l.classic_parts() as u32
                }
            };
            // Any message of the rig's DBC may be on the bus, mapped or not.
            if clash {
                return Err(invalid(
                    &format!("dbc {}", m.name),
                    format!(
                        "identifier {:#x} is amb-hil's {} frame, which still travels on this bus (heartbeat, alarms, operator, truth, end of run)",
                        m.id, l.name
                    ),
                ));
            }
        }
    }
    Ok(())
}

// ------------------------------------------------------------------ the loop

/// What a mapped receiver refused or repaired.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct MappedStats {
    pub accepted: u64,
    pub crc_errors: u64,
    pub repeated: u64,
    pub lost: u64,
    pub bad_length: u64,
    /// Sensor values outside their range or changing faster than `max_rate`.
    pub implausible: u64,
    /// Command values saturated to their signal's range (sender).
    pub saturated: u64,
}

/// Why a mapped frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MappedError {
    #[error("identifier {id:#x}: {got} bytes, the DBC has {want}")]
    Length { id: u32, got: usize, want: usize },
    #[error("identifier {0:#x}: CRC mismatch (corrupted frame)")]
    Crc(u32),
    #[error("identifier {0:#x}: repeated counter (duplicated frame)")]
    Repeated(u32),
}

/// The decoded message of a complete group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mapped {
    Sensor(SensorMsg),
    Command(CommandMsg),
    Status(AmpStatusMsg),
}

#[derive(Debug, Clone, Copy, Default)]
struct RxGroup {
    seen: u16,
    values: [f64; MAX_ROLES],
    /// Last decoded cycle and the values it had (for the rate check).
    last_cycle: Option<u32>,
    last_values: [f64; MAX_ROLES],
    count: u32,
    counters: [Option<u32>; MAX_SLOTS],
    cycle: Option<u32>,
}

/// The receiving end of a mapping (per node), no allocation per frame.
#[derive(Debug, Clone, Default)]
pub struct MappedRx {
    rx: [RxGroup; 3],
    reference: Option<u32>,
    pub stats: MappedStats,
}

/// The counter `raw` of `bits` bits as the cycle nearest `reference`.
fn extend(raw: u32, bits: u32, reference: u32) -> u32 {
    if bits >= 32 {
        return raw;
    }
    let m = 1u32 << bits;
    let delta = raw.wrapping_sub(reference) & (m - 1);
    if delta < m / 2 {
        reference.wrapping_add(delta)
    } else {
        reference.wrapping_sub(m - delta)
    }
}

fn crc_of(d: &[u8], c: Crc) -> u8 {
    let mut x = crc::crc8_update(crc::CRC8_INIT, &[c.data_id as u8, (c.data_id >> 8) as u8]);
    for (k, b) in d.iter().enumerate() {
        if k != c.byte {
            x = crc::crc8_update(x, &[*b]);
        }
    }
    crc::crc8_finish(x)
}

impl MappedRx {
    pub fn new() -> MappedRx {
        MappedRx::default()
    }

    /// The receiver's own cycle: counters are extended to the cycle nearest it (the
    /// plant sets its cycle before each receive; the controller leaves it unset and
    /// counts from the last sample).
    pub fn set_reference(&mut self, cycle: u32) {
        self.reference = Some(cycle);
    }

    /// Forget counters and partial groups (a peer restarted).
    pub fn reset(&mut self) {
        self.rx = Default::default();
    }

    /// One frame: `None` when it is not a mapped frame (ours, or another of the rig's);
    /// `Some(Ok(None))` a group still incomplete.
    pub fn decode(
        &mut self,
        map: &Mapping,
        f: &Frame,
    ) -> Option<Result<Option<Mapped>, MappedError>> {
        for (gi, g) in map.groups.iter().enumerate() {
            let Some(g) = g else { continue };
            let Some(si) = g.slots.iter().position(|s| s.matches(f)) else {
                continue;
            };
            return Some(self.slot(map, gi, g, si, f));
        }
        None
    }

    fn slot(
        &mut self,
        map: &Mapping,
        gi: usize,
        g: &Group,
        si: usize,
        f: &Frame,
    ) -> Result<Option<Mapped>, MappedError> {
        let s = &g.slots[si];
        let d = f.data();
        if d.len() < s.length {
            self.stats.bad_length += 1;
            return Err(MappedError::Length {
                id: f.id,
                got: d.len(),
                want: s.length,
            });
        }
        if let Some(c) = s.crc {
            if crc_of(&d[..s.length], c) != d[c.byte] {
                self.stats.crc_errors += 1;
                return Err(MappedError::Crc(f.id));
            }
        }
        let reference = self.reference;
        let st = &mut self.rx[gi];
        let mut cycle_of_slot = None;
        if let Some(cs) = s.counter {
            let bits = cs.codec.field.length();
            let raw = cs.codec.field.get(d).unwrap_or(0) as u32;
            if let Some(prev) = st.counters[si] {
                let m = 1u64 << bits.min(32);
                let delta = (raw as u64).wrapping_sub(prev as u64) % m;
                if delta == 0 {
                    self.stats.repeated += 1;
                    return Err(MappedError::Repeated(f.id));
                }
                if g.counter_slot == Some(si) {
                    self.stats.lost += delta - 1;
                }
            }
            st.counters[si] = Some(raw);
            if g.counter_slot == Some(si) {
                let r = reference.or(st.last_cycle).unwrap_or(raw);
                cycle_of_slot = Some(extend(raw, bits, r));
            }
        }
        if st.seen & (1 << si) != 0 {
            // The same frame again before the others: one of theirs was lost (with a
            // counter, its gap counts the loss).
            if g.counter_slot.is_none() {
                self.stats.lost += 1;
            }
            st.seen = 0;
        }
        for (k, r) in g.roles.iter().enumerate() {
            if let Some(r) = r {
                if r.in_slot(si, s) {
                    st.values[k] = r.sig.codec.decode(d).unwrap_or(f64::NAN) * r.to_si;
                }
            }
        }
        if let Some(c) = cycle_of_slot {
            st.cycle = Some(c);
        }
        st.seen |= 1 << si;
        let all = (1u16 << g.slots.len()) - 1;
        if st.seen != all {
            return Ok(None);
        }
        st.seen = 0;
        let cycle = match st.cycle.take() {
            Some(c) => c,
            None => match reference {
                Some(r) if gi == GroupKind::Command.index() => r,
                _ => {
                    let c = st.count;
                    st.count = st.count.wrapping_add(1);
                    c
                }
            },
        };
        let dt = match st.last_cycle {
            Some(p) if cycle.wrapping_sub(p) < 1 << 30 && cycle != p => {
                cycle.wrapping_sub(p) as f64 * map.period_s
            }
            _ => f64::INFINITY,
        };
        let mut valid = [true; MAX_ROLES];
        for (k, r) in g.roles.iter().enumerate() {
            let Some(r) = r else {
                valid[k] = false;
                continue;
            };
            let v = st.values[k];
            let ok = v.is_finite()
                && v >= r.min
                && v <= r.max
                && (dt.is_infinite()
                    || !st.last_values[k].is_finite()
                    || (v - st.last_values[k]).abs() <= r.max_rate * dt);
            if !ok && gi == GroupKind::Sensor.index() {
                self.stats.implausible += 1;
            }
            valid[k] = ok;
        }
        st.last_values = st.values;
        st.last_cycle = Some(cycle);
        self.stats.accepted += 1;
        let v = &st.values;
        Ok(Some(match gi {
            0 => {
                let mut m = SensorMsg {
                    cycle,
                    ..SensorMsg::default()
                };
                for p in 0..PLANES {
                    for a in 0..2 {
                        let k = SENSOR_RADIAL + 2 * p + a;
                        m.radial_valid[p][a] = valid[k];
                        m.radial_m[p][a] = if valid[k] { v[k] } else { 0.0 };
                    }
                }
                m.axial_valid = valid[SENSOR_AXIAL];
                m.axial_m = if m.axial_valid { v[SENSOR_AXIAL] } else { 0.0 };
                m.speed_valid = valid[SENSOR_SPEED];
                m.speed_rad_s = if m.speed_valid { v[SENSOR_SPEED] } else { 0.0 };
                m.amp_enabled = self.rx[GroupKind::Status.index()].enabled_mask(map);
                Mapped::Sensor(m)
            }
            1 => {
                let mut m = CommandMsg {
                    cycle,
                    ..CommandMsg::default()
                };
                let mut mask = 0u8;
                for a in 0..AXES {
                    if g.roles[CMD_CURRENT + a].is_some() {
                        m.current_a[a] = if v[CMD_CURRENT + a].is_finite() {
                            v[CMD_CURRENT + a]
                        } else {
                            0.0
                        };
                    }
                    let on = match g.roles[CMD_ENABLE + a] {
                        Some(_) => v[CMD_ENABLE + a] >= 0.5,
                        // No enable signal: an axis with a current command is on.
                        None => g.roles[CMD_CURRENT + a].is_some(),
                    };
                    if on {
                        mask |= 1 << a;
                    }
                }
                m.enable_mask = mask;
                m.drive_enabled = g.roles[CMD_DRIVE].is_some() && v[CMD_DRIVE] >= 0.5;
                m.brake_engaged = g.roles[CMD_BRAKE].is_some() && v[CMD_BRAKE] >= 0.5;
                if g.roles[CMD_BRAKE_TORQUE].is_some() && v[CMD_BRAKE_TORQUE].is_finite() {
                    m.brake_torque_n_m = v[CMD_BRAKE_TORQUE];
                }
                if g.roles[CMD_SPEED].is_some() && v[CMD_SPEED].is_finite() {
                    m.speed_setpoint_rad_s = v[CMD_SPEED];
                }
                Mapped::Command(m)
            }
            _ => {
                let mut m = AmpStatusMsg {
                    cycle,
                    ..AmpStatusMsg::default()
                };
                for a in 0..AXES {
                    if g.roles[ST_MEASURED + a].is_some() && v[ST_MEASURED + a].is_finite() {
                        m.measured_a[a] = v[ST_MEASURED + a];
                    }
                }
                m.amp_enabled = mask_of(g, v, ST_ENABLED);
                m.command_timeout = g.roles[ST_TIMEOUT].is_some() && v[ST_TIMEOUT] >= 0.5;
                Mapped::Status(m)
            }
        }))
    }
}

fn mask_of(g: &Group, v: &[f64; MAX_ROLES], base: usize) -> u8 {
    let mut mask = 0u8;
    for a in 0..AXES {
        if g.roles[base + a].is_some() && v[base + a] >= 0.5 {
            mask |= 1 << a;
        }
    }
    mask
}

impl RxGroup {
    /// The enable mask the last amplifier status reported.
    fn enabled_mask(&self, map: &Mapping) -> u8 {
        match &map.groups[GroupKind::Status.index()] {
            Some(g) if self.last_cycle.is_some() => mask_of(g, &self.last_values, ST_ENABLED),
            _ => 0,
        }
    }
}

/// The sending end of a mapping.
#[derive(Debug, Clone, Default)]
pub struct MappedTx {
    pub stats: MappedStats,
}

impl MappedTx {
    pub fn new() -> MappedTx {
        MappedTx::default()
    }

    /// The frames of `msg` as the mapping lays them out, appended to `out`; `false`
    /// when the mapping has no foreign frames for it (it travels natively).
    pub fn encode<const N: usize>(
        &mut self,
        map: &Mapping,
        msg: &Mapped,
        out: &mut heapless::Vec<Frame, N>,
    ) -> bool {
        let (gi, cycle) = match msg {
            Mapped::Sensor(m) => (0, m.cycle),
            Mapped::Command(m) => (1, m.cycle),
            Mapped::Status(m) => (2, m.cycle),
        };
        let Some(g) = &map.groups[gi] else {
            return false;
        };
        let mut values = [f64::NAN; MAX_ROLES];
        match msg {
            Mapped::Sensor(m) => {
                for p in 0..PLANES {
                    for a in 0..2 {
                        values[SENSOR_RADIAL + 2 * p + a] = m.radial_m[p][a];
                    }
                }
                values[SENSOR_AXIAL] = m.axial_m;
                values[SENSOR_SPEED] = m.speed_rad_s;
            }
            Mapped::Command(m) => {
                for a in 0..AXES {
                    values[CMD_CURRENT + a] = m.current_a[a];
                    values[CMD_ENABLE + a] = f64::from((m.enable_mask >> a) & 1);
                }
                values[CMD_DRIVE] = f64::from(u8::from(m.drive_enabled));
                values[CMD_BRAKE] = f64::from(u8::from(m.brake_engaged));
                values[CMD_BRAKE_TORQUE] = m.brake_torque_n_m;
                values[CMD_SPEED] = m.speed_setpoint_rad_s;
            }
            Mapped::Status(m) => {
                for a in 0..AXES {
                    values[ST_MEASURED + a] = m.measured_a[a];
                    values[ST_ENABLED + a] = f64::from((m.amp_enabled >> a) & 1);
                }
                values[ST_TIMEOUT] = f64::from(u8::from(m.command_timeout));
            }
        }
        for (si, s) in g.slots.iter().enumerate() {
            let mut d = [0u8; MAX_DATA];
            let p = &mut d[..s.length];
            if let Some((sel, v)) = s.mux {
                let _ = sel.put(p, v);
            }
            for (k, r) in g.roles.iter().enumerate() {
                if let Some(r) = r {
                    if r.in_slot(si, s) {
                        let phys = values[k] / r.to_si;
                        if let Ok(Fit::Saturated) = r.sig.encode(p, phys) {
                            self.stats.saturated += 1;
                        }
                    }
                }
            }
            if let Some(c) = s.counter {
                let bits = c.codec.field.length();
                let mask = if bits >= 32 {
                    u32::MAX
                } else {
                    (1u32 << bits) - 1
                };
                let _ = c.codec.field.put(p, u64::from(cycle & mask));
            }
            if let Some(c) = s.crc {
                p[c.byte] = crc_of(p, c);
            }
            if let Ok(f) = Frame::new(s.id, s.extended, s.fd, p) {
                if out.push(f).is_err() {
                    return true;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_extend_to_the_nearest_cycle() {
        assert_eq!(extend(8, 4, 1000), 1000);
        assert_eq!(extend(9, 4, 1000), 1001);
        assert_eq!(extend(7, 4, 1000), 999);
        assert_eq!(extend(0, 4, 15), 16);
        assert_eq!(extend(15, 4, 0), u32::MAX);
        assert_eq!(extend(200, 8, 100), 200);
    }

    #[test]
    fn dbc_units_have_si_factors() {
        assert_eq!(unit_to_si("um"), Some(1e-6));
        assert!((unit_to_si("rpm").unwrap() - 0.104_719_755_119_659_77).abs() < 1e-15);
        assert_eq!(unit_to_si("furlong"), None);
    }
}
