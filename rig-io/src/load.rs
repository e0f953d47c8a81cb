//! Bus load of the real CAN bus a configuration stands for.
//!
//! vcan and shared memory have no bit rate; a rig does. Frame lengths follow ISO
//! 11898-1 with worst-case bit stuffing, the figure a bus design must fit:
//!
//! - classic, 11-bit id, n data bytes: 47 + 8n bits, of which 34 + 8n are stuffed,
//!   worst case ⌊(34 + 8n − 1)/4⌋ stuff bits (135 bits for 8 bytes: 7.4 k frames/s at
//!   1 Mbit/s);
//! - CAN FD, 11-bit id, BRS: the arbitration phase (SOF … BRS, 17 bits, ⌊16/4⌋ stuff
//!   bits; CRC delimiter, ACK, ACK delimiter, EOF and the 3-bit intermission, 13 bits) at
//!   the nominal rate; the data phase (ESI, DLC, data, stuff count, CRC-17 for ≤ 16 bytes
//!   or CRC-21 above, with its fixed stuff bits every 4 bits, plus worst-case dynamic
//!   stuffing ⌊(5 + 8n − 1)/4⌋ of ESI, DLC and data) at the data rate.
//!
//! Why refuse above 100 %: a loop whose frames do not fit in its period loses its
//! samples to arbitration on the real bus, however well it runs on vcan.

use crate::codec::Shape;
use crate::foreign::mapping::{GroupKind, Mapping};
use crate::layout::{self, MessageLayout};

/// Bits of one classic frame with 11-bit id and `n` data bytes, worst-case stuffing.
pub fn classic_frame_bits(n: usize) -> f64 {
    let stuffed = 34 + 8 * n;
    (47 + 8 * n + (stuffed - 1) / 4) as f64
}

/// (nominal-rate bits, data-rate bits) of one CAN FD frame with BRS and `n` bytes.
pub fn fd_frame_bits(n: usize) -> (f64, f64) {
    let arb = 17 + 16 / 4 + 13;
    let crc = if n <= 16 { 17 } else { 21 };
    let fixed_stuff = crc / 4 + 1;
    let data = 1 + 4 + 8 * n + 4 + crc + fixed_stuff + (5 + 8 * n - 1) / 4;
    (arb as f64, data as f64)
}

/// The real bus: shape, bit rates, channels.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusProfile {
    #[serde(default)]
    pub shape: Shape,
    /// Arbitration (nominal) bit rate, bit/s.
    #[serde(default = "default_nominal")]
    pub nominal_bitrate: f64,
    /// CAN FD data-phase bit rate, bit/s (ignored for classic).
    #[serde(default = "default_data")]
    pub data_bitrate: f64,
    /// 1: everything on one bus; 2: rig → controller frames on the first channel,
    /// controller → rig frames on the second (separate sensor and amplifier buses).
    #[serde(default = "default_channels")]
    pub channels: u8,
    /// Controller status heartbeat rate, Hz.
    #[serde(default = "default_status")]
    pub status_rate_hz: f64,
    /// The rig sends AmpStatus every this many cycles.
    #[serde(default = "default_amp_every")]
    pub amp_status_every: u32,
    /// When the bus counts as faulty for the controller (`[bus.faults]`).
    #[serde(default)]
    pub faults: crate::bus_health::BusFaultPolicy,
    /// A rig's own frame layout: a mapping file (`configs/can/mappings/*.toml`,
    /// relative to the rig file) naming its DBC; absent: amb-hil's protocol.
    #[serde(default)]
    pub mapping: Option<std::path::PathBuf>,
}

fn default_nominal() -> f64 {
    1e6
}
fn default_data() -> f64 {
    8e6
}
fn default_channels() -> u8 {
    2
}
fn default_status() -> f64 {
    200.0
}
fn default_amp_every() -> u32 {
    5
}

