//! A record read back per cycle: the controller's inputs (sensor readings with their
//! validity, speed, the operator commands it received) and its recorded outputs
//! (positions, current commands, state), plus the plant truth when the record has it.
//! `amb replay --to-bus` plays the inputs onto a bus; `amb replay --controller` feeds
//! them through a controller and diffs its outputs against the recorded ones.

use super::inputs::CommandRecord;
use super::mcap_in;
use super::proto;
use super::sample::{VALID_AXIAL, VALID_SPEED};
use mcap::records::Record;
use std::collections::BTreeMap;

/// One recorded cycle.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplaySample {
    pub cycle: u64,
    pub time_s: f64,
    /// Plane j axis k at index 2j + k, m.
    pub sensor_m: [f64; 4],
    pub planes: usize,
    pub axial_m: f64,
    /// `VALID_*` bits and plane bits; all valid in a record that predates them.
    pub valid: u8,
    pub speed_rad_s: f64,
    /// Commands received before this cycle's step.
    pub commands: Vec<CommandRecord>,
    /// Live tuning changes of this cycle (`/amb/tuning`): accepted ones took effect
    /// with this cycle's step.
    pub tunes: Vec<super::inputs::TuneRecord>,
    /// The excitation at the summing point this cycle (`/amb/excitation`); its `start`
    /// was started before this cycle's step.
    pub excitation: Option<super::inputs::ExcitationRecord>,
    /// Recorded outputs: position and current command per axis.
    pub position_m: Vec<f64>,
    pub current_cmd_a: Vec<f64>,
    pub current_meas_a: Vec<f64>,
    /// State name and enable mask, where the record has a state message this cycle.
    pub state: Option<(String, u8)>,
    /// The bus health the link reported, per channel (`/bus/health`; `None` in a record
    /// of a link without one). `since` is not recorded.
    pub bus: Option<crate::bus_health::ChannelsHealth>,
    /// The controller's bus-fault input of the step (false without `/bus/health`).
    pub bus_fault: bool,
}

impl ReplaySample {
    pub fn radial_valid(&self, plane: usize, axis: usize) -> bool {
        self.valid & (1 << (2 * plane + axis)) != 0
    }
    pub fn axial_valid(&self) -> bool {
        self.valid & VALID_AXIAL != 0
    }
    pub fn speed_valid(&self) -> bool {
        self.valid & VALID_SPEED != 0
    }
}

/// Plant truth of one recorded cycle (co-simulated plant only).
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
pub struct TruthSample {
    pub t_s: f64,
    pub cycle: u64,
    pub normal_force_n: Vec<f64>,
    /// Largest normal force since the previous recorded sample, N.
    #[serde(default)]
    pub peak_force_n: Vec<f64>,
    #[serde(default)]
    pub tangential_force_n: Vec<f64>,
    #[serde(default)]
    pub penetration_m: Vec<f64>,
    pub race_speed_rad_s: Vec<f64>,
    #[serde(default)]
    pub unit_force_n: Vec<Vec<f64>>,
    #[serde(default)]
    pub roller_speed_rad_s: Vec<Vec<f64>>,
    pub x_m: Vec<f64>,
    pub y_m: Vec<f64>,
}

/// A record read back.
#[derive(Debug, Clone, Default)]
pub struct Replay {
    pub samples: Vec<ReplaySample>,
    pub truth: Vec<TruthSample>,
    /// The `amb_hil.record` metadata.
    pub meta: BTreeMap<String, String>,
    /// Control axis names (`/amb/position` channel metadata).
    pub axes: Vec<String>,
    /// Cycles left out because one of their per-cycle messages (sensor, speed,
    /// position, currents) is not in the file: a cycle split by a lost chunk or by the
    /// end of a killed writer's file. Such a cycle is never read as zeros.
    pub incomplete_cycles: u64,
    /// The `amb_hil.recovered` metadata of a file rewritten by `amb replay --recover`:
    /// what its source lost.
    pub recovered: Option<BTreeMap<String, String>>,
    /// The attached rig file.
    pub rig_text: Option<String>,
}

fn all_valid() -> u8 {
    0x3F
}

fn pb<M: prost::Message + Default>(data: &[u8]) -> Result<M, String> {
    M::decode(data).map_err(|e| e.to_string())
}

fn need<T>(v: Option<T>, what: &str) -> Result<T, String> {
    v.ok_or_else(|| format!("`{what}` missing"))
}

/// A message of scalar fields, looked up by name (JSON) or tag (protobuf).
enum Fields {
    Proto(BTreeMap<u32, proto::Wire>),
    Json(serde_json::Map<String, serde_json::Value>),
}

