//! The fixed-rate loop runtime: histogram percentiles on known data, the timer's
//! deadline grid and overrun accounting (checked by arithmetic, never against the wall
//! clock), the lockstep clock's cycle count, the real-time set-up's refusals, and a
//! loop that allocates nothing (a counting global allocator watches this binary's
//! measuring thread).

mod common;

use amb_controller::runtime::{
    self, rt, step_fn, Discard, EndReason, Histogram, Lockstep, PeriodicTimer, Tick, TimerClock,
};
use amb_controller::{Command, Controller, OperatorCommand, SensorSample, State};
use std::time::Duration;

// ---------------------------------------------------------------- counting allocator

mod watch_alloc;
use watch_alloc::allocations_in;

#[global_allocator]
static GLOBAL: watch_alloc::Counting = watch_alloc::Counting;

// ---------------------------------------------------------------- histogram

#[test]
fn histogram_percentiles_of_1_to_100_are_exact() {
    let mut h = Histogram::new();
    assert!(h.is_empty());
    assert_eq!(h.percentile(50.0), None);
    assert_eq!(h.percentiles().p99, 0);
    // Shuffled order: the result does not depend on it.
    for i in 0..100u64 {
        h.record((i * 37) % 100 + 1);
    }
    let p = h.percentiles();
    assert_eq!(p.count, 100);
    assert_eq!((p.min, p.max), (1, 100));
    assert_eq!(p.mean, 50); // 50.5 rounded down
    assert_eq!(p.p50, 50);
    assert_eq!(p.p90, 90);
    assert_eq!(p.p99, 99);
    assert_eq!(p.p999, 100); // rank ⌈99.9⌉ = 100
    assert_eq!(h.percentile(0.0), Some(1));
    assert_eq!(h.percentile(100.0), Some(100));
    assert_eq!(h.percentile(1.0), Some(1));
    assert_eq!(h.percentile(1.5), Some(2));
}

#[test]
fn histogram_tail_ranks() {
    // 999 × 10 ns and one 100 ns: p99.9 is rank 999 → 10; max 100.
    let mut h = Histogram::new();
    for _ in 0..999 {
        h.record(10);
    }
    h.record(100);
    assert_eq!(h.percentile(99.9), Some(10));
    assert_eq!(h.percentile(99.95), Some(100));
    assert_eq!(h.max(), Some(100));
    // One more slow value moves p99.9 into the tail: 998 fast of 1000.
    let mut h = Histogram::new();
    for _ in 0..998 {
        h.record(10);
    }
    h.record(100);
    h.record(100);
    assert_eq!(h.percentile(99.9), Some(100));
    assert_eq!(h.percentile(99.8), Some(10));
}

#[test]
fn histogram_large_values_within_bin_resolution() {
    // A wake-lateness-like distribution: 9000 × 21 µs, 900 × 40 µs, 90 × 91 µs,
    // 10 × 2.5 ms.
    let mut h = Histogram::new();
    for (n, v) in [
        (9000, 21_000u64),
        (900, 40_000),
        (90, 91_000),
        (10, 2_500_000),
    ] {
        for _ in 0..n {
            h.record(v);
        }
    }
    let p = h.percentiles();
    let close = |got: u64, want: u64| {
        let rel = (got as f64 - want as f64).abs() / want as f64;
        assert!(rel <= 1.0 / 128.0, "{got} vs {want}: {rel}");
    };
    close(p.p50, 21_000);
    close(p.p90, 21_000); // rank 9000 is the last 21 µs value
    close(p.p99, 40_000); // rank 9900 is the last 40 µs value
    close(p.p999, 91_000);
    assert_eq!(p.max, 2_500_000);
    assert_eq!(p.min, 21_000);
    assert_eq!(
        p.mean,
        (9000 * 21_000 + 900 * 40_000 + 90 * 91_000 + 10 * 2_500_000) / 10_000
    );
    for (q, v) in [
        (50.0, 21_000),
        (99.0, 40_000),
        (99.9, 91_000),
        (99.99, 2_500_000),
    ] {
        let (lo, hi) = h.percentile_bounds(q).unwrap();
        assert!(lo <= v && v < hi, "p{q}: {v} not in [{lo}, {hi})");
        assert!((hi - lo) * 64 <= lo, "bin [{lo}, {hi}) wider than 1/64");
    }
    // Bins list what was recorded, in order, and add up.
    let bins: Vec<_> = h.bins().collect();
    assert_eq!(bins.len(), 4);
    assert!(bins.windows(2).all(|w| w[0].0 < w[1].0));
    assert_eq!(bins.iter().map(|b| b.2).sum::<u64>(), 10_000);
    // Merge doubles the counts and keeps the percentiles.
    let mut m = h.clone();
    m.merge(&h);
    assert_eq!(m.count(), 20_000);
    assert_eq!(m.percentiles().p99, p.p99);
    // Huge values saturate into the last bin but keep an exact max.
    h.record(u64::MAX);
    assert_eq!(h.saturated(), 1);
    assert_eq!(h.max(), Some(u64::MAX));
    h.clear();
    assert!(h.is_empty());
}

