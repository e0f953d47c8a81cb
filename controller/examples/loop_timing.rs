//! Benchmark (not a test) of the fixed-rate loop: wake lateness of the controller's
//! timer loop against `cyclictest` (Debian rt-tests) in the same run, at the same rate,
//! priority and CPU, and the controller's compute time per cycle measured in the loop.
//!
//! ```text
//! cargo run --release -p amb-controller --example loop_timing -- \
//!     [--rate 10000] [--seconds 10] [--rounds 1] [--cpu N|none] [--priority 80|none]
//!     [--no-mlock] [--no-latency-target] [--hist-us 10000] [--no-cyclictest]
//! ```
//!
//! The controller is the expander's (`controller/tests/data/expander-controller.toml`),
//! levitated, on a synthetic sample (a small orbit, all five axes computing). The loop
//! runs `rate · seconds` cycles on its own thread with the real-time set-up attempted
//! (SCHED_FIFO, affinity to one CPU (default: the last allowed one), mlockall, CPU
//! wake-up latency target 0 µs as cyclictest's default; what was refused is printed).
//! If `cyclictest` is missing, `apt-get install -y rt-tests` is tried first (and said
//! so); then `cyclictest -t1 -p<prio> -i<period µs> -l<same cycles> -q -h<hist-us>
//! [-a<cpu>] [-m] [--laptop]` runs for the same number of cycles, with the same
//! settings as were granted to the loop. Its µs histogram gives its percentiles. With
//! `--rounds R` the pair runs R times, in alternating order, and the pooled histograms
//! are compared at the end as well.
//!
//! Like for like: both measure wake-up minus absolute deadline on CLOCK_MONOTONIC
//! after `clock_nanosleep(TIMER_ABSTIME)`. cyclictest truncates to whole µs, so its
//! bin k is reported as k + 0.5 µs; ours is the midpoint of a ≤ 1.6 % wide bin. Ratios
//! are ours / cyclictest (target ≤ 1.25 at p50 and p99). The two run one after the
//! other, not together, so that they do not compete for the two CPUs.

use amb_controller::runtime::{self, rt, Histogram, PeriodicTimer, Tick, TimerClock};
use amb_controller::{Command, Controller, ControllerConfig, OperatorCommand, SensorSample, State};
use std::process::Command as Process;

#[derive(serde::Deserialize)]
struct RigFile {
    controller: ControllerConfig,
}

#[derive(Clone, Copy)]
struct Args {
    rate_hz: f64,
    seconds: f64,
    cpu: Option<usize>,
    priority: Option<i32>,
    mlock: bool,
    hist_us: u64,
    cyclictest: bool,
    latency_target: bool,
    rounds: usize,
}

fn usage(problem: &str) -> ! {
    eprintln!(
        "loop_timing: {problem}\nusage: loop_timing [--rate HZ] [--seconds S] [--cpu N|none] \
         [--priority P|none] [--no-mlock] [--no-latency-target] [--hist-us N] [--rounds R] \
         [--no-cyclictest]"
    );
    std::process::exit(2)
}

fn parse_args() -> Args {
    let last_cpu = rt::allowed_cpus().ok().and_then(|c| c.last().copied());
    let mut a = Args {
        rate_hz: 10_000.0,
        seconds: 10.0,
        cpu: last_cpu,
        priority: Some(80),
        mlock: true,
        hist_us: 10_000,
        cyclictest: true,
        latency_target: true,
        rounds: 1,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .unwrap_or_else(|| usage(&format!("{flag} needs a value")))
        };
        let num = |v: String| -> f64 {
            v.parse()
                .unwrap_or_else(|_| usage(&format!("{flag}: not a number: {v}")))
        };
        match flag.as_str() {
            "--rate" => a.rate_hz = num(value()),
            "--seconds" => a.seconds = num(value()),
            "--hist-us" => a.hist_us = num(value()) as u64,
            "--cpu" => {
                let v = value();
                a.cpu = (v != "none").then(|| num(v) as usize);
            }
            "--priority" => {
                let v = value();
                a.priority = (v != "none").then(|| num(v) as i32);
            }
            "--no-mlock" => a.mlock = false,
            "--no-latency-target" => a.latency_target = false,
            "--rounds" => a.rounds = (num(value()) as usize).max(1),
            "--no-cyclictest" => a.cyclictest = false,
            "-h" | "--help" => usage("help"),
            _ => usage(&format!("unknown argument {flag}")),
        }
    }
    if !(a.rate_hz > 0.0 && a.seconds > 0.0) {
        usage("--rate and --seconds must be positive");
    }
    a
}

