//! Messages ↔ frames with end-to-end protection (AUTOSAR E2E style): a CRC over the
//! frame and its data ID, and a rolling counter, so that the receiver detects
//! corruption (CRC), repetition (same counter) and loss (counter jumps).
//!
//! Why in every frame and not only in CAN's own CRC: CAN's CRC protects the wire, not
//! the path through drivers, queues, shared memory or a replayed log; a duplicated,
//! stale or reordered command to an amplifier is exactly what E2E protection exists
//! to catch. Nothing here allocates (fixed arrays, heapless output) and no byte
//! sequence can make it panic (fuzzed: `fuzz/fuzz_targets/decode.rs`).

use crate::crc;
use crate::foreign::mapping::{Mapped, MappedError, MappedRx, MappedTx, Mapping};
use crate::frame::{Frame, MAX_DATA};
use crate::layout::{self, MessageLayout, CLASSIC_HEADER, CLASSIC_PART, FD_HEADER};
use crate::message::{kind_of, Message, KINDS};
use std::sync::Arc;

/// Payload bytes of an operator command (kept per node for repetition checks).
const OPERATOR_PAYLOAD: usize = layout::OPERATOR_COMMAND.payload_len;

/// Most classic parts of one message.
pub const MAX_PARTS: usize = 10;

/// The frame shape of a bus (see [`crate::layout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    /// One CAN FD frame per message (default).
    #[default]
    Fd,
    /// Classic 8-byte frames, a message split over several.
    Classic,
}

/// Frames of one message.
pub type Frames = heapless::Vec<Frame, MAX_PARTS>;

/// Builds frames with per-message rolling counters.
#[derive(Debug, Clone)]
pub struct Encoder {
    shape: Shape,
    counters: [u8; KINDS],
    /// Values saturated to their signal's range so far.
    pub saturated: u64,
    /// A rig's own layout for the sample, the command and the amplifier status.
    mapped: Option<(Arc<Mapping>, MappedTx)>,
}

impl Encoder {
    pub fn new(shape: Shape) -> Encoder {
        Encoder {
            shape,
            counters: [0; KINDS],
            saturated: 0,
            mapped: None,
        }
    }

    /// Samples, commands and amplifier status in a rig's own layout (`None`: ours);
    /// everything else, and the co-simulation's end-of-run command and rig-stopped
    /// status, in ours (see [`crate::foreign::mapping`]).
    pub fn with_mapping(mut self, mapping: Option<Arc<Mapping>>) -> Encoder {
        self.mapped = mapping.map(|m| (m, MappedTx::new()));
        self
    }

    pub fn shape(&self) -> Shape {
        self.shape
    }

    /// The frames of `msg` (one FD frame or its classic parts, or the frames of a
    /// rig's own layout) into `out` (cleared).
    pub fn encode(&mut self, msg: &Message, out: &mut Frames) {
        out.clear();
        if let Some((map, tx)) = &mut self.mapped {
            let m = match msg {
                Message::Sensor(m) => Some(Mapped::Sensor(*m)),
                Message::Command(m) if !m.run_end => Some(Mapped::Command(*m)),
                Message::AmpStatus(m) if !m.rig_stopped => Some(Mapped::Status(*m)),
                _ => None,
            };
            if let Some(m) = m {
                let before = tx.stats.saturated;
                if tx.encode(map, &m, out) {
                    self.saturated += tx.stats.saturated - before;
                    return;
                }
            }
        }
        let l = msg.layout();
        let kind = msg.kind();
        let mut payload = [0u8; MAX_DATA];
        self.saturated += msg.pack(&mut payload[..l.payload_len]) as u64;
        let ctr = self.counters[kind];
        match self.shape {
            Shape::Fd => {
                self.counters[kind] = ctr.wrapping_add(1);
                let len = l.fd_len();
                let mut d = [0u8; MAX_DATA];
                d[2] = ctr;
                d[FD_HEADER..FD_HEADER + l.payload_len].copy_from_slice(&payload[..l.payload_len]);
                let c = fd_crc(&d[..len], l.fd_id);
                d[0] = c as u8;
                d[1] = (c >> 8) as u8;
                if let Ok(f) = Frame::new(l.fd_id, false, true, &d[..len]) {
                    let _ = out.push(f);
                }
            }
            Shape::Classic => {
                self.counters[kind] = (ctr + 1) & 0x0F;
                for part in 0..l.classic_parts().min(MAX_PARTS) {
                    let mut d = [0u8; 8];
                    d[1] = (ctr & 0x0F) | ((part as u8) << 4);
                    let a = part * CLASSIC_PART;
                    let b = (a + CLASSIC_PART).min(l.payload_len);
                    d[CLASSIC_HEADER..CLASSIC_HEADER + (b - a)].copy_from_slice(&payload[a..b]);
                    let id = l.classic_id + part as u32;
                    d[0] = classic_crc(&d, id);
                    if let Ok(f) = Frame::new(id, false, false, &d) {
                        let _ = out.push(f);
                    }
                }
            }
        }
    }
}

