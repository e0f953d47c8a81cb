//! The sensor stream of a record, for replaying it onto a bus (`amb replay --to-bus`):
//! per recorded sample its cycle, rig time, sensor readings and speed, as a controller
//! received them.

use super::recover;
use mcap::records::Record;
use std::collections::BTreeMap;

/// One recorded sensor sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplaySample {
    pub cycle: u64,
    pub time_s: f64,
    /// Plane j axis k at index 2j + k, m.
    pub sensor_m: [f64; 4],
    pub planes: usize,
    pub speed_rad_s: f64,
}

#[derive(serde::Deserialize)]
struct Axes {
    t_s: f64,
    cycle: u64,
    values: Vec<f64>,
}

#[derive(serde::Deserialize)]
struct Speed {
    cycle: u64,
    speed_rad_s: f64,
}

/// The samples of a record, in cycle order; a damaged file gives what is readable.
pub fn sensor_stream(buf: &[u8]) -> Result<Vec<ReplaySample>, String> {
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut by_cycle: BTreeMap<u64, ReplaySample> = BTreeMap::new();
    let mut speeds: BTreeMap<u64, f64> = BTreeMap::new();
    let mut bad: Option<String> = None;
    let ins = recover::walk_records(buf, |r| {
        match r {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic.clone());
            }
            Record::Message { header, data } => {
                match topics.get(&header.channel_id).map(String::as_str) {
                    Some("/amb/sensor") => match serde_json::from_slice::<Axes>(&data) {
                        Ok(a) => {
                            let mut s = [0.0; 4];
                            let n = a.values.len().min(4);
                            s[..n].copy_from_slice(&a.values[..n]);
                            by_cycle.insert(
                                a.cycle,
                                ReplaySample {
                                    cycle: a.cycle,
                                    time_s: a.t_s,
                                    sensor_m: s,
                                    planes: n / 2,
                                    speed_rad_s: 0.0,
                                },
                            );
                        }
                        Err(e) => bad = bad.clone().or(Some(format!("/amb/sensor message: {e}"))),
                    },
                    Some("/amb/speed") => match serde_json::from_slice::<Speed>(&data) {
                        Ok(v) => {
                            speeds.insert(v.cycle, v.speed_rad_s);
                        }
                        Err(e) => bad = bad.clone().or(Some(format!("/amb/speed message: {e}"))),
                    },
                    _ => {}
                }
            }
            _ => {}
        }
        Ok(())
    })?;
    if let Some(e) = bad {
        return Err(e);
    }
    if !ins.metadata.contains_key("amb_hil.record") {
        return Err("not an amb-hil drop record (no amb_hil.record metadata)".into());
    }
    let mut v: Vec<ReplaySample> = by_cycle.into_values().collect();
    for s in v.iter_mut() {
        s.speed_rad_s = speeds.get(&s.cycle).copied().unwrap_or(0.0);
    }
    Ok(v)
}
