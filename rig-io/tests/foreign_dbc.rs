//! A foreign rig's DBC (`rig_io::foreign`) against Python cantools, the project's own
//! DBC and codec, and broken input.
//!
//! - `parse_matches_cantools`: `tests/data/foreign_rig.dbc` (Intel and Motorola signals
//!   across byte boundaries, signed, float32 / float64 in both orders, a multiplexed
//!   message, a 64-byte FD message, an extended id, value tables, INT cycle times,
//!   comments, skipped sections) reads into the same messages and signals as cantools
//!   reads: ids, lengths, FD, cycle times, every signal's numbers, mux roles, value
//!   names, comments.
//! - `cantools_encodes_rust_decodes` / `rust_encodes_cantools_decodes`: chosen values of
//!   every signal kind go through one side's encoder and the other side's decoder; the
//!   frames are byte-identical, the decoded values are the chosen ones within half the
//!   factor (floats: exactly the value as float32 / float64), and both decoders give
//!   the same f64. The multiplexed message reports exactly the signals of its page.
//! - `project_dbc_decodes_project_frames`: `configs/can/amb-hil.dbc` parsed here has
//!   every message and signal of `rig_io::layout`, and frames made by
//!   `rig_io::codec::Encoder` (both shapes) decode to the codec's values.
//! - `broken_snippets_name_line_and_fault`, `mutated_files_never_panic`: errors with the
//!   right line and kind; thousands of seeded mutations of the test DBC never panic.
//!
//! cantools is required (scripts/test-all.sh installs it).

use rig_io::codec::{Encoder, Frames};
use rig_io::foreign::dbc::{DbcErrorKind as K, WarningKind};
use rig_io::foreign::{ByteOrder, Dbc, FieldError, Fit, Mux, SignalError, ValueType};
use rig_io::layout::{self, CLASSIC_HEADER, CLASSIC_PART, FD_HEADER, MESSAGES};
use rig_io::message::{CommandMsg, SensorMsg};
use rig_io::{Message, Shape};
use serde_json::{json, Value};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn test_dbc_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/foreign_rig.dbc")
}

fn test_dbc() -> Dbc {
    Dbc::read(&test_dbc_path()).unwrap_or_else(|e| panic!("{e}"))
}

/// Run the cantools peer; its JSON answer.
fn peer(mode: &str, input: &Value) -> Value {
    let mut child = Command::new("python3")
        .arg(root().join("tests/python/foreign_dbc_peer.py"))
        .arg(mode)
        .arg(test_dbc_path())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}): pip install cantools"));
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.to_string().as_bytes())
        .expect("write to the peer");
    let out = child.wait_with_output().expect("peer output");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "the cantools peer failed ({}); is cantools installed (pip install cantools)?\n{stderr}",
        out.status
    );
    serde_json::from_slice(&out.stdout).expect("JSON from the peer")
}

/// Chosen values: every signal kind, values crossing bytes, negative, near the limits,
/// never on a rounding tie.
fn cases() -> Vec<(&'static str, Vec<(&'static str, f64)>)> {
    vec![
        (
            "SensorBox",
            vec![
                ("GapX", -510.1),
                ("GapY", 300.3),
                ("Speed", 4321.07),
                ("Temp", -55.6),
                ("Status", 5.0),
                ("Flag", 1.0),
            ],
        ),
        (
            "SensorBox",
            vec![
                ("GapX", 1013.4),
                ("GapY", -511.75),
                ("Speed", 0.06),
                ("Temp", 147.75),
                ("Status", 2.0),
                ("Flag", 0.0),
            ],
        ),
        (
            "AmpCmd",
            vec![
                ("CurrentA", 12.375),
                ("CurrentB", -0.1),
                ("Position", std::f64::consts::PI * 1e-3),
                ("Setpoint", -2.5e-7),
                ("Counter", 9.0),
                ("Trim", -3.217),
            ],
        ),
        (
            "AmpCmd",
            vec![
                ("CurrentA", -1.0e-3),
                ("CurrentB", 999.9),
                ("Position", -1.0e300),
                ("Setpoint", 6.02214076e23),
                ("Counter", 15.0),
                ("Trim", 4.0951),
            ],
        ),
        (
            "AmpStatus",
            vec![
                ("Page", 0.0),
                ("Fault", 0xBEEF as f64),
                ("BusVoltage", -48.27),
                ("Alive", 201.0),
            ],
        ),
        (
            "AmpStatus",
            vec![
                ("Page", 1.0),
                ("CoilTemp", 87.34),
                ("Enabled", 1.0),
                ("Alive", 3.0),
            ],
        ),
        (
            "FdBig",
            vec![
                ("First", 0xA55A as f64),
                ("Wide", -123456.789012),
                ("BigMoto", 4.0e9 + 0.5),
                ("Raw64", 2f64.powi(63) + 4096.0),
                ("Last", 165.0),
            ],
        ),
        (
            "FdShort",
            vec![("Word", 0xDEADBEEFu32 as f64), ("Tail", -201.0)],
        ),
    ]
}

