//! Where a submission stands, per shard and per run: queued, running, done or failed
//! (with the reason), from the shards' folders (`runs/<id>/outcome.json`, the shard's
//! `summary.json`) and, when the scheduler still knows the jobs, from
//! `scontrol show job` (a task that failed, ran out of time or was cancelled; a merge
//! that failed or whose dependency can never be met).

use super::slurm::{self, JobRecord};
use super::{Attempt, ClusterError, Submission};
use crate::campaign::outcome::{CampaignSummary, Outcome};
use crate::campaign::spec::Campaign;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunState {
    Queued,
    Running,
    Done,
    Failed,
}

impl RunState {
    pub fn name(self) -> &'static str {
        match self {
            RunState::Queued => "queued",
            RunState::Running => "running",
            RunState::Done => "done",
            RunState::Failed => "failed",
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RunStatus {
    pub index: usize,
    pub id: String,
    pub shard: usize,
    pub state: RunState,
    pub reason: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ShardStatus {
    pub index: usize,
    pub dir: PathBuf,
    pub state: RunState,
    /// The shard's array task as the scheduler reports it (last attempt with it).
    pub task: Option<JobRecord>,
    pub runs: usize,
    pub done: usize,
    pub running: usize,
    pub queued: usize,
    pub failed: usize,
}

/// The merged summary in the submission folder.
#[derive(Debug, Clone, Serialize)]
pub struct MergedStatus {
    pub runs: usize,
    pub failed: usize,
    /// Written after the last attempt was submitted.
    pub fresh: bool,
    /// Fresh, every run of the campaign in it, none failed.
    pub complete: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Status {
    pub campaign: String,
    pub dir: PathBuf,
    pub attempts: usize,
    pub last_attempt: Option<Attempt>,
    /// Why the scheduler was not asked or could not answer (states from the folders).
    pub scheduler_note: Option<String>,
    pub shards: Vec<ShardStatus>,
    pub runs: Vec<RunStatus>,
    pub merge: Option<JobRecord>,
    pub merged: Option<MergedStatus>,
}

impl Status {
    fn count(&self, s: RunState) -> usize {
        self.runs.iter().filter(|r| r.state == s).count()
    }

    /// Every job of the last attempt has ended (or the scheduler cannot tell).
    pub fn ended(&self) -> bool {
        if self.scheduler_note.is_some() {
            return true;
        }
        let Some(at) = &self.last_attempt else {
            return true;
        };
        let tasks_ended = self
            .shards
            .iter()
            .filter(|s| at.shards.contains(&s.index))
            .all(|s| s.task.as_ref().is_none_or(JobRecord::ended));
        tasks_ended
            && self
                .merge
                .as_ref()
                .is_none_or(|m| m.ended() || m.reason == "DependencyNeverSatisfied")
    }

    /// Every run done and the merged summary complete.
    pub fn complete(&self) -> bool {
        self.count(RunState::Done) == self.runs.len()
            && self.merged.as_ref().is_some_and(|m| m.complete)
    }

    /// One line of counts, for progress.
    pub fn counts_line(&self) -> String {
        format!(
            "{} runs: {} done, {} running, {} queued, {} failed; merge {}",
            self.runs.len(),
            self.count(RunState::Done),
            self.count(RunState::Running),
            self.count(RunState::Queued),
            self.count(RunState::Failed),
            match (&self.merge, &self.merged) {
                (_, Some(m)) if m.fresh && m.complete => "done".to_string(),
                (Some(j), _) => j.describe(),
                (None, Some(m)) if m.fresh => format!("wrote {} runs, {} failed", m.runs, m.failed),
                (None, _) => "not known to the scheduler".to_string(),
            }
        )
    }

    /// The status as a person reads it: per shard, then the runs not done.
    pub fn text(&self) -> String {
        let mut t = format!(
            "campaign {} in {} ({} attempt(s))\n",
            self.campaign,
            self.dir.display(),
            self.attempts
        );
        if let Some(n) = &self.scheduler_note {
            t.push_str(&format!("note: {n}\n"));
        }
        for s in &self.shards {
            t.push_str(&format!(
                "shard {:>3}: {:<7} {} runs: {} done, {} running, {} queued, {} failed{}\n",
                s.index,
                s.state.name(),
                s.runs,
                s.done,
                s.running,
                s.queued,
                s.failed,
                s.task
                    .as_ref()
                    .map_or(String::new(), |j| format!("; task {}", j.describe()))
            ));
        }
        for r in self.runs.iter().filter(|r| r.state != RunState::Done) {
            t.push_str(&format!(
                "run {:>4} {} (shard {}): {}{}\n",
                r.index,
                r.id,
                r.shard,
                r.state.name(),
                r.reason
                    .as_ref()
                    .map_or(String::new(), |w| format!(": {w}"))
            ));
        }
        t.push_str(&self.counts_line());
        t.push('\n');
        t
    }
}

fn mtime_unix_s(p: &Path) -> Option<f64> {
    let m = std::fs::metadata(p).ok()?.modified().ok()?;
    Some(m.duration_since(std::time::UNIX_EPOCH).ok()?.as_secs_f64())
}

fn read_json<T: serde::de::DeserializeOwned>(p: &Path) -> Option<T> {
    serde_json::from_slice(&std::fs::read(p).ok()?).ok()
}

/// The status of submission `s`; `ask`: ask the scheduler too.
pub fn of(s: &Submission, ask: bool) -> Result<Status, ClusterError> {
    let c = Campaign::load(&s.spec).map_err(ClusterError::Campaign)?;
    let plans = c.expand();
    // Per shard, the last attempt that ran it, and its task's record.
    let mut note = (!ask).then(|| "the scheduler was not asked".to_string());
    let mut jobs: HashMap<String, Option<Vec<JobRecord>>> = HashMap::new();
    let mut ask_job = |id: &str, note: &mut Option<String>| -> Option<Vec<JobRecord>> {
        if note.is_some() || id.is_empty() {
            return None;
        }
        if let Some(v) = jobs.get(id) {
            return v.clone();
        }
        match slurm::show_job(id) {
            Ok(v) => {
                jobs.insert(id.to_string(), v.clone());
                v
            }
            Err(e) => {
                *note = Some(format!("{e}; the states are from the folders only"));
                None
            }
        }
    };
    let mut shards = Vec::new();
    let mut runs = Vec::new();
    for i in 1..=s.shards {
        let at = s.attempts.iter().rev().find(|a| a.shards.contains(&i));
        let task = at.and_then(|a| {
            ask_job(&a.array_job, &mut note)?
                .into_iter()
                .find(|r| r.array_tasks.contains(&i))
        });
        let since = at.map_or(0.0, |a| a.submitted_unix_s);
        let dir = s.shard_dir(i);
        let summary: Option<CampaignSummary> = read_json(&dir.join("summary.json"));
        let summary_fresh = mtime_unix_s(&dir.join("summary.json")).is_some_and(|t| t >= since);
        let active = task.as_ref().is_some_and(|t| !t.ended());
        let running = task.as_ref().is_some_and(|t| t.state == "RUNNING");
        let log = at.map(|a| {
            s.out
                .join("slurm")
                .join("logs")
                .join(format!("array-{}_{i}.out", a.array_job))
        });
        let mut sh = ShardStatus {
            index: i,
            dir: dir.clone(),
            state: RunState::Done,
            task: task.clone(),
            runs: 0,
            done: 0,
            running: 0,
            queued: 0,
            failed: 0,
        };
        for p in plans.iter().filter(|p| p.index % s.shards == i - 1) {
            let rd = dir.join("runs").join(&p.id);
            let oc_path = rd.join("outcome.json");
            let outcome: Option<Outcome> = read_json(&oc_path);
            let oc_fresh = mtime_unix_s(&oc_path).is_some_and(|t| t >= since);
            let row = summary
                .as_ref()
                .and_then(|s| s.runs.iter().find(|r| r.index == p.index && r.id == p.id));
            let failed_why = |o: &Outcome| {
                Some(
                    o.error
                        .clone()
                        .unwrap_or_else(|| "failed, no reason recorded".into()),
                )
            };
            let (state, reason) = match (&outcome, active) {
                (Some(o), _) if o.ok => (RunState::Done, None),
                (Some(o), true) if oc_fresh => (RunState::Failed, failed_why(o)),
                (_, true) => {
                    let started = mtime_unix_s(&rd.join("rig.toml")).is_some_and(|t| t >= since);
                    if running && started {
                        (RunState::Running, None)
                    } else {
                        (
                            RunState::Queued,
                            task.as_ref().map(|t| format!("task {}", t.describe())),
                        )
                    }
                }
                (Some(o), false) => (RunState::Failed, failed_why(o)),
                (None, false) => match (row, &task) {
                    (Some(r), _) if summary_fresh || task.is_none() => {
                        (RunState::Failed, failed_why(r))
                    }
                    (_, Some(t)) if !t.completed() => (
                        RunState::Failed,
                        Some(format!(
                            "the shard's task ended {} before the run finished{}",
                            t.describe(),
                            log.as_ref()
                                .map_or(String::new(), |l| format!("; see {}", l.display()))
                        )),
                    ),
                    (_, Some(_)) => (
                        RunState::Failed,
                        Some("the shard's task completed without a result for this run".into()),
                    ),
                    (_, None) if at.is_none() => (
                        RunState::Failed,
                        Some("no attempt has run its shard".into()),
                    ),
                    (_, None) => (
                        RunState::Failed,
                        Some(format!(
                            "no result, and the scheduler no longer knows its task{}",
                            log.as_ref()
                                .map_or(String::new(), |l| format!("; see {}", l.display()))
                        )),
                    ),
                },
            };
            sh.runs += 1;
            match state {
                RunState::Done => sh.done += 1,
                RunState::Running => sh.running += 1,
                RunState::Queued => sh.queued += 1,
                RunState::Failed => sh.failed += 1,
            }
            runs.push(RunStatus {
                index: p.index,
                id: p.id.clone(),
                shard: i,
                state,
                reason,
            });
        }
        sh.state = if sh.running > 0 {
            RunState::Running
        } else if sh.queued > 0 {
            RunState::Queued
        } else if sh.failed > 0 {
            RunState::Failed
        } else {
            RunState::Done
        };
        shards.push(sh);
    }
    runs.sort_by_key(|r| r.index);
    let last = s.attempts.last().cloned();
    let merge = last.as_ref().and_then(|a| {
        ask_job(&a.merge_job, &mut note)?
            .into_iter()
            .find(|r| r.job_id == a.merge_job)
    });
    let since = last.as_ref().map_or(0.0, |a| a.submitted_unix_s);
    let sp = s.out.join("summary.json");
    let merged = read_json::<CampaignSummary>(&sp).map(|m| {
        let fresh = mtime_unix_s(&sp).is_some_and(|t| t >= since);
        MergedStatus {
            runs: m.runs.len(),
            failed: m.failed,
            fresh,
            complete: fresh && m.failed == 0 && m.runs.len() == s.runs,
        }
    });
    Ok(Status {
        campaign: s.campaign.clone(),
        dir: s.out.clone(),
        attempts: s.attempts.len(),
        last_attempt: last,
        scheduler_note: note,
        shards,
        runs,
        merge,
        merged,
    })
}
