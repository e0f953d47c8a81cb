//! The committed DBC file (`configs/can/amb-hil.dbc`) against the layout tables.
//!
//! - `dbc_matches_layout`: the file is byte for byte what `rig_io::dbc::generate()`
//!   writes, so nobody hand-edits it and nobody forgets to regenerate it.
//! - `dbc_file_describes_the_layout`: an independent reading that does not use the
//!   generator: a small DBC parser here reads the file's `BO_` / `SG_` lines and every
//!   message and signal of `rig_io::layout::MESSAGES` is checked against it from the
//!   layout's own numbers (positions, widths, sign, factor, range, unit), both frame
//!   shapes, and the file may hold no message or signal the layout lacks.

use rig_io::layout::{MessageLayout, Signal, CLASSIC_HEADER, CLASSIC_PART, FD_HEADER, MESSAGES};
use std::collections::{BTreeMap, BTreeSet};

const REGENERATE: &str = "cargo run -p rig-io --example gen_dbc > configs/can/amb-hil.dbc";

fn dbc_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/can/amb-hil.dbc")
}

fn committed() -> String {
    let p = dbc_path();
    std::fs::read_to_string(&p).unwrap_or_else(|e| {
        panic!(
            "cannot read {}: {e}; generate it with `{REGENERATE}`",
            p.display()
        )
    })
}

#[test]
fn dbc_matches_layout() {
    let file = committed();
    let generated = rig_io::dbc::generate();
    if file != generated {
        let (fl, gl): (Vec<&str>, Vec<&str>) =
            (file.lines().collect(), generated.lines().collect());
        let first = (0..fl.len().max(gl.len()))
            .find(|&i| fl.get(i) != gl.get(i))
            .unwrap_or(0);
        panic!(
            "configs/can/amb-hil.dbc differs from rig_io::dbc::generate() (the layout \
             changed, or the file was edited by hand). Regenerate it from the workspace \
             root with\n    {REGENERATE}\nand commit it. First difference at line {}:\n  \
             file:      {:?}\n  generated: {:?}\n(file {} bytes, generated {} bytes)",
            first + 1,
            fl.get(first),
            gl.get(first),
            file.len(),
            generated.len()
        );
    }
}

/// One `SG_` line.
#[derive(Debug, Clone, PartialEq)]
struct DbcSignal {
    name: String,
    start: u32,
    len: u32,
    /// `@1` Intel (little-endian), `@0` Motorola.
    little_endian: bool,
    signed: bool,
    factor: f64,
    offset: f64,
    min: f64,
    max: f64,
    unit: String,
    receivers: Vec<String>,
}

/// One `BO_` block.
#[derive(Debug, Clone, PartialEq)]
struct DbcMessage {
    id: u32,
    name: String,
    len: usize,
    sender: String,
    signals: Vec<DbcSignal>,
}

#[derive(Debug, Default)]
struct Dbc {
    messages: BTreeMap<u32, DbcMessage>,
    /// `BA_ "VFrameFormat" BO_ <id> <value>;`
    frame_format: BTreeMap<u32, u32>,
}

fn num(s: &str, what: &str, line: usize) -> f64 {
    s.trim()
        .parse()
        .unwrap_or_else(|_| panic!("line {line}: {what} `{s}` is not a number"))
}

fn parse_bo(rest: &str, line: usize) -> DbcMessage {
    // BO_ <id> <name>: <len> <sender>
    let (head, tail) = rest
        .split_once(':')
        .unwrap_or_else(|| panic!("line {line}: BO_ without `:`"));
    let mut h = head.split_whitespace();
    let id: u32 = h
        .next()
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("line {line}: BO_ id"));
    let name = h
        .next()
        .unwrap_or_else(|| panic!("line {line}: BO_ name"))
        .to_string();
    assert!(h.next().is_none(), "line {line}: BO_ head `{head}`");
    let mut t = tail.split_whitespace();
    let len: usize = t
        .next()
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("line {line}: BO_ length"));
    let sender = t
        .next()
        .unwrap_or_else(|| panic!("line {line}: BO_ sender"))
        .to_string();
    assert!(t.next().is_none(), "line {line}: BO_ tail `{tail}`");
    DbcMessage {
        id,
        name,
        len,
        sender,
        signals: Vec::new(),
    }
}