/// How close a decoded value must be to the chosen one.
fn expected(dbc: &Dbc, msg: &str, sig: &str, v: f64) -> (f64, f64) {
    let s = dbc
        .message(msg)
        .and_then(|m| m.signals.iter().find(|s| s.name == sig))
        .unwrap_or_else(|| panic!("{msg}.{sig}"));
    match s.value_type {
        ValueType::Float32 => ((v as f32) as f64, 0.0),
        ValueType::Float64 => (v, 0.0),
        ValueType::Integer => (v, s.factor.abs() / 2.0 * (1.0 + 1e-9)),
    }
}

fn rust_encode(dbc: &Dbc, msg: &str, values: &[(&str, f64)]) -> Vec<u8> {
    let m = dbc.message(msg).expect("message");
    let mut p = vec![0u8; m.length];
    for (sig, v) in values {
        let r = dbc.signal(&format!("{msg}.{sig}")).expect("signal");
        assert_eq!(r.encode(&mut p, *v), Ok(Fit::InRange), "{msg}.{sig} = {v}");
    }
    p
}

fn hex(p: &[u8]) -> String {
    p.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|k| u8::from_str_radix(&s[2 * k..2 * k + 2], 16).expect("hex"))
        .collect()
}

#[test]
fn parse_matches_cantools() {
    let dbc = test_dbc();
    assert!(dbc.warnings.is_empty(), "{:?}", dbc.warnings);
    let theirs = peer("describe", &json!(null));
    let theirs = theirs.as_array().expect("list");
    assert_eq!(theirs.len(), dbc.messages.len());
    assert_eq!(dbc.messages.len(), 5);
    for t in theirs {
        let name = t["name"].as_str().expect("name");
        let m = dbc
            .message_by_id(
                t["frame_id"].as_u64().expect("id") as u32,
                t["is_extended_frame"].as_bool().expect("ext"),
            )
            .unwrap_or_else(|| panic!("{name}: not found by id"));
        assert_eq!(m.name, name);
        assert_eq!(
            m.length as u64,
            t["length"].as_u64().expect("length"),
            "{name}"
        );
        assert_eq!(m.fd, t["is_fd"].as_bool().expect("fd"), "{name}: FD");
        assert_eq!(
            m.cycle_time_s,
            t["cycle_time"].as_f64().map(|ms| ms / 1e3),
            "{name}: cycle time"
        );
        assert_eq!(
            m.sender,
            t["senders"][0].as_str().expect("sender"),
            "{name}"
        );
        assert_eq!(m.comment.as_deref(), t["comment"].as_str(), "{name}");
        let sigs = t["signals"].as_array().expect("signals");
        assert_eq!(m.signals.len(), sigs.len(), "{name}");
        for ts in sigs {
            let sn = ts["name"].as_str().expect("name");
            let s = m
                .signals
                .iter()
                .find(|s| s.name == sn)
                .unwrap_or_else(|| panic!("{name}.{sn} missing"));
            let at = format!("{name}.{sn}");
            assert_eq!(s.start_bit as u64, ts["start"].as_u64().unwrap(), "{at}");
            assert_eq!(s.length as u64, ts["length"].as_u64().unwrap(), "{at}");
            let order = match s.byte_order {
                ByteOrder::Intel => "little_endian",
                ByteOrder::Motorola => "big_endian",
            };
            assert_eq!(order, ts["byte_order"], "{at}");
            assert_eq!(s.signed, ts["is_signed"].as_bool().unwrap(), "{at}");
            assert_eq!(
                s.value_type != ValueType::Integer,
                ts["is_float"].as_bool().unwrap(),
                "{at}"
            );
            assert_eq!(s.factor, ts["scale"].as_f64().unwrap(), "{at}");
            assert_eq!(s.offset, ts["offset"].as_f64().unwrap(), "{at}");
            assert_eq!(s.min, ts["minimum"].as_f64().unwrap_or(0.0), "{at}");
            assert_eq!(s.max, ts["maximum"].as_f64().unwrap_or(0.0), "{at}");
            assert_eq!(s.unit, ts["unit"].as_str().unwrap_or(""), "{at}");
            let rx: Vec<&str> = ts["receivers"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(Value::as_str)
                .collect();
            assert_eq!(s.receivers, rx, "{at}");
            let mux = match (
                ts["is_multiplexer"].as_bool().unwrap(),
                ts["multiplexer_ids"].as_array(),
            ) {
                (true, _) => Mux::Multiplexor,
                (false, Some(ids)) => Mux::Multiplexed(ids[0].as_u64().unwrap()),
                (false, None) => Mux::Plain,
            };
            assert_eq!(s.mux, mux, "{at}");
            let choices: Vec<(i64, String)> = ts["choices"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.parse().unwrap(), v.as_str().unwrap().to_string()))
                .collect();
            let mut ours = s.values.clone();
            ours.sort();
            let mut choices = choices;
            choices.sort();
            assert_eq!(ours, choices, "{at}: value names");
            assert_eq!(s.comment.as_deref(), ts["comment"].as_str(), "{at}");
        }
    }
    // What cantools does not report: the value table, the attributes, float kinds.
    assert_eq!(
        dbc.value_tables["OnOff"],
        [(1, "on".to_string()), (0, "off".to_string())]
    );
    let amp = dbc.message("AmpCmd").unwrap();
    assert_eq!((amp.id, amp.extended), (0x400, true));
    let kinds: Vec<ValueType> = amp.signals.iter().map(|s| s.value_type).collect();
    use ValueType::*;
    assert_eq!(
        kinds,
        [Float32, Float32, Float64, Float64, Integer, Integer]
    );
    assert_eq!(
        dbc.comment.as_deref(),
        Some("A foreign rig for the parser's tests.")
    );
    assert_eq!(dbc.node_comments["AMP"], "the amplifiers");
    assert_eq!(dbc.nodes, ["SENSORBOX", "AMP", "CTRL"]);
    assert_eq!(
        dbc.message("SensorBox").unwrap().signals[2].attributes["GenSigStartValue"],
        rig_io::foreign::dbc::AttrValue::Number(5.0)
    );
}

