//! Real-time set-up of the loop thread: SCHED_FIFO priority, CPU affinity, locked
//! memory, a PM QoS CPU wake-up latency target, and the timer slack.
//!
//! Each helper returns a `Result` whose error carries the errno and says what it means
//! and what the loop does instead; [`setup`] tries what an [`RtRequest`] asks for and
//! reports, per item, granted, refused (with the reason) or not requested. None of
//! them is fatal: a loop without SCHED_FIFO still runs, only with more wake lateness,
//! which its histogram then shows.
//!
//! Scope: priority and affinity apply to the **calling thread** (call them on the loop
//! thread); `mlockall` applies to the whole process; the latency target applies to the
//! whole machine for as long as its [`LatencyTarget`] is alive (the report keeps it).
//! Call all of this before the loop, never in it: it allocates (the report's strings)
//! and makes system calls.
//!
//! Why the latency target: `cyclictest` writes 0 to `/dev/cpu_dma_latency` by default,
//! which keeps idle CPUs out of deep C-states (here: in cpuidle's polling state instead
//! of halting); a wake-up from a halted CPU costs tens of µs more. A loop compared with
//! cyclictest must do the same to compare like with like.
//!
//! Why the timer slack: a SCHED_OTHER thread's timed sleeps may end up to its timer
//! slack (default 50 µs) late, so that the kernel can batch wake-ups; SCHED_FIFO threads
//! have none. Setting it to 1 ns makes the fallback, when SCHED_FIFO is refused, wake
//! on time as far as the scheduler lets it.

use core::fmt;

/// What the loop thread should get.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtRequest {
    /// SCHED_FIFO with this priority (1..=99); `None` keeps the current policy.
    pub fifo_priority: Option<i32>,
    /// Pin the calling thread to this CPU; `None` leaves the affinity alone.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`, then touch [`PREFAULT_STACK_BYTES`] of stack.
    pub lock_memory: bool,
    /// Hold `/dev/cpu_dma_latency` at this many µs (0: shallowest idle state only), as
    /// `cyclictest` does; `None` leaves the idle states alone.
    pub cpu_wakeup_latency_us: Option<i32>,
    /// `prctl(PR_SET_TIMERSLACK, ns)` for the calling thread (1 ns is the least; 0
    /// restores the default); `None` leaves it alone.
    pub timer_slack_ns: Option<u64>,
}

impl Default for RtRequest {
    /// Priority 80 (as `cyclictest -p80`), no pinning, memory locked, wake-up latency
    /// target 0 µs (as cyclictest's default), timer slack 1 ns.
    fn default() -> Self {
        RtRequest {
            fifo_priority: Some(80),
            cpu: None,
            lock_memory: true,
            cpu_wakeup_latency_us: Some(0),
            timer_slack_ns: Some(1),
        }
    }
}

/// Which set-up step an error belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RtStep {
    Fifo { priority: i32 },
    Affinity { cpu: usize },
    LockMemory,
    CpuWakeupLatency { us: i32 },
    TimerSlack { ns: u64 },
}

/// A refused set-up step: which one, and the errno.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtError {
    pub step: RtStep,
    pub errno: i32,
}

impl std::error::Error for RtError {}