/// Centred rotor with a small orbit (inside the alarm limits), different every cycle.
fn synthetic(cycle: u32, dt: f64) -> SensorSample {
    let t = f64::from(cycle) * dt;
    let mut s = SensorSample::new(cycle, t);
    s.radial_m = [
        [2e-6 * (900.0 * t).sin(), 2e-6 * (900.0 * t).cos()],
        [1e-6 * (1300.0 * t).sin(), -1e-6 * (700.0 * t).cos()],
    ];
    s.axial_m = 1e-6 * (400.0 * t).sin();
    s
}

/// The expander's controller at `rate_hz`, levitated; and the next sample's counter.
fn levitated_controller(rate_hz: f64) -> (Controller, u32) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/expander-controller.toml"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut cfg = toml::from_str::<RigFile>(&text)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .controller;
    cfg.loop_rate_hz = rate_hz;
    let mut c = Controller::new(&cfg).unwrap_or_else(|e| panic!("{path}: {e}"));
    let dt = 1.0 / rate_hz;
    c.step(&synthetic(0, dt));
    c.command(OperatorCommand::Arm).expect("arm");
    c.command(OperatorCommand::Levitate).expect("levitate");
    let mut k = 1;
    while c.state() != State::Levitated {
        c.step(&synthetic(k, dt));
        k += 1;
        assert!(k < 1_000_000, "no lift-off: {:?}", c.state());
    }
    (c, k)
}

struct LoopRun {
    report: rt::RtReport,
    policy: (&'static str, i32),
    slack_ns: u64,
    cpu_at_end: Option<usize>,
    stats: runtime::LoopStats,
    state: State,
    watchdog_missed: u64,
}

fn run_loop(args: &Args, cycles: u64) -> LoopRun {
    let (mut c, next) = levitated_controller(args.rate_hz);
    let request = rt::RtRequest {
        fifo_priority: args.priority,
        cpu: args.cpu,
        lock_memory: args.mlock,
        cpu_wakeup_latency_us: args.latency_target.then_some(0),
        timer_slack_ns: Some(1),
    };
    let rate = args.rate_hz;
    std::thread::Builder::new()
        .name("amb-loop".into())
        .spawn(move || {
            let mut report = rt::setup(&request);
            let policy = rt::current_policy();
            let slack_ns = rt::timer_slack_ns();
            let dt = 1.0 / rate;
            // The cycle counter follows the cycles run (not the deadline index), so that a
            // skipped deadline does not trip the controller's watchdog and change its work.
            let reader = move |tick: &Tick, s: &mut SensorSample| {
                *s = synthetic(next + tick.cycle as u32, dt)
            };
            let mut clock = TimerClock::new(PeriodicTimer::at_rate_hz(rate), reader);
            let mut acc = 0.0;
            let mut sink = |_: &Tick, out: &Command| acc += out.current_a[0];
            let stats = runtime::run(&mut clock, &mut c, &mut sink, |s| s.cycles >= cycles);
            std::hint::black_box(acc);
            // cyclictest sets its own target; ours must not bias a `--laptop` run.
            report.release_latency_target();
            LoopRun {
                report,
                policy,
                slack_ns,
                cpu_at_end: rt::current_cpu(),
                stats,
                state: c.state(),
                watchdog_missed: c.watchdog().total_missed(),
            }
        })
        .expect("spawn the loop thread")
        .join()
        .expect("loop thread")
}

/// Mean cost of one `monotonic_ns()` read, ns.
fn clock_read_ns() -> f64 {
    const N: u64 = 100_000;
    let t0 = runtime::monotonic_ns();
    let mut x = 0;
    for _ in 0..N {
        x ^= std::hint::black_box(runtime::monotonic_ns());
    }
    std::hint::black_box(x);
    (runtime::monotonic_ns() - t0) as f64 / N as f64
}

fn find_in_path(name: &str) -> Option<std::path::PathBuf> {
    std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join(name))
            .find(|f| f.is_file())
    })
}