impl Fields {
    fn parse(data: &[u8], is_proto: bool) -> Result<Fields, String> {
        let f = if is_proto {
            Fields::Proto(proto::wire_fields(data)?)
        } else {
            match serde_json::from_slice(data).map_err(|e| e.to_string())? {
                serde_json::Value::Object(m) => Fields::Json(m),
                _ => return Err("not a JSON object".into()),
            }
        };
        // The per-axis arrays of earlier files (`values`, tag 3; the truth's arrays).
        let legacy = match &f {
            Fields::Proto(m) => matches!(m.get(&3), Some(proto::Wire::Bytes(_))),
            Fields::Json(m) => m
                .get("values")
                .or(m.get("normal_force_n"))
                .is_some_and(|v| v.is_array()),
        };
        if legacy {
            return Err("per-axis arrays (a record written before the scalar fields of docs/mcap-format.md); this build reads scalar fields only".into());
        }
        Ok(f)
    }

    fn f64(&self, name: &str, tag: u32) -> Option<f64> {
        match self {
            Fields::Proto(m) => m.get(&tag).and_then(proto::Wire::f64),
            Fields::Json(m) => m.get(name).and_then(serde_json::Value::as_f64),
        }
    }

    fn u64(&self, name: &str, tag: u32) -> Option<u64> {
        match self {
            Fields::Proto(m) => m.get(&tag).and_then(proto::Wire::u64),
            Fields::Json(m) => m.get(name).and_then(serde_json::Value::as_u64),
        }
    }

    /// The fields `names` from tag `first` on, up to the first one missing.
    fn series<S: AsRef<str>>(&self, names: &[S], first: u32) -> Vec<f64> {
        names
            .iter()
            .zip(first..)
            .map_while(|(n, t)| self.f64(n.as_ref(), t))
            .collect()
    }

    fn head(&self) -> Result<(f64, u64), String> {
        Ok((
            need(self.f64("t_s", 1), "t_s")?,
            need(self.u64("cycle", 2), "cycle")?,
        ))
    }
}

struct Axes {
    t_s: f64,
    cycle: u64,
    values: Vec<f64>,
    axial_m: f64,
    valid: u8,
}

/// A per-axis message (`AxisPositions`, `AxisCurrents`: fields `names`).
fn decode_axes(data: &[u8], is_proto: bool, names: &[&str; 5]) -> Result<Axes, String> {
    let m = Fields::parse(data, is_proto)?;
    let (t_s, cycle) = m.head()?;
    Ok(Axes {
        t_s,
        cycle,
        values: m.series(names, proto::AXIS_TAG),
        axial_m: 0.0,
        valid: all_valid(),
    })
}

fn decode_sensor(data: &[u8], is_proto: bool) -> Result<Axes, String> {
    let m = Fields::parse(data, is_proto)?;
    let (t_s, cycle) = m.head()?;
    let mut values = m.series(&proto::PLANE_FIELDS, proto::PLANE_TAG);
    values.truncate(values.len() / 2 * 2);
    Ok(Axes {
        t_s,
        cycle,
        values,
        axial_m: m.f64("axial_m", 4).unwrap_or(0.0),
        valid: m.u64("valid", 5).map(|v| v as u8).unwrap_or_else(all_valid),
    })
}

fn speed(data: &[u8], proto: bool) -> Result<Speed, String> {
    if !proto {
        return serde_json::from_slice(data).map_err(|e| e.to_string());
    }
    let m: super::proto::SpeedMsg = pb(data)?;
    Ok(Speed {
        cycle: need(m.cycle, "cycle")?,
        speed_rad_s: need(m.speed_rad_s, "speed_rad_s")?,
    })
}

fn state(data: &[u8], proto: bool) -> Result<StateRec, String> {
    if !proto {
        return serde_json::from_slice(data).map_err(|e| e.to_string());
    }
    let m: super::proto::ControllerStateMsg = pb(data)?;
    Ok(StateRec {
        cycle: need(m.cycle, "cycle")?,
        state: need(m.state, "state")?,
        enable_mask: need(m.enable_mask, "enable_mask")? as u8,
    })
}

fn command(data: &[u8], proto: bool) -> Result<CommandRecord, String> {
    if !proto {
        return serde_json::from_slice(data).map_err(|e| e.to_string());
    }
    let m: super::proto::OperatorCommandMsg = pb(data)?;
    Ok(CommandRecord {
        t_s: need(m.t_s, "t_s")?,
        cycle: need(m.cycle, "cycle")?,
        command: need(m.command, "command")?,
        value: m.value,
        pattern: m.pattern,
        amb: m.amb,
        axis: m.axis,
        accepted: need(m.accepted, "accepted")?,
    })
}

