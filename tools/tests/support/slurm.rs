//! A real single-node Slurm cluster for the tests of `amb campaign`'s Slurm job arrays
//! (issue 16): munged, slurmctld and slurmd on this host, with a configuration, state,
//! spool, pid and log files in a fresh temporary directory that is removed again.
//!
//! ```ignore
//! let cluster = support::slurm::Cluster::start()?; // Err(NotInstalled): skip or fail
//! Command::new(env!("CARGO_BIN_EXE_amb")).envs(cluster.env()) /* ... */;
//! ```
//!
//! Clients (`sbatch`, `squeue`, `scontrol`, `scancel`, `sinfo`) find this cluster only
//! through `SLURM_CONF`: the caller sets [`Cluster::env`] on every child process it
//! starts ([`Cluster::command`] does it for one client). `amb` inherits the variable
//! and passes it on to the `sbatch`/`squeue` it runs. Jobs run as root in the submit
//! directory; give `sbatch` `--chdir`/`--output` under [`Cluster::dir`] so their
//! `slurm-*.out` files do not land in the test's working directory.
//!
//! Only one cluster can run per host (ports 6817/6818, one munged socket). A cluster
//! holds an exclusive `flock` on [`LOCK_PATH`] from start to drop, so two test binaries
//! (or two tests of one binary) take turns. Daemons whose configuration lies under
//! [`DIR_PREFIX`] and that run while the lock is free are left over from a test that
//! crashed: start kills them by pid, with the jobs they left (slurmstepd and its
//! children, whose environment names our `SLURM_CONF`). Any other slurmctld/slurmd is refused
//! ([`SlurmError::Foreign`]). A munged that already runs is reused and left running.
//!
//! Drop cancels the jobs still running, then stops slurmd, slurmctld and the munged it
//! started, by pid (SIGTERM, up to 5 s, SIGKILL), reaps them (no zombies waiting on a
//! slow PID 1) and removes the directory.

use std::fmt::Write as _;
use std::fs::{self, File, OpenOptions};
use std::io;
use std::os::unix::fs::PermissionsExt;
use std::os::unix::io::AsRawFd;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};

/// The host-wide lock a running [`Cluster`] holds.
pub const LOCK_PATH: &str = "/tmp/amb-slurm.lock";
/// Every cluster's directory is `DIR_PREFIX<pid>-<n>`; daemons whose command line names
/// such a path are ours.
pub const DIR_PREFIX: &str = "/tmp/amb-slurm-";
/// The partition every cluster has (Default=YES).
pub const PARTITION: &str = "main";

const LOCK_WAIT: Duration = Duration::from_secs(900);
const IDLE_WAIT: Duration = Duration::from_secs(30);
const STOP_WAIT: Duration = Duration::from_secs(5);
const MUNGE_SOCKET: &str = "/run/munge/munge.socket.2";
const MUNGE_KEY: &str = "/etc/munge/munge.key";

/// Why a cluster did not start.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// A program is missing; the caller decides whether that skips or fails its test.
    #[error(
        "Slurm not installed: {} not found (Debian: apt-get install slurmctld slurmd slurm-client munge)",
        missing.join(", ")
    )]
    NotInstalled { missing: Vec<&'static str> },
    /// slurmd needs root (and the configuration says SlurmUser=root).
    #[error("a Slurm test cluster needs root (slurmd, SlurmUser=root); this is uid {uid}")]
    NotRoot { uid: u32 },
    #[error("no user `munge` in /etc/passwd (the munge package creates it)")]
    NoMungeUser,
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: io::Error,
    },
    #[error("another Slurm test cluster held {LOCK_PATH} for more than {waited_s} s")]
    LockTimeout { waited_s: u64 },
    /// A slurmctld/slurmd that is not one of ours holds the ports.
    #[error("a {name} that is not a test cluster's runs (pid {pid}: {cmdline}); it holds the Slurm ports 6817/6818, stop it first")]
    Foreign {
        name: String,
        pid: u32,
        cmdline: String,
    },
    /// A leftover daemon of ours survived SIGKILL.
    #[error("left-over {name} (pid {pid}) does not stop")]
    Unkillable { name: String, pid: u32 },
    #[error("{program} failed ({status}): {stderr}")]
    Command {
        program: String,
        status: String,
        stderr: String,
    },
    #[error("{daemon} exited while starting ({status}); its log ends:\n{log_tail}")]
    Exited {
        daemon: &'static str,
        status: String,
        log_tail: String,
    },
    #[error("munged did not answer on {MUNGE_SOCKET} within {waited_s} s; munged's log ends:\n{log_tail}")]
    MungeNoSocket { waited_s: u64, log_tail: String },
    #[error("the node is not idle after {waited_s} s (sinfo says {state:?});\nslurmctld's log ends:\n{ctld_log}\nslurmd's log ends:\n{slurmd_log}")]
    NotIdle {
        waited_s: u64,
        state: String,
        ctld_log: String,
        slurmd_log: String,
    },
}

