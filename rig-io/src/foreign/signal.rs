//! One signal of a foreign DBC, decoded from and encoded into a payload without
//! allocation (the control loop calls these every cycle).
//!
//! - [`BitField`]: where a signal's bits are, precomputed from the DBC's start bit,
//!   length and byte order. Intel (`@1`): the start bit is the signal's least
//!   significant bit, bit `b` of byte `B` is `8·B + b`, the signal runs upwards.
//!   Motorola (`@0`): the start bit is the signal's **most** significant bit in the same
//!   "sawtooth" numbering (byte `B` holds bits `8·B+7` … `8·B`, MSB first), and the
//!   signal runs towards less significant bits and on into the next byte's bit 7.
//!   Both are read by gathering the (at most 9) bytes it touches into one integer and
//!   shifting once.
//! - [`SignalCodec`]: raw bits → physical (`raw × factor + offset`, two's complement
//!   sign extension, IEEE float32 / float64 raw values) and back (rounded half away
//!   from zero, saturated to the raw range, the saturation reported).
//! - [`SignalRef`] / [`MessageRef`]: a signal or a message resolved once by name
//!   (`Dbc::signal("Msg.Sig")`, `Dbc::message_ref("Msg")`), carrying everything decoding
//!   needs including the multiplexor condition, so the loop decodes with no lookup.

use crate::frame::Frame;

/// A signal's byte order (`@1` / `@0` in the DBC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ByteOrder {
    /// `@1`: little-endian, the start bit is the least significant bit.
    Intel,
    /// `@0`: big-endian, the start bit is the most significant bit (sawtooth numbering).
    Motorola,
}

/// What a signal's raw bits are (`SIG_VALTYPE_`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueType {
    /// A two's-complement (`-`) or unsigned (`+`) integer.
    Integer,
    /// IEEE 754 binary32 (`SIG_VALTYPE_ … : 1;`, length 32).
    Float32,
    /// IEEE 754 binary64 (`SIG_VALTYPE_ … : 2;`, length 64).
    Float64,
}

/// Why a bit field cannot exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FieldError {
    #[error("length {0}: a signal has 1 to 64 bits")]
    Length(u32),
    #[error("start bit {start} with {length} bits ends beyond byte 63")]
    Beyond { start: u32, length: u32 },
}

/// Why a signal could not be read or written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SignalError {
    #[error("payload of {got} bytes, the signal needs {needed}")]
    Short { needed: usize, got: usize },
    #[error("not in this frame: the multiplexor is {found}, the signal is sent with {wanted}")]
    NotPresent { found: u64, wanted: u64 },
}

/// Whether an encoded value fitted its signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use]
pub enum Fit {
    /// Written (rounded to the resolution).
    InRange,
    /// Outside the raw range (or NaN for an integer signal): the nearest limit (0 for
    /// NaN) was written.
    Saturated,
}

/// The position of a signal's bits in a payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BitField {
    order: ByteOrder,
    first_byte: u8,
    last_byte: u8,
    shift: u8,
    length: u8,
}

fn mask(length: u8) -> u64 {
    if length >= 64 {
        u64::MAX
    } else {
        (1u64 << length) - 1
    }
}

impl BitField {
    /// The field of a DBC signal `start|length@order`.
    pub fn new(start_bit: u32, length: u32, order: ByteOrder) -> Result<BitField, FieldError> {
        if length == 0 || length > 64 {
            return Err(FieldError::Length(length));
        }
        let (start, len) = (start_bit as u64, length as u64);
        let beyond = FieldError::Beyond {
            start: start_bit,
            length,
        };
        let (first, last, shift) = match order {
            ByteOrder::Intel => {
                let end = start + len - 1;
                (start / 8, end / 8, start % 8)
            }
            ByteOrder::Motorola => {
                // Position counted from byte 0's MSB: there the signal is contiguous.
                let msb = 8 * (start / 8) + 7 - start % 8;
                let lsb = msb + len - 1;
                (msb / 8, lsb / 8, 7 - lsb % 8)
            }
        };
        if last >= 64 {
            return Err(beyond);
        }
        Ok(BitField {
            order,
            first_byte: first as u8,
            last_byte: last as u8,
            shift: shift as u8,
            length: length as u8,
        })
    }