fn fd_crc(d: &[u8], id: u32) -> u16 {
    let c = crc::crc16_update(crc::CRC16_INIT, &d[2..]);
    crc::crc16_update(c, &[id as u8, (id >> 8) as u8])
}

fn classic_crc(d: &[u8; 8], id: u32) -> u8 {
    let c = crc::crc8_update(crc::CRC8_INIT, &[id as u8, (id >> 8) as u8]);
    crc::crc8_finish(crc::crc8_update(c, &d[1..]))
}

/// Why a frame was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("unknown identifier {0:#x}")]
    UnknownId(u32),
    #[error("identifier {id:#x}: {got} bytes, the layout has {want}")]
    Length { id: u32, got: usize, want: usize },
    #[error("identifier {0:#x}: CRC mismatch (corrupted frame)")]
    Crc(u32),
    #[error("identifier {0:#x}: repeated counter (duplicated frame)")]
    Repeated(u32),
    #[error("identifier {0:#x}: a {1} frame on a bus of the other shape")]
    WrongShape(u32, &'static str),
    #[error("identifier {0:#x}: classic part out of sequence (message dropped)")]
    PartSequence(u32),
}

/// What the receiver has seen, per bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxStats {
    pub accepted: u64,
    pub crc_errors: u64,
    /// Messages missing according to the counters.
    pub lost: u64,
    pub repeated: u64,
    pub unknown_id: u64,
    pub bad_length: u64,
    pub wrong_shape: u64,
    /// Classic messages dropped because a part was missing or out of order.
    pub incomplete: u64,
    /// A rig's own layout: sensor values out of range or changing too fast (passed
    /// on as invalid).
    pub implausible: u64,
}

impl RxStats {
    /// All frames refused.
    pub fn refused(&self) -> u64 {
        self.crc_errors + self.repeated + self.unknown_id + self.bad_length + self.wrong_shape
    }
}

#[derive(Debug, Clone, Copy)]
struct Assembly {
    counter: u8,
    next_part: usize,
    payload: [u8; MAX_PARTS * CLASSIC_PART],
}

/// Checks and decodes frames; keeps the counters per message kind (and per operator
/// node for operator commands, which several nodes may send).
#[derive(Debug, Clone)]
pub struct Decoder {
    shape: Shape,
    last: [Option<u8>; KINDS],
    last_operator: [Option<(u8, [u8; OPERATOR_PAYLOAD])>; 256],
    assembly: [Option<Assembly>; KINDS],
    pub stats: RxStats,
    mapped: Option<(Arc<Mapping>, MappedRx)>,
}

impl Decoder {
    pub fn new(shape: Shape) -> Decoder {
        Decoder {
            shape,
            last: [None; KINDS],
            last_operator: [None; 256],
            assembly: [None; KINDS],
            stats: RxStats::default(),
            mapped: None,
        }
    }

    /// Read a rig's own layout too (see [`Encoder::with_mapping`]).
    pub fn with_mapping(mut self, mapping: Option<Arc<Mapping>>) -> Decoder {
        self.mapped = mapping.map(|m| (m, MappedRx::new()));
        self
    }

    /// The receiver's cycle, for a rig layout's short counters (see
    /// [`MappedRx::set_reference`]); nothing without a mapping.
    #[inline]
    pub fn set_cycle_reference(&mut self, cycle: u32) {
        if let Some((_, rx)) = &mut self.mapped {
            rx.set_reference(cycle);
        }
    }

    /// Whether `f` is a frame of the rig's own layout.
    pub fn is_mapped(&self, f: &Frame) -> bool {
        self.mapped.as_ref().is_some_and(|(m, _)| m.is_foreign(f))
    }

    pub fn shape(&self) -> Shape {
        self.shape
    }

    /// Forget the counters (a peer restarted).
    pub fn reset_counters(&mut self) {
        self.last = [None; KINDS];
        self.last_operator = [None; 256];
        self.assembly = [None; KINDS];
        if let Some((_, rx)) = &mut self.mapped {
            rx.reset();
        }
    }

