//! Campaigns on a cluster: `amb campaign submit` splits a campaign into the shards of
//! a Slurm job array, one task per shard (`--shard auto/N` into `DIR/shards/<i>`), and
//! a merge job after them (`--dependency=afterok`) that writes the merged summary into
//! `DIR`. The submission is recorded in `DIR/cluster.json` (what was submitted, each
//! attempt's job ids); `amb campaign status DIR` reads it with the shards' folders and
//! the scheduler; `--retry-failed DIR` submits again the shards with runs not done.
//!
//! ```text
//! DIR/cluster.json            the submission (this module's Submission)
//! DIR/campaign.json           DIR belongs to the campaign (out_dir)
//! DIR/slurm/array.sbatch      the array, re-submittable by hand
//! DIR/slurm/merge.sbatch      the merge
//! DIR/slurm/logs/             array-<job>_<task>.out, merge-<job>.out
//! DIR/shards/<i>/             shard i: runs/<id>/, summary.json
//! DIR/summary.{json,csv}      the merged summary, points.csv
//! ```
//!
//! | module | idea |
//! |---|---|
//! | [`slurm`] | the Slurm commands: sbatch, scontrol, scancel, and their answers |
//! | [`scripts`] | the two batch scripts |
//! | [`status`] | per shard and per run: queued, running, done, failed (why) |

pub mod scripts;
pub mod slurm;
pub mod status;

use super::out_dir::{self, OutDirError};
use super::spec::Campaign;
use crate::output::{write_atomic, OutputError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The submission record in the campaign's folder.
pub const SUBMISSION_FILE: &str = "cluster.json";

/// How the shards are to be run (`amb campaign submit`'s options).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SubmitOptions {
    pub shards: usize,
    pub partition: Option<String>,
    /// Slurm's time limit of a task (`HH:MM:SS`, `D-HH:MM:SS`, minutes …).
    pub time: Option<String>,
    pub cpus_per_task: usize,
    /// More sbatch options, passed to both sbatch calls.
    pub sbatch_args: Vec<String>,
    pub run_timeout_s: f64,
    pub record_compression: String,
}

/// One submission of (some of) the shards and the merge.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Attempt {
    pub array_job: String,
    pub merge_job: String,
    /// The shards this attempt runs (1-based).
    pub shards: Vec<usize>,
    /// When it was submitted, s since the Unix epoch.
    pub submitted_unix_s: f64,
}

/// `DIR/cluster.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Submission {
    pub scheduler: String,
    pub campaign: String,
    /// The campaign file, absolute.
    pub spec: PathBuf,
    /// The `amb` binary the tasks run, absolute.
    pub exe: PathBuf,
    /// The submission folder, absolute.
    pub out: PathBuf,
    pub shards: usize,
    /// Runs of the campaign.
    pub runs: usize,
    pub options: SubmitOptions,
    pub attempts: Vec<Attempt>,
}