fn truth(data: &[u8], is_proto: bool) -> Result<TruthSample, String> {
    use super::sample::{TRUTH_BEARINGS, TRUTH_UNITS};
    let m = Fields::parse(data, is_proto)?;
    let (t_s, cycle) = m.head()?;
    let mut t = TruthSample {
        t_s,
        cycle,
        ..TruthSample::default()
    };
    let names = proto::truth_field_names();
    let nq = proto::TRUTH_QUANTITIES.len();
    // Bearing b is there when its first field is.
    for b in 0..TRUTH_BEARINGS {
        let base = b * proto::TRUTH_FIELDS;
        let tag = |j: usize| proto::TRUTH_TAG + (base + j) as u32;
        let get = |j: usize| m.f64(&names[base + j], tag(j));
        let Some(normal) = get(0) else { break };
        let q = |j: usize| need(get(j), &names[base + j]);
        t.normal_force_n.push(normal);
        t.tangential_force_n.push(q(1)?);
        t.penetration_m.push(q(2)?);
        t.race_speed_rad_s.push(q(3)?);
        t.x_m.push(q(4)?);
        t.y_m.push(q(5)?);
        t.peak_force_n.push(q(6)?);
        t.unit_force_n
            .push(m.series(&names[base + nq..base + nq + TRUTH_UNITS], tag(nq)));
        t.roller_speed_rad_s.push(m.series(
            &names[base + nq + TRUTH_UNITS..base + proto::TRUTH_FIELDS],
            tag(nq + TRUTH_UNITS),
        ));
    }
    Ok(t)
}

/// A `/bus/health` message: its cycle, the fault flag and the channels.
fn bus_health(
    data: &[u8],
    is_proto: bool,
) -> Result<(u64, bool, crate::bus_health::ChannelsHealth), String> {
    use crate::bus_health::{BusHealth, BusState, ChannelsHealth, MAX_CHANNELS};
    let m = Fields::parse(data, is_proto)?;
    let (_, cycle) = m.head()?;
    let fault = need(m.u64("fault", 3), "fault")? != 0;
    let n = need(m.u64("channels", 4), "channels")?;
    if n > MAX_CHANNELS as u64 {
        return Err(format!("`channels` {n}: at most {MAX_CHANNELS}"));
    }
    let names = proto::bus_field_names();
    let nq = proto::BUS_QUANTITIES.len();
    let mut hs = [BusHealth::default(); MAX_CHANNELS];
    for (c, h) in hs.iter_mut().enumerate().take(n as usize) {
        let q = |j: usize| {
            let i = c * nq + j;
            need(m.u64(&names[i], proto::BUS_TAG + i as u32), &names[i])
        };
        let small = |j: usize| -> Result<u8, String> {
            u8::try_from(q(j)?).map_err(|_| format!("`{}` beyond 255", names[c * nq + j]))
        };
        let state = small(0)?;
        *h = BusHealth {
            state: BusState::from_code(state)
                .ok_or_else(|| format!("`{}` {state}: not a bus state", names[c * nq]))?,
            tx_errors: small(1)?,
            rx_errors: small(2)?,
            error_frames: q(3)?,
            bus_errors: q(4)?,
            bus_off_count: u32::try_from(q(5)?).unwrap_or(u32::MAX),
            restarts: u32::try_from(q(6)?).unwrap_or(u32::MAX),
            tx_queue_full: q(7)?,
            rx_overruns: q(8)?,
            controller_overflows: q(9)?,
            since: None,
        };
    }
    Ok((cycle, fault, ChannelsHealth::of(&hs[..n as usize])))
}

#[derive(serde::Deserialize)]
struct Speed {
    cycle: u64,
    speed_rad_s: f64,
}

#[derive(serde::Deserialize)]
struct StateRec {
    cycle: u64,
    state: String,
    enable_mask: u8,
}

/// Why a record could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Not MCAP, or damaged (a CRC, a magic, truncated): refused whole.
    #[error(transparent)]
    File(#[from] mcap_in::ReadError),
    /// Whole, but not a drop record this build reads (the message names the channel).
    #[error("{0}")]
    Content(String),
}

/// The per-cycle messages of a sample (bits of [`read`]'s completeness check).
const HAS_SENSOR: u8 = 1;
const HAS_SPEED: u8 = 2;
const HAS_POSITION: u8 = 4;
const HAS_CURRENT_CMD: u8 = 8;
const HAS_CURRENT_MEAS: u8 = 16;