impl fmt::Display for RtError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let e = self.errno;
        let what = format!("{}: {}", errno_name(e), errno_text(e));
        let refused = if e == libc::EPERM {
            "not permitted"
        } else {
            "refused"
        };
        match self.step {
            RtStep::Fifo { priority } => {
                let hint = match e {
                    libc::EPERM => {
                        "run as root or with CAP_SYS_NICE (or an RLIMIT_RTPRIO of at least the \
                         priority); in a container also a non-zero RT budget \
                         (kernel.sched_rt_runtime_us, cgroup cpu.rt_runtime_us)"
                            .to_string()
                    }
                    libc::EINVAL => {
                        let (lo, hi) = fifo_priority_range();
                        format!("SCHED_FIFO priorities here are {lo}..={hi}")
                    }
                    _ => "unexpected".to_string(),
                };
                write!(
                    f,
                    "SCHED_FIFO priority {priority} {refused} ({what}): {hint}; \
                     continuing with SCHED_OTHER"
                )
            }
            RtStep::Affinity { cpu } => {
                let hint = match e {
                    libc::EINVAL => format!(
                        "no such CPU in this thread's cpuset (allowed: {:?})",
                        allowed_cpus().unwrap_or_default()
                    ),
                    libc::EPERM => "run as root or with CAP_SYS_NICE".to_string(),
                    _ => "unexpected".to_string(),
                };
                write!(
                    f,
                    "CPU affinity to CPU {cpu} {refused} ({what}): {hint}; continuing unpinned"
                )
            }
            RtStep::LockMemory => {
                let hint = match e {
                    libc::EPERM => "run as root or with CAP_IPC_LOCK".to_string(),
                    libc::ENOMEM => format!(
                        "more than RLIMIT_MEMLOCK ({}) would be locked; raise `ulimit -l` \
                         or run with CAP_IPC_LOCK",
                        memlock_limit_text()
                    ),
                    libc::EAGAIN => "some of the memory could not be locked".to_string(),
                    _ => "unexpected".to_string(),
                };
                write!(
                    f,
                    "mlockall(MCL_CURRENT|MCL_FUTURE) {refused} ({what}): {hint}; \
                     continuing with pageable memory (page faults can add latency)"
                )
            }
            RtStep::CpuWakeupLatency { us } => {
                let hint = match e {
                    libc::EACCES | libc::EPERM => "run as root".to_string(),
                    libc::ENOENT => "no PM QoS device (kernel without CONFIG_PM?)".to_string(),
                    _ => "unexpected".to_string(),
                };
                write!(
                    f,
                    "CPU wake-up latency target {us} µs ({CPU_DMA_LATENCY}) {refused} ({what}): \
                     {hint}; continuing with the default idle states (waking a CPU from a \
                     deep idle state adds latency)"
                )
            }
            RtStep::TimerSlack { ns } => write!(
                f,
                "timer slack {ns} ns {refused} ({what}); continuing with the default slack \
                 (a SCHED_OTHER thread may then wake up to 50 µs late)"
            ),
        }
    }
}

/// Symbolic name of the errno values these calls return.
pub fn errno_name(errno: i32) -> &'static str {
    match errno {
        libc::EPERM => "EPERM",
        libc::EINVAL => "EINVAL",
        libc::ENOMEM => "ENOMEM",
        libc::EAGAIN => "EAGAIN",
        libc::ESRCH => "ESRCH",
        libc::EFAULT => "EFAULT",
        libc::ENOSYS => "ENOSYS",
        libc::EACCES => "EACCES",
        libc::ENOENT => "ENOENT",
        _ => "errno",
    }
}

/// The C library's text for an errno, without Rust's " (os error N)" suffix.
pub fn errno_text(errno: i32) -> String {
    let s = std::io::Error::from_raw_os_error(errno).to_string();
    match s.find(" (os error") {
        Some(i) => s[..i].to_string(),
        None => s,
    }
}

fn last_errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// SCHED_FIFO's priority range on this system (1..=99 on Linux).
pub fn fifo_priority_range() -> (i32, i32) {
    // SAFETY: plain queries without pointers.
    unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    }
}

/// Put the calling thread under SCHED_FIFO at `priority`.
pub fn set_fifo(priority: i32) -> Result<(), RtError> {
    let err = |errno| RtError {
        step: RtStep::Fifo { priority },
        errno,
    };
    let (lo, hi) = fifo_priority_range();
    if priority < lo || priority > hi {
        return Err(err(libc::EINVAL));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pthread_self() is the calling thread.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(err(rc))
    }
}

/// Scheduling policy and priority of the calling thread, e.g. `("SCHED_FIFO", 80)`.
pub fn current_policy() -> (&'static str, i32) {
    let mut policy = 0;
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: both out-pointers are valid.
    unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
    let name = match policy {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "other",
    };
    (name, param.sched_priority)
}

