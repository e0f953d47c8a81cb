//! Sensor-sample watchdog: counts samples that did not arrive in time and raises an
//! alarm after more than N in a row.
//!
//! Why by sequence number and not by clock: the controller has no clock of its own
//! (it runs once per call of `step`); the sensor frames carry a cycle counter. A repeated
//! (or older, out-of-order) counter means no fresh sample for this period: the loop ran
//! on stale data once more. A jump by k > 1 means k − 1 samples were lost or arrived
//! too late to be used. Why consecutive: an isolated late frame costs one period of
//! delay, which the loop's phase margin absorbs; a run of them is an open loop.

/// What one observation found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WatchdogStatus {
    /// Samples newly missed at this observation: 1 for a stale sample; for a jump by k,
    /// the k − 1 skipped samples less the stale periods already counted for them.
    pub missed: u32,
    /// More than `max_consecutive_missed` samples missed in a row.
    pub alarm: bool,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Watchdog {
    max_consecutive_missed: u32,
    last_cycle: Option<u32>,
    consecutive: u32,
    total_missed: u64,
}

impl Watchdog {
    pub fn new(max_consecutive_missed: u32) -> Watchdog {
        Watchdog {
            max_consecutive_missed,
            last_cycle: None,
            consecutive: 0,
            total_missed: 0,
        }
    }

    /// Observe the cycle counter of this period's sample.
    pub fn observe(&mut self, cycle: u32) -> WatchdogStatus {
        let Some(last) = self.last_cycle else {
            self.last_cycle = Some(cycle);
            return WatchdogStatus::default();
        };
        let ahead = cycle.wrapping_sub(last);
        let (missed, run) = if ahead == 0 || ahead > u32::MAX / 2 {
            // Same or older sample than the last used: stale for this period.
            self.consecutive = self.consecutive.saturating_add(1);
            (1, self.consecutive)
        } else {
            // Fresh: ahead − 1 samples in between never reached the loop. The periods
            // already counted as stale were waiting for those very samples, so only
            // the excess is new (a late loop that skipped periods).
            self.last_cycle = Some(cycle);
            let lost = ahead - 1;
            let new = lost.saturating_sub(self.consecutive);
            let run = self.consecutive.max(lost);
            self.consecutive = 0;
            (new, run)
        };
        self.total_missed += u64::from(missed);
        WatchdogStatus {
            missed,
            alarm: run > self.max_consecutive_missed,
        }
    }

    /// Missed samples in the current run.
    pub fn consecutive_missed(&self) -> u32 {
        self.consecutive
    }

    /// Missed samples since construction or [`Watchdog::reset`].
    pub fn total_missed(&self) -> u64 {
        self.total_missed
    }

    /// Forget the history (the next sample is the first).
    pub fn reset(&mut self) {
        *self = Watchdog::new(self.max_consecutive_missed);
    }
}