    /// Check one frame. `Ok(Some)` a complete message, `Ok(None)` a classic part of a
    /// message still being assembled, `Err` a refused frame (counted in `stats`).
    pub fn decode(&mut self, f: &Frame) -> Result<Option<Message>, DecodeError> {
        let r = self.decode_inner(f);
        match &r {
            Ok(Some(_)) => self.stats.accepted += 1,
            Ok(None) => {}
            Err(DecodeError::UnknownId(_)) => self.stats.unknown_id += 1,
            Err(DecodeError::Length { .. }) => self.stats.bad_length += 1,
            Err(DecodeError::Crc(_)) => self.stats.crc_errors += 1,
            Err(DecodeError::Repeated(_)) => self.stats.repeated += 1,
            Err(DecodeError::WrongShape(..)) => self.stats.wrong_shape += 1,
            Err(DecodeError::PartSequence(_)) => self.stats.incomplete += 1,
        }
        r
    }

    fn decode_inner(&mut self, f: &Frame) -> Result<Option<Message>, DecodeError> {
        if let Some((map, rx)) = &mut self.mapped {
            let (lost, implausible) = (rx.stats.lost, rx.stats.implausible);
            if let Some(r) = rx.decode(map, f) {
                self.stats.lost += rx.stats.lost - lost;
                self.stats.implausible += rx.stats.implausible - implausible;
                return match r {
                    Ok(Some(Mapped::Sensor(m))) => Ok(Some(Message::Sensor(m))),
                    Ok(Some(Mapped::Command(m))) => Ok(Some(Message::Command(m))),
                    Ok(Some(Mapped::Status(m))) => Ok(Some(Message::AmpStatus(m))),
                    Ok(None) => Ok(None),
                    Err(MappedError::Length { id, got, want }) => {
                        Err(DecodeError::Length { id, got, want })
                    }
                    Err(MappedError::Crc(id)) => Err(DecodeError::Crc(id)),
                    Err(MappedError::Repeated(id)) => Err(DecodeError::Repeated(id)),
                };
            }
        }
        if f.extended {
            return Err(DecodeError::UnknownId(f.id));
        }
        match self.shape {
            Shape::Fd => {
                let Some(l) = layout::MESSAGES.iter().find(|m| m.fd_id == f.id) else {
                    if classic_of(f.id).is_some() {
                        return Err(DecodeError::WrongShape(f.id, "classic"));
                    }
                    return Err(DecodeError::UnknownId(f.id));
                };
                if !f.fd {
                    return Err(DecodeError::WrongShape(f.id, "classic"));
                }
                let d = f.data();
                if d.len() != l.fd_len() {
                    return Err(DecodeError::Length {
                        id: f.id,
                        got: d.len(),
                        want: l.fd_len(),
                    });
                }
                let c = fd_crc(d, l.fd_id);
                if d[0] != c as u8 || d[1] != (c >> 8) as u8 {
                    return Err(DecodeError::Crc(f.id));
                }
                let kind = kind_of(l);
                let payload = &d[FD_HEADER..FD_HEADER + l.payload_len];
                self.check_counter(kind, l, payload, d[2], 256)?;
                Ok(Message::unpack(kind, payload))
            }
            Shape::Classic => {
                let Some((l, part)) = classic_of(f.id) else {
                    if layout::MESSAGES.iter().any(|m| m.fd_id == f.id) {
                        return Err(DecodeError::WrongShape(f.id, "CAN FD"));
                    }
                    return Err(DecodeError::UnknownId(f.id));
                };
                if f.fd {
                    return Err(DecodeError::WrongShape(f.id, "CAN FD"));
                }
                let d = f.data();
                if d.len() != 8 {
                    return Err(DecodeError::Length {
                        id: f.id,
                        got: d.len(),
                        want: 8,
                    });
                }
                let mut a8 = [0u8; 8];
                a8.copy_from_slice(d);
                if classic_crc(&a8, f.id) != d[0] {
                    return Err(DecodeError::Crc(f.id));
                }
                if (d[1] >> 4) as usize != part {
                    return Err(DecodeError::Crc(f.id));
                }
                let ctr = d[1] & 0x0F;
                let kind = kind_of(l);
                let parts = l.classic_parts();
                let slot = &mut self.assembly[kind];
                if part == 0 {
                    *slot = Some(Assembly {
                        counter: ctr,
                        next_part: 0,
                        payload: [0; MAX_PARTS * CLASSIC_PART],
                    });
                }
                let Some(asm) = slot.as_mut() else {
                    return Err(DecodeError::PartSequence(f.id));
                };
                if asm.counter != ctr || asm.next_part != part {
                    *slot = None;
                    return Err(DecodeError::PartSequence(f.id));
                }
                let a = part * CLASSIC_PART;
                asm.payload[a..a + CLASSIC_PART].copy_from_slice(&d[CLASSIC_HEADER..8]);
                asm.next_part += 1;
                if asm.next_part < parts {
                    return Ok(None);
                }
                let payload = asm.payload;
                *slot = None;
                let payload = &payload[..l.payload_len];
                self.check_counter(kind, l, payload, ctr, 16)?;
                Ok(Message::unpack(kind, payload))
            }
        }
    }

