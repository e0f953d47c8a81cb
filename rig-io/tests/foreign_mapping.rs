//! A rig's own layout through a mapping (`rig_io::foreign::mapping`), with the example
//! of `configs/can/mappings/expander-acme.toml` (Motorola and Intel signals, other
//! scalings in µm and rpm, a multiplexed amplifier status, alive counters, a CRC).
//!
//! - `cantools_decodes_the_mapped_frames`: our sample, command and status become the
//!   vendor's frames; cantools decodes them with the vendor's DBC to the values we
//!   sent, within half a resolution step, in the DBC's units.
//! - `round_trip_within_the_resolution`: encoder → codec `Decoder` with the mapping.
//! - `counters_crc_and_plausibility`: a lost frame is counted by the alive counter, a
//!   duplicate refused, a 4-bit counter read as the receiver's cycle 1000, a corrupted
//!   command refused by its CRC, a jump faster than `max_rate` and a value out of range
//!   passed on as invalid and counted.
//! - `bad_mappings_name_what_is_wrong`: unknown signal, native id clash, cycle time
//!   too long, unknown unit, TOML errors.
//!
//! cantools is required (scripts/test-all.sh installs it).

use amb_units::rpm_to_rad_s;
use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::foreign::mapping::{Mapping, MappingError, MappingFile};
use rig_io::foreign::Dbc;
use rig_io::message::{AmpStatusMsg, CommandMsg, SensorMsg};
use rig_io::{Frame, Message};
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn mapping_path() -> PathBuf {
    root().join("configs/can/mappings/expander-acme.toml")
}

fn dbc_path() -> PathBuf {
    root().join("configs/can/mappings/expander-acme.dbc")
}

fn mapping() -> Arc<Mapping> {
    Arc::new(Mapping::load(&mapping_path(), Shape::Fd, 10_000.0).unwrap_or_else(|e| panic!("{e}")))
}

fn peer_decode(frames: &[(&str, &Frame)]) -> Value {
    let input: Vec<Value> = frames
        .iter()
        .map(|(m, f)| {
            let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
            json!({"message": m, "hex": hex})
        })
        .collect();
    let mut child = Command::new("python3")
        .arg(root().join("tests/python/foreign_dbc_peer.py"))
        .arg("decode")
        .arg(dbc_path())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}): pip install cantools"));
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(Value::Array(input).to_string().as_bytes())
        .expect("write");
    let out = child.wait_with_output().expect("peer");
    assert!(
        out.status.success(),
        "cantools peer: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn sample(cycle: u32) -> SensorMsg {
    SensorMsg {
        cycle,
        radial_m: [[12.345e-6, -61.27e-6], [-33.336e-6, 80.014e-6]],
        speed_rad_s: rpm_to_rad_s(29_876.3),
        radial_valid: [[true; 2]; 2],
        speed_valid: true,
        ..SensorMsg::default()
    }
}

fn command(cycle: u32) -> CommandMsg {
    CommandMsg {
        cycle,
        current_a: [1.2345, -2.5003, 0.777, -0.0312, 0.0],
        enable_mask: 0b1011,
        drive_enabled: true,
        brake_engaged: false,
        speed_setpoint_rad_s: rpm_to_rad_s(30_000.0),
        ..CommandMsg::default()
    }
}

fn status(cycle: u32) -> AmpStatusMsg {
    AmpStatusMsg {
        cycle,
        amp_enabled: 0b0111,
        command_timeout: true,
        measured_a: [1.0013, -0.5033, 2.9987, -4.0, 0.0],
        ..AmpStatusMsg::default()
    }
}

fn encode(enc: &mut Encoder, m: Message) -> Frames {
    let mut out = Frames::new();
    enc.encode(&m, &mut out);
    out
}

fn near(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} ± {tol}"
    );
}

