//! What starts a cycle: the loop's own periodic timer, or the arrival of a sensor sample.
//!
//! Both are a [`Clock`]: `wait` blocks until the next cycle is due, fills in that
//! cycle's sensor sample and says when and how late the cycle started ([`Tick`]). The
//! loop runner ([`super::looper::run`]) does not know which one it drives, so the same
//! controller runs at 10 kHz against a rig and as fast as a simulated plant can go.
//!
//! - [`TimerClock`]: a [`PeriodicTimer`] (absolute deadlines on `CLOCK_MONOTONIC`,
//!   `clock_nanosleep` with `TIMER_ABSTIME`) plus a [`SampleReader`] that fetches the
//!   newest sample once the cycle is released (a shared-memory slot, a CAN mailbox, a
//!   synthetic generator).
//! - [`Lockstep`]: the cycle starts when a [`SampleSource`] delivers a sample, like a
//!   CANopen SYNC: a co-simulated plant that produces the next sample only after it has
//!   had the last command runs in lockstep with the controller, at its own speed.
//!
//! # Overrun policy of the timer: skip ahead, never catch up
//!
//! Deadline k is `start + k · period`, computed from k (integer nanoseconds), never by
//! adding to the previous wake-up, so no error accumulates and the grid never drifts,
//! whatever the wake-ups do. A wake-up at `woke` for deadline `d_k` is late by
//! `woke − d_k`; if that is one or more whole periods, the `o = ⌊(woke − d_k)/period⌋`
//! deadlines `d_{k+1} … d_{k+o}` have already passed: they are counted as **overruns**
//! and skipped, and the next wait is for `d_{k+o+1}`, the first deadline after `woke`.
//! The cycle that runs late is still the cycle of `d_k` (its lateness is recorded in
//! full, as `cyclictest` does), so `cycles + overruns` equals the index of the next
//! deadline. A step that runs longer than a period shows up the same way, at the
//! next wake-up.
//!
//! Why not catch up (run the missed cycles back to back): each of them would run on
//! the same, stale sample with the controller's filters and integrators assuming a
//! period had passed, and the burst would make the next on-time cycle late as well. A
//! skipped cycle is what a lost sensor frame looks like to the controller, and its
//! watchdog already counts and alarms on those.

use crate::controller::SensorSample;
use core::time::Duration;

/// `CLOCK_MONOTONIC` now, ns.
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleep until `CLOCK_MONOTONIC` reaches `deadline_ns` (returns at once if it has).
/// Interrupted sleeps (`EINTR`) are resumed with the same absolute deadline.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            debug_assert_eq!(rc, 0, "clock_nanosleep: {rc}");
            return;
        }
    }
}

/// A deadline of a [`PeriodicTimer`]: its index on the grid and its time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Deadline {
    /// k in `start + k · period`.
    pub index: u64,
    /// `CLOCK_MONOTONIC`, ns.
    pub at_ns: u64,
}

/// One wake-up of a [`PeriodicTimer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// The deadline this wake-up was for (the cycle it releases).
    pub deadline: Deadline,
    /// When the wait returned, `CLOCK_MONOTONIC` ns.
    pub woke_ns: u64,
    /// Whole periods of lateness: the deadlines after `deadline` that were skipped.
    pub overruns: u64,
}

impl Wake {
    pub fn lateness_ns(&self) -> u64 {
        self.woke_ns.saturating_sub(self.deadline.at_ns)
    }
}

/// Absolute-deadline periodic timer on `CLOCK_MONOTONIC`; see the module documentation
/// for the overrun policy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PeriodicTimer {
    start_ns: u64,
    period_ns: u64,
    next_index: u64,
}

impl PeriodicTimer {
    /// First deadline one period from now.
    pub fn new(period: Duration) -> PeriodicTimer {
        let period_ns = duration_ns(period);
        PeriodicTimer::starting_at(monotonic_ns() + period_ns, period)
    }

    /// At `rate_hz`, the period rounded to whole nanoseconds (10 kHz is exactly 100 µs).
    ///
    /// # Panics
    /// If the rate is not positive and finite or its period rounds to zero.
    pub fn at_rate_hz(rate_hz: f64) -> PeriodicTimer {
        PeriodicTimer::new(period_for_rate_hz(rate_hz))
    }

