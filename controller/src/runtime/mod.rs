//! The fixed-rate loop around [`crate::Controller::step`] (Linux).
//!
//! | module | idea |
//! |---|---|
//! | [`clock`] | what starts a cycle: [`PeriodicTimer`] (absolute deadlines, `clock_nanosleep` `TIMER_ABSTIME`, overruns skipped without drift) in a [`TimerClock`], or the arrival of a sample ([`Lockstep`]) |
//! | [`rt`] | SCHED_FIFO, CPU affinity, `mlockall`, CPU wake-up latency target, timer slack: each with a result; an [`RtReport`] of what was granted and why not |
//! | [`histogram`] | fixed-size log-linear [`Histogram`] of ns durations: p50/p90/p99/p99.9/max, no allocation |
//! | [`looper`] | [`run`]: wait, sample, step, sink; returns [`LoopStats`] |
//!
//! ```no_run
//! use amb_controller::runtime::{self, rt, Discard, PeriodicTimer, TimerClock};
//! # fn f(mut controller: amb_controller::Controller) {
//! let report = rt::setup(&rt::RtRequest { cpu: Some(1), ..Default::default() });
//! eprint!("{report}");
//! let reader = |tick: &runtime::Tick, s: &mut amb_controller::SensorSample| {
//!     s.cycle = tick.cycle as u32; // … the newest frame from the bus
//! };
//! let mut clock = TimerClock::new(PeriodicTimer::at_rate_hz(10_000.0), reader);
//! let stats = runtime::run(&mut clock, &mut controller, &mut Discard, |s| s.cycles >= 100_000);
//! println!("{stats}");
//! # }
//! ```
//!
//! Why two clocks behind one trait: against a rig the loop owns time (the timer), while
//! against the co-simulated plant time is the plant's, and the loop should run as fast
//! as the plant produces samples. The runner, the controller and the sink are the same
//! in both cases.

pub mod clock;
pub mod histogram;
pub mod looper;
pub mod rt;

pub use clock::{
    monotonic_ns, period_for_rate_hz, sleep_until_ns, Clock, Deadline, FromIter, Lockstep,
    PeriodicTimer, SampleReader, SampleSource, Tick, TimerClock, Wake,
};
pub use histogram::{Histogram, Percentiles};
pub use looper::{run, step_fn, Discard, EndReason, LoopStats, Sink, Step, StepFn};
pub use rt::{Outcome, RtError, RtReport, RtRequest, RtStep};