#[test]
fn cantools_decodes_the_mapped_frames() {
    let map = mapping();
    let mut enc = Encoder::new(Shape::Fd).with_mapping(Some(map));
    let s = encode(&mut enc, Message::Sensor(sample(300)));
    assert_eq!(s.len(), 1, "one SensorBlock frame");
    assert_eq!((s[0].id, s[0].fd, s[0].data().len()), (0xC0, true, 16));
    let c = encode(&mut enc, Message::Command(command(1000)));
    assert_eq!(c.len(), 1);
    assert_eq!((c[0].id, c[0].fd), (0xD0, true));
    let st = encode(&mut enc, Message::AmpStatus(status(5)));
    assert_eq!(st.len(), 2, "one AmpFeedback page per bearing");
    assert!(st
        .iter()
        .all(|f| f.id == 0x1A0 && !f.fd && f.data().len() == 8));
    let d = peer_decode(&[
        ("SensorBlock", &s[0]),
        ("AmpDemand", &c[0]),
        ("AmpFeedback", &st[0]),
        ("AmpFeedback", &st[1]),
    ]);
    let v = |k: usize, sig: &str| {
        d[k][sig]
            .as_f64()
            .unwrap_or_else(|| panic!("{sig} missing in {}", d[k]))
    };
    // Sensor box: µm at 0.01 (DE) and 0.02 (NDE), rpm at 0.5; alive = cycle mod 256.
    near(v(0, "DE_X"), 12.345, 0.005, "DE_X um");
    near(v(0, "DE_Y"), -61.27, 0.005, "DE_Y um");
    near(v(0, "NDE_X"), -33.336, 0.01, "NDE_X um");
    near(v(0, "NDE_Y"), 80.014, 0.01, "NDE_Y um");
    near(v(0, "Speed"), 29_876.3, 0.25, "Speed rpm");
    assert_eq!(v(0, "Alive"), f64::from(300u32 % 256));
    // Amplifier demand: A at 0.0005 (DE, Intel) and 0.001 (NDE, Motorola).
    near(v(1, "I_DE_X"), 1.2345, 0.00025, "I_DE_X");
    near(v(1, "I_DE_Y"), -2.5003, 0.00025, "I_DE_Y");
    near(v(1, "I_NDE_X"), 0.777, 0.0005, "I_NDE_X");
    near(v(1, "I_NDE_Y"), -0.0312, 0.0005, "I_NDE_Y");
    assert_eq!(
        [
            v(1, "En_DE_X"),
            v(1, "En_DE_Y"),
            v(1, "En_NDE_X"),
            v(1, "En_NDE_Y")
        ],
        [1.0, 1.0, 0.0, 1.0]
    );
    assert_eq!((v(1, "DriveEnable"), v(1, "Brake")), (1.0, 0.0));
    near(v(1, "SpeedDemand"), 30_000.0, 0.5, "SpeedDemand rpm");
    assert_eq!(v(1, "Alive"), f64::from(1000u32 % 16));
    // The CRC cantools sees is the one over bytes 0-14 with the data id first.
    let mut crc_in = vec![0xD0u8, 0x00];
    crc_in.extend_from_slice(&c[0].data()[..15]);
    assert_eq!(v(1, "Crc"), f64::from(rig_io::crc::crc8(&crc_in)));
    // Amplifier feedback: page 0 the expander end, page 1 the generator end.
    assert_eq!((v(2, "Page"), v(3, "Page")), (0.0, 1.0));
    near(v(2, "Meas_DE_X"), 1.0013, 0.001, "Meas_DE_X");
    near(v(2, "Meas_DE_Y"), -0.5033, 0.001, "Meas_DE_Y");
    near(v(3, "Meas_NDE_X"), 2.9987, 0.001, "Meas_NDE_X");
    near(v(3, "Meas_NDE_Y"), -4.0, 0.001, "Meas_NDE_Y");
    assert_eq!((v(2, "En_DE_X"), v(2, "En_DE_Y")), (1.0, 1.0));
    assert_eq!((v(3, "En_NDE_X"), v(3, "En_NDE_Y")), (1.0, 0.0));
    assert_eq!((v(2, "CmdTimeout"), v(3, "CmdTimeout")), (1.0, 1.0));
    assert!(
        d[2].get("Meas_NDE_X").is_none(),
        "page 0 carries only its own signals"
    );
}