    /// Deadline 0 at `start_ns` (`CLOCK_MONOTONIC`).
    ///
    /// # Panics
    /// If `period` is zero.
    pub fn starting_at(start_ns: u64, period: Duration) -> PeriodicTimer {
        let period_ns = duration_ns(period);
        assert!(period_ns > 0, "a timer period must be at least 1 ns");
        PeriodicTimer {
            start_ns,
            period_ns,
            next_index: 0,
        }
    }

    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Deadline `index`: exactly `start + index · period`.
    pub fn deadline(&self, index: u64) -> Deadline {
        Deadline {
            index,
            at_ns: self
                .start_ns
                .saturating_add(index.saturating_mul(self.period_ns)),
        }
    }

    /// The deadline the next [`PeriodicTimer::wait`] sleeps for.
    pub fn next_deadline(&self) -> Deadline {
        self.deadline(self.next_index)
    }

    /// Sleep until the next deadline, then account for the wake-up.
    pub fn wait(&mut self) -> Wake {
        sleep_until_ns(self.next_deadline().at_ns);
        self.account(monotonic_ns())
    }

    /// The bookkeeping of [`PeriodicTimer::wait`] without the sleep: a wake-up at
    /// `woke_ns` releases the next deadline's cycle, counts the whole periods it is late
    /// as overruns and moves the next deadline to the first one after `woke_ns`.
    /// Public so that the arithmetic can be checked with made-up times.
    pub fn account(&mut self, woke_ns: u64) -> Wake {
        let deadline = self.next_deadline();
        let overruns = woke_ns.saturating_sub(deadline.at_ns) / self.period_ns;
        self.next_index = deadline.index + 1 + overruns;
        Wake {
            deadline,
            woke_ns,
            overruns,
        }
    }
}

/// The period of `rate_hz`, rounded to whole nanoseconds.
///
/// # Panics
/// If the rate is not positive and finite or its period rounds to zero.
pub fn period_for_rate_hz(rate_hz: f64) -> Duration {
    assert!(
        rate_hz.is_finite() && rate_hz > 0.0,
        "loop rate must be positive and finite, got {rate_hz}"
    );
    let ns = (1e9 / rate_hz).round();
    assert!(
        ns >= 1.0 && ns < u64::MAX as f64,
        "loop rate {rate_hz} Hz has no whole-ns period"
    );
    Duration::from_nanos(ns as u64)
}

fn duration_ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// What a cycle knows about its own start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Cycles this clock released before this one (0 for the first).
    pub cycle: u64,
    /// When the wait returned, `CLOCK_MONOTONIC` ns.
    pub woke_ns: u64,
    /// The timer deadline that released this cycle; `None` for lockstep.
    pub deadline: Option<Deadline>,
    /// Deadlines skipped after this one (always 0 for lockstep).
    pub overruns: u64,
}

impl Tick {
    /// How late the cycle started against its deadline; `None` without a deadline.
    pub fn lateness_ns(&self) -> Option<u64> {
        self.deadline.map(|d| self.woke_ns.saturating_sub(d.at_ns))
    }
}

/// What starts a cycle and delivers its sample.
pub trait Clock {
    /// Block until the next cycle is due and write its sample into `sample`.
    /// `None`: there will be no more cycles (the sample source has ended).
    fn wait(&mut self, sample: &mut SensorSample) -> Option<Tick>;

    /// The nominal period, ns, if the clock has one.
    fn period_ns(&self) -> Option<u64> {
        None
    }
}

/// Fetches the sample for a cycle the timer has released (the newest frame in a
/// mailbox, a synthetic generator, …). Must not allocate, lock or block for long.
pub trait SampleReader {
    fn read(&mut self, tick: &Tick, sample: &mut SensorSample);
}

impl<F: FnMut(&Tick, &mut SensorSample)> SampleReader for F {
    fn read(&mut self, tick: &Tick, sample: &mut SensorSample) {
        self(tick, sample)
    }
}

/// The loop's own timer: a [`PeriodicTimer`] and the [`SampleReader`] it reads from
/// after each wake-up.
#[derive(Debug, Clone)]
pub struct TimerClock<R> {
    pub timer: PeriodicTimer,
    pub reader: R,
    cycles: u64,
}