fn parse_sg(rest: &str, line: usize) -> DbcSignal {
    // SG_ <name> : <start>|<len>@<order><sign> (<factor>,<offset>) [<min>|<max>] "<unit>" <rx>
    let (name, tail) = rest
        .split_once(':')
        .unwrap_or_else(|| panic!("line {line}: SG_ without `:`"));
    let name = name.trim();
    assert!(
        !name.contains(' '),
        "line {line}: multiplexed signals are not part of this protocol: `{name}`"
    );
    let tail = tail.trim_start();
    let (pos, tail) = tail
        .split_once(' ')
        .unwrap_or_else(|| panic!("line {line}: SG_ position"));
    let (start, rest_pos) = pos
        .split_once('|')
        .unwrap_or_else(|| panic!("line {line}: SG_ `start|len`"));
    let (len, order_sign) = rest_pos
        .split_once('@')
        .unwrap_or_else(|| panic!("line {line}: SG_ `@order`"));
    let mut os = order_sign.chars();
    let little_endian = match os.next() {
        Some('1') => true,
        Some('0') => false,
        o => panic!("line {line}: byte order {o:?}"),
    };
    let signed = match os.next() {
        Some('-') => true,
        Some('+') => false,
        o => panic!("line {line}: sign {o:?}"),
    };
    assert!(os.next().is_none(), "line {line}: `{order_sign}`");
    let tail = tail.trim_start();
    let (scale, tail) = tail
        .strip_prefix('(')
        .and_then(|t| t.split_once(')'))
        .unwrap_or_else(|| panic!("line {line}: SG_ `(factor,offset)`"));
    let (factor, offset) = scale
        .split_once(',')
        .unwrap_or_else(|| panic!("line {line}: SG_ factor,offset"));
    let tail = tail.trim_start();
    let (range, tail) = tail
        .strip_prefix('[')
        .and_then(|t| t.split_once(']'))
        .unwrap_or_else(|| panic!("line {line}: SG_ `[min|max]`"));
    let (min, max) = range
        .split_once('|')
        .unwrap_or_else(|| panic!("line {line}: SG_ min|max"));
    let tail = tail.trim_start();
    let (unit, tail) = tail
        .strip_prefix('"')
        .and_then(|t| t.split_once('"'))
        .unwrap_or_else(|| panic!("line {line}: SG_ unit"));
    let receivers = tail
        .trim()
        .split(',')
        .map(|r| r.trim().to_string())
        .filter(|r| !r.is_empty())
        .collect();
    DbcSignal {
        name: name.to_string(),
        start: num(start, "start bit", line) as u32,
        len: num(len, "length", line) as u32,
        little_endian,
        signed,
        factor: num(factor, "factor", line),
        offset: num(offset, "offset", line),
        min: num(min, "minimum", line),
        max: num(max, "maximum", line),
        unit: unit.to_string(),
        receivers,
    }
}

fn parse_dbc(text: &str) -> Dbc {
    let mut dbc = Dbc::default();
    let mut current: Option<u32> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let t = raw.trim();
        if let Some(rest) = t.strip_prefix("BO_ ") {
            let m = parse_bo(rest, line);
            let id = m.id;
            assert!(
                dbc.messages.insert(id, m).is_none(),
                "line {line}: message id {id} defined twice"
            );
            current = Some(id);
        } else if let Some(rest) = t.strip_prefix("SG_ ") {
            let id = current.unwrap_or_else(|| panic!("line {line}: SG_ outside a BO_"));
            let s = parse_sg(rest, line);
            dbc.messages.get_mut(&id).unwrap().signals.push(s);
        } else if let Some(rest) = t.strip_prefix("BA_ \"VFrameFormat\" BO_ ") {
            let mut p = rest.trim_end_matches(';').split_whitespace();
            let id = num(p.next().unwrap_or(""), "VFrameFormat id", line) as u32;
            let v = num(p.next().unwrap_or(""), "VFrameFormat value", line) as u32;
            dbc.frame_format.insert(id, v);
            current = None;
        } else if t.is_empty() {
            current = None;
        } else if t.starts_with("SG_") || t.starts_with("BO_") {
            panic!("line {line}: unparsed `{t}`");
        }
    }
    dbc
}

fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

/// What the layout says a signal must look like at `start`.
struct Expect<'a> {
    name: &'a str,
    start: u32,
    bits: u32,
    signed: bool,
    factor: f64,
    min: f64,
    max: f64,
    unit: &'a str,
}

fn expect_signal(s: &Signal, start: u32) -> Expect<'_> {
    // Computed here from the raw width, not through Signal::range().
    let (lo, hi) = if s.signed {
        (
            -(2f64.powi(s.bits as i32 - 1)),
            2f64.powi(s.bits as i32 - 1) - 1.0,
        )
    } else {
        (0.0, 2f64.powi(s.bits as i32) - 1.0)
    };
    Expect {
        name: s.name,
        start,
        bits: s.bits,
        signed: s.signed,
        factor: s.factor,
        min: lo * s.factor,
        max: hi * s.factor,
        unit: s.unit,
    }
}

fn header(name: &str, start: u32, bits: u32) -> Expect<'_> {
    Expect {
        name,
        start,
        bits,
        signed: false,
        factor: 1.0,
        min: 0.0,
        max: 2f64.powi(bits as i32) - 1.0,
        unit: "",
    }
}