#[test]
fn cantools_encodes_rust_decodes() {
    let dbc = test_dbc();
    let cases = cases();
    let input: Vec<Value> = cases
        .iter()
        .map(|(m, vs)| {
            json!({"message": m, "values": vs.iter().map(|(s, v)| (s.to_string(), json!(v))).collect::<serde_json::Map<_, _>>()})
        })
        .collect();
    let frames = peer("encode", &json!(input));
    let frames = frames.as_array().expect("list");
    assert_eq!(frames.len(), cases.len());
    for ((msg, values), h) in cases.iter().zip(frames) {
        let payload = unhex(h.as_str().expect("hex"));
        // Same bytes as our encoder writes.
        assert_eq!(
            hex(&payload),
            hex(&rust_encode(&dbc, msg, values)),
            "{msg}: frames differ"
        );
        let mref = dbc.message_ref(msg).expect("message");
        assert_eq!(payload.len(), mref.length);
        let mut present = BTreeSet::new();
        for (s, v) in mref.decode(&payload) {
            let name = &dbc.messages[s.message].signals[s.signal].name;
            let v = v.unwrap_or_else(|e| panic!("{msg}.{name}: {e}"));
            let &(_, chosen) = values
                .iter()
                .find(|(n, _)| n == name)
                .unwrap_or_else(|| panic!("{msg}.{name} decoded but not sent"));
            let (want, tol) = expected(&dbc, msg, name, chosen);
            assert!(
                (v - want).abs() <= tol,
                "{msg}.{name}: decoded {v}, cantools encoded {chosen} (want {want} ± {tol})"
            );
            assert_eq!(
                dbc.signal(&format!("{msg}.{name}"))
                    .unwrap()
                    .decode(&payload),
                Ok(v)
            );
            present.insert(name.as_str());
        }
        let sent: BTreeSet<&str> = values.iter().map(|(n, _)| *n).collect();
        assert_eq!(present, sent, "{msg}: signals present");
    }
}

