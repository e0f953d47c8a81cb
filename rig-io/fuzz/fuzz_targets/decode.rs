//! Arbitrary bytes as a sequence of frames into the decoder of both shapes, and as a
//! candump log into the log parser: nothing may panic, and the decoder's statistics
//! must add up to the frames it was given.
//!
//! Each frame record: a flags byte (bit 0 CAN FD, bit 1 extended id, bit 2 id taken
//! from the protocol's own ids, bit 3 E2E CRC fixed up so the frame gets past the CRC
//! check and exercises counters and classic reassembly, bit 4 feed the classic-shape
//! decoder first), the id (2 bytes, 4 if extended; with bit 2 one byte indexing the
//! protocol's ids), a length byte, then the data. Invalid frames are skipped.

#![no_main]

use libfuzzer_sys::fuzz_target;
use rig_io::candump::{format_line, parse_line, parse_log};
use rig_io::codec::DecodeError;
use rig_io::layout::MESSAGES;
use rig_io::{crc, Decoder, Frame, Shape};

#[derive(Default)]
struct Tally {
    some: u64,
    none: u64,
    refused: u64,
    part_sequence: u64,
}

fn feed(d: &mut Decoder, t: &mut Tally, f: &Frame) {
    match d.decode(f) {
        Ok(Some(m)) => {
            t.some += 1;
            // a message that passed must pack into its layout again
            let mut p = [0u8; 64];
            m.pack(&mut p[..m.layout().payload_len]);
        }
        Ok(None) => t.none += 1,
        Err(DecodeError::PartSequence(_)) => t.part_sequence += 1,
        Err(_) => t.refused += 1,
    }
}

fn protocol_ids() -> Vec<u32> {
    let mut v = Vec::new();
    for m in MESSAGES {
        v.push(m.fd_id);
        for k in 0..=m.classic_parts() {
            v.push(m.classic_id + k as u32);
        }
    }
    v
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

fuzz_target!(|input: &[u8]| {
    let ids = protocol_ids();
    let mut fd_dec = Decoder::new(Shape::Fd);
    let mut cl_dec = Decoder::new(Shape::Classic);
    let (mut tf, mut tc) = (Tally::default(), Tally::default());
    let mut frames = 0u64;
    let mut i = 0;
    while i < input.len() {
        let flags = input[i];
        i += 1;
        let (fd, ext, proto, fix, classic_first) = (
            flags & 1 != 0,
            flags & 2 != 0,
            flags & 4 != 0,
            flags & 8 != 0,
            flags & 16 != 0,
        );
        let id = if proto {
            let Some(&b) = input.get(i) else { break };
            i += 1;
            ids[b as usize % ids.len()]
        } else {
            let n = if ext { 4 } else { 2 };
            let Some(b) = input.get(i..i + n) else { break };
            i += n;
            b.iter().rev().fold(0u32, |a, &x| a << 8 | x as u32)
        };
        let Some(&len) = input.get(i) else { break };
        i += 1;
        let len = (len as usize % 65).min(input.len() - i);
        let mut data = [0u8; 64];
        data[..len].copy_from_slice(&input[i..i + len]);
        i += len;
        if fix {
            fix_crc(&mut data[..len], id, fd);
        }
        let Ok(f) = Frame::new(id, ext && !proto, fd, &data[..len]) else {
            continue;
        };
        frames += 1;
        if classic_first {
            feed(&mut cl_dec, &mut tc, &f);
            feed(&mut fd_dec, &mut tf, &f);
        } else {
            feed(&mut fd_dec, &mut tf, &f);
            feed(&mut cl_dec, &mut tc, &f);
        }
        // a frame written as a candump line reads back the same
        let line = format_line(1.5, "vcan0", &f);
        let back = parse_line(&line, 1).expect("a formatted line parses");
        assert_eq!(back.frame, f, "{line}");
    }
    for (d, t) in [(&fd_dec, &tf), (&cl_dec, &tc)] {
        let s = d.stats;
        assert_eq!(t.some + t.none + t.refused + t.part_sequence, frames);
        assert_eq!(s.accepted, t.some, "{s:?}");
        assert_eq!(s.refused(), t.refused, "{s:?}");
        assert_eq!(s.incomplete, t.part_sequence, "{s:?}");
        assert!(s.lost <= 255 * frames, "{s:?}");
    }
    // the same bytes as a candump log
    let text = String::from_utf8_lossy(input);
    if let Ok(lines) = parse_log(&text) {
        let mut d = Decoder::new(Shape::Fd);
        for l in &lines {
            let _ = d.decode(&l.frame);
        }
    }
    for (n, l) in text.lines().enumerate() {
        let _ = parse_line(l, n + 1);
    }
});