fn apt_install_rt_tests() -> bool {
    let install = || {
        Process::new("apt-get")
            .args(["install", "-y", "-q", "rt-tests"])
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    };
    println!("cyclictest is not installed: trying `apt-get install -y rt-tests`");
    if install() {
        return true;
    }
    println!("apt-get install failed: trying `apt-get update`, then the install again");
    let updated = Process::new("apt-get")
        .args(["update", "-q"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    updated && install()
}

/// cyclictest's result: its µs histogram plus its own summary lines.
struct Cyclic {
    /// counts[k]: samples of k µs (truncated).
    counts: Vec<u64>,
    overflows: u64,
    min_us: Option<u64>,
    avg_us: Option<u64>,
    max_us: Option<u64>,
}

impl Cyclic {
    fn merge(&mut self, o: &Cyclic) {
        if self.counts.len() < o.counts.len() {
            self.counts.resize(o.counts.len(), 0);
        }
        for (a, b) in self.counts.iter_mut().zip(&o.counts) {
            *a += b;
        }
        let (n0, n1) = (self.total() - o.total(), o.total());
        self.overflows += o.overflows;
        self.min_us = match (self.min_us, o.min_us) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        self.max_us = match (self.max_us, o.max_us) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        self.avg_us = match (self.avg_us, o.avg_us) {
            (Some(a), Some(b)) if n0 + n1 > 0 => Some((a * n0 + b * n1) / (n0 + n1)),
            (a, b) => a.or(b),
        };
    }

    fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.overflows
    }

    /// Quantile (same rank rule as ours), µs: bin k reported as k + 0.5; `None` if it
    /// lies among the overflows (beyond the histogram).
    fn percentile_us(&self, p: f64) -> Option<f64> {
        let n = self.total();
        if n == 0 {
            return None;
        }
        let rank = ((p / 100.0 * n as f64) - 1e-9).ceil().clamp(1.0, n as f64) as u64;
        let mut seen = 0;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(k as f64 + 0.5);
            }
        }
        None
    }
}

fn parse_cyclictest(out: &str) -> Cyclic {
    let mut c = Cyclic {
        counts: Vec::new(),
        overflows: 0,
        min_us: None,
        avg_us: None,
        max_us: None,
    };
    let field = |line: &str| -> Option<u64> {
        line.split(':')
            .nth(1)?
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    };
    for line in out.lines() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix('#') {
            let rest = rest.trim();
            if rest.starts_with("Min Latencies") {
                c.min_us = field(rest);
            } else if rest.starts_with("Avg Latencies") {
                c.avg_us = field(rest);
            } else if rest.starts_with("Max Latencies") {
                c.max_us = field(rest);
            } else if rest.starts_with("Histogram Overflows") {
                c.overflows = field(rest).unwrap_or(0);
            }
            continue;
        }
        let mut w = line.split_whitespace();
        if let (Some(Ok(bin)), Some(Ok(count))) = (
            w.next().map(str::parse::<usize>),
            w.next().map(str::parse::<u64>),
        ) {
            if c.counts.len() <= bin {
                c.counts.resize(bin + 1, 0);
            }
            c.counts[bin] += count;
        }
    }
    c
}

/// cyclictest's path, installing rt-tests if it is missing.
fn cyclictest_exe() -> Option<std::path::PathBuf> {
    if let Some(p) = find_in_path("cyclictest") {
        return Some(p);
    }
    if !apt_install_rt_tests() {
        println!("rt-tests could not be installed: no cyclictest comparison");
        return None;
    }
    let p = find_in_path("cyclictest");
    if p.is_none() {
        println!("rt-tests installed but no cyclictest in PATH: no comparison");
    }
    p
}

/// What the loop was granted, for cyclictest to get the same.
#[derive(Clone, Copy)]
struct Granted {
    affinity: bool,
    mlock: bool,
    latency_target: bool,
}

impl Granted {
    fn of(r: &rt::RtReport) -> Granted {
        Granted {
            affinity: r.affinity.granted(),
            mlock: r.memory_lock.granted(),
            latency_target: r.wakeup_latency.granted(),
        }
    }
}

