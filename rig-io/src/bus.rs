//! One interface for every transport: send a frame, receive a frame (with a timeout).
//!
//! Why a trait and not an enum: the control loop is generic over its bus, so the
//! SocketCAN, shared-memory and in-memory paths compile to direct calls with no
//! dispatch and no allocation; tools that open a bus by name use [`AnyBus`].

use crate::frame::Frame;
use std::time::Duration;

/// A transport failure (not a refused frame: those are the codec's business).
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("{bus}: {what}: {source}")]
    Io {
        bus: String,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{bus}: {0}", bus = .1)]
    Setup(String, String),
    #[error("{0}: the peer is gone")]
    Closed(String),
    #[error("bus specification `{0}`: {1}")]
    Spec(String, String),
}

/// Frames the transport itself knows this node did not get (not the codec's E2E
/// counters): the shared-memory bus numbers every sender's frames, so a subscriber that
/// fell behind (its buffer overwrote the oldest frames) counts exactly what it lost.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TransportLoss {
    /// Frames overwritten or missing between two frames of the same sender.
    pub lost: u64,
    /// Frames a sender had sent before the first one this node received (sent before
    /// it subscribed, or overwritten before it first read).
    pub before_first: u64,
}

/// A CAN-like broadcast bus as one node sees it: what it sends reaches every other
/// node, not itself (like a CAN socket without `CAN_RAW_RECV_OWN_MSGS`).
pub trait Bus {
    /// Queue one frame. Must not block for long (a full queue drops or errors).
    fn send(&mut self, frame: &Frame) -> Result<(), BusError>;
    /// The next frame: `Ok(None)` when `timeout` passed without one (`None` = do not
    /// wait: poll).
    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Frame>, BusError>;
    /// A name for messages (`vcan0`, `shm:rig1`, `mem`).
    fn name(&self) -> &str;
    /// What the transport knows was lost on this node's receive path; `None` when it
    /// cannot tell (SocketCAN, in-memory: only the E2E counters show losses there).
    fn transport_loss(&self) -> Option<TransportLoss> {
        None
    }
    /// The bus's error state and what this node's socket lost, per channel, when the
    /// transport has them (SocketCAN); `None` for transports without a CAN controller.
    fn health(&self) -> Option<crate::bus_health::ChannelsHealth> {
        None
    }
}

impl<B: Bus + ?Sized> Bus for Box<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Frame>, BusError> {
        (**self).recv(timeout)
    }
    fn name(&self) -> &str {
        (**self).name()
    }
    fn transport_loss(&self) -> Option<TransportLoss> {
        (**self).transport_loss()
    }
    fn health(&self) -> Option<crate::bus_health::ChannelsHealth> {
        (**self).health()
    }
}

/// Waits in three stages: spin, yield, then short sleeps, so that lockstep over
/// shared memory answers in microseconds while an idle node does not burn a core.
#[derive(Debug, Clone, Copy)]
pub struct Backoff {
    n: u32,
}

impl Backoff {
    pub fn new() -> Backoff {
        Backoff { n: 0 }
    }
    pub fn wait(&mut self) {
        self.n = self.n.saturating_add(1);
        if self.n < 64 {
            std::hint::spin_loop();
        } else if self.n < 2000 {
            std::thread::yield_now();
        } else {
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff::new()
    }
}
