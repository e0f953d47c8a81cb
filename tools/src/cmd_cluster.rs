//! `amb campaign submit`, `amb campaign status` and `amb campaign merge`: a campaign on
//! a cluster (docs/cluster.md). The work is in [`crate::campaign::cluster`] and
//! [`crate::campaign::merge`]; this is the command line and what it prints.

use crate::campaign::cluster::{self, status::Status, Submission, SubmitOptions};
use crate::rig_link::exit::CommandError;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct SubmitArgs {
    /// Campaign file (configs/campaigns/*.toml).
    #[arg(
        required_unless_present = "retry_failed",
        conflicts_with = "retry_failed"
    )]
    pub spec: Option<PathBuf>,
    /// Submission folder, on a filesystem every node sees: slurm/ (scripts, logs),
    /// shards/<i>/, and the merged summary.
    #[arg(long, required_unless_present = "retry_failed")]
    pub out: Option<PathBuf>,
    /// The scheduler (only `slurm`).
    #[arg(long, default_value = "slurm")]
    pub scheduler: String,
    /// Array tasks: run k goes to shard k mod N + 1.
    #[arg(long, default_value_t = 1)]
    pub shards: usize,
    /// Slurm partition (default: the cluster's default).
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm time limit of each task and of the merge (HH:MM:SS, D-HH:MM:SS, minutes).
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs per task; a task runs that many runs at a time.
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
    /// Another sbatch option for both jobs (repeat it): --sbatch-arg=--account=lab.
    /// With --retry-failed: replaces the submission's.
    #[arg(long, allow_hyphen_values = true)]
    pub sbatch_arg: Vec<String>,
    /// Wait for the jobs (polling scontrol); exit 1 when a task or the merge failed or
    /// a run failed.
    #[arg(long)]
    pub wait: bool,
    /// Submit again, into the submission folder DIR, the shards with runs that failed or
    /// never finished: only those runs run, then the merge.
    #[arg(long, value_name = "DIR")]
    pub retry_failed: Option<PathBuf>,
    /// Replace the submission (or campaign) in --out; refused while its jobs run.
    #[arg(long)]
    pub overwrite: bool,
    /// Wall-time limit of one run, s.
    #[arg(long, default_value_t = 1800.0)]
    pub run_timeout: f64,
    /// Chunk compression of the records: `lz4`, `zstd` or `none`.
    #[arg(long, default_value = "lz4", value_name = "none|lz4|zstd")]
    pub record_compression: String,
    /// Print the submission (and with --wait the final status) as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// The submission folder (`amb campaign submit --out`).
    pub dir: PathBuf,
    /// Wait until the last attempt's jobs have ended; exit 1 unless every run is done
    /// and merged.
    #[arg(long)]
    pub wait: bool,
    /// Print the status as JSON.
    #[arg(long)]
    pub json: bool,
}

fn err(e: impl std::fmt::Display) -> CommandError {
    CommandError::Input(e.to_string())
}

fn to_json<T: serde::Serialize>(v: &T) -> Result<String, CommandError> {
    serde_json::to_string_pretty(v).map_err(err)
}

/// Wait for the submission's jobs, progress on stderr; exit as the status says.
fn wait_and_report(s: &Submission, json: bool) -> Result<(), CommandError> {
    crate::rig_link::signals::install();
    let st = cluster::wait(s, Duration::from_millis(500), &mut |st| {
        if !json {
            eprintln!("{}", st.counts_line());
        }
    })
    .map_err(err)?;
    finish(&st, json)
}

fn finish(st: &Status, json: bool) -> Result<(), CommandError> {
    if json {
        println!("{}", to_json(st)?);
    } else {
        print!("{}", st.text());
    }
    if crate::rig_link::signals::stop_requested() {
        return Err(CommandError::Failed(
            "interrupted while waiting; the jobs go on (amb campaign status DIR --wait)".into(),
        ));
    }
    if st.complete() {
        return Ok(());
    }
    Err(CommandError::Failed(format!(
        "{}: not complete; amb campaign submit --retry-failed {} runs the failed runs again",
        st.dir.display(),
        st.dir.display()
    )))
}