impl SlurmError {
    /// Slurm cannot run on this machine at all (not installed, or not root): what a test
    /// skips on unless `AMB_SLURM_REQUIRED=1`.
    pub fn is_unavailable(&self) -> bool {
        matches!(
            self,
            SlurmError::NotInstalled { .. } | SlurmError::NotRoot { .. }
        )
    }
}

fn io_err(what: impl Into<String>) -> impl FnOnce(io::Error) -> SlurmError {
    let what = what.into();
    move |source| SlurmError::Io { what, source }
}

/// A running single-node cluster: partition [`PARTITION`] on this host.
pub struct Cluster {
    /// slurm.conf, state/, spool/, logs and pid files; removed on drop. Jobs may write here.
    pub dir: PathBuf,
    /// The default partition's name.
    pub partition: String,
    /// The node's (and controller's) name: the short hostname.
    pub host: String,
    /// CPUs the node offers (`nproc`).
    pub cpus: usize,
    pub slurmctld_pid: Option<u32>,
    pub slurmd_pid: Option<u32>,
    /// `Some` only when this cluster started munged (a running munged is reused).
    pub munged_pid: Option<u32>,
    /// Our children in start order; stopped in reverse.
    children: Vec<(&'static str, Child)>,
    _lock: File,
}

impl Cluster {
    /// Start munged (unless one runs), slurmctld and slurmd, and wait until the node is
    /// idle. Blocks while another cluster holds [`LOCK_PATH`] (up to 15 min).
    pub fn start() -> Result<Cluster, SlurmError> {
        let missing: Vec<&'static str> = [
            "slurmctld",
            "slurmd",
            "munged",
            "sbatch",
            "squeue",
            "scontrol",
            "scancel",
            "sinfo",
        ]
        .into_iter()
        .filter(|p| which(p).is_none())
        .collect();
        if !missing.is_empty() {
            return Err(SlurmError::NotInstalled { missing });
        }
        // SAFETY: getuid has no preconditions.
        let uid = unsafe { libc::getuid() };
        if uid != 0 {
            return Err(SlurmError::NotRoot { uid });
        }
        let lock = take_lock()?;
        remove_leftovers()?;

        let dir = fresh_dir()?;
        let host = short_hostname()?;
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut cluster = Cluster {
            dir,
            partition: PARTITION.to_string(),
            host,
            cpus,
            slurmctld_pid: None,
            slurmd_pid: None,
            munged_pid: None,
            children: Vec::new(),
            _lock: lock,
        };
        // From here on an error drops `cluster`, which stops what started.
        cluster.boot()?;
        Ok(cluster)
    }

    fn boot(&mut self) -> Result<(), SlurmError> {
        for sub in ["state", "spool"] {
            fs::create_dir(self.dir.join(sub))
                .map_err(io_err(format!("creating {}", self.dir.join(sub).display())))?;
        }
        if !processes().iter().any(|p| p.name == "munged" && !p.zombie) {
            self.start_munged()?;
        }
        let conf = self.conf_path();
        let text = self.conf_text()?;
        fs::write(&conf, text).map_err(io_err(format!("writing {}", conf.display())))?;

        let ctld = self.spawn("slurmctld", &["-D", "-f"])?;
        self.slurmctld_pid = Some(ctld);
        let slurmd = self.spawn("slurmd", &["-D", "-f"])?;
        self.slurmd_pid = Some(slurmd);
        self.wait_idle()
    }

    /// `<dir>/slurm.conf`.
    pub fn conf_path(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }

    /// What a client process needs to find this cluster: `SLURM_CONF=<dir>/slurm.conf`.
    /// Set it on every child (`Command::envs`); `amb` passes it on to sbatch/squeue.
    pub fn env(&self) -> Vec<(String, String)> {
        vec![(
            "SLURM_CONF".to_string(),
            self.conf_path().to_string_lossy().into_owned(),
        )]
    }

    /// A command for a Slurm client (`sbatch`, `squeue`, ...) with [`Cluster::env`] set.
    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(which(program).unwrap_or_else(|| PathBuf::from(program)));
        c.envs(self.env());
        c
    }

    /// The last lines of slurmctld's and slurmd's logs (for a failing test's message).
    pub fn log_tail(&self) -> String {
        format!(
            "slurmctld's log ends:\n{}\nslurmd's log ends:\n{}",
            tail(&self.dir.join("slurmctld.log")),
            tail(&self.dir.join("slurmd.log"))
        )
    }

    /// The pids of the daemons this cluster started (slurmctld, slurmd, munged).
    pub fn pids(&self) -> Vec<u32> {
        self.children.iter().map(|(_, c)| c.id()).collect()
    }

    fn conf_text(&self) -> Result<String, SlurmError> {
        let meminfo =
            fs::read_to_string("/proc/meminfo").map_err(io_err("reading /proc/meminfo"))?;
        let mem_kb: u64 = meminfo
            .lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(1024 * 1024);
        let real_memory_mb = (mem_kb / 1024) * 9 / 10;
        let d = self.dir.display();
        let h = &self.host;
        // No cgroups (proctrack/linuxproc,
        // task/none), no accounting (squeue/scontrol see finished jobs for MinJobAge s),
        // MailProg=/bin/true (Debian's /usr/bin/mail is absent: an error at each start).
        let mut s = String::new();
        let _ = write!(
            s,
            "# Written by tools/tests/support/slurm.rs: a single-node test cluster.\n\
             ClusterName=ambtest\n\
             SlurmctldHost={h}\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             MpiDefault=none\n\
             MailProg=/bin/true\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\n\
             ReturnToService=2\n\
             SchedulerParameters=batch_sched_delay=0,sched_min_interval=0\n\
             MinJobAge=3600\n\
             StateSaveLocation={d}/state\n\
             SlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/slurmctld.log\n\
             SlurmdLogFile={d}/slurmd.log\n\
             NodeName={h} CPUs={cpus} RealMemory={real_memory_mb} State=UNKNOWN\n\
             PartitionName={p} Nodes={h} Default=YES MaxTime=INFINITE State=UP\n",
            cpus = self.cpus,
            p = self.partition,
        );
        Ok(s)
    }

    fn start_munged(&mut self) -> Result<(), SlurmError> {
        let (uid, gid) = munge_user()?;
        if !Path::new(MUNGE_KEY).exists() {
            let o = Command::new(which("mungekey").unwrap_or_else(|| "mungekey".into()))
                .arg("--create")
                .uid(uid)
                .gid(gid)
                .output()
                .map_err(io_err("running mungekey --create"))?;
            if !o.status.success() {
                return Err(SlurmError::Command {
                    program: "mungekey --create".into(),
                    status: o.status.to_string(),
                    stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
                });
            }
        }
        // No systemd here, so no tmpfiles.d: munged needs /run/munge owned by munge.
        let run = Path::new("/run/munge");
        if !run.is_dir() {
            fs::create_dir_all(run).map_err(io_err("creating /run/munge"))?;
        }
        std::os::unix::fs::chown(run, Some(uid), Some(gid))
            .map_err(io_err("chown munge /run/munge"))?;
        fs::set_permissions(run, fs::Permissions::from_mode(0o755))
            .map_err(io_err("chmod 755 /run/munge"))?;
        // munged checks that its log's directory is not writable by others.
        let mdir = self.dir.join("munge");
        fs::create_dir(&mdir).map_err(io_err(format!("creating {}", mdir.display())))?;
        std::os::unix::fs::chown(&mdir, Some(uid), Some(gid))
            .map_err(io_err(format!("chown munge {}", mdir.display())))?;
        fs::set_permissions(&mdir, fs::Permissions::from_mode(0o700))
            .map_err(io_err(format!("chmod 700 {}", mdir.display())))?;
        let log = mdir.join("munged.log");
        let out =
            File::create(self.dir.join("munged.out")).map_err(io_err("creating munged.out"))?;
        let err = out.try_clone().map_err(io_err("munged.out"))?;
        // munged refuses root: run it as munge, in the foreground so it is our child.
        let child = Command::new(which("munged").unwrap_or_else(|| "munged".into()))
            .arg("--foreground")
            .arg(format!("--log-file={}", log.display()))
            .uid(uid)
            .gid(gid)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .map_err(io_err("starting munged"))?;
        self.munged_pid = Some(child.id());
        self.children.push(("munged", child));
        let t0 = Instant::now();
        // A SIGKILLed munged leaves its socket file: wait until one answers.
        while std::os::unix::net::UnixStream::connect(MUNGE_SOCKET).is_err() {
            self.check_children()?;
            if t0.elapsed() > STOP_WAIT {
                return Err(SlurmError::MungeNoSocket {
                    waited_s: STOP_WAIT.as_secs(),
                    log_tail: format!("{}\n{}", tail(&log), tail(&self.dir.join("munged.out"))),
                });
            }
            sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    /// Start `daemon args <conf>` as our child, its stdout/stderr into `<dir>/<daemon>.out`.
    fn spawn(&mut self, daemon: &'static str, args: &[&str]) -> Result<u32, SlurmError> {
        let out = File::create(self.dir.join(format!("{daemon}.out")))
            .map_err(io_err(format!("creating {daemon}.out")))?;
        let err = out.try_clone().map_err(io_err(format!("{daemon}.out")))?;
        let child = Command::new(which(daemon).unwrap_or_else(|| daemon.into()))
            .args(args)
            .arg(self.conf_path())
            .env("SLURM_CONF", self.conf_path())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .map_err(io_err(format!("starting {daemon}")))?;
        let pid = child.id();
        self.children.push((daemon, child));
        Ok(pid)
    }

    /// An error naming the first of our daemons that has exited.
    fn check_children(&mut self) -> Result<(), SlurmError> {
        for (name, c) in &mut self.children {
            if let Ok(Some(status)) = c.try_wait() {
                let log = match *name {
                    "munged" => self.dir.join("munge/munged.log"),
                    n => self.dir.join(format!("{n}.log")),
                };
                return Err(SlurmError::Exited {
                    daemon: name,
                    status: status.to_string(),
                    log_tail: format!(
                        "{}\n{}",
                        tail(&log),
                        tail(&self.dir.join(format!("{name}.out")))
                    ),
                });
            }
        }
        Ok(())
    }

    fn wait_idle(&mut self) -> Result<(), SlurmError> {
        let t0 = Instant::now();
        let mut state = String::new();
        loop {
            self.check_children()?;
            if let Ok(o) = self
                .command("sinfo")
                .args(["-h", "-o", "%t"])
                .stderr(Stdio::null())
                .output()
            {
                state = String::from_utf8_lossy(&o.stdout).trim().to_string();
                if o.status.success() && state == "idle" {
                    return Ok(());
                }
            }
            if t0.elapsed() > IDLE_WAIT {
                return Err(SlurmError::NotIdle {
                    waited_s: IDLE_WAIT.as_secs(),
                    state,
                    ctld_log: tail(&self.dir.join("slurmctld.log")),
                    slurmd_log: tail(&self.dir.join("slurmd.log")),
                });
            }
            sleep(Duration::from_millis(50));
        }
    }

    /// Cancel what still runs (its slurmstepd would outlive slurmd) and wait a little.
    fn cancel_running(&self) {
        let running = || {
            self.command("squeue")
                .args(["-h", "-t", "PD,R,CG,S", "-o", "%i"])
                .stderr(Stdio::null())
                .output()
                .map(|o| !o.stdout.is_empty())
                .unwrap_or(false)
        };
        if self.slurmctld_pid.is_none() || !running() {
            return;
        }
        let _ = self
            .command("scancel")
            .args(["-p", &self.partition])
            .stderr(Stdio::null())
            .status();
        let t0 = Instant::now();
        while running() && t0.elapsed() < STOP_WAIT {
            sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        self.cancel_running();
        while let Some((_, mut child)) = self.children.pop() {
            stop_child(&mut child);
        }
        // A job scancel did not end in time would outlive slurmd with its slurmstepd.
        kill_jobs(&self.conf_path().to_string_lossy());
        let _ = fs::remove_dir_all(&self.dir);
        // The lock (an open file) is released as `_lock` drops.
    }
}

/// SIGTERM, up to [`STOP_WAIT`] for it to exit, then SIGKILL; reaped either way.
fn stop_child(child: &mut Child) {
    if let Ok(Some(_)) = child.try_wait() {
        return;
    }
    // SAFETY: kill with a pid we own (our unreaped child, so not reused).
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let t0 = Instant::now();
    while t0.elapsed() < STOP_WAIT {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// One process as /proc shows it.
#[derive(Debug, Clone)]
pub struct Proc {
    pub pid: u32,
    /// `comm`: the program's name (15 bytes at most).
    pub name: String,
    /// The arguments, joined by spaces.
    pub cmdline: String,
    pub ppid: u32,
    pub zombie: bool,
}

/// Every process on the host.
pub fn processes() -> Vec<Proc> {
    let mut out = Vec::new();
    let Ok(rd) = fs::read_dir("/proc") else {
        return out;
    };
    for e in rd.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        if let Some(p) = process(pid) {
            out.push(p);
        }
    }
    out
}

/// The process `pid`, if it exists.
pub fn process(pid: u32) -> Option<Proc> {
    let dir = PathBuf::from(format!("/proc/{pid}"));
    let stat = fs::read_to_string(dir.join("stat")).ok()?;
    // `pid (comm) S ppid ...`: comm may hold spaces and parentheses, so split at the last ')'.
    let rest: Vec<&str> = stat
        .rsplit_once(')')
        .map(|(_, rest)| rest.split_whitespace().collect())
        .unwrap_or_default();
    let zombie = rest.first().is_some_and(|s| s.starts_with(['Z', 'X']));
    let ppid = rest.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let name = fs::read_to_string(dir.join("comm"))
        .unwrap_or_default()
        .trim_end()
        .to_string();
    let cmdline = fs::read(dir.join("cmdline"))
        .map(|b| {
            b.split(|&c| c == 0)
                .filter(|a| !a.is_empty())
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_default();
    Some(Proc {
        pid,
        name,
        cmdline,
        ppid,
        zombie,
    })
}

/// Live (not zombie) slurmctld, slurmd and munged processes started by a test cluster
/// (their command line names a path under [`DIR_PREFIX`]).
pub fn our_daemons() -> Vec<Proc> {
    processes()
        .into_iter()
        .filter(|p| {
            !p.zombie
                && matches!(p.name.as_str(), "slurmctld" | "slurmd" | "munged")
                && p.cmdline.contains(DIR_PREFIX)
        })
        .collect()
}

/// Whether `pid` is a live process (a zombie is not).
pub fn alive(pid: u32) -> bool {
    process(pid).is_some_and(|p| !p.zombie)
}

/// Kill left-over daemons of ours (a crashed test's, reparented to PID 1) and their
/// directories; refuse a foreign slurmctld/slurmd. Called with the lock held, so
/// nothing under [`DIR_PREFIX`] belongs to a live cluster.
fn remove_leftovers() -> Result<(), SlurmError> {
    for p in processes() {
        if p.zombie || !matches!(p.name.as_str(), "slurmctld" | "slurmd" | "munged") {
            continue;
        }
        if p.cmdline.contains(DIR_PREFIX) {
            kill_pid(&p, libc::SIGTERM)?;
        } else if p.name != "munged" {
            return Err(SlurmError::Foreign {
                name: p.name,
                pid: p.pid,
                cmdline: p.cmdline,
            });
        }
    }
    kill_jobs(DIR_PREFIX);
    let parent = Path::new(DIR_PREFIX).parent().unwrap_or(Path::new("/tmp"));
    let stem = Path::new(DIR_PREFIX)
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    if let Ok(rd) = fs::read_dir(parent) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&stem) && e.path().is_dir() {
                let _ = fs::remove_dir_all(e.path());
            }
        }
    }
    Ok(())
}

/// The jobs of a test cluster that lost its slurmd (a crashed test's, or one scancel
/// did not end): every slurmstepd whose environment has `SLURM_CONF` under `prefix`
/// (slurmd passes its own on) and all its descendants, by pid, with SIGKILL
/// (slurmstepd ignores SIGTERM while it cannot reach slurmd). Best effort.
fn kill_jobs(prefix: &str) {
    let all = processes();
    let needle = format!("SLURM_CONF={prefix}");
    let mut doomed: Vec<&Proc> = all
        .iter()
        .filter(|p| {
            !p.zombie
                && p.name == "slurmstepd"
                && fs::read(format!("/proc/{}/environ", p.pid)).is_ok_and(|env| {
                    env.split(|&c| c == 0)
                        .any(|v| v.starts_with(needle.as_bytes()))
                })
        })
        .collect();
    // Descendants, breadth first; killed deepest first.
    let mut i = 0;
    while i < doomed.len() {
        let parent = doomed[i].pid;
        doomed.extend(all.iter().filter(|p| p.ppid == parent && !p.zombie));
        i += 1;
    }
    for p in doomed.iter().rev() {
        let _ = kill_pid(p, libc::SIGKILL);
    }
}

/// Send `first` to a process that is not our child, wait up to [`STOP_WAIT`], then
/// SIGKILL; gone or a zombie counts as stopped.
fn kill_pid(p: &Proc, first: libc::c_int) -> Result<(), SlurmError> {
    for (sig, wait) in [(first, STOP_WAIT), (libc::SIGKILL, STOP_WAIT)] {
        // SAFETY: kill has no memory preconditions; pid is a left-over daemon of ours.
        unsafe { libc::kill(p.pid as libc::pid_t, sig) };
        let t0 = Instant::now();
        while t0.elapsed() < wait {
            if !alive(p.pid) {
                return Ok(());
            }
            sleep(Duration::from_millis(10));
        }
    }
    Err(SlurmError::Unkillable {
        name: p.name.clone(),
        pid: p.pid,
    })
}

fn take_lock() -> Result<File, SlurmError> {
    let f = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(LOCK_PATH)
        .map_err(io_err(format!("opening {LOCK_PATH}")))?;
    let t0 = Instant::now();
    loop {
        // SAFETY: flock on a descriptor we own.
        if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
            return Ok(f);
        }
        let e = io::Error::last_os_error();
        if e.raw_os_error() != Some(libc::EWOULDBLOCK) && e.raw_os_error() != Some(libc::EINTR) {
            return Err(SlurmError::Io {
                what: format!("flock {LOCK_PATH}"),
                source: e,
            });
        }
        if t0.elapsed() > LOCK_WAIT {
            return Err(SlurmError::LockTimeout {
                waited_s: LOCK_WAIT.as_secs(),
            });
        }
        sleep(Duration::from_millis(100));
    }
}

fn fresh_dir() -> Result<PathBuf, SlurmError> {
    for n in 0..1000u32 {
        let dir = PathBuf::from(format!("{DIR_PREFIX}{}-{n}", std::process::id()));
        match fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io_err(format!("creating {}", dir.display()))(e)),
        }
    }
    Err(SlurmError::Io {
        what: format!("creating {DIR_PREFIX}{}-*", std::process::id()),
        source: io::Error::from(io::ErrorKind::AlreadyExists),
    })
}

