//! The decoder and the candump parser on 200 000 seeded random frames and lines: no
//! panic, and the receive statistics add up to the frames given (a plain-`cargo test`
//! companion of the cargo-fuzz targets in `rig-io/fuzz`).
//!
//! The frames are a mix of pure noise, noise on the protocol's identifiers, noise with
//! a correct E2E CRC (so it reaches the counter and classic reassembly logic), and
//! genuine encoded messages with bit flips, duplicates and drops.

use rig_io::candump::{format_line, parse_line, parse_log};
use rig_io::codec::{DecodeError, Frames};
use rig_io::faults::Rng;
use rig_io::frame::FD_LENGTHS;
use rig_io::layout::MESSAGES;
use rig_io::message::*;
use rig_io::{crc, Decoder, Encoder, Frame, Message, Shape};

const FRAMES: usize = 200_000;
const LINES: usize = 20_000;

#[derive(Default, Debug)]
struct Tally {
    frames: u64,
    complete: u64,
    part: u64,
    refused: u64,
    part_sequence: u64,
}

fn feed(d: &mut Decoder, t: &mut Tally, f: &Frame) {
    t.frames += 1;
    match d.decode(f) {
        Ok(Some(m)) => {
            t.complete += 1;
            let mut p = [0u8; 64];
            m.pack(&mut p[..m.layout().payload_len]);
        }
        Ok(None) => t.part += 1,
        Err(DecodeError::PartSequence(_)) => t.part_sequence += 1,
        Err(_) => t.refused += 1,
    }
}

fn pick<T: Copy>(r: &mut Rng, v: &[T]) -> T {
    v[(r.next_u64() % v.len() as u64) as usize]
}

fn fix_crc(data: &mut [u8], id: u32, fd: bool) {
    let idb = [id as u8, (id >> 8) as u8];
    if fd && data.len() >= 2 {
        let c = crc::crc16_update(crc::crc16_update(crc::CRC16_INIT, &data[2..]), &idb);
        data[0] = c as u8;
        data[1] = (c >> 8) as u8;
    } else if !fd && data.len() == 8 {
        let c = crc::crc8_update(crc::CRC8_INIT, &idb);
        data[0] = crc::crc8_finish(crc::crc8_update(c, &data[1..]));
    }
}

fn random_f64(r: &mut Rng) -> f64 {
    match r.next_u64() % 4 {
        0 => f64::from_bits(r.next_u64()),
        1 => (r.uniform() - 0.5) * 1e-3,
        2 => (r.uniform() - 0.5) * 1e7,
        _ => (r.next_u64() as i32) as f64 * 1e-5,
    }
}

fn random_message(r: &mut Rng) -> Message {
    let u8_ = |r: &mut Rng| r.next_u64() as u8;
    match r.next_u64() % 8 {
        6 => Message::Truth(TruthMsg {
            bearing: u8_(r),
            units: u8_(r),
            cycle: r.next_u64() as u32,
            normal_force_n: random_f64(r),
            penetration_m: random_f64(r),
            roller_speed_rad_s: [random_f64(r); 6],
            ..TruthMsg::default()
        }),
        0 => Message::Sensor(SensorMsg {
            cycle: r.next_u64() as u32,
            radial_m: [
                [random_f64(r), random_f64(r)],
                [random_f64(r), random_f64(r)],
            ],
            axial_m: random_f64(r),
            speed_rad_s: random_f64(r),
            radial_valid: [[true, false], [false, true]],
            axial_valid: r.next_u64() & 1 == 1,
            speed_valid: true,
            amp_enabled: u8_(r),
        }),
        1 => Message::Command(CommandMsg {
            cycle: r.next_u64() as u32,
            current_a: [
                random_f64(r),
                random_f64(r),
                random_f64(r),
                random_f64(r),
                random_f64(r),
            ],
            enable_mask: u8_(r),
            drive_enabled: true,
            brake_engaged: false,
            brake_torque_n_m: random_f64(r),
            speed_setpoint_rad_s: random_f64(r),
            run_end: r.next_u64() & 1 == 1,
        }),
        2 => Message::AmpStatus(AmpStatusMsg {
            cycle: r.next_u64() as u32,
            amp_enabled: u8_(r),
            command_timeout: false,
            rig_stopped: r.next_u64() & 1 == 1,
            measured_a: [random_f64(r); 5],
        }),
        3 => Message::Status(StatusMsg {
            state: u8_(r),
            speed_rad_s: random_f64(r),
            cycle: r.next_u64() as u32,
            position_m: [random_f64(r); 5],
            ..StatusMsg::default()
        }),
        4 => Message::Alarm(AlarmMsg {
            raised: u8_(r),
            latched: u8_(r),
            cycle: r.next_u64() as u32,
            state: u8_(r),
        }),
        5 => Message::OperatorCommand(OperatorCmdMsg {
            source_node: u8_(r) % 4,
            sequence: u8_(r),
            command: u8_(r),
            value: (r.next_u64() & 1 == 1).then(|| random_f64(r)),
            ..OperatorCmdMsg::default()
        }),
        _ => Message::OperatorAck(OperatorAckMsg {
            dest_node: u8_(r),
            value_a: random_f64(r),
            value_b: random_f64(r),
            ..OperatorAckMsg::default()
        }),
    }
}