impl Default for BusProfile {
    fn default() -> Self {
        BusProfile {
            shape: Shape::Fd,
            nominal_bitrate: default_nominal(),
            data_bitrate: default_data(),
            channels: default_channels(),
            status_rate_hz: default_status(),
            amp_status_every: default_amp_every(),
            faults: Default::default(),
            mapping: None,
        }
    }
}

/// One line of the load table.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadLine {
    pub message: String,
    pub channel: u8,
    pub frames_per_s: f64,
    pub us_per_frame: f64,
    /// Fraction of the channel's time.
    pub load: f64,
}

/// The load per channel and per message.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadReport {
    pub profile: BusProfile,
    pub loop_rate_hz: f64,
    pub lines: Vec<LoadLine>,
    /// Load per channel (fraction; 1.0 = 100 %).
    pub channel_load: Vec<f64>,
}

impl LoadReport {
    pub fn max_load(&self) -> f64 {
        self.channel_load.iter().copied().fold(0.0, f64::max)
    }

    pub fn table(&self) -> String {
        let mut s = format!(
            "{:?} bus, {} channel(s), {:.0} kbit/s nominal{}, loop {:.0} Hz (worst-case bit stuffing, ISO 11898-1)\n",
            self.profile.shape,
            self.profile.channels,
            self.profile.nominal_bitrate / 1e3,
            if self.profile.shape == Shape::Fd {
                format!(" / {:.0} kbit/s data", self.profile.data_bitrate / 1e3)
            } else {
                String::new()
            },
            self.loop_rate_hz
        );
        s.push_str("  message              ch  frames/s   µs/frame   load\n");
        for l in &self.lines {
            s.push_str(&format!(
                "  {:<20} {:>2} {:>9.0} {:>10.2} {:>6.1} %\n",
                l.message,
                l.channel,
                l.frames_per_s,
                l.us_per_frame,
                100.0 * l.load
            ));
        }
        for (c, l) in self.channel_load.iter().enumerate() {
            s.push_str(&format!("  channel {c}: {:.1} %\n", 100.0 * l));
        }
        s
    }
}

/// Why a bus profile cannot carry the loop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoadError {
    #[error("bus profile: {0}")]
    Profile(String),
    #[error("bus load {load:.1} % on channel {channel} exceeds 100 % (at most {max_rate_hz:.0} Hz loop rate on this bus):\n{table}")]
    Overload {
        load: f64,
        channel: usize,
        max_rate_hz: f64,
        table: String,
    },
}

fn frame_time_s(p: &BusProfile, l: &MessageLayout) -> (f64, usize) {
    match p.shape {
        Shape::Classic => (one_frame_s(p, false, 8, false), l.classic_parts()),
        Shape::Fd => (one_frame_s(p, true, l.fd_len(), false), 1),
    }
}

/// One frame's time on the bus of `p`, s: CAN FD (data phase at the data rate) or
/// classic, `len` bytes, with an 11- or 29-bit identifier.
fn one_frame_s(p: &BusProfile, fd: bool, len: usize, extended: bool) -> f64 {
    let ext = if extended { EXTENDED_ID_BITS } else { 0.0 };
    if fd {
        let (a, d) = fd_frame_bits(len);
        (a + ext) / p.nominal_bitrate + d / p.data_bitrate
    } else {
        (classic_frame_bits(len.min(8)) + ext) / p.nominal_bitrate
    }
}

/// Load of the periodic traffic: sensor and command frames every cycle, AmpStatus
/// every `amp_status_every` cycles, status and bus health at `status_rate_hz`. Event frames (alarm,
/// operator) are rare and not counted. Refused above 100 % on any channel.
pub fn load(p: &BusProfile, loop_rate_hz: f64) -> Result<LoadReport, LoadError> {
    load_mapped(p, loop_rate_hz, None)
}

