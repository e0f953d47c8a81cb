//! `amb campaign SPEC --out DIR [--jobs N] [--resume] [--shard I/N|auto]`, and its
//! subcommands `merge`, `submit`, `status` (the cluster ones in [`crate::cmd_cluster`]).

use crate::campaign::runner::{self, RunLink, RunOptions};
use crate::campaign::spec::Campaign;
use crate::rig_link::exit::CommandError;
use rig_io::recorder::mcap_out::RecordCompression;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct CampaignArgs {
    #[command(subcommand)]
    pub cmd: Option<CampaignCmd>,
    /// Campaign file (configs/campaigns/*.toml).
    #[arg(required = true)]
    pub spec: Option<PathBuf>,
    /// Output folder: runs/<id>/ (rig, scenario, record, analysis), summary.csv/json.
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Runs at a time (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Continue the campaign in --out: keep the runs an earlier invocation finished
    /// whose inputs are unchanged (runs/<id>/inputs.sha256), run the rest.
    #[arg(long, conflicts_with = "overwrite")]
    pub resume: bool,
    /// Start afresh in an --out folder that holds a campaign: its runs and summaries
    /// are removed first. Without --resume or --overwrite such a folder is refused.
    #[arg(long)]
    pub overwrite: bool,
    /// Only every N-th run from the I-th on (1-based), for a cluster's job array.
    /// `auto`: I and N from Slurm (SLURM_ARRAY_TASK_ID, _MIN, _COUNT); `auto/N`: I from
    /// SLURM_ARRAY_TASK_ID (an array 1-N) or a Kubernetes Indexed Job's
    /// JOB_COMPLETION_INDEX + 1.
    #[arg(long, value_name = "I/N|auto|auto/N")]
    pub shard: Option<String>,
    /// A run that fails is recorded in the summary (for the merge to report) and does
    /// not make the exit code non-zero: for job array tasks, whose merge runs only after
    /// every task succeeded.
    #[arg(long)]
    pub failed_runs_ok: bool,
    /// Check everything a run would check (the --out folder, every run's rig and
    /// scenario, the first run of each set built with its materials, controller and
    /// wiring, the disk) and list this invocation's runs (the shard's), without running.
    #[arg(long)]
    pub dry_run: bool,
    /// Wall-time limit of one run, s.
    #[arg(long, default_value_t = 1800.0)]
    pub run_timeout: f64,
    /// How plant and controller of a run are linked: `in-process` (default: one thread
    /// per run, no transport), `shm` (two processes on a private shared-memory bus per
    /// run), or SocketCAN interfaces separated by commas (`vcan0,vcan1`, or pairs
    /// `can0+can1`), one job per interface. The frames are the same on every link.
    /// Overrides the campaign file's `bus`.
    #[arg(long)]
    pub bus: Option<String>,
    /// Chunk compression of the records: `lz4` (default), `zstd` or `none`.
    #[arg(long, default_value = "lz4", value_name = "none|lz4|zstd")]
    pub record_compression: String,
    /// Print the campaign's outcome as JSON instead of progress lines.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Subcommand)]
pub enum CampaignCmd {
    /// Merge the output folders of `--shard I/N` invocations into one summary.
    Merge {
        /// The shards' output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Folder of the merged summary (refused when it holds a campaign, unless
        /// --overwrite).
        #[arg(long)]
        out: PathBuf,
        /// Replace the summary in a folder that already holds one.
        #[arg(long)]
        overwrite: bool,
        /// Print the merge's report (summary, missing and duplicate runs) as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the campaign on a cluster: a job array of shards and a merge job.
    Submit(crate::cmd_cluster::SubmitArgs),
    /// Where a submitted campaign stands: per shard and per run.
    Status(crate::cmd_cluster::StatusArgs),
}

pub fn cmd_campaign(a: &CampaignArgs) -> Result<(), CommandError> {
    match &a.cmd {
        Some(CampaignCmd::Merge {
            dirs,
            out,
            overwrite,
            json,
        }) => return crate::cmd_cluster::cmd_merge(dirs, out, *overwrite, *json),
        Some(CampaignCmd::Submit(s)) => return crate::cmd_cluster::cmd_submit(s),
        Some(CampaignCmd::Status(s)) => return crate::cmd_cluster::cmd_status(s),
        None => {}
    }
    let (Some(spec), Some(out)) = (&a.spec, &a.out) else {
        return Err("amb campaign SPEC --out DIR (or amb campaign merge DIR… --out DIR)".into());
    };
    let c = Campaign::load(spec)?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = a.jobs.unwrap_or(cores);
    if jobs == 0 || jobs > 64 {
        return Err(format!("--jobs {jobs}: between 1 and 64").into());
    }
    if a.run_timeout.is_nan() || a.run_timeout <= 0.0 {
        return Err("--run-timeout must be positive".into());
    }
    let link = RunLink::parse(
        &a.bus
            .clone()
            .or_else(|| c.file.campaign.bus.clone())
            .unwrap_or_else(|| "in-process".into()),
    )?;
    if link.jobs(jobs) < jobs && a.jobs.is_some() && !a.json {
        eprintln!(
            "--bus {}: {} run(s) at a time, one per interface (runs sharing a CAN bus would hear each other)",
            link.name(),
            link.jobs(jobs)
        );
    }
    let record_compression = RecordCompression::parse(&a.record_compression)
        .map_err(|e| format!("--record-compression: {e}"))?;
    let o = RunOptions {
        out: out.clone(),
        jobs,
        link,
        record_compression,
        resume: a.resume,
        overwrite: a.overwrite,
        shard: a
            .shard
            .as_deref()
            .map(crate::campaign::shard::from_arg)
            .transpose()
            .map_err(|e| CommandError::Input(e.to_string()))?,
        failed_runs_ok: a.failed_runs_ok,
        exe: std::env::current_exe().map_err(|e| format!("the amb binary: {e}"))?,
        run_timeout_s: a.run_timeout,
    };
    if a.dry_run {
        return dry_run(&c, &o);
    }
    crate::rig_link::signals::install();
    let quiet = a.json;
    // A bar on a terminal (runs done, elapsed, ETA); plain lines in a log.
    use std::io::IsTerminal;
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} runs, {elapsed} elapsed, ETA {eta} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let s = runner::run_all(&c, &o, &|r, done, total| {
        if quiet {
            return;
        }
        let line = match &r.error {
            None => format!(
                "[{done}/{total}] {}: peak {:.0} N, D_val {:.1}, {} ({:.1} s)",
                r.id,
                r.peak_force_n.unwrap_or(f64::NAN),
                r.max_d_val.unwrap_or(f64::NAN),
                match r.pass {
                    Some(true) => "pass",
                    Some(false) => "FAIL",
                    None => "-",
                },
                r.wall_s
            ),
            Some(e) => format!("[{done}/{total}] {}: failed: {e}", r.id),
        };
        match &bar {
            Some(b) => {
                b.set_length(total as u64);
                b.set_position(done as u64);
                b.println(line);
            }
            None => eprintln!("{line}"),
        }
    })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "campaign {}: {} runs ({} resumed, {} failed) in {:.1} s with {} job(s) on {}; {}",
            s.campaign,
            s.runs.len(),
            s.resumed,
            s.failed,
            s.wall_s,
            s.jobs,
            s.link,
            out.join("summary.csv").display()
        );
        println!(
            "physics: {:.1} s of plant integration in {:.1} s of job time ({:.0} %); records {:.1} MB on disk",
            // + 0.0: an empty sum of f64 is −0.0 (every run resumed).
            s.physics_s + 0.0,
            s.wall_s * s.jobs as f64,
            100.0 * s.physics_s / (s.wall_s * s.jobs as f64).max(1e-9) + 0.0,
            s.record_bytes as f64 / 1e6
        );
    }
    if crate::rig_link::signals::stop_requested() {
        return Err(CommandError::Failed(format!(
            "interrupted: {} runs finished and are in the summary; run again with --resume to finish the rest",
            s.runs.iter().filter(|r| r.ok).count(),
        )));
    }
    if s.failed > 0 && !a.failed_runs_ok {
        return Err(CommandError::Failed(format!(
            "{} of {} runs failed (see summary.csv)",
            s.failed,
            s.runs.len()
        )));
    }
    Ok(())
}