#[test]
fn rust_encodes_cantools_decodes() {
    let dbc = test_dbc();
    let cases = cases();
    let frames: Vec<Value> = cases
        .iter()
        .map(|(m, vs)| json!({"message": m, "hex": hex(&rust_encode(&dbc, m, vs))}))
        .collect();
    let decoded = peer("decode", &json!(frames));
    let decoded = decoded.as_array().expect("list");
    for ((msg, values), d) in cases.iter().zip(decoded) {
        let d = d.as_object().expect("dict");
        assert_eq!(d.len(), values.len(), "{msg}: {d:?}");
        let payload = rust_encode(&dbc, msg, values);
        for (sig, chosen) in values {
            let theirs = d[*sig]
                .as_f64()
                .unwrap_or_else(|| panic!("{msg}.{sig}: {:?}", d[*sig]));
            let (want, tol) = expected(&dbc, msg, sig, *chosen);
            assert!(
                (theirs - want).abs() <= tol,
                "{msg}.{sig}: cantools decoded {theirs}, we encoded {chosen} (± {tol})"
            );
            let ours = dbc
                .signal(&format!("{msg}.{sig}"))
                .unwrap()
                .decode(&payload);
            assert_eq!(ours, Ok(theirs), "{msg}.{sig}: the two decoders differ");
        }
    }
    // Raw64's 2^63 + 4096 is beyond i64 and exact in u64 on both sides.
    let p = rust_encode(&dbc, "FdBig", &cases[6].1);
    let r = dbc.signal("FdBig.Raw64").unwrap();
    assert_eq!(r.raw_bits(&p), Ok((1u64 << 63) + 4096));
}

#[test]
fn multiplexed_signals_know_their_page() {
    let dbc = test_dbc();
    let p = rust_encode(&dbc, "AmpStatus", &cases()[5].1);
    let volt = dbc.signal("AmpStatus.BusVoltage").unwrap();
    assert_eq!(
        volt.decode(&p),
        Err(SignalError::NotPresent {
            found: 1,
            wanted: 0
        })
    );
    assert_eq!(volt.is_present(&p), Ok(false));
    let temp = dbc.signal("AmpStatus.CoilTemp").unwrap();
    assert_eq!(temp.is_present(&p), Ok(true));
    // Encoding a page-0 signal switches the frame to page 0.
    let mut q = p.clone();
    assert_eq!(volt.encode(&mut q, 12.0), Ok(Fit::InRange));
    assert_eq!(dbc.message_ref("AmpStatus").unwrap().mux_value(&q), Some(0));
    assert!((volt.decode(&q).unwrap() - 12.0).abs() < 0.005);
    // Saturation is reported and writes the limit.
    let gap = dbc.signal("SensorBox.GapX").unwrap();
    let mut s = [0u8; 8];
    assert_eq!(gap.encode(&mut s, 1e6), Ok(Fit::Saturated));
    assert_eq!(gap.decode(&s), Ok(2047.0 * 0.5 - 10.0));
    // A payload shorter than the signal is an error, not a panic.
    assert_eq!(
        dbc.signal("FdBig.Last").unwrap().decode(&[0; 8]),
        Err(SignalError::Short { needed: 64, got: 8 })
    );
}

