//! A record read back per cycle: the controller's inputs (sensor readings with their
//! validity, speed, the operator commands it received) and its recorded outputs
//! (positions, current commands, state), plus the plant truth when the record has it.
//! `amb replay --to-bus` plays the inputs onto a bus; `amb replay --controller` feeds
//! them through a controller and diffs its outputs against the recorded ones.

use super::inputs::CommandRecord;
use super::recover;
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
    /// Recorded outputs: position and current command per axis.
    pub position_m: Vec<f64>,
    pub current_cmd_a: Vec<f64>,
    pub current_meas_a: Vec<f64>,
    /// State name and enable mask, where the record has a state message this cycle.
    pub state: Option<(String, u8)>,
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
    /// Why the file ends early, when it does (the samples are what is readable).
    pub damaged: Option<String>,
    /// The attached rig file.
    pub rig_text: Option<String>,
}

#[derive(serde::Deserialize)]
struct Axes {
    t_s: f64,
    cycle: u64,
    values: Vec<f64>,
    #[serde(default)]
    axial_m: f64,
    #[serde(default = "all_valid")]
    valid: u8,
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

fn decode_axes(data: &[u8], proto: bool) -> Result<Axes, String> {
    if !proto {
        return serde_json::from_slice(data).map_err(|e| e.to_string());
    }
    let m: super::proto::AxisValuesMsg = pb(data)?;
    Ok(Axes {
        t_s: need(m.t_s, "t_s")?,
        cycle: need(m.cycle, "cycle")?,
        values: m.values,
        axial_m: m.axial_m.unwrap_or(0.0),
        valid: m.valid.map(|v| v as u8).unwrap_or_else(all_valid),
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

fn truth(data: &[u8], proto: bool) -> Result<TruthSample, String> {
    if !proto {
        return serde_json::from_slice(data).map_err(|e| e.to_string());
    }
    let m: super::proto::BearingTruthMsg = pb(data)?;
    let units = |v: Vec<super::proto::UnitValuesMsg>| v.into_iter().map(|u| u.values).collect();
    Ok(TruthSample {
        t_s: need(m.t_s, "t_s")?,
        cycle: need(m.cycle, "cycle")?,
        normal_force_n: m.normal_force_n,
        tangential_force_n: m.tangential_force_n,
        penetration_m: m.penetration_m,
        race_speed_rad_s: m.race_speed_rad_s,
        unit_force_n: units(m.unit_force_n),
        roller_speed_rad_s: units(m.roller_speed_rad_s),
        x_m: m.x_m,
        y_m: m.y_m,
    })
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

/// Read a record; a file that is not an amb-hil drop record or whose messages do not
/// parse is an error naming the channel, a truncated one gives what is readable.
pub fn read(buf: &[u8]) -> Result<Replay, String> {
    let mut topics: BTreeMap<u16, (String, bool)> = BTreeMap::new();
    let mut axes: Vec<String> = Vec::new();
    let mut by_cycle: BTreeMap<u64, ReplaySample> = BTreeMap::new();
    let mut truth = Vec::new();
    let mut bad: Option<String> = None;
    let mut rig_text = None;
    fn at(m: &mut BTreeMap<u64, ReplaySample>, cycle: u64) -> &mut ReplaySample {
        m.entry(cycle).or_insert_with(|| ReplaySample {
            cycle,
            valid: all_valid(),
            ..ReplaySample::default()
        })
    }
    let ins = recover::walk_records(buf, |r| {
        match r {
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
                let (topic, proto) = match topics.get(&header.channel_id) {
                    Some((t, p)) => (Some(t.as_str()), *p),
                    None => (None, false),
                };
                let fail = |e: String| format!("{} message: {e}", topic.unwrap_or("?"));
                let r: Result<(), String> = (|| {
                    match topic {
                        Some("/amb/sensor") => {
                            let a = decode_axes(&data, proto).map_err(fail)?;
                            let s = at(&mut by_cycle, a.cycle);
                            let n = a.values.len().min(4);
                            s.sensor_m[..n].copy_from_slice(&a.values[..n]);
                            s.planes = n / 2;
                            s.time_s = a.t_s;
                            s.axial_m = a.axial_m;
                            s.valid = a.valid;
                        }
                        Some("/amb/speed") => {
                            let v = speed(&data, proto).map_err(fail)?;
                            at(&mut by_cycle, v.cycle).speed_rad_s = v.speed_rad_s;
                        }
                        Some("/amb/position") => {
                            let a = decode_axes(&data, proto).map_err(fail)?;
                            at(&mut by_cycle, a.cycle).position_m = a.values;
                        }
                        Some("/amb/current_command") => {
                            let a = decode_axes(&data, proto).map_err(fail)?;
                            at(&mut by_cycle, a.cycle).current_cmd_a = a.values;
                        }
                        Some("/amb/current_measured") => {
                            let a = decode_axes(&data, proto).map_err(fail)?;
                            at(&mut by_cycle, a.cycle).current_meas_a = a.values;
                        }
                        Some("/amb/state") => {
                            let v = state(&data, proto).map_err(fail)?;
                            at(&mut by_cycle, v.cycle).state = Some((v.state, v.enable_mask));
                        }
                        Some("/amb/commands") => {
                            let c = command(&data, proto).map_err(fail)?;
                            at(&mut by_cycle, c.cycle).commands.push(c);
                        }
                        Some("/plant/bearing_truth") => {
                            truth.push(self::truth(&data, proto).map_err(fail)?);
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
        }
        Ok(())
    })?;
    if let Some(e) = bad {
        return Err(e);
    }
    let Some(meta) = ins.metadata.get("amb_hil.record") else {
        return Err("not an amb-hil drop record (no amb_hil.record metadata)".into());
    };
    truth.sort_by_key(|t: &TruthSample| t.cycle);
    Ok(Replay {
        samples: by_cycle.into_values().collect(),
        truth,
        meta: meta.clone(),
        axes,
        damaged: ins.error.clone(),
        rig_text,
    })
}

/// The samples of a record, in cycle order; a damaged file gives what is readable.
pub fn sensor_stream(buf: &[u8]) -> Result<Vec<ReplaySample>, String> {
    Ok(read(buf)?.samples)
}
