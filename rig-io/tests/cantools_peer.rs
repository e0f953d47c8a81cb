//! Peer check of the protocol against Python cantools and the committed DBC file.
//!
//! A deterministic sequence of every message kind, in both frame shapes, is encoded
//! with `rig_io::codec::Encoder` and written as a candump `-L` log;
//! `tests/python/decode_candump.py` decodes it with cantools and
//! `configs/can/amb-hil.dbc` alone and recomputes the E2E CRCs in Python. Then, for
//! every frame and every signal:
//!
//! - cantools' physical value equals what the Rust side reads from the payload
//!   (`rig_io::codec::Decoder`'s message, packed again, read through
//!   `layout::get_raw` / `to_phys`) within half an LSB;
//! - cantools' value equals the value written by hand here for the message (so a
//!   field mapped to the wrong signal in `message.rs` shows), within half an LSB, or
//!   the signal's range limit where the value was out of range;
//! - the CRC / Counter / Part signals equal the frame's bytes and the CRC recomputed
//!   in Python equals the frame's (an independent check of the E2E protection).
//!
//! cantools is required: without python3 or cantools the test fails and says
//! `pip install cantools` (scripts/test-all.sh installs it).

use rig_io::candump::format_line;
use rig_io::codec::{Encoder, Frames};
use rig_io::layout::{self, get_raw, to_phys, MessageLayout, CLASSIC_HEADER, FD_HEADER};
use rig_io::message::*;
use rig_io::{Decoder, Frame, Message, Shape};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A message and the physical value of every signal, written by hand.
type Case = (Message, Vec<(&'static str, f64)>);

fn b(x: bool) -> f64 {
    x as u8 as f64
}

fn sensor(i: u32) -> Case {
    let f = i as f64;
    let radial_m = [
        [12.34e-6 + 1e-6 * f, -5.678e-6 * (f + 1.0)],
        // range limits, and out of range in the last round (saturates)
        [
            if i == 2 { 0.1 } else { 0.083_886_07 },
            -0.083_886_08 + 1e-8 * f,
        ],
    ];
    let axial_m = -1.5e-6 * f + 0.25e-6;
    let speed_rad_s = 3141.593 * (f - 1.0) + 0.0004;
    let v = 37 * i + 5;
    let radial_valid = [[v & 1 != 0, v & 2 != 0], [v & 4 != 0, v & 8 != 0]];
    let (axial_valid, speed_valid) = (v & 16 != 0, v & 32 == 0);
    let cycle = 1_000 + 0x7FFF_FFF0u32.wrapping_mul(i);
    let amp_enabled = 0b1_0101 ^ i as u8;
    let m = SensorMsg {
        cycle,
        radial_m,
        axial_m,
        speed_rad_s,
        radial_valid,
        axial_valid,
        speed_valid,
        amp_enabled,
    };
    (
        Message::Sensor(m),
        vec![
            ("RadialValid0X", b(radial_valid[0][0])),
            ("RadialValid0Y", b(radial_valid[0][1])),
            ("RadialValid1X", b(radial_valid[1][0])),
            ("RadialValid1Y", b(radial_valid[1][1])),
            ("AxialValid", b(axial_valid)),
            ("SpeedValid", b(speed_valid)),
            ("Cycle", cycle as f64),
            ("AmpEnabled", amp_enabled as f64),
            ("Radial0X", radial_m[0][0]),
            ("Radial0Y", radial_m[0][1]),
            ("Radial1X", radial_m[1][0]),
            ("Radial1Y", radial_m[1][1]),
            ("Speed", speed_rad_s),
            ("Axial", axial_m),
        ],
    )
}

fn command(i: u32) -> Case {
    let f = i as f64;
    let current_a = [
        1.234_56 + f,
        -2.5 * (f + 1.0),
        0.000_07,
        -83.886_08,
        if i == 1 { 200.0 } else { 83.886_07 },
    ];
    let m = CommandMsg {
        cycle: 0xFFFF_FFFF - i,
        current_a,
        enable_mask: 0b1_1111 >> i,
        drive_enabled: i.is_multiple_of(2),
        brake_engaged: i % 2 == 1,
        brake_torque_n_m: 12.5 * f + 0.01,
        speed_setpoint_rad_s: -1047.2 * (f + 0.5),
        run_end: i == 2,
    };
    (
        Message::Command(m),
        vec![
            ("EnableMask", m.enable_mask as f64),
            ("DriveEnable", b(m.drive_enabled)),
            ("BrakeEngaged", b(m.brake_engaged)),
            ("RunEnd", b(m.run_end)),
            ("Cycle", m.cycle as f64),
            ("Current0", current_a[0]),
            ("Current1", current_a[1]),
            ("Current2", current_a[2]),
            ("Current3", current_a[3]),
            ("Current4", current_a[4]),
            ("BrakeTorque", m.brake_torque_n_m),
            ("SpeedSetpoint", m.speed_setpoint_rad_s),
        ],
    )
}

fn amp_status(i: u32) -> Case {
    let f = i as f64;
    let measured_a = [-0.5 * f, 3.333_33, -3.333_33 * (f + 1.0), 42.0 + f, -1e-5];
    let m = AmpStatusMsg {
        cycle: 77 * i + 3,
        amp_enabled: 0b0_1111 | (i as u8) << 4,
        command_timeout: i == 1,
        rig_stopped: i != 1,
        measured_a,
    };
    (
        Message::AmpStatus(m),
        vec![
            ("AmpEnabled", m.amp_enabled as f64),
            ("CommandTimeout", b(m.command_timeout)),
            ("RigStopped", b(m.rig_stopped)),
            ("Cycle", m.cycle as f64),
            ("Measured0", measured_a[0]),
            ("Measured1", measured_a[1]),
            ("Measured2", measured_a[2]),
            ("Measured3", measured_a[3]),
            ("Measured4", measured_a[4]),
        ],
    )
}

fn status(i: u32) -> Case {
    let f = i as f64;
    let position_m = [
        1e-6 * (f + 1.0),
        -2e-6 * (f + 1.0),
        3.5e-7,
        -0.05 + 1e-8 * f,
        0.012_345_67,
    ];
    let m = StatusMsg {
        state: (3 * i % 7) as u8,
        armed: i != 1,
        drive_enabled: i == 2,
        brake_engaged: i == 0,
        speed_rad_s: 2000.0 * f - 1234.567,
        cycle: 100_000 * i + 9,
        alarms: (1 << i) as u8,
        enable_mask: 0b1_1111 ^ (1 << i) as u8,
        position_m,
        saturated: (i * 3) as u8,
        drop_counter: (250 + 3 * i) as u8,
        recorder_fault: i == 1,
    };
    (
        Message::Status(m),
        vec![
            ("State", m.state as f64),
            ("Armed", b(m.armed)),
            ("DriveEnable", b(m.drive_enabled)),
            ("BrakeEngaged", b(m.brake_engaged)),
            ("RecorderFault", b(m.recorder_fault)),
            ("Speed", m.speed_rad_s),
            ("Cycle", m.cycle as f64),
            ("Alarms", m.alarms as f64),
            ("EnableMask", m.enable_mask as f64),
            ("Position0", position_m[0]),
            ("Position1", position_m[1]),
            ("Position2", position_m[2]),
            ("Position3", position_m[3]),
            ("Position4", position_m[4]),
            ("Saturated", m.saturated as f64),
            ("DropCounter", m.drop_counter as f64),
        ],
    )
}

fn alarm(i: u32) -> Case {
    let m = AlarmMsg {
        raised: (1 << i) as u8,
        latched: (0b11 << i) as u8 | 0x80,
        cycle: 0xDEAD_BEEF ^ i,
        state: 4 + i as u8,
    };
    (
        Message::Alarm(m),
        vec![
            ("Raised", m.raised as f64),
            ("Latched", m.latched as f64),
            ("Cycle", m.cycle as f64),
            ("State", m.state as f64),
        ],
    )
}

fn operator_command(i: u32) -> Case {
    let value = match i {
        0 => Some(1047.198),
        1 => None,
        _ => Some(-12.5),
    };
    let m = OperatorCmdMsg {
        source_node: 0x20 + i as u8,
        sequence: 200 + 20 * i as u8,
        command: [3, 4, 5][i as usize % 3],
        pattern: i as u8,
        amb: 1 - (i as u8 & 1),
        axis: i as u8 & 1,
        value,
    };
    (
        Message::OperatorCommand(m),
        vec![
            ("SourceNode", m.source_node as f64),
            ("Sequence", m.sequence as f64),
            ("Command", m.command as f64),
            ("Pattern", m.pattern as f64),
            ("Amb", m.amb as f64),
            ("Axis", m.axis as f64),
            ("HasValue", b(value.is_some())),
            ("Value", value.unwrap_or(0.0)),
        ],
    )
}

fn operator_ack(i: u32) -> Case {
    let f = i as f64;
    let m = OperatorAckMsg {
        dest_node: 0x20 + i as u8,
        sequence: 255 - i as u8,
        command: 1 + i as u8,
        result: i as u8,
        reason: 17 * i as u8 + 1,
        state: 2,
        value_a: -2147483.648 + f,
        value_b: 1e9 * (f - 1.0),
    };
    (
        Message::OperatorAck(m),
        vec![
            ("DestNode", m.dest_node as f64),
            ("Sequence", m.sequence as f64),
            ("Command", m.command as f64),
            ("Result", m.result as f64),
            ("Reason", m.reason as f64),
            ("State", m.state as f64),
            ("ValueA", m.value_a),
            ("ValueB", m.value_b),
        ],
    )
}

fn truth(i: u32) -> Case {
    let f = i as f64;
    let m = TruthMsg {
        bearing: i as u8,
        units: 3,
        // The truth's cycle travels as its low 16 bits.
        cycle: 65_535 - i,
        peak_force_n: 262_140.0 - 4.0 * f,
        normal_force_n: 1_677_721.5 - 1234.5 * f,
        tangential_force_n: 0.1 * f,
        penetration_m: -8.388608e-3 + 1e-6 * f,
        race_speed_rad_s: 3141.59 - 83_886.08 * f / 3.0,
        unit_force_n: [12.3, 45_678.9, 0.0, 1.1 * f, 1_000_000.0, 0.1],
        roller_speed_rad_s: [-83_886.08, 15_707.96, 0.01 * f, 83_886.07, -1.0, 2.5],
        x_m: -2.5e-4 + 1e-8 * f,
        y_m: 0.083_886_07 - f * 1e-3,
    };
    (
        Message::Truth(m),
        vec![
            ("Bearing", m.bearing as f64),
            ("Units", m.units as f64),
            ("Cycle", m.cycle as f64),
            ("PeakForce", m.peak_force_n),
            ("NormalForce", m.normal_force_n),
            ("TangentialForce", m.tangential_force_n),
            ("Penetration", m.penetration_m),
            ("RaceSpeed", m.race_speed_rad_s),
            ("UnitForce0", m.unit_force_n[0]),
            ("UnitForce1", m.unit_force_n[1]),
            ("UnitForce2", m.unit_force_n[2]),
            ("UnitForce3", m.unit_force_n[3]),
            ("UnitForce4", m.unit_force_n[4]),
            ("UnitForce5", m.unit_force_n[5]),
            ("RollerSpeed0", m.roller_speed_rad_s[0]),
            ("RollerSpeed1", m.roller_speed_rad_s[1]),
            ("RollerSpeed2", m.roller_speed_rad_s[2]),
            ("RollerSpeed3", m.roller_speed_rad_s[3]),
            ("RollerSpeed4", m.roller_speed_rad_s[4]),
            ("RollerSpeed5", m.roller_speed_rad_s[5]),
            ("X", m.x_m),
            ("Y", m.y_m),
        ],
    )
}

fn bus_health(i: u32) -> Case {
    let ch = |k: u32| BusChannelMsg {
        state: ((i + k) % 4) as u8,
        tx_errors: (128 + 60 * i + k) as u8,
        rx_errors: (255 - 40 * i - k) as u8,
        bus_offs: (i * 100 + k) as u8,
        error_frames: (65_535 - 1000 * i - k) as u16,
        tx_queue_full: (i * 7 + k) as u16,
        rx_overruns: (30_000 * i + k) as u16,
    };
    let m = BusHealthMsg {
        present: true,
        fault: i == 1,
        channels: 1 + (i as u8 & 1),
        channel: [ch(0), ch(1)],
    };
    let mut v = vec![
        ("Present", b(m.present)),
        ("Fault", b(m.fault)),
        ("Channels", m.channels as f64),
    ];
    const NAMES: [[&str; 7]; 2] = [
        [
            "State0",
            "TxErrors0",
            "RxErrors0",
            "BusOffs0",
            "ErrorFrames0",
            "TxQueueFull0",
            "RxOverruns0",
        ],
        [
            "State1",
            "TxErrors1",
            "RxErrors1",
            "BusOffs1",
            "ErrorFrames1",
            "TxQueueFull1",
            "RxOverruns1",
        ],
    ];
    for (n, c) in NAMES.iter().zip(&m.channel) {
        let vals = [c.state, c.tx_errors, c.rx_errors, c.bus_offs]
            .map(f64::from)
            .into_iter()
            .chain([c.error_frames, c.tx_queue_full, c.rx_overruns].map(f64::from));
        v.extend(n.iter().copied().zip(vals));
    }
    (Message::BusHealth(m), v)
}

/// Three rounds of every kind.
fn cases() -> Vec<Case> {
    let mut v = Vec::new();
    for i in 0..3 {
        v.push(alarm(i));
        v.push(sensor(i));
        v.push(command(i));
        v.push(amp_status(i));
        v.push(operator_command(i));
        v.push(operator_ack(i));
        v.push(status(i));
        v.push(bus_health(i));
        v.push(truth(i));
    }
    v
}

// ---- a minimal JSON reader (the script prints flat objects of numbers and strings)

#[derive(Debug, Clone, PartialEq)]
enum Json {
    Null,
    Bool(bool),
    Num(f64),
    Str(String),
    Arr(Vec<Json>),
    Obj(BTreeMap<String, Json>),
}

impl Json {
    fn get(&self, k: &str) -> Option<&Json> {
        match self {
            Json::Obj(m) => m.get(k),
            _ => None,
        }
    }
    fn num(&self) -> Option<f64> {
        match self {
            Json::Num(x) => Some(*x),
            _ => None,
        }
    }
}

struct JsonParser<'a> {
    s: &'a [u8],
    i: usize,
}

impl JsonParser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) -> Result<(), String> {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            Ok(())
        } else {
            Err(format!("expected `{}` at {}", c as char, self.i))
        }
    }
    fn value(&mut self) -> Result<Json, String> {
        self.ws();
        match self.s.get(self.i) {
            Some(b'{') => {
                self.i += 1;
                let mut m = BTreeMap::new();
                self.ws();
                if self.s.get(self.i) == Some(&b'}') {
                    self.i += 1;
                    return Ok(Json::Obj(m));
                }
                loop {
                    self.ws();
                    let Json::Str(k) = self.value()? else {
                        return Err(format!("object key at {}", self.i));
                    };
                    self.eat(b':')?;
                    let v = self.value()?;
                    m.insert(k, v);
                    self.ws();
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b'}') => {
                            self.i += 1;
                            return Ok(Json::Obj(m));
                        }
                        _ => return Err(format!("`,` or `}}` at {}", self.i)),
                    }
                }
            }
            Some(b'[') => {
                self.i += 1;
                let mut v = Vec::new();
                self.ws();
                if self.s.get(self.i) == Some(&b']') {
                    self.i += 1;
                    return Ok(Json::Arr(v));
                }
                loop {
                    v.push(self.value()?);
                    self.ws();
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b']') => {
                            self.i += 1;
                            return Ok(Json::Arr(v));
                        }
                        _ => return Err(format!("`,` or `]` at {}", self.i)),
                    }
                }
            }
            Some(b'"') => {
                self.i += 1;
                let mut out = String::new();
                loop {
                    let c = *self.s.get(self.i).ok_or("unterminated string")?;
                    self.i += 1;
                    match c {
                        b'"' => return Ok(Json::Str(out)),
                        b'\\' => {
                            let e = *self.s.get(self.i).ok_or("bad escape")?;
                            self.i += 1;
                            match e {
                                b'n' => out.push('\n'),
                                b't' => out.push('\t'),
                                b'r' => out.push('\r'),
                                b'b' => out.push('\u{8}'),
                                b'f' => out.push('\u{c}'),
                                b'u' => {
                                    let h = self.s.get(self.i..self.i + 4).ok_or("bad \\u")?;
                                    let h = std::str::from_utf8(h).map_err(|e| e.to_string())?;
                                    let u =
                                        u32::from_str_radix(h, 16).map_err(|e| e.to_string())?;
                                    out.push(char::from_u32(u).unwrap_or('\u{fffd}'));
                                    self.i += 4;
                                }
                                other => out.push(other as char),
                            }
                        }
                        _ => {
                            // copy a UTF-8 sequence through
                            let start = self.i - 1;
                            let mut end = self.i;
                            while end < self.s.len() && (self.s[end] & 0xC0) == 0x80 {
                                end += 1;
                            }
                            out.push_str(
                                std::str::from_utf8(&self.s[start..end])
                                    .map_err(|e| e.to_string())?,
                            );
                            self.i = end;
                        }
                    }
                }
            }
            Some(b't') if self.s[self.i..].starts_with(b"true") => {
                self.i += 4;
                Ok(Json::Bool(true))
            }
            Some(b'f') if self.s[self.i..].starts_with(b"false") => {
                self.i += 5;
                Ok(Json::Bool(false))
            }
            Some(b'n') if self.s[self.i..].starts_with(b"null") => {
                self.i += 4;
                Ok(Json::Null)
            }
            Some(_) => {
                let start = self.i;
                while self.i < self.s.len()
                    && matches!(
                        self.s[self.i],
                        b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9'
                    )
                {
                    self.i += 1;
                }
                let t = std::str::from_utf8(&self.s[start..self.i]).map_err(|e| e.to_string())?;
                t.parse()
                    .map(Json::Num)
                    .map_err(|_| format!("bad number `{t}` at {start}"))
            }
            None => Err("unexpected end".into()),
        }
    }
}