#[test]
fn project_dbc_decodes_project_frames() {
    let dbc = Dbc::read(&root().join("configs/can/amb-hil.dbc")).unwrap_or_else(|e| panic!("{e}"));
    assert!(dbc.warnings.is_empty(), "{:?}", dbc.warnings);
    let mut expected_messages = 0;
    for l in MESSAGES {
        let m = dbc.message_by_id(l.fd_id, false).expect(l.name);
        assert_eq!(
            (m.name.as_str(), m.length, m.fd),
            (l.name, l.fd_len(), true)
        );
        expected_messages += 1 + l.classic_parts();
        for s in l.signals {
            let d = m.signals.iter().find(|d| d.name == s.name).expect(s.name);
            let start = 8 * (FD_HEADER + s.offset) + if s.bits == 1 { s.bit as usize } else { 0 };
            assert_eq!(
                (d.start_bit as usize, d.length, d.signed, d.factor),
                (start, s.bits, s.signed, s.factor),
                "{}.{}",
                l.name,
                s.name
            );
        }
        for k in 0..l.classic_parts() {
            let c = dbc
                .message_by_id(l.classic_id + k as u32, false)
                .expect("classic part");
            assert_eq!(c.name, format!("{}_P{k}", l.name));
            assert!(!c.fd && c.length == 8);
            let n = l
                .signals
                .iter()
                .filter(|s| s.offset / CLASSIC_PART == k)
                .count();
            assert_eq!(c.signals.len(), n + 3, "{}", c.name);
        }
        let cycle = rig_io::dbc::cycle_time_ms(l).map(|ms| ms / 1e3);
        assert_eq!(m.cycle_time_s, cycle, "{}", l.name);
    }
    assert_eq!(dbc.messages.len(), expected_messages);
    assert_eq!(
        dbc.message("ControllerStatus")
            .unwrap()
            .signals
            .iter()
            .find(|s| s.name == "State")
            .unwrap()
            .value_name(2),
        Some("levitated")
    );

    let sensor = SensorMsg {
        cycle: 0xDEAD_BEEF,
        radial_m: [[12.3456e-6, -83.0e-3], [1.0e-8, -7.77e-6]],
        axial_m: -0.5e-3,
        speed_rad_s: -1234.567,
        radial_valid: [[true, false], [false, true]],
        axial_valid: true,
        speed_valid: false,
        amp_enabled: 0b1_0110,
    };
    let command = CommandMsg {
        cycle: 7,
        current_a: [1.23456, -2.5, 0.00007, -83.0, 83.886],
        enable_mask: 0b1_1011,
        drive_enabled: true,
        brake_engaged: false,
        brake_torque_n_m: 12.34,
        speed_setpoint_rad_s: 3141.593,
        run_end: true,
    };
    for msg in [Message::Sensor(sensor), Message::Command(command)] {
        let l = msg.layout();
        let mut payload = vec![0u8; l.payload_len];
        let _ = msg.pack(&mut payload);
        for shape in [Shape::Fd, Shape::Classic] {
            let mut frames = Frames::new();
            Encoder::new(shape).encode(&msg, &mut frames);
            for f in &frames {
                let m = dbc.message_by_id(f.id, false).expect("frame's message");
                let mref = dbc.message_ref(&m.name).unwrap();
                assert!(mref.matches(f));
                let mut seen = 0;
                for (s, v) in mref.decode(f.data()) {
                    let name = m.signals[s.signal].name.as_str();
                    let v = v.unwrap();
                    let want = match name {
                        "CRC" if shape == Shape::Fd => {
                            u16::from_le_bytes([f.data()[0], f.data()[1]]) as f64
                        }
                        "CRC" => f.data()[0] as f64,
                        "Counter" if shape == Shape::Fd => f.data()[2] as f64,
                        "Counter" => (f.data()[1] & 0x0F) as f64,
                        "Part" => (f.data()[1] >> 4) as f64,
                        _ => {
                            let ls = l.signal(name).expect(name);
                            layout::to_phys(ls, layout::get_raw(&payload, ls))
                        }
                    };
                    assert_eq!(v, want, "{} {name} ({shape:?})", m.name);
                    seen += 1;
                }
                assert_eq!(seen, m.signals.len());
                let _ = CLASSIC_HEADER;
            }
        }
    }
    // And the hand values, within half an LSB.
    let mut frames = Frames::new();
    Encoder::new(Shape::Fd).encode(&Message::Sensor(sensor), &mut frames);
    let d = frames[0].data();
    let get = |n: &str| {
        dbc.signal(&format!("SensorSample.{n}"))
            .unwrap()
            .decode(d)
            .unwrap()
    };
    assert!((get("Radial0X") - 12.3456e-6).abs() <= 0.5e-8);
    assert!((get("Radial0Y") + 83.0e-3).abs() <= 0.5e-8);
    assert!((get("Speed") + 1234.567).abs() <= 0.5e-3);
    assert_eq!(get("Cycle"), 0xDEAD_BEEFu32 as f64);
    assert_eq!((get("RadialValid0X"), get("RadialValid0Y")), (1.0, 0.0));
    assert_eq!(get("AmpEnabled"), 0b1_0110 as f64);
}