/// Pin the calling thread to `cpu`.
pub fn set_affinity(cpu: usize) -> Result<(), RtError> {
    let err = |errno| RtError {
        step: RtStep::Affinity { cpu },
        errno,
    };
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(err(libc::EINVAL));
    }
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET stay inside it (cpu < CPU_SETSIZE);
    // pid 0 is the calling thread.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(err(last_errno()))
    }
}

/// CPUs the calling thread may run on.
pub fn allowed_cpus() -> Result<Vec<usize>, std::io::Error> {
    // SAFETY: `set` is a valid out-buffer of the size passed; pid 0 is this thread.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect())
    }
}

/// The CPU the calling thread runs on now.
pub fn current_cpu() -> Option<usize> {
    // SAFETY: no arguments.
    let c = unsafe { libc::sched_getcpu() };
    usize::try_from(c).ok()
}

/// Stack touched after locking memory, so that the loop's first deep call does not
/// fault pages in.
pub const PREFAULT_STACK_BYTES: usize = 256 * 1024;

/// `mlockall(MCL_CURRENT | MCL_FUTURE)` for the whole process, then prefault
/// [`PREFAULT_STACK_BYTES`] of the calling thread's stack.
pub fn lock_memory() -> Result<(), RtError> {
    // SAFETY: no pointers.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return Err(RtError {
            step: RtStep::LockMemory,
            errno: last_errno(),
        });
    }
    prefault_stack();
    Ok(())
}

/// Touch [`PREFAULT_STACK_BYTES`] of the calling thread's stack.
#[inline(never)]
pub fn prefault_stack() {
    let mut buf = [0u8; PREFAULT_STACK_BYTES];
    for b in buf.iter_mut().step_by(4096) {
        // SAFETY: `b` is a valid, aligned reference into `buf`.
        unsafe { core::ptr::write_volatile(b, 1) };
    }
    core::hint::black_box(&buf);
}

fn memlock_limit_text() -> String {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid out-pointer.
    if unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } != 0 {
        return "unknown".into();
    }
    if lim.rlim_cur == libc::RLIM_INFINITY {
        "unlimited".into()
    } else {
        format!("{} KiB", lim.rlim_cur / 1024)
    }
}

/// Set the calling thread's timer slack, ns (0 restores the default).
pub fn set_timer_slack_ns(ns: u64) -> Result<(), RtError> {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc == 0 {
        Ok(())
    } else {
        Err(RtError {
            step: RtStep::TimerSlack { ns },
            errno: last_errno(),
        })
    }
}

/// The calling thread's timer slack, ns (0 for SCHED_FIFO threads).
pub fn timer_slack_ns() -> u64 {
    // SAFETY: PR_GET_TIMERSLACK takes no argument and returns the value.
    let v = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    u64::try_from(v).unwrap_or(0)
}

/// The PM QoS device of the CPU wake-up latency target.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A held CPU wake-up latency target: in force until dropped (the kernel drops the
/// request when the file is closed).
#[derive(Debug)]
pub struct LatencyTarget {
    _file: std::fs::File,
    pub us: i32,
}

/// Ask the kernel to keep CPU wake-up latency at or below `us` µs (write the value to
/// [`CPU_DMA_LATENCY`] and keep the file open).
pub fn hold_cpu_wakeup_latency(us: i32) -> Result<LatencyTarget, RtError> {
    use std::io::Write;
    let err = |e: std::io::Error| RtError {
        step: RtStep::CpuWakeupLatency { us },
        errno: e.raw_os_error().unwrap_or(libc::EINVAL),
    };
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open(CPU_DMA_LATENCY)
        .map_err(err)?;
    file.write_all(&us.max(0).to_ne_bytes()).map_err(err)?;
    Ok(LatencyTarget { _file: file, us })
}

/// The outcome of one requested step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    NotRequested,
    Granted,
    Refused(RtError),
}

impl Outcome {
    fn of(requested: bool, r: impl FnOnce() -> Result<(), RtError>) -> Outcome {
        if !requested {
            return Outcome::NotRequested;
        }
        match r() {
            Ok(()) => Outcome::Granted,
            Err(e) => Outcome::Refused(e),
        }
    }