/// [`load`] of a rig on its own layout: the mapped groups' foreign frames (each page
/// of a multiplexed message a frame) in place of our sample, command and amplifier
/// status; the rig's frames on the rig's channel, the commands on the controller's.
pub fn load_mapped(
    p: &BusProfile,
    loop_rate_hz: f64,
    mapping: Option<&Mapping>,
) -> Result<LoadReport, LoadError> {
    let (rep, per_hz, fixed) = compute(p, loop_rate_hz, mapping)?;
    if let Some((c, &l)) = rep.channel_load.iter().enumerate().find(|(_, &l)| l > 1.0) {
        let max_rate_hz = (0..per_hz.len())
            .map(|k| (1.0 - fixed[k]).max(0.0) / per_hz[k].max(1e-300))
            .fold(f64::INFINITY, f64::min);
        return Err(LoadError::Overload {
            load: 100.0 * l,
            channel: c,
            max_rate_hz,
            table: rep.table(),
        });
    }
    Ok(rep)
}

/// [`load`] without the refusal above 100 %: the table of any valid profile, for
/// checks that grade the load themselves ([`crate::link_check`]). A bad profile is
/// still an error.
pub fn report(p: &BusProfile, loop_rate_hz: f64) -> Result<LoadReport, LoadError> {
    compute(p, loop_rate_hz, None).map(|(rep, _, _)| rep)
}

/// The report, and per channel the load per Hz of loop rate and the fixed-rate load.
type Computed = (LoadReport, Vec<f64>, Vec<f64>);

/// Extra bits of a 29-bit identifier: the 18-bit extension, SRR and IDE, with their
/// worst-case stuff bits (ISO 11898-1).
const EXTENDED_ID_BITS: f64 = 20.0 + 5.0;

