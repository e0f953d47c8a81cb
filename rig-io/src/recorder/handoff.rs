//! The lock-free hand-off from the control loop to the recorder's writer thread: a
//! single-producer single-consumer ring of `Copy` records, allocated once.
//!
//! Why not a channel: the loop must never block, lock or allocate. `push` is two
//! atomic loads, a copy and a release store; when the writer falls behind and the ring
//! is full, the record is dropped and counted (`overflows`), and the loop goes on — the
//! recorder reports it as a status instead.

use std::cell::UnsafeCell;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;

struct Ring<T> {
    slots: Box<[UnsafeCell<MaybeUninit<T>>]>,
    mask: usize,
    /// Next slot to write (producer only writes it).
    head: AtomicUsize,
    /// Next slot to read (consumer only writes it).
    tail: AtomicUsize,
    overflows: AtomicU64,
}

// SAFETY: a slot is written only by the producer while it is outside [tail, head) and
// read only by the consumer while it is inside; the release/acquire pairs on head and
// tail order those accesses. T: Copy + Send, so no drop glue runs on the slots.
unsafe impl<T: Copy + Send> Sync for Ring<T> {}
unsafe impl<T: Copy + Send> Send for Ring<T> {}

/// The loop's end.
pub struct Producer<T> {
    ring: Arc<Ring<T>>,
}

/// The writer's end.
pub struct Consumer<T> {
    ring: Arc<Ring<T>>,
}

/// A ring of at least `capacity` records (rounded up to a power of two).
pub fn handoff<T: Copy + Send>(capacity: usize) -> (Producer<T>, Consumer<T>) {
    let n = capacity.max(2).next_power_of_two();
    let slots = (0..n)
        .map(|_| UnsafeCell::new(MaybeUninit::uninit()))
        .collect::<Vec<_>>()
        .into_boxed_slice();
    let ring = Arc::new(Ring {
        slots,
        mask: n - 1,
        head: AtomicUsize::new(0),
        tail: AtomicUsize::new(0),
        overflows: AtomicU64::new(0),
    });
    (Producer { ring: ring.clone() }, Consumer { ring })
}

impl<T: Copy + Send> Producer<T> {
    /// Hand over one record; `false` (and counted) when the ring is full.
    pub fn push(&mut self, v: &T) -> bool {
        let r = &*self.ring;
        let head = r.head.load(Ordering::Relaxed);
        let tail = r.tail.load(Ordering::Acquire);
        if head.wrapping_sub(tail) > r.mask {
            r.overflows.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        // SAFETY: the slot is outside [tail, head): the consumer does not read it.
        unsafe { (*r.slots[head & r.mask].get()).write(*v) };
        r.head.store(head.wrapping_add(1), Ordering::Release);
        true
    }

    /// Records dropped because the ring was full.
    pub fn overflows(&self) -> u64 {
        self.ring.overflows.load(Ordering::Relaxed)
    }
}

impl<T: Copy + Send> Consumer<T> {
    /// Take the oldest record, if any.
    pub fn pop(&mut self) -> Option<T> {
        let r = &*self.ring;
        let tail = r.tail.load(Ordering::Relaxed);
        let head = r.head.load(Ordering::Acquire);
        if tail == head {
            return None;
        }
        // SAFETY: the slot is inside [tail, head): written by the producer before its
        // release store of head, which our acquire load has seen.
        let v = unsafe { (*r.slots[tail & r.mask].get()).assume_init() };
        r.tail.store(tail.wrapping_add(1), Ordering::Release);
        Some(v)
    }

    pub fn overflows(&self) -> u64 {
        self.ring.overflows.load(Ordering::Relaxed)
    }

    /// Records waiting.
    pub fn len(&self) -> usize {
        let r = &*self.ring;
        r.head
            .load(Ordering::Acquire)
            .wrapping_sub(r.tail.load(Ordering::Relaxed))
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_and_overflow() {
        let (mut p, mut c) = handoff::<u64>(4);
        for k in 0..4 {
            assert!(p.push(&k));
        }
        assert!(!p.push(&99));
        assert_eq!(p.overflows(), 1);
        assert_eq!(c.len(), 4);
        for k in 0..4 {
            assert_eq!(c.pop(), Some(k));
        }
        assert_eq!(c.pop(), None);
    }

    #[test]
    fn two_threads_see_every_record_in_order() {
        let (mut p, mut c) = handoff::<[u64; 8]>(1024);
        const N: u64 = 200_000;
        let t = std::thread::spawn(move || {
            let mut k = 0;
            while k < N {
                if p.push(&[k; 8]) {
                    k += 1;
                } else {
                    std::thread::yield_now();
                }
            }
        });
        let mut next = 0;
        while next < N {
            match c.pop() {
                Some(v) => {
                    assert_eq!(v, [next; 8]);
                    next += 1;
                }
                None => std::thread::yield_now(),
            }
        }
        t.join().unwrap();
    }
}