    pub fn granted(&self) -> bool {
        matches!(self, Outcome::Granted)
    }
}

/// What [`setup`] got; keeps the latency target in force while it lives.
#[derive(Debug)]
pub struct RtReport {
    pub request: RtRequest,
    pub fifo: Outcome,
    pub affinity: Outcome,
    pub memory_lock: Outcome,
    pub wakeup_latency: Outcome,
    pub timer_slack: Outcome,
    latency_target: Option<LatencyTarget>,
}

impl RtReport {
    /// Everything requested was granted.
    pub fn all_granted(&self) -> bool {
        [
            self.fifo,
            self.affinity,
            self.memory_lock,
            self.wakeup_latency,
            self.timer_slack,
        ]
        .iter()
        .all(|o| !matches!(o, Outcome::Refused(_)))
    }

    /// The refusals, each with its reason.
    pub fn refusals(&self) -> impl Iterator<Item = &RtError> {
        [
            &self.fifo,
            &self.affinity,
            &self.memory_lock,
            &self.wakeup_latency,
            &self.timer_slack,
        ]
        .into_iter()
        .filter_map(|o| match o {
            Outcome::Refused(e) => Some(e),
            _ => None,
        })
    }

    /// Give up the latency target now (it also ends when the report is dropped).
    pub fn release_latency_target(&mut self) {
        self.latency_target = None;
    }
}

/// Memory first (so that the stack prefault is locked), then the latency target,
/// affinity, timer slack, priority.
pub fn setup(request: &RtRequest) -> RtReport {
    let memory_lock = Outcome::of(request.lock_memory, lock_memory);
    let mut latency_target = None;
    let wakeup_latency = Outcome::of(request.cpu_wakeup_latency_us.is_some(), || {
        latency_target = Some(hold_cpu_wakeup_latency(
            request.cpu_wakeup_latency_us.unwrap_or(0),
        )?);
        Ok(())
    });
    let affinity = Outcome::of(request.cpu.is_some(), || {
        set_affinity(request.cpu.unwrap_or(0))
    });
    let timer_slack = Outcome::of(request.timer_slack_ns.is_some(), || {
        set_timer_slack_ns(request.timer_slack_ns.unwrap_or(0))
    });
    let fifo = Outcome::of(request.fifo_priority.is_some(), || {
        set_fifo(request.fifo_priority.unwrap_or(0))
    });
    RtReport {
        request: request.clone(),
        fifo,
        affinity,
        memory_lock,
        wakeup_latency,
        timer_slack,
        latency_target,
    }
}

impl fmt::Display for RtReport {
    /// One line per step: `granted`, `not requested`, or the refusal and its reason.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let line = |f: &mut fmt::Formatter<'_>, what: String, o: &Outcome| match o {
            Outcome::NotRequested => writeln!(f, "{what}: not requested"),
            Outcome::Granted => writeln!(f, "{what}: granted"),
            Outcome::Refused(e) => writeln!(f, "{e}"),
        };
        line(
            f,
            match self.request.fifo_priority {
                Some(p) => format!("SCHED_FIFO priority {p}"),
                None => "SCHED_FIFO".into(),
            },
            &self.fifo,
        )?;
        line(
            f,
            match self.request.cpu {
                Some(c) => format!("CPU affinity to CPU {c}"),
                None => "CPU affinity".into(),
            },
            &self.affinity,
        )?;
        line(
            f,
            "mlockall(MCL_CURRENT|MCL_FUTURE)".into(),
            &self.memory_lock,
        )?;
        line(
            f,
            match self.request.cpu_wakeup_latency_us {
                Some(us) => format!("CPU wake-up latency target {us} µs ({CPU_DMA_LATENCY})"),
                None => "CPU wake-up latency target".into(),
            },
            &self.wakeup_latency,
        )?;
        line(
            f,
            match self.request.timer_slack_ns {
                Some(ns) => format!("timer slack {ns} ns"),
                None => "timer slack".into(),
            },
            &self.timer_slack,
        )
    }
}