fn check_message(dbc: &Dbc, id: u32, name: &str, len: usize, sender: &str, want: &[Expect]) {
    let m = dbc
        .messages
        .get(&id)
        .unwrap_or_else(|| panic!("no BO_ {id} ({name}) in the DBC"));
    assert_eq!(m.name, name, "BO_ {id}");
    assert_eq!(m.len, len, "{name}: frame length");
    assert_eq!(m.sender, sender, "{name}: sender");
    let have: BTreeSet<&str> = m.signals.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        have.len(),
        m.signals.len(),
        "{name}: a signal appears twice"
    );
    let wanted: BTreeSet<&str> = want.iter().map(|w| w.name).collect();
    let extra: Vec<_> = have.difference(&wanted).collect();
    let missing: Vec<_> = wanted.difference(&have).collect();
    assert!(
        extra.is_empty() && missing.is_empty(),
        "{name}: signals the layout lacks {extra:?}, signals the DBC lacks {missing:?}"
    );
    let mut used = vec![false; 8 * len];
    for w in want {
        let s = m.signals.iter().find(|s| s.name == w.name).unwrap();
        let ctx = format!("{name}.{}", w.name);
        assert_eq!(s.start, w.start, "{ctx}: start bit");
        assert_eq!(s.len, w.bits, "{ctx}: bit length");
        assert!(s.little_endian, "{ctx}: must be @1 (Intel, little-endian)");
        assert_eq!(s.signed, w.signed, "{ctx}: signedness");
        assert!(close(s.factor, w.factor), "{ctx}: factor {}", s.factor);
        assert_eq!(s.offset, 0.0, "{ctx}: offset");
        assert!(close(s.min, w.min), "{ctx}: min {} vs {}", s.min, w.min);
        assert!(close(s.max, w.max), "{ctx}: max {} vs {}", s.max, w.max);
        assert_eq!(s.unit, w.unit, "{ctx}: unit");
        assert!(!s.receivers.is_empty(), "{ctx}: no receiver");
        assert!(
            !s.receivers.iter().any(|r| r == sender),
            "{ctx}: the sender receives its own signal"
        );
        for b in s.start..s.start + s.len {
            let b = b as usize;
            assert!(b < used.len(), "{ctx}: beyond the {len}-byte frame");
            assert!(!used[b], "{ctx}: overlaps another signal at bit {b}");
            used[b] = true;
        }
    }
}

fn sender_name(m: &MessageLayout) -> &'static str {
    m.sender.dbc_name()
}

#[test]
fn dbc_file_describes_the_layout() {
    let dbc = parse_dbc(&committed());
    let mut expected_ids = BTreeSet::new();
    for m in MESSAGES {
        // CAN FD: one frame, CRC-16 in bytes 0-1, counter in byte 2, payload from byte 3.
        assert_eq!(FD_HEADER, 3);
        let mut want = vec![header("CRC", 0, 16), header("Counter", 16, 8)];
        for s in m.signals {
            want.push(expect_signal(
                s,
                8 * (3 + s.offset as u32) + s.bit * (s.bits == 1) as u32,
            ));
        }
        check_message(&dbc, m.fd_id, m.name, m.fd_len(), sender_name(m), &want);
        assert_eq!(
            dbc.frame_format.get(&m.fd_id),
            Some(&14),
            "{}: must be marked StandardCAN_FD (VFrameFormat 14)",
            m.name
        );
        expected_ids.insert(m.fd_id);
        // Classic: 6 payload bytes per part, CRC-8 in byte 0, counter | part in byte 1.
        assert_eq!((CLASSIC_HEADER, CLASSIC_PART), (2, 6));
        let parts = m.payload_len.div_ceil(6);
        let mut placed = 0;
        for k in 0..parts {
            let id = m.classic_id + k as u32;
            let mut want = vec![
                header("CRC", 0, 8),
                header("Counter", 8, 4),
                header("Part", 12, 4),
            ];
            for s in m.signals.iter().filter(|s| s.offset / 6 == k) {
                let byte = 2 + s.offset as i64 - 6 * k as i64;
                want.push(expect_signal(
                    s,
                    (8 * byte) as u32 + s.bit * (s.bits == 1) as u32,
                ));
                placed += 1;
            }
            let name = format!("{}_P{k}", m.name);
            check_message(&dbc, id, &name, 8, sender_name(m), &want);
            assert!(
                !matches!(dbc.frame_format.get(&id), Some(14) | Some(15)),
                "{name}: a classic part marked as CAN FD"
            );
            expected_ids.insert(id);
        }
        assert_eq!(
            placed,
            m.signals.len(),
            "{}: every signal in some classic part",
            m.name
        );
    }
    let have: BTreeSet<u32> = dbc.messages.keys().copied().collect();
    let extra: Vec<_> = have.difference(&expected_ids).collect();
    assert!(
        extra.is_empty(),
        "the DBC has messages the layout lacks: {extra:?}"
    );
    assert_eq!(have, expected_ids);
}

#[test]
fn parser_reads_a_known_line() {
    let s = parse_sg(
        "Radial0X : 72|24@1- (1e-8,0) [-0.08388608|0.08388607000000001] \"m\" CONTROLLER",
        1,
    );
    assert_eq!(
        (s.start, s.len, s.little_endian, s.signed),
        (72, 24, true, true)
    );
    assert_eq!((s.factor, s.offset), (1e-8, 0.0));
    assert_eq!((s.unit.as_str(), s.receivers.len()), ("m", 1));
    let m = parse_bo("256 SensorSample: 32 RIG", 1);
    assert_eq!((m.id, m.name.as_str(), m.len), (256, "SensorSample", 32));
}
