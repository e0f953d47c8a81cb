//! The loop runner: wait for the cycle, take its sample, step, hand the output on.
//!
//! Per cycle [`run`] does, in this order: ask the stop condition, [`Clock::wait`]
//! (which also fills in the sample), [`Step::step`], [`Sink::put`], then records the
//! cycle in [`LoopStats`]: wake lateness (clocks with deadlines), compute time of the
//! step, busy time from wake-up to the end of the sink, overruns. The runner itself
//! allocates nothing, takes no lock and does no I/O: the statistics are fixed-size
//! histograms on its stack, the sample buffer is reused, and everything beyond that is
//! whatever the clock, the step and the sink do (the [`Controller`] allocates nothing
//! either; test `runtime::loop_allocates_nothing`).
//!
//! Operator commands reach a running [`Controller`] through the caller's own [`Step`]
//! (for example one that drains a lock-free queue before calling `Controller::step`).

use super::clock::{monotonic_ns, Clock, Tick};
use super::histogram::Histogram;
use crate::controller::{Command, Controller, SensorSample};
use core::fmt;

/// One cycle's computation: a sample in, an output out (owned by the step, lent to
/// the sink). [`Controller`] is one; [`StepFn`] makes one from a closure.
pub trait Step {
    type Output: ?Sized;
    fn step(&mut self, tick: &Tick, sample: &SensorSample) -> &Self::Output;
}

impl Step for Controller {
    type Output = Command;
    #[inline]
    fn step(&mut self, _tick: &Tick, sample: &SensorSample) -> &Command {
        Controller::step(self, sample)
    }
}

/// A [`Step`] from a closure that writes into an output it is lent each cycle.
#[derive(Debug, Clone)]
pub struct StepFn<F, O> {
    pub f: F,
    pub out: O,
}

/// `step_fn(initial_output, |tick, sample, out| …)`.
pub fn step_fn<O, F: FnMut(&Tick, &SensorSample, &mut O)>(out: O, f: F) -> StepFn<F, O> {
    StepFn { f, out }
}

impl<O, F: FnMut(&Tick, &SensorSample, &mut O)> Step for StepFn<F, O> {
    type Output = O;
    #[inline]
    fn step(&mut self, tick: &Tick, sample: &SensorSample) -> &O {
        (self.f)(tick, sample, &mut self.out);
        &self.out
    }
}

/// Where each cycle's output goes (amplifier frames, a recorder ring, a plant).
pub trait Sink<O: ?Sized> {
    fn put(&mut self, tick: &Tick, out: &O);
}

impl<O: ?Sized, F: FnMut(&Tick, &O)> Sink<O> for F {
    #[inline]
    fn put(&mut self, tick: &Tick, out: &O) {
        self(tick, out)
    }
}

/// A sink that drops every output.
#[derive(Debug, Clone, Copy, Default)]
pub struct Discard;

impl<O: ?Sized> Sink<O> for Discard {
    #[inline]
    fn put(&mut self, _tick: &Tick, _out: &O) {}
}

/// Why [`run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndReason {
    /// Not ended (statistics seen by the stop condition during the run).
    Running,
    /// The stop condition said so.
    Stopped,
    /// The clock's sample source ended.
    SourceEnded,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Cycles run.
    pub cycles: u64,
    /// Timer deadlines skipped because a wake-up came one or more whole periods late.
    pub overruns: u64,
    /// Cycles that were followed by skipped deadlines.
    pub late_cycles: u64,
    /// The most deadlines skipped at once.
    pub max_overruns: u64,
    /// Wake-up minus deadline, ns (only clocks with deadlines).
    pub wake_lateness: Histogram,
    /// Duration of `Step::step`, ns (includes one clock read, ~20–50 ns).
    pub compute: Histogram,
    /// From wake-up to the end of `Sink::put` (sample read + step + sink), ns.
    pub busy: Histogram,
    /// The clock's nominal period, ns.
    pub period_ns: Option<u64>,
    /// The last cycle's tick.
    pub last_tick: Option<Tick>,
    pub end: EndReason,
}

impl LoopStats {
    pub fn new(period_ns: Option<u64>) -> LoopStats {
        LoopStats {
            cycles: 0,
            overruns: 0,
            late_cycles: 0,
            max_overruns: 0,
            wake_lateness: Histogram::new(),
            compute: Histogram::new(),
            busy: Histogram::new(),
            period_ns,
            last_tick: None,
            end: EndReason::Running,
        }
    }

    /// Timer periods accounted for, run or skipped: `cycles + overruns`, which is the
    /// index of the next deadline of a timer that started at deadline 0.
    pub fn periods(&self) -> u64 {
        self.cycles + self.overruns
    }

    #[inline]
    fn record(&mut self, tick: &Tick, compute_ns: u64, busy_ns: u64) {
        self.cycles += 1;
        if tick.overruns > 0 {
            self.overruns += tick.overruns;
            self.late_cycles += 1;
            self.max_overruns = self.max_overruns.max(tick.overruns);
        }
        if let Some(l) = tick.lateness_ns() {
            self.wake_lateness.record(l);
        }
        self.compute.record(compute_ns);
        self.busy.record(busy_ns);
        self.last_tick = Some(*tick);
    }
}

impl fmt::Display for LoopStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "cycles {}, overruns {} (in {} late cycles, at most {} at once), end {:?}",
            self.cycles, self.overruns, self.late_cycles, self.max_overruns, self.end
        )?;
        if !self.wake_lateness.is_empty() {
            writeln!(
                f,
                "wake lateness: {}",
                self.wake_lateness.percentiles().line_us()
            )?;
        }
        writeln!(f, "compute:       {}", self.compute.percentiles().line_us())?;
        write!(f, "busy:          {}", self.busy.percentiles().line_us())
    }
}

/// Run cycles until `stop` returns true (asked before each wait, with the statistics
/// so far) or the clock's source ends.
///
/// `stop` runs in the loop: it must not allocate or block (compare counters, load an
/// `AtomicBool`).
pub fn run<C, S, K, F>(clock: &mut C, step: &mut S, sink: &mut K, mut stop: F) -> LoopStats
where
    C: Clock + ?Sized,
    S: Step + ?Sized,
    K: Sink<S::Output> + ?Sized,
    F: FnMut(&LoopStats) -> bool,
{
    let mut stats = LoopStats::new(clock.period_ns());
    let mut sample = SensorSample::new(0, 0.0);
    loop {
        if stop(&stats) {
            stats.end = EndReason::Stopped;
            break;
        }
        let Some(tick) = clock.wait(&mut sample) else {
            stats.end = EndReason::SourceEnded;
            break;
        };
        let t0 = monotonic_ns();
        let out = step.step(&tick, &sample);
        let t1 = monotonic_ns();
        sink.put(&tick, out);
        let t2 = monotonic_ns();
        stats.record(&tick, t1 - t0, t2.saturating_sub(tick.woke_ns));
    }
    stats
}
