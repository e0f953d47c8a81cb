//! Seeded, bounded fault injection around any bus: random loss, loss bursts, delay
//! with jitter, duplication and bit corruption of received frames.
//!
//! Why on the receive side: a fault between two nodes is what the receiver sees; the
//! sender's own bookkeeping stays true. Everything draws from one xoshiro-style
//! generator seeded by the caller, so a fault run is reproducible to the frame (given
//! the same frame sequence). Delayed frames wait in a bounded queue (at most
//! `MAX_DELAYED`; beyond it they are lost, as a full FIFO would lose them).

use crate::bus::{Bus, BusError};
use crate::frame::Frame;
use std::time::{Duration, Instant};

/// Most frames held back for delay.
pub const MAX_DELAYED: usize = 64;

/// What to inject, per received frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultConfig {
    pub seed: u64,
    /// Probability that a frame is lost.
    pub loss: f64,
    /// Probability per frame that a loss burst starts, and its length in frames.
    pub burst_probability: f64,
    pub burst_frames: u32,
    /// Loss burst at a fixed frame index (after this many frames), for tests.
    pub burst_at_frame: Option<u64>,
    /// Probability that a frame is delivered twice.
    pub duplicate: f64,
    /// Probability that one bit of a frame is flipped.
    pub corrupt: f64,
    /// Mean added delay and its uniform jitter (±), s.
    pub delay_s: f64,
    pub jitter_s: f64,
}

impl FaultConfig {
    /// Range checks; `Err` names the field.
    pub fn validate(&self) -> Result<(), String> {
        for (n, p) in [
            ("loss", self.loss),
            ("burst_probability", self.burst_probability),
            ("duplicate", self.duplicate),
            ("corrupt", self.corrupt),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!("faults.{n} = {p}: a probability must be in [0, 1]"));
            }
        }
        if !(self.delay_s >= 0.0 && self.jitter_s >= 0.0 && self.jitter_s <= self.delay_s) {
            return Err("faults.delay_s and jitter_s must be ≥ 0 with jitter_s ≤ delay_s".into());
        }
        if self.delay_s > 1.0 {
            return Err("faults.delay_s above 1 s is not a bus fault".into());
        }
        Ok(())
    }
}

/// Counts of what was injected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultStats {
    pub seen: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub corrupted: u64,
    pub delayed: u64,
}

/// SplitMix64 → xoshiro256** (small, seeded, no dependency).
#[derive(Debug, Clone)]
pub struct Rng([u64; 4]);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Rng([next(), next(), next(), next()])
    }
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.0;
        let r = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        r
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// A bus with faults on its receive path.
pub struct FaultyBus<B> {
    inner: B,
    cfg: FaultConfig,
    rng: Rng,
    burst_left: u32,
    held: heapless::Deque<(Instant, Frame), MAX_DELAYED>,
    dup: Option<Frame>,
    pub stats: FaultStats,
}

impl<B: Bus> FaultyBus<B> {
    pub fn new(inner: B, cfg: FaultConfig) -> Result<FaultyBus<B>, String> {
        cfg.validate()?;
        Ok(FaultyBus {
            inner,
            rng: Rng::new(cfg.seed),
            cfg,
            burst_left: 0,
            held: heapless::Deque::new(),
            dup: None,
            stats: FaultStats::default(),
        })
    }

    pub fn inner(&self) -> &B {
        &self.inner
    }

    /// Apply the faults to one arrived frame: `None` lost (or held back).
    fn mangle(&mut self, mut f: Frame) -> Option<Frame> {
        let idx = self.stats.seen;
        self.stats.seen += 1;
        if self.cfg.burst_at_frame == Some(idx) {
            self.burst_left = self.cfg.burst_frames;
        }
        if self.burst_left == 0
            && self.cfg.burst_probability > 0.0
            && self.rng.uniform() < self.cfg.burst_probability
        {
            self.burst_left = self.cfg.burst_frames;
        }
        if self.burst_left > 0 {
            self.burst_left -= 1;
            self.stats.lost += 1;
            return None;
        }
        if self.cfg.loss > 0.0 && self.rng.uniform() < self.cfg.loss {
            self.stats.lost += 1;
            return None;
        }
        if self.cfg.corrupt > 0.0 && self.rng.uniform() < self.cfg.corrupt && !f.is_empty() {
            let bit = (self.rng.next_u64() % (8 * f.len() as u64)) as usize;
            f.data_mut()[bit / 8] ^= 1 << (bit % 8);
            self.stats.corrupted += 1;
        }
        if self.cfg.duplicate > 0.0 && self.rng.uniform() < self.cfg.duplicate {
            self.dup = Some(f);
            self.stats.duplicated += 1;
        }
        if self.cfg.delay_s > 0.0 {
            let d = self.cfg.delay_s + self.cfg.jitter_s * (2.0 * self.rng.uniform() - 1.0);
            let due = Instant::now() + Duration::from_secs_f64(d.max(0.0));
            self.stats.delayed += 1;
            if self.held.push_back((due, f)).is_err() {
                self.stats.lost += 1;
            }
            return None;
        }
        Some(f)
    }
}

