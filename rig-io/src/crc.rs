//! The two CRCs of the AUTOSAR E2E profiles this protocol follows.
//!
//! - CRC-8 SAE J1850 (poly 0x1D, init 0xFF, final XOR 0xFF), as in E2E profile 1, for
//!   classic 8-byte frames;
//! - CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR), as in
//!   E2E profile 5, for CAN FD frames.
//!
//! Table driven (256-entry tables built at compile time): a 32-byte FD frame costs 34
//! table look-ups, and nothing here can allocate or panic.

const fn table8(poly: u8) -> [u8; 256] {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u8;
        let mut b = 0;
        while b < 8 {
            c = if c & 0x80 != 0 {
                (c << 1) ^ poly
            } else {
                c << 1
            };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

const fn table16(poly: u16) -> [u16; 256] {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u16) << 8;
        let mut b = 0;
        while b < 8 {
            c = if c & 0x8000 != 0 {
                (c << 1) ^ poly
            } else {
                c << 1
            };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static T8: [u8; 256] = table8(0x1D);
static T16: [u16; 256] = table16(0x1021);

/// CRC-8 SAE J1850 state: start with [`CRC8_INIT`], feed, then [`crc8_finish`].
pub const CRC8_INIT: u8 = 0xFF;

pub fn crc8_update(mut crc: u8, data: &[u8]) -> u8 {
    for &b in data {
        crc = T8[(crc ^ b) as usize];
    }
    crc
}

pub fn crc8_finish(crc: u8) -> u8 {
    crc ^ 0xFF
}

/// CRC-8 SAE J1850 of `data`.
pub fn crc8(data: &[u8]) -> u8 {
    crc8_finish(crc8_update(CRC8_INIT, data))
}

pub const CRC16_INIT: u16 = 0xFFFF;

pub fn crc16_update(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        crc = (crc << 8) ^ T16[((crc >> 8) as u8 ^ b) as usize];
    }
    crc
}

/// CRC-16/CCITT-FALSE of `data`.
pub fn crc16(data: &[u8]) -> u16 {
    crc16_update(CRC16_INIT, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The catalogue check values (CRC RevEng: "123456789").
    #[test]
    fn check_values() {
        assert_eq!(crc8(b"123456789"), 0x4B); // CRC-8/SAE-J1850
        assert_eq!(crc16(b"123456789"), 0x29B1); // CRC-16/IBM-3740 (CCITT-FALSE)
    }

    /// AUTOSAR SWS CRC Library examples for the SAE J1850 CRC.
    #[test]
    fn autosar_examples() {
        assert_eq!(crc8(&[0x00, 0x00, 0x00, 0x00]), 0x59);
        assert_eq!(crc8(&[0xF2, 0x01, 0x83]), 0x37);
        assert_eq!(crc8(&[0x0F, 0xAA, 0x00, 0x55]), 0x79);
        assert_eq!(crc16(&[0x00, 0x00, 0x00, 0x00]), 0x84C0);
        assert_eq!(crc16(&[0xF2, 0x01, 0x83]), 0xD374);
    }
}