#[test]
fn round_trip_within_the_resolution() {
    let map = mapping();
    let mut enc = Encoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    let mut dec = Decoder::new(Shape::Fd).with_mapping(Some(map));
    let s = encode(&mut enc, Message::Sensor(sample(7)));
    let Ok(Some(Message::Sensor(got))) = dec.decode(&s[0]) else {
        panic!("sensor frame not decoded")
    };
    assert_eq!(got.cycle, 7);
    for p in 0..2 {
        for a in 0..2 {
            let lsb = if p == 0 { 0.01e-6 } else { 0.02e-6 };
            near(
                got.radial_m[p][a],
                sample(7).radial_m[p][a],
                lsb / 2.0,
                "position m",
            );
            assert!(got.radial_valid[p][a]);
        }
    }
    near(
        got.speed_rad_s,
        sample(7).speed_rad_s,
        rpm_to_rad_s(0.25),
        "speed rad/s",
    );
    assert!(
        got.speed_valid && !got.axial_valid,
        "no axial probe is mapped"
    );
    // Status: both pages make one message; the sample then reports the enables.
    let st = encode(&mut enc, Message::AmpStatus(status(5)));
    assert!(matches!(dec.decode(&st[0]), Ok(None)), "half a status");
    let Ok(Some(Message::AmpStatus(a))) = dec.decode(&st[1]) else {
        panic!("status not complete")
    };
    assert_eq!((a.amp_enabled, a.command_timeout), (0b0111, true));
    near(a.measured_a[3], -4.0, 0.001, "measured");
    let s = encode(&mut enc, Message::Sensor(sample(8)));
    let Ok(Some(Message::Sensor(got))) = dec.decode(&s[0]) else {
        panic!("sensor")
    };
    assert_eq!(got.amp_enabled, 0b0111);
    // Command, as the plant reads it.
    let c = encode(&mut enc, Message::Command(command(9)));
    let Ok(Some(Message::Command(m))) = dec.decode(&c[0]) else {
        panic!("command")
    };
    assert_eq!((m.cycle, m.enable_mask, m.drive_enabled), (9, 0b1011, true));
    near(m.current_a[0], 1.2345, 0.00025, "current");
    near(
        m.speed_setpoint_rad_s,
        rpm_to_rad_s(30_000.0),
        rpm_to_rad_s(0.5),
        "setpoint",
    );
    // The co-simulation's last command has no foreign signal: it travels in ours.
    let last = CommandMsg {
        run_end: true,
        ..command(10)
    };
    let c = encode(&mut enc, Message::Command(last));
    assert_eq!(c[0].id, rig_io::layout::COMMAND.fd_id);
    let Ok(Some(Message::Command(m))) = dec.decode(&c[0]) else {
        panic!("native end-of-run command")
    };
    assert!(m.run_end);
}