    pub fn order(&self) -> ByteOrder {
        self.order
    }

    /// Bits of the field.
    pub fn length(&self) -> u32 {
        self.length as u32
    }

    /// Bytes a payload needs to hold the field.
    pub fn bytes_needed(&self) -> usize {
        self.last_byte as usize + 1
    }

    /// The field's raw bits (right-aligned); `None` when the payload is too short.
    #[inline]
    pub fn get(&self, payload: &[u8]) -> Option<u64> {
        let bytes = payload.get(self.first_byte as usize..=self.last_byte as usize)?;
        let mut acc: u128 = 0;
        match self.order {
            ByteOrder::Intel => {
                for (k, &b) in bytes.iter().enumerate() {
                    acc |= (b as u128) << (8 * k);
                }
            }
            ByteOrder::Motorola => {
                for &b in bytes {
                    acc = (acc << 8) | b as u128;
                }
            }
        }
        Some((acc >> self.shift) as u64 & mask(self.length))
    }

    /// Write the low `length` bits of `raw`, leaving every other bit as it was;
    /// `None` (nothing written) when the payload is too short.
    #[inline]
    pub fn put(&self, payload: &mut [u8], raw: u64) -> Option<()> {
        let bytes = payload.get_mut(self.first_byte as usize..=self.last_byte as usize)?;
        let m = (mask(self.length) as u128) << self.shift;
        let v = ((raw & mask(self.length)) as u128) << self.shift;
        let n = bytes.len();
        for (k, b) in bytes.iter_mut().enumerate() {
            let s = match self.order {
                ByteOrder::Intel => 8 * k,
                ByteOrder::Motorola => 8 * (n - 1 - k),
            };
            let (mk, vk) = ((m >> s) as u8, (v >> s) as u8);
            *b = (*b & !mk) | (vk & mk);
        }
        Some(())
    }

    /// The field's bits set in an otherwise empty 64-byte payload (overlap checks).
    pub fn footprint(&self) -> [u8; 64] {
        let mut p = [0u8; 64];
        let _ = self.put(&mut p, u64::MAX);
        p
    }
}

/// Everything needed to turn a signal's bits into its physical value and back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalCodec {
    pub field: BitField,
    pub signed: bool,
    pub value_type: ValueType,
    pub factor: f64,
    pub offset: f64,
}

fn sign_extend(bits: u64, length: u8) -> i64 {
    if length >= 64 {
        return bits as i64;
    }
    let s = 64 - length as u32;
    ((bits << s) as i64) >> s
}

impl SignalCodec {
    /// The raw integer range (two's complement or unsigned), as f64; for floats the
    /// finite range of the type.
    pub fn raw_range(&self) -> (f64, f64) {
        let n = self.field.length as i32;
        match self.value_type {
            ValueType::Float32 => (f32::MIN as f64, f32::MAX as f64),
            ValueType::Float64 => (f64::MIN, f64::MAX),
            ValueType::Integer if self.signed => (-(2f64.powi(n - 1)), 2f64.powi(n - 1) - 1.0),
            ValueType::Integer => (0.0, 2f64.powi(n) - 1.0),
        }
    }

    /// The raw value of the bits as a number (sign-extended, or the float they hold).
    #[inline]
    pub fn raw_value(&self, bits: u64) -> f64 {
        match self.value_type {
            ValueType::Integer if self.signed => sign_extend(bits, self.field.length) as f64,
            ValueType::Integer => bits as f64,
            ValueType::Float32 => f32::from_bits(bits as u32) as f64,
            ValueType::Float64 => f64::from_bits(bits),
        }
    }

    /// Raw bits → physical value.
    #[inline]
    pub fn to_phys(&self, bits: u64) -> f64 {
        self.raw_value(bits) * self.factor + self.offset
    }