/// Why a submission, its status or a retry cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum ClusterError {
    #[error("--scheduler `{0}`: only `slurm` is supported (Kubernetes Indexed Jobs: see docs/cluster.md, --shard auto/N)")]
    Scheduler(String),
    #[error("{0}")]
    Option(String),
    #[error("{0}")]
    Campaign(String),
    #[error(transparent)]
    Plan(#[from] super::plan::PlanError),
    #[error(transparent)]
    OutDir(#[from] OutDirError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Slurm(#[from] slurm::SlurmError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a submission folder ({SUBMISSION_FILE}: {reason}); `amb campaign submit` makes one", dir.display())]
    NoSubmission { dir: PathBuf, reason: String },
    #[error("{}: jobs of the last attempt are still queued or running ({jobs}); wait for them (amb campaign status --wait) or scancel them", dir.display())]
    Active { dir: PathBuf, jobs: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ClusterError + '_ {
    move |source| ClusterError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl Submission {
    /// Read `dir/cluster.json`.
    pub fn read(dir: &Path) -> Result<Submission, ClusterError> {
        let p = dir.join(SUBMISSION_FILE);
        let no = |reason: String| ClusterError::NoSubmission {
            dir: dir.to_path_buf(),
            reason,
        };
        let b = std::fs::read(&p).map_err(|e| no(e.to_string()))?;
        serde_json::from_slice(&b).map_err(|e| no(e.to_string()))
    }

    fn write(&self) -> Result<(), ClusterError> {
        let j =
            serde_json::to_vec_pretty(self).map_err(|e| io(&self.out)(std::io::Error::other(e)))?;
        write_atomic(&self.out.join(SUBMISSION_FILE), &j)?;
        Ok(())
    }

    /// Shard `i`'s folder.
    pub fn shard_dir(&self, i: usize) -> PathBuf {
        self.out.join("shards").join(i.to_string())
    }

    pub fn array_script(&self) -> PathBuf {
        self.out.join("slurm").join("array.sbatch")
    }

    pub fn merge_script(&self) -> PathBuf {
        self.out.join("slurm").join("merge.sbatch")
    }
}

/// Paths go into `#SBATCH` lines, which Slurm splits at white space and where `%` is
/// a pattern: such paths are refused.
fn sbatch_safe(p: &Path, what: &str) -> Result<(), ClusterError> {
    let s = p.display().to_string();
    if s.chars().any(|c| c.is_whitespace() || c == '%' || c == '"') {
        return Err(ClusterError::Option(format!(
            "{what} `{s}`: a path with white space, `%` or `\"` cannot go into an #SBATCH line; choose another"
        )));
    }
    Ok(())
}

fn check_options(o: &SubmitOptions, runs: usize) -> Result<(), ClusterError> {
    let bad = |m: String| Err(ClusterError::Option(m));
    if o.shards == 0 || o.shards > runs {
        return bad(format!(
            "--shards {}: between 1 and the campaign's {runs} runs",
            o.shards
        ));
    }
    if o.cpus_per_task == 0 || o.cpus_per_task > 64 {
        return bad(format!(
            "--cpus-per-task {}: between 1 and 64 (a task runs that many runs at a time)",
            o.cpus_per_task
        ));
    }
    if let Some(t) = &o.time {
        let ok = !t.is_empty()
            && t.chars()
                .all(|c| c.is_ascii_digit() || c == ':' || c == '-')
            && t.chars().next().is_some_and(|c| c.is_ascii_digit());
        if !ok {
            return bad(format!(
                "--time `{t}`: Slurm's form, e.g. 01:30:00, 2-00:00:00 or 90 (minutes)"
            ));
        }
    }
    if let Some(p) = &o.partition {
        if p.is_empty() || p.chars().any(|c| c.is_whitespace() || c == '\'') {
            return bad(format!("--partition `{p}`: one partition name"));
        }
    }
    for a in &o.sbatch_args {
        for own in [
            "--array",
            "--dependency",
            "-d",
            "--parsable",
            "--wrap",
            "--output",
            "-o",
        ] {
            if a == own || a.starts_with(&format!("{own}=")) {
                return bad(format!(
                    "--sbatch-arg `{a}`: amb campaign submit sets {own} itself"
                ));
            }
        }
        if !a.starts_with('-') {
            return bad(format!(
                "--sbatch-arg `{a}`: one sbatch option, as --sbatch-arg=--account=lab"
            ));
        }
    }
    if o.run_timeout_s.is_nan() || o.run_timeout_s <= 0.0 {
        return bad("--run-timeout must be positive".into());
    }
    Ok(())
}

fn now_unix_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn absolute(p: &Path, what: &str) -> Result<PathBuf, ClusterError> {
    std::fs::canonicalize(p)
        .map_err(|e| ClusterError::Option(format!("{what} {}: {e}", p.display())))
}

/// Submit the array of `shards` and the merge for `s` (`shards`: 1-based).
fn submit_attempt(
    s: &mut Submission,
    shards: &[usize],
    args: &[String],
) -> Result<Attempt, ClusterError> {
    let list = shards
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let mut a: Vec<String> = args.to_vec();
    a.push(format!("--array={list}"));
    a.push(s.array_script().display().to_string());
    let array_job = slurm::sbatch(&a)?;
    let mut m: Vec<String> = args.to_vec();
    m.push(format!("--dependency=afterok:{array_job}"));
    m.push(s.merge_script().display().to_string());
    let merge_job = match slurm::sbatch(&m) {
        Ok(id) => id,
        Err(e) => {
            // No array without its merge.
            let _ = slurm::cancel(std::slice::from_ref(&array_job));
            return Err(e.into());
        }
    };
    let at = Attempt {
        array_job,
        merge_job,
        shards: shards.to_vec(),
        submitted_unix_s: now_unix_s(),
    };
    s.attempts.push(at.clone());
    s.write()?;
    Ok(at)
}

/// `amb campaign submit SPEC --out DIR`: check the campaign as a run would, take the
/// folders, write the scripts, submit the array and the merge.
pub fn submit(
    spec: &Path,
    out: &Path,
    o: SubmitOptions,
    overwrite: bool,
) -> Result<Submission, ClusterError> {
    let c = Campaign::load(spec).map_err(ClusterError::Campaign)?;
    let runs = c.run_count();
    check_options(&o, runs)?;
    // Every run generated, each set's first run built: a bad campaign is refused now,
    // not when its task starts.
    let plan = super::plan::plan(&c, None)?;
    // Every path that goes into the scripts, checked before anything is written.
    let out_abs = std::path::absolute(out)
        .map_err(|e| ClusterError::Option(format!("--out {}: {e}", out.display())))?;
    let exe = std::env::current_exe()
        .and_then(std::fs::canonicalize)
        .map_err(|e| ClusterError::Option(format!("the amb binary: {e}")))?;
    let spec_abs = absolute(spec, "the campaign file")?;
    for (p, what) in [
        (&out_abs, "--out"),
        (&exe, "the amb binary"),
        (&spec_abs, "the campaign file"),
    ] {
        sbatch_safe(p, what)?;
    }
    if !slurm::available() {
        return Err(slurm::SlurmError::NotFound { cmd: "sbatch" }.into());
    }
    if overwrite && out.join(SUBMISSION_FILE).is_file() {
        clear_submission(out)?;
    }
    out_dir::claim(out, &c.file.campaign.name, &c.path, false, overwrite, false)?;
    // Now that it exists: without `..` or links.
    let out_abs = absolute(&out_abs, "--out")?;
    sbatch_safe(&out_abs, "--out")?;
    crate::output::check_space(out, plan.bytes_estimate)?;
    let mut s = Submission {
        scheduler: "slurm".into(),
        campaign: c.file.campaign.name.clone(),
        spec: spec_abs,
        exe,
        out: out_abs,
        shards: o.shards,
        runs,
        options: o,
        attempts: Vec::new(),
    };
    for i in 1..=s.shards {
        out_dir::claim(&s.shard_dir(i), &s.campaign, &s.spec, true, false, false)?;
    }
    let logs = s.out.join("slurm").join("logs");
    std::fs::create_dir_all(&logs).map_err(io(&logs))?;
    write_atomic(&s.array_script(), scripts::array(&s).as_bytes())?;
    write_atomic(&s.merge_script(), scripts::merge(&s).as_bytes())?;
    s.write()?;
    let all: Vec<usize> = (1..=s.shards).collect();
    let args = s.options.sbatch_args.clone();
    submit_attempt(&mut s, &all, &args)?;
    Ok(s)
}

/// Remove what a submission wrote (for `--overwrite`); refused while its jobs run.
fn clear_submission(out: &Path) -> Result<(), ClusterError> {
    let s = Submission::read(out)?;
    if let Some(active) = active_jobs(&s)? {
        return Err(ClusterError::Active {
            dir: out.to_path_buf(),
            jobs: active,
        });
    }
    for d in ["shards", "slurm"] {
        match std::fs::remove_dir_all(out.join(d)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&out.join(d))(e)),
            _ => {}
        }
    }
    std::fs::remove_file(out.join(SUBMISSION_FILE)).map_err(io(&out.join(SUBMISSION_FILE)))
}

/// The last attempt's jobs that have not ended, as text (`None`: all ended or
/// forgotten).
fn active_jobs(s: &Submission) -> Result<Option<String>, ClusterError> {
    let Some(at) = s.attempts.last() else {
        return Ok(None);
    };
    let mut active = Vec::new();
    for id in [&at.array_job, &at.merge_job] {
        if let Some(recs) = slurm::show_job(id)? {
            for r in recs.iter().filter(|r| !r.ended()) {
                active.push(format!("{} {}", r.job_id, r.state));
            }
        }
    }
    Ok((!active.is_empty()).then(|| active.join(", ")))
}

/// What a retry submitted (`None`: nothing to retry).
#[derive(Debug, Clone, Serialize)]
pub struct Retry {
    pub attempt: Option<Attempt>,
    /// The runs to be run again: (campaign index, id).
    pub runs: Vec<(usize, String)>,
}

/// `amb campaign submit --retry-failed DIR`: submit again the shards that have a run
/// not done (failed, or never finished); each task runs only those runs (`--resume`
/// keeps the finished ones), then the merge. `args`: the sbatch options of this
/// attempt (`None`: those of the submission).
pub fn retry_failed(
    dir: &Path,
    args: Option<Vec<String>>,
) -> Result<(Submission, Retry), ClusterError> {
    let mut s = Submission::read(dir)?;
    if let Some(active) = active_jobs(&s)? {
        return Err(ClusterError::Active {
            dir: dir.to_path_buf(),
            jobs: active,
        });
    }
    let st = status::of(&s, true)?;
    let runs: Vec<(usize, String)> = st
        .runs
        .iter()
        .filter(|r| r.state != status::RunState::Done)
        .map(|r| (r.index, r.id.clone()))
        .collect();
    let mut shards: Vec<usize> = runs.iter().map(|(k, _)| k % s.shards + 1).collect();
    shards.sort_unstable();
    shards.dedup();
    // Every run done but the merge failed or never ran: the merge alone, as a job
    // without dependency (an array of no tasks cannot be submitted).
    if shards.is_empty() {
        if st.merged.as_ref().is_some_and(|m| m.complete) {
            return Ok((
                s,
                Retry {
                    attempt: None,
                    runs,
                },
            ));
        }
        let mut m = args.unwrap_or_else(|| s.options.sbatch_args.clone());
        m.push(s.merge_script().display().to_string());
        let merge_job = slurm::sbatch(&m)?;
        let at = Attempt {
            array_job: String::new(),
            merge_job,
            shards: Vec::new(),
            submitted_unix_s: now_unix_s(),
        };
        s.attempts.push(at.clone());
        s.write()?;
        return Ok((
            s,
            Retry {
                attempt: Some(at),
                runs,
            },
        ));
    }
    let args = args.unwrap_or_else(|| s.options.sbatch_args.clone());
    check_options(
        &SubmitOptions {
            sbatch_args: args.clone(),
            ..s.options.clone()
        },
        s.runs,
    )?;
    let at = submit_attempt(&mut s, &shards, &args)?;
    Ok((
        s,
        Retry {
            attempt: Some(at),
            runs,
        },
    ))
}

/// Poll the scheduler until the last attempt's jobs have all ended; `progress` is told
/// each status that differs from the one before. Returns the final status.
pub fn wait(
    s: &Submission,
    poll: Duration,
    progress: &mut dyn FnMut(&status::Status),
) -> Result<status::Status, ClusterError> {
    let mut last = String::new();
    loop {
        let st = status::of(s, true)?;
        let line = st.counts_line();
        if line != last {
            progress(&st);
            last = line;
        }
        if st.ended() {
            return Ok(st);
        }
        if crate::rig_link::signals::stop_requested() {
            return Ok(st);
        }
        std::thread::sleep(poll);
    }
}