fn parse_json(line: &str) -> Result<Json, String> {
    let mut p = JsonParser {
        s: line.as_bytes(),
        i: 0,
    };
    let v = p.value()?;
    p.ws();
    if p.i != p.s.len() {
        return Err(format!("trailing text at {}", p.i));
    }
    Ok(v)
}

// ---- the test

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Run the Python peer on `log`; its JSON lines.
fn run_peer(log: &Path) -> Vec<Json> {
    let script = root().join("tests/python/decode_candump.py");
    let dbc = root().join("configs/can/amb-hil.dbc");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&dbc)
        .arg(log)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run python3 ({e}): this peer check needs python3 with cantools \
                 (pip install cantools; scripts/test-all.sh installs it)"
            )
        });
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(2) && stderr.contains("cantools") {
        panic!(
            "Python cantools is missing: pip install cantools (scripts/test-all.sh \
             installs it). {stderr}"
        );
    }
    assert!(
        out.status.success(),
        "the cantools peer failed ({}); is cantools installed (pip install cantools)?\n{stderr}",
        out.status
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| parse_json(l).unwrap_or_else(|e| panic!("bad JSON from the peer ({e}): {l}")))
        .collect()
}

/// The signals of `l` carried by `part` (FD: `None`), with their start byte in the frame.
fn frame_signals(l: &MessageLayout, part: Option<usize>) -> Vec<&'static layout::Signal> {
    l.signals
        .iter()
        .filter(|s| part.is_none_or(|k| s.offset / layout::CLASSIC_PART == k))
        .collect()
}