/// One random frame (or a few: a message's frames, possibly damaged).
fn random_frames(r: &mut Rng, encoders: &mut [Encoder; 2], ids: &[u32], out: &mut Vec<Frame>) {
    out.clear();
    let kind = r.next_u64() % 8;
    if kind < 3 {
        // a genuine message, maybe damaged, duplicated or partly dropped
        let e = &mut encoders[(r.next_u64() & 1) as usize];
        let mut fr = Frames::new();
        e.encode(&random_message(r), &mut fr);
        for f in &fr {
            let mut f = *f;
            match r.next_u64() % 16 {
                0 => continue,
                1 if !f.is_empty() => {
                    let n = f.len();
                    let b = (r.next_u64() % n as u64) as usize;
                    f.data_mut()[b] ^= 1 << (r.next_u64() % 8);
                }
                2 => out.push(f),
                _ => {}
            }
            out.push(f);
        }
        return;
    }
    let fd = r.next_u64() & 1 == 1;
    let extended = kind == 3 && r.next_u64() & 1 == 1;
    let id = if kind < 6 {
        pick(r, ids)
    } else if extended {
        (r.next_u64() & 0x3FFF_FFFF) as u32
    } else {
        (r.next_u64() & 0xFFF) as u32
    };
    let len = if r.next_u64().is_multiple_of(4) {
        (r.next_u64() % 70) as usize
    } else if fd {
        pick(r, &FD_LENGTHS)
    } else {
        8
    };
    let mut data = [0u8; 70];
    for b in data.iter_mut().take(len) {
        *b = r.next_u64() as u8;
    }
    if kind == 5 && !fd {
        // a plausible classic part header: part nibble 0..5
        data[1] = (data[1] & 0x0F) | ((r.next_u64() % 6) as u8) << 4;
    }
    if kind >= 4 {
        fix_crc(&mut data[..len.min(64)], id, fd);
    }
    if let Ok(f) = Frame::new(id, extended, fd, &data[..len.min(70)]) {
        out.push(f);
    }
}

fn random_line(r: &mut Rng, f: Option<&Frame>) -> String {
    const ALPHABET: &[u8] = b"0123456789ABCDEFabcdefxR#()_. -\t+e";
    let mut s = match f {
        Some(f) => format_line(r.uniform() * 2e9, "vcan0", f),
        None => String::new(),
    };
    match r.next_u64() % 5 {
        0 => {}
        1 => {
            // replace some characters
            let mut b: Vec<char> = s.chars().collect();
            for _ in 0..1 + r.next_u64() % 3 {
                if !b.is_empty() {
                    let i = (r.next_u64() % b.len() as u64) as usize;
                    b[i] = pick(r, ALPHABET) as char;
                }
            }
            s = b.into_iter().collect();
        }
        2 => {
            let n = (r.next_u64() % s.len().max(1) as u64) as usize;
            s.truncate(n);
        }
        3 => {
            // non-ASCII and multi-byte text in the middle
            let at = (r.next_u64() % (s.len() as u64 + 1)) as usize;
            let at = (0..=at).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
            s.insert_str(
                at,
                pick(r, &["é", "€", "\u{1F600}", "##", "#", "\0", "(", ")"]),
            );
        }
        _ => {
            s = (0..r.next_u64() % 60)
                .map(|_| pick(r, ALPHABET) as char)
                .collect()
        }
    }
    s
}

