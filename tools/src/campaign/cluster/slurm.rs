//! The Slurm client side: `sbatch` to submit, `scontrol -o show job` to read a job's
//! (or a job array's) state, `scancel`. The commands are found on `PATH` and inherit
//! the environment (`SLURM_CONF` names a cluster's configuration). Facts measured on
//! Slurm 22.05 (Debian 12): `../shared/notes/slurm-local.md`.

use std::process::Command;

/// A Slurm command that could not be run or failed.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error(
        "`{cmd}` not found on PATH: submit from a Slurm login node (Debian: apt install slurm-client), or run the shards yourself with --shard I/N"
    )]
    NotFound { cmd: &'static str },
    #[error("`{cmd}` failed{}: {stderr}", code.map_or(String::new(), |c| format!(" (exit {c})")))]
    Failed {
        cmd: String,
        code: Option<i32>,
        stderr: String,
    },
    #[error("`{cmd}`: cannot read its answer `{output}`")]
    Answer { cmd: String, output: String },
}

fn run(cmd: &'static str, args: &[String]) -> Result<std::process::Output, SlurmError> {
    Command::new(cmd).args(args).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            SlurmError::NotFound { cmd }
        } else {
            SlurmError::Failed {
                cmd: cmd.to_string(),
                code: None,
                stderr: e.to_string(),
            }
        }
    })
}

fn line(cmd: &str, args: &[String]) -> String {
    std::iter::once(cmd.to_string())
        .chain(args.iter().cloned())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Whether `sbatch` can be run here.
pub fn available() -> bool {
    Command::new("sbatch")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// `sbatch --parsable ARGS… SCRIPT`: the new job's id.
pub fn sbatch(args: &[String]) -> Result<String, SlurmError> {
    let mut a = vec!["--parsable".to_string()];
    a.extend(args.iter().cloned());
    let o = run("sbatch", &a)?;
    let out = String::from_utf8_lossy(&o.stdout).trim().to_string();
    if !o.status.success() {
        return Err(SlurmError::Failed {
            cmd: line("sbatch", &a),
            code: o.status.code(),
            stderr: String::from_utf8_lossy(&o.stderr).trim().to_string(),
        });
    }
    // `<id>` or `<id>;<cluster>`.
    let id = out.split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(SlurmError::Answer {
            cmd: line("sbatch", &a),
            output: out,
        });
    }
    Ok(id.to_string())
}

/// `scancel IDS…`.
pub fn cancel(ids: &[String]) -> Result<(), SlurmError> {
    let o = run("scancel", ids)?;
    if !o.status.success() {
        return Err(SlurmError::Failed {
            cmd: line("scancel", ids),
            code: o.status.code(),
            stderr: String::from_utf8_lossy(&o.stderr).trim().to_string(),
        });
    }
    Ok(())
}

/// One job record as `scontrol -o show job` gives it: a plain job, one task of an
/// array, or the array's record of its tasks not yet started (`array_tasks` a range).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JobRecord {
    pub job_id: String,
    pub array_job_id: Option<String>,
    /// The tasks the record stands for (one, or the pending ones).
    pub array_tasks: Vec<usize>,
    /// `PENDING`, `RUNNING`, `COMPLETED`, `FAILED`, `CANCELLED`, `TIMEOUT`, …
    pub state: String,
    pub reason: String,
    /// The script's exit code and the signal that ended it.
    pub exit_code: Option<(i32, i32)>,
}

impl JobRecord {
    /// The job will not run or change any more.
    pub fn ended(&self) -> bool {
        ended(&self.state)
    }

    /// Ended and succeeded.
    pub fn completed(&self) -> bool {
        self.state == "COMPLETED"
    }

    /// The state with its reason or exit code, for a person.
    pub fn describe(&self) -> String {
        let mut s = self.state.clone();
        match self.exit_code {
            Some((c, sig)) if self.ended() && (c != 0 || sig != 0) => {
                s.push_str(&format!(" (exit {c}"));
                if sig != 0 {
                    s.push_str(&format!(", signal {sig}"));
                }
                s.push(')');
            }
            _ => {}
        }
        if !self.reason.is_empty() && self.reason != "None" && !self.completed() {
            s.push_str(&format!(": {}", self.reason));
        }
        s
    }
}

/// Whether a job state is final.
pub fn ended(state: &str) -> bool {
    matches!(
        state,
        "COMPLETED"
            | "FAILED"
            | "CANCELLED"
            | "TIMEOUT"
            | "OUT_OF_MEMORY"
            | "NODE_FAIL"
            | "BOOT_FAIL"
            | "DEADLINE"
            | "PREEMPTED"
            | "SPECIAL_EXIT"
    )
}