impl<B: Bus> Bus for FaultyBus<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Frame>, BusError> {
        let deadline = timeout.map(|t| Instant::now() + t);
        loop {
            if let Some(f) = self.dup.take() {
                return Ok(Some(f));
            }
            if let Some(&(due, f)) = self.held.front() {
                if Instant::now() >= due {
                    self.held.pop_front();
                    return Ok(Some(f));
                }
            }
            let now = Instant::now();
            let wait = match (deadline, self.held.front()) {
                (Some(d), Some(&(due, _))) => Some(d.min(due).saturating_duration_since(now)),
                (Some(d), None) => Some(d.saturating_duration_since(now)),
                (None, _) => None,
            };
            match self.inner.recv(wait)? {
                Some(f) => {
                    if let Some(g) = self.mangle(f) {
                        return Ok(Some(g));
                    }
                }
                None => {
                    let held_due = self
                        .held
                        .front()
                        .is_some_and(|&(due, _)| Instant::now() >= due);
                    if !held_due && deadline.is_none_or(|d| Instant::now() >= d) {
                        return Ok(None);
                    }
                }
            }
        }
    }

    fn name(&self) -> &str {
        self.inner.name()
    }

    fn health(&self) -> Option<crate::bus_health::ChannelsHealth> {
        self.inner.health()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::mem::MemBus;

    #[test]
    fn loss_rate_is_seeded_and_near_the_setting() {
        let run = |seed| {
            let bus = MemBus::new(20_000);
            let mut tx = bus.node();
            let rx = bus.node();
            let mut rx = FaultyBus::new(
                rx,
                FaultConfig {
                    seed,
                    loss: 0.01,
                    ..FaultConfig::default()
                },
            )
            .unwrap();
            let f = Frame::new(1, false, false, &[0]).unwrap();
            for _ in 0..10_000 {
                tx.send(&f).unwrap();
            }
            let mut got = 0;
            while rx.recv(None).unwrap().is_some() {
                got += 1;
            }
            (got, rx.stats)
        };
        let (a, sa) = run(1);
        let (b, _) = run(1);
        let (c, _) = run(2);
        assert_eq!(a, b);
        assert_ne!(a, c);
        // binomial(10 000, 0.01): mean 100, sd ≈ 10
        assert!((60..140).contains(&sa.lost), "{}", sa.lost);
        assert_eq!(a + sa.lost, 10_000);
    }

    #[test]
    fn delay_and_jitter_hold_frames_back_within_bounds() {
        let bus = MemBus::new(100);
        let mut tx = bus.node();
        let mut rx = FaultyBus::new(
            bus.node(),
            FaultConfig {
                seed: 4,
                delay_s: 0.004,
                jitter_s: 0.002,
                ..FaultConfig::default()
            },
        )
        .unwrap();
        let mut delays = Vec::new();
        for k in 0..20u8 {
            let f = Frame::new(1, false, false, &[k]).unwrap();
            let sent = Instant::now();
            tx.send(&f).unwrap();
            let got = rx.recv(Some(Duration::from_millis(100))).unwrap().unwrap();
            assert_eq!(got, f);
            delays.push(sent.elapsed().as_secs_f64());
        }
        // 4 ms ± 2 ms, plus scheduling slack on a busy machine.
        for d in &delays {
            assert!((0.002..0.030).contains(d), "{d}");
        }
        let min = delays.iter().copied().fold(f64::INFINITY, f64::min);
        let max = delays.iter().copied().fold(0.0, f64::max);
        assert!(max - min > 0.0005, "jitter: {min}..{max}");
        assert_eq!(rx.stats.delayed, 20);
    }

    #[test]
    fn bursts_and_validation() {
        let bus = MemBus::new(100);
        let mut tx = bus.node();
        let mut rx = FaultyBus::new(
            bus.node(),
            FaultConfig {
                burst_at_frame: Some(10),
                burst_frames: 20,
                ..FaultConfig::default()
            },
        )
        .unwrap();
        let f = Frame::new(1, false, false, &[0]).unwrap();
        for _ in 0..50 {
            tx.send(&f).unwrap();
        }
        let mut got = 0;
        while rx.recv(None).unwrap().is_some() {
            got += 1;
        }
        assert_eq!(got, 30);
        assert!(FaultConfig {
            loss: 1.5,
            ..FaultConfig::default()
        }
        .validate()
        .is_err());
    }
}