// ---------------------------------------------------------------- timer clock

fn idle_sample(tick: &Tick, s: &mut SensorSample) {
    *s = SensorSample::new(tick.cycle as u32, tick.cycle as f64 * 1e-3);
}

#[test]
fn timer_deadlines_sit_on_the_grid_without_drift() {
    // 1 kHz for 300 periods (0.3 s of grid time).
    let period = Duration::from_millis(1);
    let p_ns = 1_000_000u64;
    let timer = PeriodicTimer::new(period);
    let start = timer.start_ns();
    assert_eq!(timer.next_deadline().at_ns, start);
    let mut clock = TimerClock::new(timer, idle_sample);
    let mut ticks: Vec<Tick> = Vec::with_capacity(400);
    let mut step = step_fn(0u64, |tick: &Tick, s: &SensorSample, out: &mut u64| {
        assert_eq!(u64::from(s.cycle), tick.cycle, "the reader saw this tick");
        *out = tick.cycle;
    });
    let mut sink = |tick: &Tick, _out: &u64| ticks.push(*tick);
    let stats = runtime::run(&mut clock, &mut step, &mut sink, |s| s.periods() >= 300);

    assert_eq!(stats.end, EndReason::Stopped);
    assert_eq!(stats.period_ns, Some(p_ns));
    // Every period is either run or counted as skipped: the run stops at the first
    // cycle boundary at or past 300 periods (past it if the last cycle skipped some).
    let periods = stats.cycles + stats.overruns;
    assert_eq!(periods, clock.timer.next_deadline().index);
    assert!(periods >= 300);
    let last = stats.last_tick.unwrap().deadline.unwrap();
    assert!(last.index < 300, "ran past the stop: {last:?}");
    assert!(stats.cycles >= 1);
    assert_eq!(ticks.len() as u64, stats.cycles);
    assert_eq!(stats.wake_lateness.count(), stats.cycles);
    let mut index = 0u64;
    for (k, t) in ticks.iter().enumerate() {
        let d = t.deadline.expect("a timer tick has a deadline");
        assert_eq!(t.cycle, k as u64);
        // The k-th cycle's deadline is exactly start + index · period, where index
        // counts the cycles run and the deadlines skipped before it.
        assert_eq!(d.index, index);
        assert_eq!(d.at_ns, start + index * p_ns);
        assert_eq!(d.at_ns, clock.timer.deadline(index).at_ns);
        // TIMER_ABSTIME never returns before the deadline; the overruns are the whole
        // periods of lateness, and the next deadline lies after the wake-up.
        assert!(t.woke_ns >= d.at_ns);
        let late = t.woke_ns - d.at_ns;
        assert_eq!(t.overruns, late / p_ns);
        assert!(d.at_ns + (t.overruns + 1) * p_ns > t.woke_ns);
        index += 1 + t.overruns;
    }
    assert_eq!(index, periods);
    assert_eq!(clock.timer.next_deadline().at_ns, start + periods * p_ns);
    println!("{stats}");
}

