//! One CAN frame as every transport carries it: a fixed 64-byte buffer, no allocation.

/// Largest CAN FD payload.
pub const MAX_DATA: usize = 64;

/// The payload lengths a CAN FD DLC can express.
pub const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// A CAN or CAN FD data frame.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    /// 11-bit (standard) or 29-bit (extended) identifier.
    pub id: u32,
    pub extended: bool,
    /// A CAN FD frame (bit-rate switch on).
    pub fd: bool,
    len: u8,
    data: [u8; MAX_DATA],
}

/// Why a frame cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("identifier {id:#x} does not fit in {bits} bits")]
    Id { id: u32, bits: u32 },
    #[error("{len} bytes: a classic frame carries at most 8")]
    ClassicLength { len: usize },
    #[error("{len} bytes: not a CAN FD length (0–8, 12, 16, 20, 24, 32, 48 or 64)")]
    FdLength { len: usize },
}

impl Frame {
    pub fn new(id: u32, extended: bool, fd: bool, data: &[u8]) -> Result<Frame, FrameError> {
        let bits = if extended { 29 } else { 11 };
        if id >> bits != 0 {
            return Err(FrameError::Id { id, bits });
        }
        if !fd && data.len() > 8 {
            return Err(FrameError::ClassicLength { len: data.len() });
        }
        if fd && !FD_LENGTHS.contains(&data.len()) {
            return Err(FrameError::FdLength { len: data.len() });
        }
        let mut d = [0u8; MAX_DATA];
        d[..data.len()].copy_from_slice(data);
        Ok(Frame {
            id,
            extended,
            fd,
            len: data.len() as u8,
            data: d,
        })
    }

    /// A zeroed standard frame of `len` bytes (len must be valid for the kind).
    pub fn zeroed(id: u32, fd: bool, len: usize) -> Result<Frame, FrameError> {
        if len > MAX_DATA {
            return Err(FrameError::FdLength { len });
        }
        Frame::new(id, false, fd, &[0u8; MAX_DATA][..len])
    }

    pub fn data(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data[..self.len as usize]
    }

    pub fn len(&self) -> usize {
        self.len as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl core::fmt::Debug for Frame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:03X}{}", self.id, if self.fd { "##" } else { "#" })?;
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_bad_frames() {
        assert!(matches!(
            Frame::new(0x800, false, false, &[]),
            Err(FrameError::Id { .. })
        ));
        assert!(matches!(
            Frame::new(1, false, false, &[0; 9]),
            Err(FrameError::ClassicLength { len: 9 })
        ));
        assert!(matches!(
            Frame::new(1, false, true, &[0; 13]),
            Err(FrameError::FdLength { len: 13 })
        ));
        assert!(Frame::zeroed(1, true, 100).is_err());
        let f = Frame::new(0x1FFF_FFFF, true, true, &[1; 64]).unwrap();
        assert_eq!(f.len(), 64);
    }
}