fn run_cyclictest(
    exe: &std::path::Path,
    args: &Args,
    granted: Granted,
    cycles: u64,
) -> Option<Cyclic> {
    let interval_us = (1e6 / args.rate_hz).round() as u64;
    if (interval_us as f64 - 1e6 / args.rate_hz).abs() > 1e-6 {
        println!(
            "note: cyclictest's interval is whole µs: {interval_us} µs for {} Hz",
            args.rate_hz
        );
    }
    let mut cmd = Process::new(exe);
    cmd.arg("-t1")
        .arg("-q")
        .arg(format!("-i{interval_us}"))
        .arg(format!("-l{cycles}"))
        .arg(format!("-h{}", args.hist_us));
    if let Some(p) = args.priority {
        cmd.arg(format!("-p{p}"));
    }
    if granted.affinity {
        cmd.arg(format!("-a{}", args.cpu.unwrap_or(0)));
    }
    if granted.mlock {
        cmd.arg("-m");
    }
    if !granted.latency_target {
        cmd.arg("--laptop"); // no /dev/cpu_dma_latency, as for the loop
    }
    let shown: Vec<String> = std::iter::once(exe.display().to_string())
        .chain(cmd.get_args().map(|a| a.to_string_lossy().into_owned()))
        .collect();
    println!("running: {}", shown.join(" "));
    let out = match cmd.output() {
        Ok(o) => o,
        Err(e) => {
            println!("cyclictest did not start: {e}");
            return None;
        }
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !stderr.trim().is_empty() {
        println!("cyclictest stderr: {}", stderr.trim());
    }
    if !out.status.success() {
        println!("cyclictest failed: {}", out.status);
        return None;
    }
    let c = parse_cyclictest(&String::from_utf8_lossy(&out.stdout));
    if c.total() == 0 {
        println!("cyclictest printed no histogram");
        return None;
    }
    Some(c)
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

fn print_loop(r: &LoopRun) {
    println!("real-time set-up of the loop thread:");
    for line in r.report.to_string().lines() {
        println!("  {line}");
    }
    println!(
        "  loop thread ran as {} priority {} (timer slack {} ns), on CPU {:?} at the end",
        r.policy.0, r.policy.1, r.slack_ns, r.cpu_at_end
    );
    println!(
        "amb loop (expander controller, levitated; state at the end {:?}, watchdog missed {}):",
        r.state, r.watchdog_missed
    );
    for line in r.stats.to_string().lines() {
        println!("  {line}");
    }
}

fn print_compute(compute: &Histogram, clock_ns: f64) {
    let c = compute.percentiles();
    println!(
        "controller compute time per cycle (Controller::step timed in the loop, {} cycles): \
         mean {:.3} µs, p50 {:.3}, p99 {:.3}, p99.9 {:.3}, max {:.3} µs (includes one clock \
         read of {clock_ns:.0} ns; target < 2 µs)",
        c.count,
        us(c.mean),
        us(c.p50),
        us(c.p99),
        us(c.p999),
        us(c.max)
    );
}

/// Wake lateness of ours against cyclictest's; returns the p50 and p99 ratios.
fn print_comparison(title: &str, ours: &Histogram, ct: &Cyclic, args: &Args) -> [Option<f64>; 2] {
    let lat = ours.percentiles();
    let qs = [50.0, 90.0, 99.0, 99.9];
    println!(
        "{title}: wake lateness, µs ({} vs {} cycles at {} µs)",
        lat.count,
        ct.total(),
        1e6 / args.rate_hz
    );
    println!(
        "  {:<16}{:>9}{:>9}{:>9}{:>9}{:>9}{:>9}{:>9}",
        "", "min", "p50", "p90", "p99", "p99.9", "max", "mean"
    );
    let cell = |v: Option<f64>| match v {
        Some(v) => format!("{v:>9.1}"),
        None => format!("{:>9}", format!(">{}", args.hist_us)),
    };
    let our_q: Vec<f64> = qs
        .iter()
        .map(|&q| us(ours.percentile(q).unwrap_or(0)))
        .collect();
    let ct_q: Vec<Option<f64>> = qs.iter().map(|&q| ct.percentile_us(q)).collect();
    let mut row = format!("  {:<16}{:>9.1}", "amb loop", us(lat.min));
    for v in &our_q {
        row += &format!("{v:>9.1}");
    }
    println!("{row}{:>9.1}{:>9.1}", us(lat.max), us(lat.mean));
    let mut row = format!(
        "  {:<16}{}",
        "cyclictest",
        cell(ct.min_us.map(|v| v as f64))
    );
    for v in &ct_q {
        row += &cell(*v);
    }
    println!(
        "{row}{}{}",
        cell(ct.max_us.map(|v| v as f64)),
        cell(ct.avg_us.map(|v| v as f64))
    );
    let ratios: Vec<Option<f64>> = our_q
        .iter()
        .zip(&ct_q)
        .map(|(o, c)| c.map(|c| o / c))
        .collect();
    let mut row = format!("  {:<16}{:>9}", "ratio ours/ct", "");
    for r in &ratios {
        row += &match r {
            Some(r) => format!("{r:>9.3}"),
            None => format!("{:>9}", "-"),
        };
    }
    let max_ratio = ct.max_us.map(|m| us(lat.max) / m as f64);
    println!(
        "{row}{}",
        max_ratio.map_or(String::new(), |r| format!("{r:>9.3}"))
    );
    if ct.overflows > 0 {
        println!(
            "  cyclictest: {} samples beyond its {} µs histogram",
            ct.overflows, args.hist_us
        );
    }
    let verdict = |r: Option<f64>| match r {
        Some(r) if r <= 1.25 => format!("{r:.3} (met)"),
        Some(r) => format!("{r:.3} (not met)"),
        None => "n/a".into(),
    };
    println!(
        "  target ≤ 1.25×: p50 {}, p99 {}",
        verdict(ratios[0]),
        verdict(ratios[2])
    );
    [ratios[0], ratios[2]]
}

fn main() {
    let args = parse_args();
    let cycles = (args.rate_hz * args.seconds).round().max(1.0) as u64;
    let period_ns = runtime::period_for_rate_hz(args.rate_hz).as_nanos();
    println!(
        "loop_timing: {} Hz (period {period_ns} ns), {cycles} cycles ({} s) per run, {} \
         round(s), CPU {:?}, priority {:?}, mlock {}, wake-up latency target {}",
        args.rate_hz,
        args.seconds,
        args.rounds,
        args.cpu,
        args.priority,
        args.mlock,
        if args.latency_target { "0 µs" } else { "none" }
    );
    let exe = if args.cyclictest {
        cyclictest_exe()
    } else {
        None
    };
    let clock_ns = clock_read_ns();

    let mut pooled_ours = Histogram::new();
    let mut pooled_compute = Histogram::new();
    let mut pooled_ct: Option<Cyclic> = None;
    let mut per_round = Vec::new();
    let mut granted: Option<Granted> = None;
    for round in 0..args.rounds {
        println!("\n=== round {} of {}", round + 1, args.rounds);
        let run_ct = |g: Granted| {
            exe.as_deref()
                .and_then(|e| run_cyclictest(e, &args, g, cycles))
        };
        // Alternate the order (from round 2 on, when the granted settings are known), so
        // that neither always runs on a warmer or noisier machine.
        let mut ct = match granted {
            Some(g) if round % 2 == 1 => run_ct(g),
            _ => None,
        };
        let ct_first = ct.is_some();
        let r = run_loop(&args, cycles);
        print_loop(&r);
        print_compute(&r.stats.compute, clock_ns);
        let g = *granted.get_or_insert(Granted::of(&r.report));
        if !ct_first {
            ct = run_ct(g);
        }
        pooled_ours.merge(&r.stats.wake_lateness);
        pooled_compute.merge(&r.stats.compute);
        if let Some(ct) = ct {
            let ratios = print_comparison(
                &format!("round {}", round + 1),
                &r.stats.wake_lateness,
                &ct,
                &args,
            );
            per_round.push(ratios);
            match &mut pooled_ct {
                Some(p) => p.merge(&ct),
                None => pooled_ct = Some(ct),
            }
        }
    }
    if args.rounds > 1 {
        println!("\n=== all {} rounds", args.rounds);
        print_compute(&pooled_compute, clock_ns);
        if let Some(ct) = &pooled_ct {
            for (k, [a, b]) in per_round.iter().enumerate() {
                let f = |r: &Option<f64>| r.map_or("n/a".into(), |r| format!("{r:.3}"));
                println!("round {}: ratio p50 {}, p99 {}", k + 1, f(a), f(b));
            }
            print_comparison("pooled", &pooled_ours, ct, &args);
        }
    }
}