/// A broken snippet, the line of its error and what the error must be.
type Broken = (String, usize, fn(&K) -> bool);

#[test]
fn broken_snippets_name_line_and_fault() {
    const SG: &str = " SG_ S : 0|8@1+ (1,0) [0|0] \"\" B\n";
    let table: Vec<Broken> = vec![
        (
            "BO_ 100 M: 8 A\n SG_ S : 0|x@1+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::BadNumber { what: "signal length", .. }),
        ),
        (
            "BO_ 100 M: 8 A\n SG_ S : 0|8@1+ (1e999,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::BadNumber { what: "factor", .. }),
        ),
        (
            "BO_ 100 M: 8 A\n SG_ S : 0|8@1+ (nan,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::BadNumber { what: "factor", .. }),
        ),
        (
            "BO_ 1x0 M: 8 A\n".into(),
            1,
            |k| matches!(k, K::BadNumber { what: "message id", .. }),
        ),
        (
            "BO_ 100 M: 2 A\n SG_ S : 8|16@1+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::SignalBeyondMessage { needed: 3, length: 2, .. }),
        ),
        (
            // Motorola from byte 1's MSB: bytes 1 and 2 (the LSB-start misreading
            // would keep it in bytes 0-1 and accept it).
            "BO_ 100 M: 2 A\n\n SG_ S : 15|16@0+ (1,0) [0|0] \"\" B\n".into(),
            3,
            |k| matches!(k, K::SignalBeyondMessage { needed: 3, length: 2, .. }),
        ),
        (
            format!("BO_ 100 A: 8 X\n{SG}\nBO_ 100 B: 8 X\n"),
            4,
            |k| matches!(k, K::DuplicateMessageId { first_line: 1, .. }),
        ),
        (
            "BO_ 100 A: 8 X\nBO_ 101 A: 8 X\n".into(),
            2,
            |k| matches!(k, K::DuplicateMessageName { first_line: 1, .. }),
        ),
        (
            format!("BO_ 100 A: 8 X\n{SG}{SG}"),
            3,
            |k| matches!(k, K::DuplicateSignal { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ P : 0|4@1+ (1,0) [0|0] \"\" B\n SG_ Q m1 : 8|4@1+ (1,0) [0|0] \"\" B\n".into(),
            3,
            |k| matches!(k, K::MultiplexedWithoutMultiplexor { value: 1, .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ P M : 0|4@1+ (1,0) [0|0] \"\" B\n SG_ Q M : 8|4@1+ (1,0) [0|0] \"\" B\n".into(),
            3,
            |k| matches!(k, K::TwoMultiplexors { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ P m2M : 0|4@1+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::ExtendedMux { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ P mx : 0|4@1+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::BadMux { .. }),
        ),
        (
            format!("BO_ 100 A: 8 X\n{SG}\nSIG_VALTYPE_ 100 T : 1;\n"),
            4,
            |k| matches!(k, K::UnknownValtypeTarget { .. }),
        ),
        (
            format!("BO_ 100 A: 8 X\n{SG}SIG_VALTYPE_ 101 S : 1;\n"),
            3,
            |k| matches!(k, K::UnknownValtypeTarget { .. }),
        ),
        (
            format!("BO_ 100 A: 8 X\n{SG}SIG_VALTYPE_ 100 S : 1;\n"),
            3,
            |k| matches!(k, K::FloatLength { want: 32, length: 8, .. }),
        ),
        (
            format!("BO_ 100 A: 8 X\n{SG}SIG_VALTYPE_ 100 S : 3;\n"),
            3,
            |k| matches!(k, K::BadValtype { .. }),
        ),
        (
            "BO_ 100 A: 9 X\n".into(),
            1,
            |k| matches!(k, K::BadLength { length: 9, .. }),
        ),
        (
            "\nBO_ 100 A: 65 X\n".into(),
            2,
            |k| matches!(k, K::BadLength { length: 65, .. }),
        ),
        (
            "BO_ 2048 A: 8 X\n".into(),
            1,
            |k| matches!(k, K::BadId { id: 2048, .. }),
        ),
        (
            "BO_ 4294967295 A: 8 X\n".into(),
            1,
            |k| matches!(k, K::BadId { .. }),
        ),
        (
            "BO_ 1 M: 8 A\nCM_ BO_ 1 \"abc;\n\n".into(),
            2,
            |k| matches!(k, K::UnclosedString),
        ),
        (
            "CM_ BO_ 1 \"abc\"\nBO_ 1 M: 8 A\n".into(),
            1,
            |k| matches!(k, K::Unterminated { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ S : 0|8@2+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::Expected { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ S : 0|8@1+ (0,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::ZeroFactor { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ S : 0|0@1+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::BadField { source: FieldError::Length(0), .. }),
        ),
        (
            "BO_ 100 A: 64 X\n SG_ S : 0|65@1+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::BadField { source: FieldError::Length(65), .. }),
        ),
        (
            "VERSION \"\"\n SG_ S : 0|8@1+ (1,0) [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::SignalOutsideMessage { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ S : 0|8@1+ (1,0 [0|0] \"\" B\n".into(),
            2,
            |k| matches!(k, K::Expected { .. }),
        ),
        (
            "BO_ 100 A 8 X\n".into(),
            1,
            |k| matches!(k, K::Expected { .. }),
        ),
        (
            "BO_ 100 A: 8 X\n SG_ S : 0|8@1+ (1,0) [0|0]\n".into(),
            2,
            |k| matches!(k, K::Expected { expected: "the unit string", .. }),
        ),
        (
            "BO_ 100 A: 8 X\nVAL_ 100 S 0 \"a\" 1 ;\n".into(),
            2,
            |k| matches!(k, K::Expected { .. }),
        ),
        (
            "BA_DEF_ BO_ \"X\" WORD 0 1;\n".into(),
            1,
            |k| matches!(k, K::Expected { .. }),
        ),
        (";\n".into(), 1, |k| matches!(k, K::Unexpected { .. })),
    ];
    for (text, line, is) in &table {
        match Dbc::parse(text) {
            Ok(d) => panic!("accepted {text:?}: {d:?}"),
            Err(e) => {
                assert!(is(&e.kind), "{text:?}: wrong error {e}");
                assert_eq!(e.line, *line, "{text:?}: {e}");
                assert!(e.to_string().starts_with(&format!("line {line}: ")));
            }
        }
    }
    // Warnings, not errors: overlaps, unknown targets, unknown statements.
    let d = Dbc::parse(
        "BO_ 1 M: 8 A\n SG_ S : 7|8@0+ (1,0) [0|0] \"\" B\n SG_ T : 4|8@1+ (1,0) [0|0] \"\" B\n\
         CM_ SG_ 1 Nope \"x\";\nVAL_ 2 S 0 \"a\" ;\nFOO_ bar baz;\n",
    )
    .unwrap();
    let kinds: Vec<_> = d
        .warnings
        .iter()
        .map(|w| (w.line, w.what.clone()))
        .collect();
    assert!(
        matches!(
            kinds[..],
            [
                (3, WarningKind::Overlap { .. }),
                (4, WarningKind::UnknownTarget { .. }),
                (5, WarningKind::UnknownTarget { .. }),
                (6, WarningKind::UnknownStatement { .. }),
            ]
        ),
        "{kinds:?}"
    );
    assert_eq!(d.warnings.len(), 4, "{kinds:?}");
    // Vector's holder of unplaced signals is skipped with its signals.
    let d = Dbc::parse(
        "BO_ 3221225472 VECTOR__INDEPENDENT_SIG_MSG: 0 Vector__XXX\n SG_ Lost : 0|8@1+ (1,0) [0|0] \"\" B\n",
    )
    .unwrap();
    assert!(d.messages.is_empty());
}

#[test]
fn latin1_files_are_read() {
    let dir = std::env::temp_dir().join(format!("foreign-dbc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("latin1.dbc");
    let mut text = b"BO_ 1 M: 8 A\n SG_ T : 0|8@1+ (1,0) [0|0] \"".to_vec();
    text.push(0xB0); // '°' in Latin-1, not UTF-8
    text.extend_from_slice(b"C\" B\n");
    std::fs::write(&p, &text).unwrap();
    let d = Dbc::read(&p).unwrap();
    assert_eq!(d.messages[0].signals[0].unit, "°C");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(matches!(
        Dbc::read(&dir.join("none.dbc")),
        Err(rig_io::foreign::DbcFileError::Io { .. })
    ));
}

/// xorshift64*: a seeded stream for the mutations.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(text: &str, rng: &mut Rng) -> String {
    const NUMBERS: &[&str] = &[
        "0",
        "-1",
        "1",
        "7",
        "8",
        "63",
        "64",
        "65",
        "511",
        "512",
        "4294967295",
        "4294967296",
        "2147483648",
        "3221225472",
        "1e400",
        "nan",
        "inf",
        "-0",
        "0.5",
        "x",
        "",
        "99999999999999999999",
    ];
    const CHARS: &[char] = &[
        ' ', '"', ';', ':', '|', '@', 'M', 'm', '\n', 'é', '0', '9', '-', '(', ']', ',', '\\',
    ];
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..1 + rng.below(4) {
        if lines.is_empty() {
            break;
        }
        let k = rng.below(lines.len());
        match rng.below(5) {
            0 => {
                lines.remove(k);
            }
            1 => {
                let l = lines[k].clone();
                lines.insert(rng.below(lines.len() + 1), l);
            }
            2 => {
                // replace one number
                let l = &lines[k];
                let spans: Vec<(usize, usize)> = {
                    let b = l.as_bytes();
                    let mut v = Vec::new();
                    let mut i = 0;
                    while i < b.len() {
                        if b[i].is_ascii_digit() {
                            let s = i;
                            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                                i += 1;
                            }
                            v.push((s, i));
                        } else {
                            i += 1;
                        }
                    }
                    v
                };
                if !spans.is_empty() {
                    let (a, b) = spans[rng.below(spans.len())];
                    let n = NUMBERS[rng.below(NUMBERS.len())];
                    lines[k] = format!("{}{n}{}", &l[..a], &l[b..]);
                }
            }
            3 => {
                let chars: Vec<char> = lines[k].chars().collect();
                if !chars.is_empty() {
                    let mut chars = chars;
                    let i = rng.below(chars.len());
                    chars[i] = CHARS[rng.below(CHARS.len())];
                    lines[k] = chars.into_iter().collect();
                }
            }
            _ => {
                let chars: Vec<char> = lines[k].chars().collect();
                let cut = rng.below(chars.len() + 1);
                lines[k] = chars[..cut].iter().collect();
            }
        }
    }
    lines.join("\n")
}

#[test]
fn mutated_files_never_panic() {
    let base = std::fs::read_to_string(test_dbc_path()).unwrap();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut ok, mut refused) = (0, 0);
    for round in 0..3000 {
        let text = mutate(&base, &mut rng);
        let payload_seed = rng.next();
        let r = std::panic::catch_unwind(|| {
            let Ok(d) = Dbc::parse(&text) else {
                return false;
            };
            let mut prng = Rng(payload_seed | 1);
            for m in &d.messages {
                let Ok(mref) = d.message_ref(&m.name) else {
                    continue;
                };
                for len in [0, 1, 7, 8, 64] {
                    let mut p: Vec<u8> = (0..len).map(|_| prng.next() as u8).collect();
                    let present: Vec<_> = mref.present(&p).copied().collect();
                    for s in &present {
                        let _ = s.decode(&p);
                        let _ = s.encode(&mut p.clone(), f64::NAN);
                        let _ = s.encode(&mut p, (prng.next() as i64) as f64 * 1e-3);
                        let _ = s.is_present(&p);
                    }
                }
            }
            true
        });
        match r {
            Ok(true) => ok += 1,
            Ok(false) => refused += 1,
            Err(_) => panic!("round {round}: the parser panicked on\n{text}"),
        }
    }
    // Both outcomes happen: the mutations are neither all harmless nor all fatal.
    assert!(ok > 100 && refused > 100, "{ok} parsed, {refused} refused");
}