    /// Physical value → raw bits: rounded to the resolution and saturated to the raw
    /// range (NaN → 0 for an integer signal; a float signal carries NaN as it is).
    pub fn to_bits(&self, phys: f64) -> (u64, Fit) {
        let r = (phys - self.offset) / self.factor;
        match self.value_type {
            ValueType::Float64 => (r.to_bits(), Fit::InRange),
            ValueType::Float32 => {
                let v = r as f32;
                if r.is_finite() && v.is_infinite() {
                    let c = if r > 0.0 { f32::MAX } else { f32::MIN };
                    (c.to_bits() as u64, Fit::Saturated)
                } else {
                    (v.to_bits() as u64, Fit::InRange)
                }
            }
            ValueType::Integer => {
                if r.is_nan() {
                    return (0, Fit::Saturated);
                }
                let (lo, hi) = self.raw_range();
                let r = r.round();
                let (r, fit) = if r < lo {
                    (lo, Fit::Saturated)
                } else if r > hi {
                    (hi, Fit::Saturated)
                } else {
                    (r, Fit::InRange)
                };
                let bits = if self.signed {
                    (r as i64) as u64
                } else {
                    r as u64
                };
                (bits & mask(self.field.length), fit)
            }
        }
    }

    /// The signal's physical value in `payload`.
    #[inline]
    pub fn decode(&self, payload: &[u8]) -> Result<f64, SignalError> {
        let bits = self.field.get(payload).ok_or(SignalError::Short {
            needed: self.field.bytes_needed(),
            got: payload.len(),
        })?;
        Ok(self.to_phys(bits))
    }

    /// Write `phys` into `payload` (the signal's bits only).
    #[inline]
    pub fn encode(&self, payload: &mut [u8], phys: f64) -> Result<Fit, SignalError> {
        let (bits, fit) = self.to_bits(phys);
        let got = payload.len();
        self.field.put(payload, bits).ok_or(SignalError::Short {
            needed: self.field.bytes_needed(),
            got,
        })?;
        Ok(fit)
    }
}

/// The condition under which a multiplexed signal is in a frame: the message's
/// multiplexor holds `value`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MuxCondition {
    pub selector: BitField,
    pub value: u64,
}

/// One signal of a parsed DBC, resolved for decoding (from `Dbc::signal("Msg.Sig")`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalRef {
    /// Index of the message in `Dbc::messages`.
    pub message: usize,
    /// Index of the signal in that message's `signals`.
    pub signal: usize,
    /// The frame's CAN identifier (without the DBC's bit 31).
    pub id: u32,
    pub extended: bool,
    pub codec: SignalCodec,
    /// For a multiplexed signal (`m<k>`): the multiplexor and `k`.
    pub mux: Option<MuxCondition>,
}

impl SignalRef {
    /// Whether the signal is in this payload (always, unless it is multiplexed).
    #[inline]
    pub fn is_present(&self, payload: &[u8]) -> Result<bool, SignalError> {
        match self.mux {
            None => Ok(true),
            Some(m) => Ok(m.selector.get(payload).ok_or(SignalError::Short {
                needed: m.selector.bytes_needed(),
                got: payload.len(),
            })? == m.value),
        }
    }

    /// The physical value; a multiplexed signal absent from this frame is an error.
    #[inline]
    pub fn decode(&self, payload: &[u8]) -> Result<f64, SignalError> {
        if let Some(m) = self.mux {
            let found = m.selector.get(payload).ok_or(SignalError::Short {
                needed: m.selector.bytes_needed(),
                got: payload.len(),
            })?;
            if found != m.value {
                return Err(SignalError::NotPresent {
                    found,
                    wanted: m.value,
                });
            }
        }
        self.codec.decode(payload)
    }

    /// Write `phys`; a multiplexed signal also writes its multiplexor value, so the
    /// frame carries it.
    #[inline]
    pub fn encode(&self, payload: &mut [u8], phys: f64) -> Result<Fit, SignalError> {
        if let Some(m) = self.mux {
            let got = payload.len();
            m.selector.put(payload, m.value).ok_or(SignalError::Short {
                needed: m.selector.bytes_needed(),
                got,
            })?;
        }
        self.codec.encode(payload, phys)
    }