/// Task ids of an `ArrayTaskId=` value: `3`, `1-3`, `2,5`, `1-9:2`, `1-3%2`.
pub fn task_ids(s: &str) -> Vec<usize> {
    let s = s.split('%').next().unwrap_or("");
    let mut v = Vec::new();
    for part in s.split(',') {
        let (range, step) = match part.split_once(':') {
            Some((r, st)) => (r, st.parse().unwrap_or(1usize).max(1)),
            None => (part, 1),
        };
        match range.split_once('-') {
            Some((a, b)) => {
                if let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>()) {
                    // A task range is bounded by Slurm's MaxArraySize (default 1001).
                    v.extend((a..=b.min(a + 1_000_000)).step_by(step));
                }
            }
            None => v.extend(range.parse::<usize>().ok()),
        }
    }
    v
}

/// Parse `scontrol -o show job` output: one record per line of `Key=Value` fields.
pub fn parse_records(text: &str) -> Vec<JobRecord> {
    text.lines()
        .filter(|l| l.contains("JobId="))
        .map(|l| {
            let get = |k: &str| {
                l.split_whitespace()
                    .find_map(|f| f.strip_prefix(k).and_then(|r| r.strip_prefix('=')))
                    .map(str::to_string)
            };
            JobRecord {
                job_id: get("JobId").unwrap_or_default(),
                array_job_id: get("ArrayJobId"),
                array_tasks: get("ArrayTaskId").map(|t| task_ids(&t)).unwrap_or_default(),
                state: get("JobState").unwrap_or_default(),
                reason: get("Reason").unwrap_or_default(),
                exit_code: get("ExitCode").and_then(|e| {
                    let (a, b) = e.split_once(':')?;
                    Some((a.parse().ok()?, b.parse().ok()?))
                }),
            }
        })
        .collect()
}

/// The records of job `id` (every task of an array). `Ok(None)`: the scheduler no
/// longer knows the job (it ended more than `MinJobAge` ago).
pub fn show_job(id: &str) -> Result<Option<Vec<JobRecord>>, SlurmError> {
    let args = vec![
        "-o".to_string(),
        "show".into(),
        "job".into(),
        id.to_string(),
    ];
    let o = run("scontrol", &args)?;
    let err = String::from_utf8_lossy(&o.stderr);
    if !o.status.success() {
        if err.contains("Invalid job id") {
            return Ok(None);
        }
        return Err(SlurmError::Failed {
            cmd: line("scontrol", &args),
            code: o.status.code(),
            stderr: err.trim().to_string(),
        });
    }
    Ok(Some(parse_records(&String::from_utf8_lossy(&o.stdout))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_ranges() {
        assert_eq!(task_ids("3"), vec![3]);
        assert_eq!(task_ids("1-3"), vec![1, 2, 3]);
        assert_eq!(task_ids("2,5"), vec![2, 5]);
        assert_eq!(task_ids("1-9:4"), vec![1, 5, 9]);
        assert_eq!(task_ids("1-3%2"), vec![1, 2, 3]);
        assert_eq!(task_ids("x"), Vec::<usize>::new());
    }

    #[test]
    fn scontrol_records() {
        // Slurm 22.05's one-line records (fields trimmed): an array with task 1 done,
        // task 2 failed, task 3 pending behind it; and a held merge.
        let t = "JobId=8 ArrayJobId=7 ArrayTaskId=1 JobName=amb JobState=COMPLETED Reason=None Dependency=(null) ExitCode=0:0\n\
                 JobId=9 ArrayJobId=7 ArrayTaskId=2 JobName=amb JobState=FAILED Reason=NonZeroExitCode Dependency=(null) ExitCode=2:0\n\
                 JobId=7 ArrayJobId=7 ArrayTaskId=3-4 JobName=amb JobState=PENDING Reason=Resources ExitCode=0:0\n\
                 JobId=10 JobName=merge JobState=PENDING Reason=DependencyNeverSatisfied ExitCode=0:0\n";
        let r = parse_records(t);
        assert_eq!(r.len(), 4);
        assert_eq!(r[1].array_tasks, vec![2]);
        assert_eq!(r[1].exit_code, Some((2, 0)));
        assert_eq!(r[1].describe(), "FAILED (exit 2): NonZeroExitCode");
        assert!(r[1].ended() && !r[1].completed());
        assert_eq!(r[2].array_tasks, vec![3, 4]);
        assert!(!r[2].ended());
        assert_eq!(r[3].array_job_id, None);
        assert_eq!(r[3].describe(), "PENDING: DependencyNeverSatisfied");
        assert_eq!(r[0].describe(), "COMPLETED");
    }
}