#[test]
fn counters_crc_and_plausibility() {
    let map = mapping();
    let mut enc = Encoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    let mut dec = Decoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    let f0 = encode(&mut enc, Message::Sensor(sample(0)))[0];
    let f1 = encode(&mut enc, Message::Sensor(sample(1)))[0];
    let f3 = encode(&mut enc, Message::Sensor(sample(3)))[0];
    assert!(matches!(dec.decode(&f0), Ok(Some(_))));
    assert!(matches!(dec.decode(&f1), Ok(Some(_))));
    assert!(dec.decode(&f1).is_err(), "a repeated alive counter");
    assert_eq!(dec.stats.repeated, 1);
    let Ok(Some(Message::Sensor(m))) = dec.decode(&f3) else {
        panic!("after a gap")
    };
    assert_eq!((m.cycle, dec.stats.lost), (3, 1), "cycle 2 lost");
    // The plant reads the 4-bit command counter as the cycle nearest its own.
    let mut plant = Decoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    plant.set_cycle_reference(1000);
    let c = encode(&mut enc, Message::Command(command(1000)))[0];
    let Ok(Some(Message::Command(m))) = plant.decode(&c) else {
        panic!("command")
    };
    assert_eq!(m.cycle, 1000);
    // One bit flipped: the CRC refuses it.
    let mut bad = encode(&mut enc, Message::Command(command(1001)))[0];
    let mut d = bad.data().to_vec();
    d[3] ^= 0x10;
    bad = Frame::new(bad.id, false, true, &d).expect("frame");
    plant.set_cycle_reference(1001);
    assert!(plant.decode(&bad).is_err());
    assert_eq!(plant.stats.crc_errors, 1);
    // A probe reading 0.207 mm away one period later (2.07 m/s, above 1.5) and one
    // outside the ±0.2 mm range: invalid, counted, the other axes untouched.
    let mut jump = sample(4);
    jump.radial_m[0][0] = -0.195e-3;
    jump.radial_m[1][1] = 0.25e-3;
    let f = encode(&mut enc, Message::Sensor(jump))[0];
    let Ok(Some(Message::Sensor(m))) = dec.decode(&f) else {
        panic!("sample")
    };
    assert_eq!(m.radial_valid, [[false, true], [true, false]]);
    assert_eq!(dec.stats.implausible, 2);
    // 1 µm in one period (0.01 m/s) is plausible.
    let mut step = sample(5);
    step.radial_m[0][1] += 1e-6;
    let f = encode(&mut enc, Message::Sensor(step))[0];
    let Ok(Some(Message::Sensor(m))) = dec.decode(&f) else {
        panic!("sample")
    };
    assert!(m.radial_valid[0][1]);
}

fn resolve(toml_text: &str) -> Result<Mapping, MappingError> {
    let file: MappingFile = toml::from_str(toml_text).map_err(|e| MappingError::Toml {
        path: "test.toml".into(),
        message: e.to_string(),
    })?;
    let dbc = Dbc::read(&dbc_path()).expect("dbc");
    Mapping::resolve(&file, &dbc, Shape::Fd, 10_000.0)
}