/// `--dry-run`: every check a run makes before it starts, nothing written.
fn dry_run(c: &Campaign, o: &RunOptions) -> Result<(), CommandError> {
    let p =
        crate::campaign::plan::plan(c, o.shard).map_err(|e| CommandError::Input(e.to_string()))?;
    crate::campaign::out_dir::claim(
        &o.out,
        &c.file.campaign.name,
        &c.path,
        o.resume,
        o.overwrite,
        true,
    )
    .map_err(|e| e.to_string())?;
    crate::output::check_space(&o.out, p.bytes_estimate).map_err(|e| e.to_string())?;
    for r in &p.runs {
        match r.variation {
            None => println!("{:>4} {}", r.index, r.id),
            Some(v) => println!(
                "{:>4} {} (unbalance +{:.1}°, v0 turned {:+.1}°, speed {:+.2} rpm)",
                r.index, r.id, v.unbalance_phase_deg, v.v0_rotation_deg, v.speed_offset_rpm
            ),
        }
    }
    let total = c.run_count();
    println!(
        "{} of {total} runs{}; checked: the rig and scenario of every run, each set's first run built; about {} on disk",
        p.runs.len(),
        o.shard
            .map_or(String::new(), |s| format!(" in shard {}/{}", s.index, s.count)),
        crate::output::human_bytes(p.bytes_estimate)
    );
    Ok(())
}