struct Sent {
    shape: Shape,
    frame: Frame,
    /// Index into `cases()`.
    case: usize,
    /// Classic part index.
    part: Option<usize>,
}

fn half_lsb(factor: f64) -> f64 {
    0.5 * factor * (1.0 + 1e-9)
}

#[test]
fn cantools_decodes_every_frame_like_rig_io() {
    let cases = cases();
    // the hand-written values name exactly the layout's signals
    for (m, expected) in &cases {
        let l = m.layout();
        let mut a: Vec<&str> = expected.iter().map(|(n, _)| *n).collect();
        let mut b: Vec<&str> = l.signals.iter().map(|s| s.name).collect();
        a.sort();
        b.sort();
        assert_eq!(
            a, b,
            "{}: the values written here (left) and the layout's signals (right) differ: \
             a message field without a signal in rig_io::layout never reaches the wire",
            l.name
        );
    }
    let mut sent = Vec::new();
    let mut log = String::new();
    let mut t = 1_700_000_000.0;
    for shape in [Shape::Fd, Shape::Classic] {
        let mut enc = Encoder::new(shape);
        let mut out = Frames::new();
        for (ci, (msg, _)) in cases.iter().enumerate() {
            enc.encode(msg, &mut out);
            let l = msg.layout();
            match shape {
                Shape::Fd => assert_eq!(out.len(), 1),
                Shape::Classic => assert_eq!(out.len(), l.classic_parts()),
            }
            for (k, f) in out.iter().enumerate() {
                t += 0.000_25;
                log.push_str(&format_line(t, "vcan0", f));
                log.push('\n');
                sent.push(Sent {
                    shape,
                    frame: *f,
                    case: ci,
                    part: (shape == Shape::Classic).then_some(k),
                });
            }
        }
        assert!(enc.saturated >= 2, "the sequence includes saturated values");
    }
    let path = std::env::temp_dir().join(format!(
        "rig-io-cantools-peer-{}-{:?}.log",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::write(&path, &log).unwrap();
    let peer = run_peer(&path);
    let _ = std::fs::remove_file(&path);
    assert_eq!(peer.len(), sent.len(), "one JSON line per logged frame");

    let mut problems = Vec::new();
    let mut decoders = [Decoder::new(Shape::Fd), Decoder::new(Shape::Classic)];
    // Rust-side payload of the classic message being assembled (from the decoder).
    let mut pending: Vec<usize> = Vec::new();
    let mut checked_signals = 0usize;
    for (idx, s) in sent.iter().enumerate() {
        let p = &peer[idx];
        let (msg, expected) = &cases[s.case];
        let l = msg.layout();
        let d = s.frame.data();
        let ctx = format!(
            "{:?} frame {} ({:03X}, {} part {:?})",
            s.shape, idx, s.frame.id, l.name, s.part
        );
        if let Some(e) = p.get("error") {
            problems.push(format!("{ctx}: cantools could not decode it: {e:?}"));
            continue;
        }
        // what cantools calls it
        let want_name = match s.part {
            None => l.name.to_string(),
            Some(k) => format!("{}_P{k}", l.name),
        };
        if p.get("name") != Some(&Json::Str(want_name.clone())) {
            problems.push(format!("{ctx}: cantools name {:?}", p.get("name")));
        }
        if p.get("id").and_then(Json::num) != Some(s.frame.id as f64) {
            problems.push(format!("{ctx}: id {:?}", p.get("id")));
        }
        if p.get("crc_ok") != Some(&Json::Bool(true)) {
            problems.push(format!(
                "{ctx}: E2E CRC recomputed in Python {:?}, frame {:?}, signal {:?}",
                p.get("crc_computed"),
                p.get("crc_frame"),
                p.get("crc_signal")
            ));
        }
        let Some(Json::Obj(sig)) = p.get("signals") else {
            problems.push(format!("{ctx}: no signals"));
            continue;
        };
        let val = |n: &str| sig.get(n).and_then(Json::num);
        // E2E header signals equal the frame's bytes
        let header: Vec<(&str, f64)> = match s.part {
            None => vec![
                ("CRC", (d[0] as u16 | (d[1] as u16) << 8) as f64),
                ("Counter", d[2] as f64),
            ],
            Some(k) => {
                assert_eq!((d[1] >> 4) as usize, k);
                vec![
                    ("CRC", d[0] as f64),
                    ("Counter", (d[1] & 0x0F) as f64),
                    ("Part", k as f64),
                ]
            }
        };
        for (n, v) in &header {
            if val(n) != Some(*v) {
                problems.push(format!("{ctx}: {n} cantools {:?}, frame {v}", val(n)));
            }
        }
        // the same set of signals
        let mut names: Vec<&str> = frame_signals(l, s.part).iter().map(|s| s.name).collect();
        names.extend(header.iter().map(|(n, _)| *n));
        names.sort();
        let got: Vec<&str> = sig.keys().map(String::as_str).collect();
        if got != names {
            problems.push(format!("{ctx}: cantools signals {got:?}, layout {names:?}"));
        }

        // the Rust decoder
        let dec = &mut decoders[(s.shape == Shape::Classic) as usize];
        let r = dec.decode(&s.frame);
        let last_part = s.part.is_none_or(|k| k + 1 == l.classic_parts());
        let decoded = match (r, last_part) {
            (Ok(Some(m)), true) => m,
            (Ok(None), false) => {
                pending.push(idx);
                continue;
            }
            (r, _) => {
                problems.push(format!("{ctx}: rig-io decoder: {r:?}"));
                pending.clear();
                continue;
            }
        };
        pending.push(idx);
        // payload the Rust side stands for: the decoded message packed again
        let mut payload = vec![0u8; l.payload_len];
        decoded.pack(&mut payload);
        let frame_payload: Vec<u8> = match s.shape {
            Shape::Fd => d[FD_HEADER..FD_HEADER + l.payload_len].to_vec(),
            Shape::Classic => pending
                .iter()
                .flat_map(|&i| sent[i].frame.data()[CLASSIC_HEADER..].to_vec())
                .take(l.payload_len)
                .collect(),
        };
        if payload != frame_payload {
            problems.push(format!(
                "{ctx}: decoded message packs to {payload:02X?}, the frame carried {frame_payload:02X?}"
            ));
        }
        for &fi in &pending {
            let fs = &sent[fi];
            let Some(Json::Obj(fsig)) = peer[fi].get("signals") else {
                continue;
            };
            for sg in frame_signals(l, fs.part) {
                checked_signals += 1;
                let rust = to_phys(sg, get_raw(&payload, sg));
                let py = fsig.get(sg.name).and_then(Json::num);
                let Some(py) = py else {
                    problems.push(format!("{ctx}: cantools has no {}", sg.name));
                    continue;
                };
                let tol = half_lsb(sg.factor);
                if (py - rust).abs() > tol {
                    problems.push(format!(
                        "{ctx}: {} cantools {py}, rig-io {rust} (LSB {})",
                        sg.name, sg.factor
                    ));
                }
                // against the value written by hand
                let want = expected
                    .iter()
                    .find(|(n, _)| *n == sg.name)
                    .unwrap_or_else(|| panic!("case lacks {}.{}", l.name, sg.name))
                    .1;
                let (lo, hi) = sg.range();
                let want_on_wire = if want / sg.factor > hi / sg.factor + 0.5 {
                    hi
                } else if want / sg.factor < lo / sg.factor - 0.5 {
                    lo
                } else {
                    want
                };
                if (py - want_on_wire).abs() > tol {
                    problems.push(format!(
                        "{ctx}: {} cantools {py}, sent {want} (on the wire {want_on_wire}, LSB {})",
                        sg.name, sg.factor
                    ));
                }
            }
        }
        pending.clear();
    }
    assert!(
        problems.is_empty(),
        "{} problems:\n{}",
        problems.len(),
        problems.join("\n")
    );
    for d in &decoders {
        assert_eq!(d.stats.accepted, cases.len() as u64);
        assert_eq!(d.stats.refused() + d.stats.lost + d.stats.incomplete, 0);
    }
    let per_shape: usize = cases.iter().map(|(m, _)| m.layout().signals.len()).sum();
    assert_eq!(
        checked_signals,
        2 * per_shape,
        "every signal of every frame"
    );
}

#[test]
fn json_reader() {
    let v = parse_json(r#"{"a": 1.5e-3, "b": [true, null, "x\"y"], "c": {"d": -2}}"#).unwrap();
    assert_eq!(v.get("a").and_then(Json::num), Some(1.5e-3));
    assert_eq!(
        v.get("b"),
        Some(&Json::Arr(vec![
            Json::Bool(true),
            Json::Null,
            Json::Str("x\"y".into())
        ]))
    );
    assert_eq!(
        v.get("c").and_then(|c| c.get("d")).and_then(Json::num),
        Some(-2.0)
    );
    assert!(parse_json("{\"a\": }").is_err());
}