#[test]
fn a_step_longer_than_a_period_is_counted_as_overruns() {
    // 2 ms period, every step sleeps 5 ms (2.5 periods): each wake-up after the first
    // comes at least 5 − 2 = 3 ms, i.e. at least one whole period, after its deadline.
    let p_ns = 2_000_000u64;
    let mut clock = TimerClock::new(PeriodicTimer::new(Duration::from_nanos(p_ns)), idle_sample);
    let mut ticks: Vec<Tick> = Vec::with_capacity(16);
    let mut step = step_fn((), |_: &Tick, _: &SensorSample, _: &mut ()| {
        std::thread::sleep(Duration::from_millis(5));
    });
    let mut sink = |t: &Tick, _: &()| ticks.push(*t);
    let stats = runtime::run(&mut clock, &mut step, &mut sink, |s| s.cycles >= 8);

    assert_eq!(stats.cycles, 8);
    assert_eq!(ticks.len(), 8);
    for t in &ticks[1..] {
        assert!(t.overruns >= 1, "cycle {} skipped nothing: {t:?}", t.cycle);
    }
    assert!(stats.late_cycles >= 7);
    assert_eq!(
        stats.overruns,
        ticks.iter().map(|t| t.overruns).sum::<u64>()
    );
    assert_eq!(
        stats.max_overruns,
        ticks.iter().map(|t| t.overruns).max().unwrap()
    );
    // Skipped deadlines are accounted for: the grid index advances by 1 + overruns.
    assert_eq!(clock.timer.next_deadline().index, stats.periods());
    for w in ticks.windows(2) {
        let (a, b) = (w[0].deadline.unwrap(), w[1].deadline.unwrap());
        assert_eq!(b.index, a.index + 1 + w[0].overruns);
        assert_eq!(b.at_ns - a.at_ns, (b.index - a.index) * p_ns);
    }
    // The recorded lateness includes the skipped periods.
    assert!(stats.wake_lateness.percentile(50.0).unwrap() >= p_ns);
}

// ---------------------------------------------------------------- lockstep

#[test]
fn lockstep_runs_one_cycle_per_sample() {
    let samples: Vec<SensorSample> = (0..1234u32)
        .map(|k| SensorSample::new(k, f64::from(k) * 1e-4))
        .collect();
    let mut clock = Lockstep::from_samples(samples.clone());
    let mut seen = Vec::with_capacity(samples.len());
    let mut step = step_fn(0u32, |_: &Tick, s: &SensorSample, out: &mut u32| {
        *out = s.cycle
    });
    let mut sink = |t: &Tick, out: &u32| seen.push((t.cycle, *out));
    let stats = runtime::run(&mut clock, &mut step, &mut sink, |_| false);
    assert_eq!(stats.end, EndReason::SourceEnded);
    assert_eq!(stats.cycles, 1234);
    assert_eq!(stats.overruns, 0);
    assert!(stats.wake_lateness.is_empty(), "no deadlines, no lateness");
    assert_eq!(stats.compute.count(), 1234);
    assert_eq!(stats.period_ns, None);
    assert_eq!(seen.len(), 1234);
    assert!(seen
        .iter()
        .enumerate()
        .all(|(k, &(c, s))| c == k as u64 && s == k as u32));

    // A closure as the source; the stop condition can end the run first.
    let mut n = 0u32;
    let mut clock = Lockstep::new(|| {
        n += 1;
        Some(SensorSample::new(n, 0.0))
    });
    let stats = runtime::run(&mut clock, &mut step, &mut Discard, |s| s.cycles == 10);
    assert_eq!((stats.cycles, stats.end), (10, EndReason::Stopped));
    assert_eq!(step.out, 10);
}

#[test]
fn lockstep_drives_the_controller_through_lift_off() {
    let mut c = Controller::new(&common::fixture()).unwrap();
    let rest = [[-4.5e-5f64; 2]; 2];
    let mut first = SensorSample::new(0, 0.0);
    first.radial_m = rest;
    c.step(&first);
    c.command(OperatorCommand::Arm).unwrap();
    c.command(OperatorCommand::Levitate).unwrap();
    // The rotor follows its setpoint exactly: a plant in lockstep with the controller.
    let last = std::rc::Rc::new(std::cell::Cell::new(rest));
    let pos = last.clone();
    let mut cycle = 1u32;
    let mut clock = Lockstep::new(move || {
        let mut s = SensorSample::new(cycle, f64::from(cycle) * 1e-4);
        cycle += 1;
        s.radial_m = pos.get();
        Some(s)
    });
    let mut sink = |_: &Tick, out: &Command| {
        let sp = out.setpoint_m;
        last.set([[sp[0], sp[1]], [sp[2], sp[3]]]);
    };
    let stats = runtime::run(&mut clock, &mut c, &mut sink, |s| s.cycles >= 5000);
    assert_eq!(stats.cycles, 5000);
    assert_eq!(c.state(), State::Levitated);
    assert_eq!(c.last_command().cycle, 5000);
}