impl<R: SampleReader> TimerClock<R> {
    pub fn new(timer: PeriodicTimer, reader: R) -> TimerClock<R> {
        TimerClock {
            timer,
            reader,
            cycles: 0,
        }
    }
}

impl<R: SampleReader> Clock for TimerClock<R> {
    fn wait(&mut self, sample: &mut SensorSample) -> Option<Tick> {
        let wake = self.timer.wait();
        let tick = Tick {
            cycle: self.cycles,
            woke_ns: wake.woke_ns,
            deadline: Some(wake.deadline),
            overruns: wake.overruns,
        };
        self.cycles += 1;
        self.reader.read(&tick, sample);
        Some(tick)
    }

    fn period_ns(&self) -> Option<u64> {
        Some(self.timer.period_ns())
    }
}

/// Delivers sensor samples; the arrival of one starts a cycle ([`Lockstep`]).
/// Implemented by the caller: a bus receive, a channel from a co-simulated plant, or
/// any `FnMut() -> Option<SensorSample>` closure; [`FromIter`] wraps an iterator.
pub trait SampleSource {
    /// Block until the next sample arrives; `None` when there will be no more.
    fn wait_sample(&mut self) -> Option<SensorSample>;
}

impl<F: FnMut() -> Option<SensorSample>> SampleSource for F {
    fn wait_sample(&mut self) -> Option<SensorSample> {
        self()
    }
}

/// A [`SampleSource`] that yields an iterator's samples, then ends.
#[derive(Debug, Clone)]
pub struct FromIter<I>(pub I);

impl<I: Iterator<Item = SensorSample>> SampleSource for FromIter<I> {
    fn wait_sample(&mut self) -> Option<SensorSample> {
        self.0.next()
    }
}

/// Sample-triggered clock: one cycle per sample, as fast as the source delivers them.
#[derive(Debug, Clone)]
pub struct Lockstep<S> {
    pub source: S,
    cycles: u64,
}

impl<S: SampleSource> Lockstep<S> {
    pub fn new(source: S) -> Lockstep<S> {
        Lockstep { source, cycles: 0 }
    }
}

impl<I: Iterator<Item = SensorSample>> Lockstep<FromIter<I>> {
    /// One cycle per item of `samples`.
    pub fn from_samples(samples: impl IntoIterator<IntoIter = I>) -> Self {
        Lockstep::new(FromIter(samples.into_iter()))
    }
}

impl<S: SampleSource> Clock for Lockstep<S> {
    fn wait(&mut self, sample: &mut SensorSample) -> Option<Tick> {
        *sample = self.source.wait_sample()?;
        let tick = Tick {
            cycle: self.cycles,
            woke_ns: monotonic_ns(),
            deadline: None,
            overruns: 0,
        };
        self.cycles += 1;
        Some(tick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn account_skips_whole_periods_and_stays_on_the_grid() {
        let mut t = PeriodicTimer::starting_at(1_000, Duration::from_nanos(100));
        // On time, a bit late, exactly one period late, 3.5 periods late.
        let w = t.account(1_000);
        assert_eq!((w.deadline.index, w.overruns), (0, 0));
        let w = t.account(1_199);
        assert_eq!(
            (w.deadline.index, w.deadline.at_ns, w.overruns),
            (1, 1_100, 0)
        );
        let w = t.account(1_300);
        assert_eq!(
            (w.deadline.index, w.deadline.at_ns, w.overruns),
            (2, 1_200, 1)
        );
        assert_eq!(t.next_deadline().at_ns, 1_400);
        let w = t.account(1_750);
        assert_eq!((w.deadline.index, w.overruns), (4, 3));
        assert_eq!(
            t.next_deadline(),
            Deadline {
                index: 8,
                at_ns: 1_800
            }
        );
        // An early return (not expected with TIMER_ABSTIME) is not an overrun.
        let w = t.account(1_000);
        assert_eq!((w.deadline.index, w.overruns), (8, 0));
    }

    #[test]
    fn rate_to_period() {
        assert_eq!(period_for_rate_hz(10_000.0), Duration::from_micros(100));
        assert_eq!(period_for_rate_hz(3_000.0), Duration::from_nanos(333_333));
    }
}