/// Read a record. The file is verified first ([`mcap_in::read_verified`]: magics and
/// every CRC): a damaged one is refused (`--recover` rewrites what is intact). A file
/// that is not an amb-hil drop record or whose messages do not parse is an error naming
/// the channel. A cycle that lacks one of the per-cycle messages the file carries
/// (split by a lost chunk, or the last cycle of a killed writer) is left out and
/// counted in [`Replay::incomplete_cycles`], never filled with zeros.
pub fn read(buf: &[u8]) -> Result<Replay, ReadError> {
    let mut topics: BTreeMap<u16, (String, bool)> = BTreeMap::new();
    let mut axes: Vec<String> = Vec::new();
    let mut by_cycle: BTreeMap<u64, ReplaySample> = BTreeMap::new();
    let mut truth = Vec::new();
    let mut bad: Option<String> = None;
    let mut rig_text = None;
    // Which per-cycle messages each cycle has, and which the file has at all.
    let mut has: BTreeMap<u64, u8> = BTreeMap::new();
    let mut present = 0u8;
    let mut mark = |cycle: u64, bit: u8| {
        *has.entry(cycle).or_insert(0) |= bit;
        present |= bit;
    };
    fn at(m: &mut BTreeMap<u64, ReplaySample>, cycle: u64) -> &mut ReplaySample {
        m.entry(cycle).or_insert_with(|| ReplaySample {
            cycle,
            valid: all_valid(),
            ..ReplaySample::default()
        })
    }
    let ins = mcap_in::read_verified(buf, |r| match r {
        Record::Channel(c) => {
            if c.topic == "/amb/position" {
                if let Some(a) = c.metadata.get("axes") {
                    axes = a.split(',').map(str::to_string).collect();
                }
            }
            topics.insert(c.id, (c.topic.clone(), c.message_encoding == "protobuf"));
        }
        Record::Attachment { header, data, .. } if header.name == "rig.toml" => {
            rig_text = Some(String::from_utf8_lossy(&data).into_owned());
        }
        Record::Message { header, data } => {
            let (topic, is_proto) = match topics.get(&header.channel_id) {
                Some((t, p)) => (Some(t.as_str()), *p),
                None => (None, false),
            };
            let fail = |e: String| format!("{} message: {e}", topic.unwrap_or("?"));
            let r: Result<(), String> = (|| {
                match topic {
                    Some("/amb/sensor") => {
                        let a = decode_sensor(&data, is_proto).map_err(fail)?;
                        let s = at(&mut by_cycle, a.cycle);
                        let n = a.values.len().min(4);
                        s.sensor_m[..n].copy_from_slice(&a.values[..n]);
                        s.planes = n / 2;
                        s.time_s = a.t_s;
                        s.axial_m = a.axial_m;
                        s.valid = a.valid;
                        mark(a.cycle, HAS_SENSOR);
                    }
                    Some("/amb/speed") => {
                        let v = speed(&data, is_proto).map_err(fail)?;
                        at(&mut by_cycle, v.cycle).speed_rad_s = v.speed_rad_s;
                        mark(v.cycle, HAS_SPEED);
                    }
                    Some("/amb/position") => {
                        let a =
                            decode_axes(&data, is_proto, &proto::POSITION_FIELDS).map_err(fail)?;
                        mark(a.cycle, HAS_POSITION);
                        at(&mut by_cycle, a.cycle).position_m = a.values;
                    }
                    Some("/amb/current_command") => {
                        let a =
                            decode_axes(&data, is_proto, &proto::CURRENT_FIELDS).map_err(fail)?;
                        mark(a.cycle, HAS_CURRENT_CMD);
                        at(&mut by_cycle, a.cycle).current_cmd_a = a.values;
                    }
                    Some("/amb/current_measured") => {
                        let a =
                            decode_axes(&data, is_proto, &proto::CURRENT_FIELDS).map_err(fail)?;
                        mark(a.cycle, HAS_CURRENT_MEAS);
                        at(&mut by_cycle, a.cycle).current_meas_a = a.values;
                    }
                    Some("/amb/state") => {
                        let v = state(&data, is_proto).map_err(fail)?;
                        at(&mut by_cycle, v.cycle).state = Some((v.state, v.enable_mask));
                    }
                    Some("/amb/commands") => {
                        let c = command(&data, is_proto).map_err(fail)?;
                        at(&mut by_cycle, c.cycle).commands.push(c);
                    }
                    Some("/amb/tuning") => {
                        let t: super::inputs::TuneRecord =
                            serde_json::from_slice(&data).map_err(|e| fail(e.to_string()))?;
                        t.change().map_err(fail)?;
                        at(&mut by_cycle, t.cycle).tunes.push(t);
                    }
                    Some("/amb/excitation") => {
                        let x: super::inputs::ExcitationRecord =
                            serde_json::from_slice(&data).map_err(|e| fail(e.to_string()))?;
                        let cycle = x.cycle;
                        at(&mut by_cycle, cycle).excitation = Some(x);
                    }
                    Some("/bus/health") => {
                        let (cycle, fault, h) = bus_health(&data, is_proto).map_err(fail)?;
                        let s = at(&mut by_cycle, cycle);
                        s.bus_fault = fault;
                        s.bus = (h.channels > 0).then_some(h);
                    }
                    Some("/plant/bearing_truth") => {
                        truth.push(self::truth(&data, is_proto).map_err(fail)?);
                    }
                    _ => {}
                }
                Ok(())
            })();
            if let Err(e) = r {
                bad = bad.clone().or(Some(e));
            }
        }
        _ => {}
    })?;
    if let Some(e) = bad {
        return Err(ReadError::Content(e));
    }
    let Some(meta) = ins.metadata.get("amb_hil.record") else {
        return Err(ReadError::Content(
            "not an amb-hil drop record (no amb_hil.record metadata)".into(),
        ));
    };
    truth.sort_by_key(|t: &TruthSample| t.cycle);
    let before = by_cycle.len();
    // A cycle that only has commands or a state (no per-cycle message at all) is not
    // a sample either.
    let complete = |cycle: u64| has.get(&cycle).is_some_and(|&h| h & present == present);
    let samples: Vec<ReplaySample> = by_cycle
        .into_values()
        .filter(|s| complete(s.cycle))
        .collect();
    // The truth of a left-out cycle goes with it (no truth without its sample).
    truth.retain(|t| complete(t.cycle));
    Ok(Replay {
        incomplete_cycles: (before - samples.len()) as u64,
        samples,
        truth,
        meta: meta.clone(),
        axes,
        recovered: ins
            .metadata
            .get(super::recover::RECOVERED_METADATA)
            .cloned(),
        rig_text,
    })
}