#[test]
fn decoder_never_panics_and_counts_add_up() {
    let mut r = Rng::new(0x5EED_0FD0_C0DE);
    let mut ids = Vec::new();
    for m in MESSAGES {
        ids.push(m.fd_id);
        for k in 0..=m.classic_parts() {
            ids.push(m.classic_id + k as u32);
        }
    }
    let mut encoders = [Encoder::new(Shape::Fd), Encoder::new(Shape::Classic)];
    let mut decoders = [Decoder::new(Shape::Fd), Decoder::new(Shape::Classic)];
    let mut tally = [Tally::default(), Tally::default()];
    let mut frames = Vec::new();
    let mut total = 0usize;
    while total < FRAMES {
        random_frames(&mut r, &mut encoders, &ids, &mut frames);
        for f in &frames {
            total += 1;
            for k in 0..2 {
                feed(&mut decoders[k], &mut tally[k], f);
            }
            if r.next_u64().is_multiple_of(5_000) {
                decoders[(r.next_u64() & 1) as usize].reset_counters();
            }
        }
    }
    for k in 0..2 {
        let (s, t) = (decoders[k].stats, &tally[k]);
        let name = ["FD", "classic"][k];
        assert_eq!(t.frames, total as u64);
        assert_eq!(
            t.complete + t.part + t.refused + t.part_sequence,
            t.frames,
            "{name}"
        );
        assert_eq!(s.accepted, t.complete, "{name}: {s:?} {t:?}");
        assert_eq!(s.refused(), t.refused, "{name}: {s:?} {t:?}");
        assert_eq!(s.incomplete, t.part_sequence, "{name}: {s:?} {t:?}");
        assert_eq!(
            s.accepted + s.refused() + s.incomplete + t.part,
            total as u64,
            "{name}: accepted + refused + incomplete + parts held = frames"
        );
        // the mix reaches every path
        assert!(s.accepted > 10_000, "{name}: {s:?}");
        assert!(
            s.crc_errors > 0 && s.repeated > 0 && s.unknown_id > 0 && s.bad_length > 0,
            "{name}: {s:?}"
        );
        assert!(s.wrong_shape > 0 && s.lost > 0, "{name}: {s:?}");
        if k == 1 {
            assert!(s.incomplete > 0 && t.part > 0, "{name}: {s:?}");
        }
    }
}

#[test]
fn candump_parser_never_panics() {
    let mut r = Rng::new(42);
    let mut ok = 0;
    let mut log = String::new();
    for n in 0..LINES {
        let f = if r.next_u64().is_multiple_of(4) {
            None
        } else {
            let id = (r.next_u64() & 0x7FF) as u32;
            let fd = r.next_u64() & 1 == 1;
            let len = if fd {
                pick(&mut r, &FD_LENGTHS)
            } else {
                (r.next_u64() % 9) as usize
            };
            let data: Vec<u8> = (0..len).map(|_| r.next_u64() as u8).collect();
            Frame::new(id, false, fd, &data).ok()
        };
        let line = random_line(&mut r, f.as_ref());
        if let Ok(l) = parse_line(&line, n + 1) {
            ok += 1;
            // what parses formats back to something that parses to the same frame
            let again = parse_line(&format_line(l.time_s, &l.interface, &l.frame), 1).unwrap();
            assert_eq!(again.frame, l.frame, "{line:?}");
        }
        if n % 100 == 0 {
            let _ = parse_log(&log);
            log.clear();
        }
        log.push_str(&line);
        log.push('\n');
    }
    // the unmangled lines (about a fifth of the framed ones) all parse
    assert!(ok > LINES / 10, "{ok}");
    // lossy UTF-8 of random bytes
    for _ in 0..2_000 {
        let bytes: Vec<u8> = (0..r.next_u64() % 200)
            .map(|_| r.next_u64() as u8)
            .collect();
        let _ = parse_log(&String::from_utf8_lossy(&bytes));
    }
}
