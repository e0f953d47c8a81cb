//! iceoryx2 shared memory carrying the same frames as CAN: the default bus on machines
//! without CAN, so that every feature works on any Linux machine.
//!
//! One publish–subscribe service per bus (`amb-hil/bus/NAME`); every node has a
//! publisher and a subscriber on it, so a frame reaches every node, as on CAN. A node
//! skips its own frames by the sender tag. Subscribers keep up to `BUFFER` frames and
//! overwrite the oldest when full (safe overflow): a slow node loses frames, which the
//! E2E counters report, instead of blocking the sender. Sending copies 80 bytes into a
//! preallocated sample; nothing allocates per frame.
//!
//! Resources: iceoryx2 keeps its shared memory in /dev/shm and its bookkeeping in
//! /tmp/iceoryx2. They go when the last node of a bus is dropped; a node killed with
//! SIGKILL leaves them, and the next open removes what dead nodes left
//! ([`remove_dead_nodes`]).

use crate::bus::{Backoff, Bus, BusError};
use crate::frame::Frame;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// Frames a subscriber holds.
pub const BUFFER: usize = 1024;
/// Most nodes on one bus.
pub const MAX_NODES: usize = 16;

/// The frame as it sits in shared memory.
#[derive(Debug, Clone, Copy)]
#[repr(C)]
pub struct ShmFrame {
    /// Sender's tag (process id, node number): a node skips its own frames.
    pub tag: u64,
    pub id: u32,
    /// bit 0 FD, bit 1 extended.
    pub flags: u8,
    pub len: u8,
    pub data: [u8; 64],
}

// SAFETY: plain old data (`repr(C)`, integers and a byte array, no pointers), so it
// is valid in every process that maps it.
unsafe impl ZeroCopySend for ShmFrame {}

/// A node on a shared-memory bus.
pub struct ShmBus {
    name: String,
    tag: u64,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, ShmFrame, ()>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, ShmFrame, ()>,
    // Dropped last: the ports borrow nothing but must go before the node.
    _service:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, ShmFrame, ()>,
    _node: Node<ipc::Service>,
}

fn setup(name: &str, what: &str, e: impl core::fmt::Debug) -> BusError {
    BusError::Setup(format!("{what}: {e:?}"), format!("shm:{name}"))
}

/// Remove the shared memory that nodes killed without cleanup left behind.
pub fn remove_dead_nodes() {
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}

impl ShmBus {
    /// Open (or create) bus `name` as node number `node`.
    pub fn open(name: &str, node: u8) -> Result<ShmBus, BusError> {
        set_log_level(LogLevel::Error);
        remove_dead_nodes();
        let n = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| setup(name, "create iceoryx2 node", e))?;
        let sname: ServiceName = format!("amb-hil/bus/{name}")
            .as_str()
            .try_into()
            .map_err(|e| setup(name, "service name", e))?;
        let service = n
            .service_builder(&sname)
            .publish_subscribe::<ShmFrame>()
            .max_publishers(MAX_NODES)
            .max_subscribers(MAX_NODES)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| setup(name, "open or create the bus service", e))?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| setup(name, "create subscriber", e))?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| setup(name, "create publisher", e))?;
        let tag = ((std::process::id() as u64) << 16) | ((node as u64) << 8) | next_local();
        Ok(ShmBus {
            name: format!("shm:{name}"),
            tag,
            publisher,
            subscriber,
            _service: service,
            _node: n,
        })
    }

    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        loop {
            let s = self
                .subscriber
                .receive()
                .map_err(|e| BusError::Setup(format!("receive: {e:?}"), self.name.clone()))?;
            let Some(s) = s else {
                return Ok(None);
            };
            let f: ShmFrame = *s;
            if f.tag == self.tag {
                continue;
            }
            let len = (f.len as usize).min(64);
            // A frame that does not make a valid CAN frame is skipped (a foreign writer).
            if let Ok(fr) = Frame::new(f.id, f.flags & 2 != 0, f.flags & 1 != 0, &f.data[..len]) {
                return Ok(Some(fr));
            }
        }
    }
}

fn next_local() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed) & 0xFF
}

impl Bus for ShmBus {
    fn send(&mut self, f: &Frame) -> Result<(), BusError> {
        let mut data = [0u8; 64];
        data[..f.len()].copy_from_slice(f.data());
        let v = ShmFrame {
            tag: self.tag,
            id: f.id,
            flags: f.fd as u8 | ((f.extended as u8) << 1),
            len: f.len() as u8,
            data,
        };
        self.publisher
            .send_copy(v)
            .map(|_| ())
            .map_err(|e| BusError::Setup(format!("send: {e:?}"), self.name.clone()))
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Frame>, BusError> {
        let deadline = timeout.map(|t| Instant::now() + t);
        let mut backoff = Backoff::new();
        loop {
            if let Some(f) = self.try_recv()? {
                return Ok(Some(f));
            }
            match deadline {
                Some(d) if Instant::now() < d => backoff.wait(),
                _ => return Ok(None),
            }
        }
    }

    fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_nodes_one_process() {
        let name = format!("unit-{}", std::process::id());
        let mut a = ShmBus::open(&name, 1).unwrap();
        let mut b = ShmBus::open(&name, 2).unwrap();
        let f = Frame::new(0x100, false, true, &[7; 32]).unwrap();
        a.send(&f).unwrap();
        assert_eq!(b.recv(Some(Duration::from_secs(1))).unwrap(), Some(f));
        // not to itself
        assert_eq!(a.recv(Some(Duration::from_millis(5))).unwrap(), None);
    }
}
