//! `amb validate --out DIR`: run the paper campaigns (resuming what an earlier
//! invocation finished), check each paper's statements against them and write
//! `DIR/validation.md` (and `DIR/validation.json`).

use crate::campaign::runner::{self, RunOptions};
use crate::campaign::spec::Campaign;
use crate::validation;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// Output folder: one campaign folder per paper campaign, validation.md, .json.
    #[arg(long)]
    pub out: PathBuf,
    /// Runs at a time.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Papers to check (000, 001, 002, 003), comma-separated.
    #[arg(long, default_value = "000,001,002,003", value_delimiter = ',')]
    pub papers: Vec<String>,
    /// Only check what the campaign folders under --out hold; run nothing.
    #[arg(long)]
    pub no_run: bool,
}

pub fn cmd_validate(a: &ValidateArgs) -> Result<(), String> {
    let papers: Vec<&str> = a.papers.iter().map(String::as_str).collect();
    for p in &papers {
        if !["000", "001", "002", "003"].contains(p) {
            return Err(format!("--papers: `{p}` is not one of 000, 001, 002, 003"));
        }
    }
    if a.jobs == 0 || a.jobs > 64 {
        return Err(format!("--jobs {}: between 1 and 64", a.jobs));
    }
    if !a.no_run {
        crate::rig_link::signals::install();
        for (paper, name) in validation::CAMPAIGNS {
            if !papers.contains(&paper) {
                continue;
            }
            let c = Campaign::load(&validation::campaign_file(name))?;
            let o = RunOptions {
                out: a.out.join(name),
                jobs: a.jobs,
                resume: true,
                overwrite: false,
                shard: None,
                failed_runs_ok: false,
                exe: std::env::current_exe().map_err(|e| format!("the amb binary: {e}"))?,
                run_timeout_s: 3600.0,
                link: runner::RunLink::InProcess,
                record_compression: rig_io::recorder::mcap_out::RecordCompression::Lz4,
            };
            eprintln!("campaign {name}: {} runs", c.expand().len());
            let s = runner::run_all(&c, &o, &|r, done, total| {
                if let Some(e) = &r.error {
                    eprintln!("  [{done}/{total}] {}: {e}", r.id);
                }
            })?;
            eprintln!(
                "campaign {name}: {} runs ({} resumed, {} failed) in {:.0} s",
                s.runs.len(),
                s.resumed,
                s.failed,
                s.wall_s
            );
            if crate::rig_link::signals::stop_requested() {
                return Err("interrupted; run again to resume".into());
            }
        }
    }
    let checks = validation::checks(&a.out, &papers);
    let md = validation::markdown(&a.out, &checks);
    let p = a.out.join("validation.md");
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    crate::output::write_atomic(&p, md.as_bytes()).map_err(|e| e.to_string())?;
    let j = serde_json::to_vec_pretty(&checks).map_err(|e| e.to_string())?;
    crate::output::write_atomic(&a.out.join("validation.json"), &j).map_err(|e| e.to_string())?;
    for c in &checks {
        println!("{} {:<9} {}", c.paper, format!("{:?}", c.verdict), c.claim);
    }
    println!("{}", p.display());
    Ok(())
}
