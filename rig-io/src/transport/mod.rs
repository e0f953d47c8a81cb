//! The transports behind [`crate::Bus`], and opening one by name:
//!
//! - `vcan0`, `can1`, `vcan0+vcan1`: SocketCAN ([`can`]); with two interfaces, rig →
//!   controller frames go on the first and controller → rig frames on the second (the
//!   two-channel profile of [`crate::load`]); every node receives from both;
//! - `shm:NAME`: iceoryx2 shared memory ([`shm`]), the default where there is no CAN;
//! - in-memory ([`mem`]) for unit tests (not openable by name);
//! - [`aio`]: any opened bus from tokio tasks (console, recorder).

pub mod aio;
pub mod can;
pub mod mem;
pub mod shm;

use crate::bus::{Bus, BusError};
use crate::frame::Frame;
use std::time::Duration;

/// A bus opened by name.
pub enum AnyBus {
    Can(can::CanBus),
    Shm(shm::ShmBus),
}

/// Where a bus name points.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusSpec {
    Can(Vec<String>),
    Shm(String),
}

impl BusSpec {
    pub fn parse(spec: &str) -> Result<BusSpec, BusError> {
        let bad = |m: &str| Err(BusError::Spec(spec.to_string(), m.to_string()));
        if let Some(name) = spec.strip_prefix("shm:") {
            if name.is_empty()
                || name.len() > 64
                || !name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return bad(
                    "a shared-memory bus name is 1–64 characters of [A-Za-z0-9_-] (shm:rig1)",
                );
            }
            return Ok(BusSpec::Shm(name.to_string()));
        }
        let ifs: Vec<String> = spec.split('+').map(str::to_string).collect();
        if ifs.is_empty() || ifs.len() > 2 {
            return bad("one CAN interface or two joined by + (vcan0+vcan1)");
        }
        for i in &ifs {
            if i.is_empty()
                || i.len() > 15
                || !i
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
            {
                return bad(
                    "a CAN interface name is 1–15 characters (vcan0, can1), or use shm:NAME",
                );
            }
        }
        Ok(BusSpec::Can(ifs))
    }

    pub fn open(&self, node: u8) -> Result<AnyBus, BusError> {
        match self {
            BusSpec::Can(ifs) => Ok(AnyBus::Can(can::CanBus::open(ifs)?)),
            BusSpec::Shm(name) => Ok(AnyBus::Shm(shm::ShmBus::open(name, node)?)),
        }
    }
}

/// Open `vcan0`, `vcan0+vcan1` or `shm:NAME` as node `node` (the shm transport uses it
/// to skip its own frames; CAN sockets do that themselves).
pub fn open(spec: &str, node: u8) -> Result<AnyBus, BusError> {
    BusSpec::parse(spec)?.open(node)
}

impl Bus for AnyBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        match self {
            AnyBus::Can(b) => b.send(frame),
            AnyBus::Shm(b) => b.send(frame),
        }
    }
    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Frame>, BusError> {
        match self {
            AnyBus::Can(b) => b.recv(timeout),
            AnyBus::Shm(b) => b.recv(timeout),
        }
    }
    fn name(&self) -> &str {
        match self {
            AnyBus::Can(b) => b.name(),
            AnyBus::Shm(b) => b.name(),
        }
    }
    fn transport_loss(&self) -> Option<crate::bus::TransportLoss> {
        match self {
            AnyBus::Can(b) => b.transport_loss(),
            AnyBus::Shm(b) => b.transport_loss(),
        }
    }
    fn health(&self) -> Option<crate::bus_health::ChannelsHealth> {
        match self {
            AnyBus::Can(b) => b.health(),
            AnyBus::Shm(b) => b.health(),
        }
    }
}

impl BusSpec {
    /// Open as node `node` with a receive buffer of `buffer` frames where the
    /// transport has one (shared memory, at most [`shm::MAX_BUFFER`]; a CAN socket's
    /// queue is the kernel's).
    pub fn open_buffered(&self, node: u8, buffer: usize) -> Result<AnyBus, BusError> {
        match self {
            BusSpec::Can(ifs) => Ok(AnyBus::Can(can::CanBus::open(ifs)?)),
            BusSpec::Shm(name) => Ok(AnyBus::Shm(shm::ShmBus::open_buffered(name, node, buffer)?)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs() {
        assert_eq!(
            BusSpec::parse("shm:rig1").unwrap(),
            BusSpec::Shm("rig1".into())
        );
        assert_eq!(
            BusSpec::parse("vcan0+vcan1").unwrap(),
            BusSpec::Can(vec!["vcan0".into(), "vcan1".into()])
        );
        for bad in ["shm:", "shm:a/b", "a+b+c", "", "waytoolonginterfacename"] {
            assert!(BusSpec::parse(bad).is_err(), "{bad}");
        }
    }
}