#[test]
fn bad_mappings_name_what_is_wrong() {
    let base = std::fs::read_to_string(mapping_path()).expect("mapping");
    assert!(resolve(&base).is_ok());
    let err = |t: &str| resolve(t).map(|_| ()).unwrap_err().to_string();
    let e = err(&base.replace("SensorBlock.DE_Y\"", "SensorBlock.DE_Q\""));
    assert!(
        e.contains("sensor.radial[0][1]") && e.contains("DE_Q"),
        "{e}"
    );
    let e = err(&base.replace("cycle_time_s = 1e-4             #", "cycle_time_s = 1e-3 #"));
    assert!(
        e.contains("messages.SensorBlock") && e.contains("1.000 ms"),
        "{e}"
    );
    let e = err(&base.replace("counter = \"Alive\"\ncrc", "counter = \"Beat\"\ncrc"));
    assert!(
        e.contains("messages.AmpDemand.counter") && e.contains("Beat"),
        "{e}"
    );
    let e = err(&base.replace("[messages.AmpDemand]", "[messages.AmpDemandX]"));
    assert!(e.contains("messages.AmpDemandX"), "{e}");
    let e = err(&base.replace("current = [", "currents = ["));
    assert!(e.contains("currents"), "{e}");
    let e = err(&base.replace(
        "drive_enable = \"AmpDemand.DriveEnable\"",
        "drive_enable = \"SensorBlock.BoxTemp\"",
    ));
    assert!(
        e.contains("command.drive_enable") && e.contains("degC"),
        "{e}"
    );
    // A vendor frame on one of our ids that still travel (here the heartbeat's).
    let dbc = std::fs::read_to_string(dbc_path())
        .expect("dbc")
        .replace("BO_ 416 AmpFeedback", "BO_ 768 AmpFeedback")
        .replace("BO_ 416 ", "BO_ 768 ")
        .replace("VAL_ 416", "VAL_ 768");
    let dir = std::env::temp_dir().join(format!("amb-mapping-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(dir.join("expander-acme.dbc"), dbc).expect("write");
    std::fs::write(dir.join("m.toml"), &base).expect("write");
    let e = Mapping::load(&dir.join("m.toml"), Shape::Fd, 10_000.0)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("0x300") && e.contains("ControllerStatus"), "{e}");
    let e = Mapping::load(&dir.join("missing.toml"), Shape::Fd, 10_000.0)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.toml"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_bus_load_counts_the_vendor_frames() {
    use rig_io::load::{load_mapped, BusProfile, LoadError};
    let map = mapping();
    // Default profile: CAN FD at 1 / 8 Mbit/s, two channels, 10 kHz loop.
    // SensorBlock (FD, 16 bytes): 34 nominal bits + 192 data bits (ISO 11898-1 with
    // worst-case stuffing) = 58 µs, every period: 58 % of the rig's channel.
    // AmpFeedback (classic, 8 bytes): 135 bits = 135 µs, two pages every 5th period:
    // 54 % more: 112 %, refused.
    let p = BusProfile::default();
    match load_mapped(&p, 10_000.0, Some(&map)) {
        Err(LoadError::Overload { load, channel, .. }) => {
            assert_eq!(channel, 0);
            assert!((load - 112.0).abs() < 1e-6, "{load}");
        }
        other => panic!("not refused: {other:?}"),
    }
    // Every 20th period: 58 % + 13.5 % = 71.5 %; our sample and status frames are
    // not counted, the vendor's are.
    let p = BusProfile {
        amp_status_every: 20,
        ..BusProfile::default()
    };
    let r = load_mapped(&p, 10_000.0, Some(&map)).expect("fits");
    assert!((r.channel_load[0] - 0.715).abs() < 1e-9, "{}", r.table());
    let names: Vec<&str> = r.lines.iter().map(|l| l.message.as_str()).collect();
    for n in [
        "SensorBlock",
        "AmpDemand",
        "AmpFeedback[0]",
        "AmpFeedback[1]",
    ] {
        assert!(names.contains(&n), "{n} missing: {names:?}");
    }
    for n in ["SensorSample", "AmpCommand", "AmpStatus"] {
        assert!(!names.contains(&n), "{n} still counted: {names:?}");
    }
}

#[test]
fn garbage_frames_on_the_vendor_ids_never_panic() {
    let map = mapping();
    let mut dec = Decoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    let mut plant = Decoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    const LENS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
    let mut refused = 0u64;
    for k in 0..20_000u32 {
        let id = [0xC0, 0xD0, 0x1A0][(next() % 3) as usize];
        let fd = next() % 2 == 0;
        let len = if fd {
            LENS[(next() % 16) as usize]
        } else {
            (next() % 9) as usize
        };
        let d: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        let f = Frame::new(id, false, fd, &d).expect("frame");
        plant.set_cycle_reference(k);
        for r in [dec.decode(&f), plant.decode(&f)] {
            if r.is_err() {
                refused += 1;
            }
        }
    }
    assert!(
        refused > 1000,
        "short frames and bad CRCs are refused ({refused})"
    );
    // Still decodes a good sample afterwards (a counter gap, not a stuck state).
    let mut enc = Encoder::new(Shape::Fd).with_mapping(Some(map));
    let f = encode(&mut enc, Message::Sensor(sample(77)))[0];
    assert!(matches!(dec.decode(&f), Ok(Some(Message::Sensor(_)))));
}