    /// The raw bits as they are in the payload (a multiplexed signal's, whatever the
    /// multiplexor says).
    #[inline]
    pub fn raw_bits(&self, payload: &[u8]) -> Result<u64, SignalError> {
        self.codec.field.get(payload).ok_or(SignalError::Short {
            needed: self.codec.field.bytes_needed(),
            got: payload.len(),
        })
    }

    /// This frame carries this signal's message (identifier and format).
    pub fn matches(&self, frame: &Frame) -> bool {
        frame.id == self.id && frame.extended == self.extended
    }
}

/// One message of a parsed DBC, resolved for decoding (`Dbc::message_ref("Msg")`).
#[derive(Debug, Clone, PartialEq)]
pub struct MessageRef {
    /// Index in `Dbc::messages`.
    pub message: usize,
    pub id: u32,
    pub extended: bool,
    pub fd: bool,
    /// Bytes (the DBC's length).
    pub length: usize,
    /// The multiplexor's bits, if the message is multiplexed.
    pub multiplexor: Option<BitField>,
    /// Every signal, in the DBC's order (the same index as `Message::signals`).
    pub signals: Vec<SignalRef>,
}

impl MessageRef {
    /// This frame carries this message (identifier and format).
    pub fn matches(&self, frame: &Frame) -> bool {
        frame.id == self.id && frame.extended == self.extended
    }

    /// The multiplexor's value in `payload` (`None` when not multiplexed or too short).
    #[inline]
    pub fn mux_value(&self, payload: &[u8]) -> Option<u64> {
        self.multiplexor.and_then(|m| m.get(payload))
    }