    fn check_counter(
        &mut self,
        kind: usize,
        l: &MessageLayout,
        payload: &[u8],
        ctr: u8,
        modulo: u16,
    ) -> Result<(), DecodeError> {
        if l.fd_id == layout::OPERATOR_COMMAND.fd_id {
            // Operator commands are events from nodes that come and go: a restarted
            // console starts its counter afresh. A frame is a repetition only if its
            // counter *and* its payload are the last ones from that node; counter gaps
            // are not losses (a node sends only when the operator acts).
            let node = payload.first().copied().unwrap_or(0) as usize;
            let mut p = [0u8; OPERATOR_PAYLOAD];
            let n = payload.len().min(OPERATOR_PAYLOAD);
            p[..n].copy_from_slice(&payload[..n]);
            if self.last_operator[node] == Some((ctr, p)) {
                return Err(DecodeError::Repeated(l.fd_id));
            }
            self.last_operator[node] = Some((ctr, p));
            return Ok(());
        }
        let slot = &mut self.last[kind];
        if let Some(prev) = *slot {
            let delta = (ctr as u16 + modulo - prev as u16) % modulo;
            if delta == 0 {
                return Err(DecodeError::Repeated(l.fd_id));
            }
            self.stats.lost += (delta - 1) as u64;
        }
        *slot = Some(ctr);
        Ok(())
    }
}

/// The message and part of a classic identifier.
fn classic_of(id: u32) -> Option<(&'static MessageLayout, usize)> {
    layout::MESSAGES.iter().find_map(|m| {
        let k = id.checked_sub(m.classic_id)? as usize;
        (k < m.classic_parts()).then_some((*m, k))
    })
}

/// The message layout a frame id belongs to (either shape), for logs and tools.
pub fn layout_of(id: u32) -> Option<&'static MessageLayout> {
    layout::MESSAGES
        .iter()
        .find(|m| m.fd_id == id)
        .copied()
        .or_else(|| classic_of(id).map(|(l, _)| l))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::*;

    fn sample(cycle: u32) -> Message {
        Message::Sensor(SensorMsg {
            cycle,
            radial_m: [[12.34e-6, -5.0e-6], [0.0, 99.99e-6]],
            axial_m: -1e-6,
            speed_rad_s: 3141.593,
            radial_valid: [[true, true], [true, false]],
            axial_valid: false,
            speed_valid: true,
            amp_enabled: 0b01111,
        })
    }

    #[test]
    fn both_shapes_round_trip() {
        for shape in [Shape::Fd, Shape::Classic] {
            let mut e = Encoder::new(shape);
            let mut d = Decoder::new(shape);
            let mut out = Frames::new();
            for c in 0..40 {
                e.encode(&sample(c), &mut out);
                let mut got = None;
                for f in &out {
                    if let Some(m) = d.decode(f).unwrap() {
                        got = Some(m);
                    }
                }
                assert_eq!(got, Some(sample(c)), "{shape:?}");
            }
            assert_eq!(d.stats.lost, 0);
            assert_eq!(d.stats.accepted, 40);
        }
    }

    #[test]
    fn detects_corruption_repetition_and_loss() {
        for shape in [Shape::Fd, Shape::Classic] {
            let mut e = Encoder::new(shape);
            let mut d = Decoder::new(shape);
            let mut out = Frames::new();
            e.encode(&sample(1), &mut out);
            let first = out.clone();
            for f in &first {
                d.decode(f).unwrap();
            }
            // repeated
            assert!(matches!(
                d.decode(first.last().unwrap()),
                Err(DecodeError::Repeated(_)) | Err(DecodeError::PartSequence(_))
            ));
            // every single-bit flip of every frame is caught
            e.encode(&sample(2), &mut out);
            for f in &out {
                for byte in 0..f.len() {
                    for bit in 0..8 {
                        let mut g = *f;
                        g.data_mut()[byte] ^= 1 << bit;
                        assert!(
                            d.clone().decode(&g).is_err(),
                            "{shape:?} byte {byte} bit {bit}"
                        );
                    }
                }
            }
            // two messages lost
            e.encode(&sample(3), &mut out);
            e.encode(&sample(4), &mut out);
            e.encode(&sample(5), &mut out);
            let before = d.stats.lost;
            for f in &out {
                d.decode(f).unwrap();
            }
            assert_eq!(
                d.stats.lost - before,
                3,
                "{shape:?}: messages 2, 3, 4 missing"
            );
        }
    }
}