fn compute(
    p: &BusProfile,
    loop_rate_hz: f64,
    mapping: Option<&Mapping>,
) -> Result<Computed, LoadError> {
    let bad = |m: &str| Err(LoadError::Profile(m.to_string()));
    if !(p.nominal_bitrate > 0.0 && p.nominal_bitrate <= 1e6) {
        return bad("nominal_bitrate must be in (0, 1 Mbit/s] (ISO 11898-2 arbitration)");
    }
    if p.shape == Shape::Fd && !(p.data_bitrate >= p.nominal_bitrate && p.data_bitrate <= 8e6) {
        return bad("data_bitrate must be between nominal_bitrate and 8 Mbit/s (ISO 11898-2:2016)");
    }
    if !(p.channels == 1 || p.channels == 2) {
        return bad("channels must be 1 or 2");
    }
    if !(p.status_rate_hz >= 0.0 && p.status_rate_hz <= loop_rate_hz) {
        return bad("status_rate_hz must be between 0 and the loop rate");
    }
    if p.amp_status_every == 0 {
        return bad("amp_status_every must be at least 1");
    }
    if !(loop_rate_hz > 0.0 && loop_rate_hz.is_finite()) {
        return bad("loop rate must be positive");
    }
    let rig_ch = 0u8;
    let ctrl_ch = if p.channels == 2 { 1u8 } else { 0u8 };
    // The bus health goes with every heartbeat on a CAN bus (SocketCAN always reports it).
    let traffic: [(&MessageLayout, u8, f64); 5] = [
        (&layout::SENSOR, rig_ch, loop_rate_hz),
        (&layout::COMMAND, ctrl_ch, loop_rate_hz),
        (
            &layout::AMP_STATUS,
            rig_ch,
            loop_rate_hz / p.amp_status_every as f64,
        ),
        (&layout::STATUS, ctrl_ch, p.status_rate_hz),
        (&layout::BUS_HEALTH, ctrl_ch, p.status_rate_hz),
    ];
    let mut lines = Vec::new();
    let mut channel_load = vec![0.0; p.channels as usize];
    // Load at 1 Hz loop rate per channel (for the largest rate that fits).
    let mut per_hz = vec![0.0; p.channels as usize];
    let mut fixed = vec![0.0; p.channels as usize];
    let mapped = |k: GroupKind| mapping.is_some_and(|m| m.maps(k));
    for (l, ch, rate) in traffic {
        let replaced = (l.fd_id == layout::SENSOR.fd_id && mapped(GroupKind::Sensor))
            || (l.fd_id == layout::COMMAND.fd_id && mapped(GroupKind::Command))
            || (l.fd_id == layout::AMP_STATUS.fd_id && mapped(GroupKind::Status));
        if replaced {
            continue;
        }
        let (t, n) = frame_time_s(p, l);
        let fps = rate * n as f64;
        let load = fps * t;
        channel_load[ch as usize] += load;
        if l.fd_id == layout::STATUS.fd_id || l.fd_id == layout::BUS_HEALTH.fd_id {
            fixed[ch as usize] += load;
        } else {
            per_hz[ch as usize] += load / loop_rate_hz;
        }
        lines.push(LoadLine {
            message: l.name.to_string(),
            channel: ch,
            frames_per_s: fps,
            us_per_frame: t * 1e6,
            load,
        });
    }
    for f in mapping.map(|m| m.frames.as_slice()).unwrap_or(&[]) {
        let (ch, rate) = match f.group {
            GroupKind::Sensor => (rig_ch, loop_rate_hz),
            GroupKind::Command => (ctrl_ch, loop_rate_hz),
            GroupKind::Status => (rig_ch, loop_rate_hz / p.amp_status_every as f64),
        };
        let t = one_frame_s(p, f.fd, f.length, f.extended);
        let load = rate * t;
        channel_load[ch as usize] += load;
        per_hz[ch as usize] += load / loop_rate_hz;
        lines.push(LoadLine {
            message: f.name.clone(),
            channel: ch,
            frames_per_s: rate,
            us_per_frame: t * 1e6,
            load,
        });
    }
    let rep = LoadReport {
        profile: p.clone(),
        loop_rate_hz,
        lines,
        channel_load,
    };
    Ok((rep, per_hz, fixed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_at_1_mbit_carries_about_7_4k_frames() {
        assert_eq!(classic_frame_bits(8), 135.0);
        let fps = 1e6 / classic_frame_bits(8);
        assert!((7000.0..8000.0).contains(&fps), "{fps}");
    }

    #[test]
    fn fd_frame_lengths() {
        // 64 bytes: 34 nominal bits; data phase 1+4+512+4+21+6 + 129 dynamic stuff bits.
        assert_eq!(fd_frame_bits(64), (34.0, 677.0));
        assert_eq!(
            fd_frame_bits(8),
            (34.0, 1.0 + 4.0 + 64.0 + 4.0 + 17.0 + 5.0 + 17.0)
        );
    }

    #[test]
    fn ten_khz_needs_two_fd_channels() {
        let one = BusProfile {
            channels: 1,
            ..BusProfile::default()
        };
        match load(&one, 10_000.0) {
            Err(LoadError::Overload {
                load, max_rate_hz, ..
            }) => {
                assert!(load > 100.0);
                assert!((5000.0..10_000.0).contains(&max_rate_hz), "{max_rate_hz}");
            }
            other => panic!("{other:?}"),
        }
        let two = load(&BusProfile::default(), 10_000.0).unwrap();
        assert!(two.max_load() < 1.0, "{}", two.table());
        let classic = BusProfile {
            shape: Shape::Classic,
            channels: 1,
            ..BusProfile::default()
        };
        assert!(load(&classic, 10_000.0).is_err());
        // classic 1 Mbit/s: 5 sensor + 5 command parts per cycle: ~ 700 Hz at most
        match load(&classic, 1000.0) {
            Err(LoadError::Overload { max_rate_hz, .. }) => {
                assert!((500.0..1000.0).contains(&max_rate_hz), "{max_rate_hz}")
            }
            other => panic!("{other:?}"),
        }
    }
}