fn short_hostname() -> Result<String, SlurmError> {
    let h = fs::read_to_string("/proc/sys/kernel/hostname")
        .map_err(io_err("reading /proc/sys/kernel/hostname"))?;
    Ok(h.trim()
        .split('.')
        .next()
        .unwrap_or("localhost")
        .to_string())
}

/// munge's uid and gid from /etc/passwd.
fn munge_user() -> Result<(u32, u32), SlurmError> {
    let passwd = fs::read_to_string("/etc/passwd").map_err(io_err("reading /etc/passwd"))?;
    passwd
        .lines()
        .find_map(|l| {
            let f: Vec<&str> = l.split(':').collect();
            (f.len() > 3 && f[0] == "munge")
                .then(|| Some((f[2].parse().ok()?, f[3].parse().ok()?)))
                .flatten()
        })
        .ok_or(SlurmError::NoMungeUser)
}

/// `program` on PATH, or in the sbin directories a non-root PATH often lacks.
fn which(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin", "/usr/bin"].map(PathBuf::from))
        .map(|d| d.join(program))
        .find(|p| {
            p.metadata()
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
}

/// The last 20 lines of a file (or why there are none).
fn tail(path: &Path) -> String {
    match fs::read_to_string(path) {
        Ok(s) => {
            let lines: Vec<&str> = s.lines().collect();
            lines[lines.len().saturating_sub(20)..].join("\n")
        }
        Err(e) => format!("({}: {e})", path.display()),
    }
}