/// The samples of a record, in cycle order.
pub fn sensor_stream(buf: &[u8]) -> Result<Vec<ReplaySample>, ReadError> {
    Ok(read(buf)?.samples)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `/bus/health` message as JSON.
    fn msg(extra: &str) -> Vec<u8> {
        format!(r#"{{"t_s":0.5,"cycle":5000,"fault":1,"channels":1,{extra}}}"#).into_bytes()
    }

    const CH0: &str = r#""ch0_state":3,"ch0_tx_errors":255,"ch0_rx_errors":0,"ch0_error_frames":70000,"ch0_bus_errors":1,"ch0_bus_offs":1,"ch0_restarts":0,"ch0_tx_queue_full":2,"ch0_rx_overruns":0,"ch0_controller_overflows":0"#;

    #[test]
    fn a_bus_health_message_reads_back_or_is_refused_by_its_field() {
        let (cycle, fault, h) = bus_health(&msg(CH0), false).unwrap();
        assert_eq!((cycle, fault), (5000, true));
        let c = h.channels()[0];
        assert_eq!(c.state, crate::bus_health::BusState::BusOff);
        assert_eq!(
            (c.tx_errors, c.error_frames, c.tx_queue_full),
            (255, 70_000, 2)
        );
        let bad = |from: &str, to: &str| bus_health(&msg(&CH0.replace(from, to)), false);
        let e = bad(r#""ch0_state":3"#, r#""ch0_state":4"#).unwrap_err();
        assert!(
            e.contains("ch0_state") && e.contains("not a bus state"),
            "{e}"
        );
        let e = bad(r#""ch0_tx_errors":255"#, r#""ch0_tx_errors":256"#).unwrap_err();
        assert!(e.contains("ch0_tx_errors"), "{e}");
        let e = bad(r#","ch0_restarts":0"#, "").unwrap_err();
        assert!(e.contains("ch0_restarts") && e.contains("missing"), "{e}");
        let three = String::from_utf8(msg(CH0))
            .unwrap()
            .replace(r#""channels":1"#, r#""channels":3"#);
        let e = bus_health(three.as_bytes(), false).unwrap_err();
        assert!(e.contains("channels"), "{e}");
    }
}