// ---------------------------------------------------------------- no allocation

/// A levitated controller and the cycle counter of its next sample.
fn levitated_controller() -> (Controller, u32) {
    let mut c = Controller::new(&common::fixture()).unwrap();
    c.step(&synthetic(0));
    c.command(OperatorCommand::Arm).unwrap();
    c.command(OperatorCommand::Levitate).unwrap();
    for k in 1..20_000u32 {
        c.step(&synthetic(k));
        if c.state() == State::Levitated {
            return (c, k + 1);
        }
    }
    panic!("no lift-off: {:?}", c.state());
}

/// Centred rotor with a small orbit: levitated, all five axes computing.
fn synthetic(k: u32) -> SensorSample {
    let t = f64::from(k) * 1e-4;
    let mut s = SensorSample::new(k, t);
    s.radial_m = [
        [2e-6 * (900.0 * t).sin(), 2e-6 * (900.0 * t).cos()],
        [1e-6 * (1300.0 * t).sin(), -1e-6 * (700.0 * t).cos()],
    ];
    s.axial_m = 1e-6 * (400.0 * t).sin();
    s
}

#[test]
fn loop_allocates_nothing() {
    // Lockstep: 20 000 cycles of the real controller from a prepared sample buffer.
    let (mut c, next) = levitated_controller();
    let samples: Vec<SensorSample> = (0..20_000u32).map(|k| synthetic(next + k)).collect();
    let mut clock = Lockstep::from_samples(samples.iter().copied());
    let mut sum = 0.0;
    let mut sink = |_: &Tick, out: &Command| sum += out.current_a[0];
    let (stats, allocations) =
        allocations_in(|| runtime::run(&mut clock, &mut c, &mut sink, |_| false));
    assert_eq!(stats.cycles, 20_000);
    assert_eq!(c.state(), State::Levitated);
    assert_eq!(allocations, 0, "lockstep loop allocated");

    // Timer: 200 cycles at 2 kHz, the reader generating samples.
    let (mut c, next) = levitated_controller();
    let reader = |tick: &Tick, s: &mut SensorSample| *s = synthetic(next + tick.cycle as u32);
    let mut clock = TimerClock::new(PeriodicTimer::at_rate_hz(2_000.0), reader);
    let (stats, allocations) =
        allocations_in(|| runtime::run(&mut clock, &mut c, &mut Discard, |s| s.cycles >= 200));
    assert_eq!(stats.cycles, 200);
    assert_ne!(c.state(), State::Landed);
    assert_eq!(allocations, 0, "timer loop allocated");
    std::hint::black_box(sum);

    // The counter works: an allocation on this thread is seen.
    let (v, allocations) = allocations_in(|| std::hint::black_box(vec![1u8; 16]));
    drop(v);
    assert_eq!(allocations, 1);
}

// ---------------------------------------------------------------- real-time set-up

