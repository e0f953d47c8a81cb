//! In-memory bus for unit tests: nodes of one process share a broadcast medium.
//!
//! Each node has its own queue (bounded: a full queue drops the frame, as a CAN
//! controller's receive FIFO overruns); a frame sent goes to every other node's queue.

use crate::bus::{Bus, BusError};
use crate::frame::Frame;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug, Default)]
struct Medium {
    queues: Vec<VecDeque<Frame>>,
    dropped: u64,
}

/// A bus in memory; [`MemBus::node`] adds a node.
#[derive(Debug, Clone)]
pub struct MemBus {
    medium: Arc<Mutex<Medium>>,
    capacity: usize,
}

impl MemBus {
    /// A medium whose nodes queue at most `capacity` frames each.
    pub fn new(capacity: usize) -> MemBus {
        MemBus {
            medium: Arc::new(Mutex::new(Medium::default())),
            capacity,
        }
    }

    pub fn node(&self) -> MemNode {
        let mut m = self.medium.lock().unwrap_or_else(|e| e.into_inner());
        m.queues.push(VecDeque::with_capacity(self.capacity));
        MemNode {
            medium: self.medium.clone(),
            index: m.queues.len() - 1,
            capacity: self.capacity,
        }
    }

    /// Frames dropped at full queues.
    pub fn dropped(&self) -> u64 {
        self.medium.lock().map(|m| m.dropped).unwrap_or(0)
    }
}

/// One node of a [`MemBus`].
#[derive(Debug)]
pub struct MemNode {
    medium: Arc<Mutex<Medium>>,
    index: usize,
    capacity: usize,
}

impl Bus for MemNode {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let mut m = self.medium.lock().unwrap_or_else(|e| e.into_inner());
        let mut dropped = 0;
        for (i, q) in m.queues.iter_mut().enumerate() {
            if i != self.index {
                if q.len() >= self.capacity {
                    dropped += 1;
                } else {
                    q.push_back(*frame);
                }
            }
        }
        m.dropped += dropped;
        Ok(())
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Frame>, BusError> {
        let deadline = timeout.map(|t| Instant::now() + t);
        let mut backoff = crate::bus::Backoff::new();
        loop {
            {
                let mut m = self.medium.lock().unwrap_or_else(|e| e.into_inner());
                if let Some(f) = m.queues[self.index].pop_front() {
                    return Ok(Some(f));
                }
            }
            match deadline {
                Some(d) if Instant::now() < d => backoff.wait(),
                _ => return Ok(None),
            }
        }
    }

    fn name(&self) -> &str {
        "mem"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broadcast_not_to_self_and_bounded() {
        let bus = MemBus::new(2);
        let mut a = bus.node();
        let mut b = bus.node();
        let mut c = bus.node();
        let f = Frame::new(0x100, false, false, &[1, 2]).unwrap();
        for _ in 0..3 {
            a.send(&f).unwrap();
        }
        assert_eq!(a.recv(None).unwrap(), None);
        assert_eq!(b.recv(None).unwrap(), Some(f));
        assert_eq!(c.recv(None).unwrap(), Some(f));
        assert_eq!(bus.dropped(), 2);
        assert!(b.recv(Some(Duration::from_millis(1))).unwrap().is_some());
        assert_eq!(b.recv(Some(Duration::from_millis(1))).unwrap(), None);
    }
}
