//! Async access to a bus for tokio tasks: the operator console and the recorder, which
//! wait on the bus among other things (a terminal, a disk) and must not own a thread
//! per bus. Never used in the control loop, which keeps its blocking, non-allocating
//! path.
//!
//! SocketCAN waits on the sockets' readiness (tokio's `AsyncFd`, epoll); shared memory
//! has no file descriptor to wait on, so it polls on a 1 ms tokio timer and drains
//! everything that has arrived (a subscriber holds 1024 frames: 50 ms of a 10 kHz
//! loop's traffic).

use super::AnyBus;
use crate::bus::{Bus, BusError};
use crate::frame::Frame;
use std::os::fd::{AsRawFd, RawFd};
use std::time::Duration;
use tokio::io::unix::AsyncFd;
use tokio::io::Interest;

/// A raw descriptor that the bus owns; `AsyncFd` only watches it.
struct Watched(RawFd);

impl AsRawFd for Watched {
    fn as_raw_fd(&self) -> RawFd {
        self.0
    }
}

/// A bus usable from async code. Field order matters: the registrations (`fds`) are
/// dropped before the bus that owns the descriptors.
pub struct AsyncBus {
    fds: Vec<AsyncFd<Watched>>,
    bus: AnyBus,
}

impl AsyncBus {
    /// Wrap an opened bus; must be called inside a tokio runtime (for SocketCAN the
    /// sockets are registered with its reactor).
    pub fn new(bus: AnyBus) -> Result<AsyncBus, BusError> {
        let mut fds = Vec::new();
        if let AnyBus::Can(c) = &bus {
            for fd in c.raw_fds() {
                // SAFETY: the descriptor belongs to a socket of `bus`, which this struct
                // owns and drops after the registration (see the field order).
                let r = unsafe { AsyncFd::register_with_interest(Watched(fd), Interest::READABLE) };
                fds.push(r.map_err(|e| BusError::Io {
                    bus: c.name().to_string(),
                    what: "register with tokio",
                    source: e.into_parts().1,
                })?);
            }
        }
        Ok(AsyncBus { bus, fds })
    }

    pub fn name(&self) -> &str {
        self.bus.name()
    }

    /// Send one frame (the transports never block on send).
    pub async fn send(&mut self, f: &Frame) -> Result<(), BusError> {
        self.bus.send(f)
    }

    /// The next frame.
    pub async fn recv(&mut self) -> Result<Frame, BusError> {
        loop {
            if let Some(f) = self.bus.recv(None)? {
                return Ok(f);
            }
            match self.fds.as_slice() {
                [] => tokio::time::sleep(Duration::from_millis(1)).await,
                [a] => {
                    let mut g = a.readable().await.map_err(|e| self.io(e))?;
                    g.clear_ready();
                }
                [a, b, ..] => {
                    tokio::select! {
                        g = a.readable() => g.map_err(|e| self.io(e))?.clear_ready(),
                        g = b.readable() => g.map_err(|e| self.io(e))?.clear_ready(),
                    }
                }
            }
        }
    }

    fn io(&self, e: std::io::Error) -> BusError {
        BusError::Io {
            bus: self.bus.name().to_string(),
            what: "wait for readiness",
            source: e,
        }
    }
}