pub fn cmd_submit(a: &SubmitArgs) -> Result<(), CommandError> {
    if a.scheduler != "slurm" {
        return Err(err(cluster::ClusterError::Scheduler(a.scheduler.clone())));
    }
    let (s, what) = if let Some(dir) = &a.retry_failed {
        let args = (!a.sbatch_arg.is_empty()).then(|| a.sbatch_arg.clone());
        let (s, r) = cluster::retry_failed(dir, args).map_err(err)?;
        match &r.attempt {
            None => {
                println!(
                    "{}: every run is done and merged; nothing to retry",
                    dir.display()
                );
                return Ok(());
            }
            Some(at) => {
                let ids: Vec<&str> = r.runs.iter().map(|(_, id)| id.as_str()).collect();
                (
                    s.clone(),
                    format!(
                        "retry of {} run(s) ({}) in shard(s) {:?}: array job {}, merge job {}",
                        r.runs.len(),
                        ids.join(", "),
                        at.shards,
                        if at.array_job.is_empty() {
                            "-"
                        } else {
                            &at.array_job
                        },
                        at.merge_job
                    ),
                )
            }
        }
    } else {
        let (Some(spec), Some(out)) = (&a.spec, &a.out) else {
            return Err("amb campaign submit SPEC --out DIR (or --retry-failed DIR)".into());
        };
        let o = SubmitOptions {
            shards: a.shards,
            partition: a.partition.clone(),
            time: a.time.clone(),
            cpus_per_task: a.cpus_per_task,
            sbatch_args: a.sbatch_arg.clone(),
            run_timeout_s: a.run_timeout,
            record_compression: rig_io::recorder::mcap_out::RecordCompression::parse(
                &a.record_compression,
            )
            .map(|_| a.record_compression.clone())
            .map_err(|e| err(format!("--record-compression: {e}")))?,
        };
        let s = cluster::submit(spec, out, o, a.overwrite).map_err(err)?;
        let at = s.attempts.last().cloned();
        let what = format!(
            "campaign {}: {} runs in {} shards; array job {}, merge job {} (after it); scripts in {}",
            s.campaign,
            s.runs,
            s.shards,
            at.as_ref().map_or("-", |a| a.array_job.as_str()),
            at.as_ref().map_or("-", |a| a.merge_job.as_str()),
            s.out.join("slurm").display()
        );
        (s, what)
    };
    if a.json && !a.wait {
        println!("{}", to_json(&s)?);
    } else {
        println!("{what}");
    }
    if a.wait {
        return wait_and_report(&s, a.json);
    }
    Ok(())
}

pub fn cmd_status(a: &StatusArgs) -> Result<(), CommandError> {
    let s = Submission::read(&a.dir).map_err(err)?;
    if a.wait {
        return wait_and_report(&s, a.json);
    }
    let st = cluster::status::of(&s, true).map_err(err)?;
    if a.json {
        println!("{}", to_json(&st)?);
    } else {
        print!("{}", st.text());
    }
    Ok(())
}

/// `amb campaign merge DIR… --out OUT`: exit 1 when runs failed or are missing (the
/// summary is written either way).
pub fn cmd_merge(
    dirs: &[PathBuf],
    out: &Path,
    overwrite: bool,
    json: bool,
) -> Result<(), CommandError> {
    let r = crate::campaign::merge::merge(dirs, out, overwrite).map_err(err)?;
    if json {
        println!("{}", to_json(&r)?);
    } else {
        println!(
            "campaign {}: {} runs from {} shards ({} failed); {}",
            r.summary.campaign,
            r.summary.runs.len(),
            dirs.len(),
            r.summary.failed,
            out.join("summary.csv").display()
        );
    }
    match (&r.report, &r.no_report) {
        (Some(p), _) if !json => println!("report: {}", p.display()),
        (None, Some(why)) => eprintln!("note: no merged report: {why}"),
        _ => {}
    }
    for d in &r.duplicates {
        eprintln!(
            "note: run {} ({}) is in {} shards, identical; kept once: {}",
            d.index,
            d.id,
            d.shards.len(),
            d.shards
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    for u in &r.unverified {
        eprintln!(
            "note: {} was written before summaries recorded their campaign and binary digests; not verified",
            u.display()
        );
    }
    let problems = r.problems();
    for p in &problems {
        eprintln!("{p}");
    }
    if !problems.is_empty() {
        return Err(CommandError::Failed(format!(
            "the merged campaign is incomplete ({} problem(s) above); the summary has what there is",
            problems.len()
        )));
    }
    Ok(())
}
