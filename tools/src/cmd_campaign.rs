//! `amb campaign SPEC --out DIR [--jobs N] [--resume] [--shard I/N]`.

use crate::campaign::runner::{self, RunOptions};
use crate::campaign::spec::Campaign;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct CampaignArgs {
    /// Campaign file (configs/campaigns/*.toml).
    pub spec: PathBuf,
    /// Output folder: runs/<id>/ (rig, scenario, record, analysis), summary.csv/json.
    #[arg(long)]
    pub out: PathBuf,
    /// Runs at a time (each is two processes).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Keep the runs an earlier invocation finished.
    #[arg(long)]
    pub resume: bool,
    /// Only every N-th run from the I-th on (1-based), for a cluster's job array.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// List the runs and check their files without running them.
    #[arg(long)]
    pub dry_run: bool,
    /// Wall-time limit of one run, s.
    #[arg(long, default_value_t = 1800.0)]
    pub run_timeout: f64,
    #[arg(long)]
    pub json: bool,
}

fn shard(s: &str) -> Result<(usize, usize), String> {
    let err = || format!("--shard `{s}`: I/N with 1 ≤ I ≤ N");
    let (i, n) = s.split_once('/').ok_or_else(err)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| err())?,
        n.trim().parse().map_err(|_| err())?,
    );
    if i == 0 || n == 0 || i > n {
        return Err(err());
    }
    Ok((i, n))
}

pub fn cmd_campaign(a: &CampaignArgs) -> Result<(), String> {
    let c = Campaign::load(&a.spec)?;
    if a.jobs == 0 || a.jobs > 64 {
        return Err(format!("--jobs {}: between 1 and 64", a.jobs));
    }
    if a.run_timeout.is_nan() || a.run_timeout <= 0.0 {
        return Err("--run-timeout must be positive".into());
    }
    let o = RunOptions {
        out: a.out.clone(),
        jobs: a.jobs,
        resume: a.resume,
        shard: a.shard.as_deref().map(shard).transpose()?,
        exe: std::env::current_exe().map_err(|e| format!("the amb binary: {e}"))?,
        run_timeout_s: a.run_timeout,
    };
    if a.dry_run {
        for r in c.expand() {
            println!("{:>4} {}", r.index, r.id);
        }
        return Ok(());
    }
    crate::rig_link::signals::install();
    let quiet = a.json;
    let s = runner::run_all(&c, &o, &|r, done, total| {
        if quiet {
            return;
        }
        match &r.error {
            None => eprintln!(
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
            Some(e) => eprintln!("[{done}/{total}] {}: failed: {e}", r.id),
        }
    })?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "campaign {}: {} runs ({} resumed, {} failed) in {:.1} s; {}",
            s.campaign,
            s.runs.len(),
            s.resumed,
            s.failed,
            s.wall_s,
            a.out.join("summary.csv").display()
        );
    }
    if s.failed > 0 {
        return Err(format!(
            "{} of {} runs failed (see summary.csv)",
            s.failed,
            s.runs.len()
        ));
    }
    Ok(())
}