#[test]
fn rt_refusals_say_why_and_what_happens_instead() {
    // An impossible priority is refused before the system call, with the range.
    let e = rt::set_fifo(1000).unwrap_err();
    assert_eq!(e.errno, EINVAL);
    let text = e.to_string();
    assert!(
        text.contains("SCHED_FIFO priority 1000 refused (EINVAL"),
        "{text}"
    );
    assert!(text.contains("1..=99"), "{text}");
    assert!(text.ends_with("continuing with SCHED_OTHER"), "{text}");
    // No such CPU.
    let e = rt::set_affinity(100_000).unwrap_err();
    assert_eq!(e.errno, EINVAL);
    assert!(e.to_string().contains("continuing unpinned"), "{e}");
    // The texts of refusals this machine may or may not produce.
    let eperm = rt::RtError {
        step: rt::RtStep::Fifo { priority: 80 },
        errno: 1,
    };
    let text = eperm.to_string();
    assert!(
        text.starts_with(
            "SCHED_FIFO priority 80 not permitted (EPERM: Operation not permitted): run as root \
             or with CAP_SYS_NICE"
        ),
        "{text}"
    );
    assert!(text.ends_with("continuing with SCHED_OTHER"), "{text}");
    let mem = rt::RtError {
        step: rt::RtStep::LockMemory,
        errno: 12,
    };
    assert!(mem.to_string().contains("ENOMEM"), "{mem}");
    assert!(mem.to_string().contains("RLIMIT_MEMLOCK"), "{mem}");
    assert!(mem
        .to_string()
        .starts_with("mlockall(MCL_CURRENT|MCL_FUTURE) refused (ENOMEM"));
    let mem = rt::RtError {
        step: rt::RtStep::LockMemory,
        errno: 1,
    };
    assert!(
        mem.to_string().starts_with(
            "mlockall(MCL_CURRENT|MCL_FUTURE) not permitted (EPERM: Operation not permitted): \
             run as root or with CAP_IPC_LOCK; continuing with pageable memory"
        ),
        "{mem}"
    );
    let pm = rt::RtError {
        step: rt::RtStep::CpuWakeupLatency { us: 0 },
        errno: 13,
    };
    assert!(
        pm.to_string().starts_with(
            "CPU wake-up latency target 0 µs (/dev/cpu_dma_latency) refused (EACCES: \
             Permission denied): run as root; continuing with the default idle states"
        ),
        "{pm}"
    );
    // setup() reports per step; nothing requested, nothing refused.
    let report = rt::setup(&rt::RtRequest {
        fifo_priority: None,
        cpu: None,
        lock_memory: false,
        cpu_wakeup_latency_us: None,
        timer_slack_ns: None,
    });
    assert!(report.all_granted());
    assert_eq!(report.fifo, rt::Outcome::NotRequested);
    assert!(report.to_string().contains("SCHED_FIFO: not requested"));
    let report = rt::setup(&rt::RtRequest {
        fifo_priority: Some(0),
        cpu: None,
        lock_memory: false,
        cpu_wakeup_latency_us: None,
        timer_slack_ns: None,
    });
    assert!(!report.all_granted());
    assert_eq!(report.refusals().count(), 1);
    assert!(report.to_string().contains("continuing with SCHED_OTHER"));
}

#[test]
fn timer_slack_is_set_per_thread() {
    std::thread::spawn(|| {
        if rt::current_policy().0 != "SCHED_OTHER" {
            return; // real-time threads have no timer slack to set
        }
        rt::set_timer_slack_ns(1).unwrap();
        assert_eq!(rt::timer_slack_ns(), 1);
        let report = rt::setup(&rt::RtRequest {
            fifo_priority: None,
            cpu: None,
            lock_memory: false,
            cpu_wakeup_latency_us: None,
            timer_slack_ns: Some(2_000),
        });
        assert_eq!(report.timer_slack, rt::Outcome::Granted);
        assert_eq!(rt::timer_slack_ns(), 2_000);
        assert!(report.to_string().contains("timer slack 2000 ns: granted"));
    })
    .join()
    .unwrap();
}

#[test]
fn affinity_pins_a_thread() {
    // On its own thread: affinity is per thread and must not leak into other tests.
    std::thread::spawn(|| {
        let cpus = rt::allowed_cpus().unwrap();
        let cpu = *cpus.last().unwrap();
        rt::set_affinity(cpu).unwrap();
        assert_eq!(rt::allowed_cpus().unwrap(), vec![cpu]);
        assert_eq!(rt::current_cpu(), Some(cpu));
        let report = rt::setup(&rt::RtRequest {
            fifo_priority: None,
            cpu: Some(cpu),
            lock_memory: false,
            cpu_wakeup_latency_us: None,
            timer_slack_ns: None,
        });
        assert_eq!(report.affinity, rt::Outcome::Granted);
        assert!(report
            .to_string()
            .contains(&format!("CPU affinity to CPU {cpu}: granted")));
    })
    .join()
    .unwrap();
}

/// Linux's EINVAL (the test does not depend on libc itself).
const EINVAL: i32 = 22;