    /// The signals this payload carries: every plain signal and the multiplexor, and
    /// the multiplexed signals of the multiplexor's value.
    pub fn present<'a>(&'a self, payload: &[u8]) -> impl Iterator<Item = &'a SignalRef> + 'a {
        let mux = self.mux_value(payload);
        self.signals
            .iter()
            .filter(move |s| s.mux.is_none_or(|m| Some(m.value) == mux))
    }

    /// The present signals' physical values (no allocation): each signal with its
    /// value, or why it could not be read (a payload shorter than the DBC's length).
    pub fn decode<'a>(
        &'a self,
        payload: &'a [u8],
    ) -> impl Iterator<Item = (&'a SignalRef, Result<f64, SignalError>)> + 'a {
        self.present(payload)
            .map(move |s| (s, s.codec.decode(payload)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn int(start: u32, len: u32, order: ByteOrder, signed: bool) -> SignalCodec {
        SignalCodec {
            field: BitField::new(start, len, order).unwrap(),
            signed,
            value_type: ValueType::Integer,
            factor: 1.0,
            offset: 0.0,
        }
    }

    #[test]
    fn motorola_start_bit_is_the_msb() {
        // 16 bits from bit 7 of byte 0 (its MSB): bytes 0 and 1 big-endian.
        let s = int(7, 16, ByteOrder::Motorola, false);
        assert_eq!(s.decode(&[0x12, 0x34]).unwrap(), 0x1234 as f64);
        // 12 bits from bit 3 of byte 1: byte 1 bits 3..0 then all of byte 2.
        let s = int(11, 12, ByteOrder::Motorola, false);
        assert_eq!(s.decode(&[0xFF, 0xA5, 0xBC]).unwrap(), 0x5BC as f64);
        // 10 bits from bit 4 of byte 5: bits 4..0 of byte 5, bits 7..3 of byte 6.
        let s = int(44, 10, ByteOrder::Motorola, false);
        let mut p = [0u8; 8];
        p[5] = 0b0001_0110;
        p[6] = 0b1010_1000;
        assert_eq!(s.decode(&p).unwrap(), 0b10110_10101 as f64);
        // One bit is one bit in either order.
        let s = int(13, 1, ByteOrder::Motorola, false);
        assert_eq!(s.decode(&[0, 1 << 5]).unwrap(), 1.0);
    }

    #[test]
    fn intel_crosses_bytes_and_sign_extends() {
        let s = int(4, 12, ByteOrder::Intel, true);
        // bits 4..15: low nibble of the value in byte 0's high nibble.
        assert_eq!(s.decode(&[0xF0, 0xFF]).unwrap(), -1.0);
        assert_eq!(s.decode(&[0x30, 0x12]).unwrap(), 0x123 as f64);
        let s = int(60, 64, ByteOrder::Intel, false);
        let mut p = [0u8; 16];
        assert_eq!(s.encode(&mut p, 2f64.powi(63)), Ok(Fit::InRange));
        assert_eq!(s.field.get(&p), Some(1 << 63));
        assert_eq!(p[15], 0x08);
    }

    #[test]
    fn encode_rounds_saturates_and_keeps_other_bits() {
        let mut s = int(7, 12, ByteOrder::Motorola, true);
        s.factor = 0.5;
        s.offset = 10.0;
        let mut p = [0xFFu8; 3];
        assert_eq!(s.encode(&mut p, 10.0 + 0.5 * -7.0 + 0.2), Ok(Fit::InRange));
        assert_eq!(s.decode(&p).unwrap(), 10.0 - 3.5);
        // bits 3..0 of byte 1 and byte 2 untouched
        assert_eq!(p[1] & 0x0F, 0x0F);
        assert_eq!(p[2], 0xFF);
        assert_eq!(s.encode(&mut p, 1e9), Ok(Fit::Saturated));
        assert_eq!(s.decode(&p).unwrap(), 10.0 + 0.5 * 2047.0);
        assert_eq!(s.encode(&mut p, -1e9), Ok(Fit::Saturated));
        assert_eq!(s.decode(&p).unwrap(), 10.0 - 0.5 * 2048.0);
        assert_eq!(s.encode(&mut p, f64::NAN), Ok(Fit::Saturated));
        assert_eq!(
            s.encode(&mut p[..1], 0.0),
            Err(SignalError::Short { needed: 2, got: 1 })
        );
    }

    #[test]
    fn floats_are_their_bits() {
        let s = SignalCodec {
            field: BitField::new(7, 32, ByteOrder::Motorola).unwrap(),
            signed: true,
            value_type: ValueType::Float32,
            factor: 1.0,
            offset: 0.0,
        };
        let mut p = [0u8; 4];
        assert_eq!(s.encode(&mut p, -1.5), Ok(Fit::InRange));
        assert_eq!(p, (-1.5f32).to_be_bytes());
        assert_eq!(s.encode(&mut p, 1e300), Ok(Fit::Saturated));
        assert_eq!(s.decode(&p).unwrap(), f32::MAX as f64);
        let s = SignalCodec {
            field: BitField::new(0, 64, ByteOrder::Intel).unwrap(),
            value_type: ValueType::Float64,
            ..s
        };
        let mut p = [0u8; 8];
        assert_eq!(s.encode(&mut p, std::f64::consts::PI), Ok(Fit::InRange));
        assert_eq!(p, std::f64::consts::PI.to_le_bytes());
        assert_eq!(s.decode(&p).unwrap(), std::f64::consts::PI);
    }

    #[test]
    fn fields_beyond_64_bytes_are_refused() {
        assert_eq!(
            BitField::new(0, 0, ByteOrder::Intel),
            Err(FieldError::Length(0))
        );
        assert!(BitField::new(505, 8, ByteOrder::Intel).is_err());
        assert!(BitField::new(504, 8, ByteOrder::Intel).is_ok());
        // Motorola from byte 63's bit 0 runs on into byte 64.
        assert!(BitField::new(504, 2, ByteOrder::Motorola).is_err());
        assert!(BitField::new(511, 8, ByteOrder::Motorola).is_ok());
        assert!(BitField::new(u32::MAX, 64, ByteOrder::Motorola).is_err());
    }
}
