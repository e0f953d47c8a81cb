//! Merging the summaries of a campaign's shards (`--shard I/N` invocations, or the
//! tasks of a job array) into one, as a single-machine run of the campaign gives it:
//! every run once, in campaign order, the points and the ranking computed from them.
//!
//! A merge can be trusted because it refuses what is not one campaign:
//! - shards of another campaign, of another definition (the campaign file, rig,
//!   scenario or material files changed: [`super::provenance::campaign_sha256`]), or
//!   run by another `amb` binary ([`super::provenance::software`]);
//! - shards split differently (`1/3` beside `2/4`);
//! - the same run with different results in two shards.
//!
//! and reports what is incomplete: shards not given, runs missing (a shard that stopped
//! early), runs present twice (identical, kept once), and failed runs with their
//! reasons. The merged summary is written either way; [`MergeReport::complete`] says
//! whether it is the whole campaign.

use super::out_dir::{self, OutDirError};
use super::outcome::{CampaignSummary, Outcome};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why shards cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("{}: {source} (is it a campaign's output folder? it has no summary yet when its run has not finished)", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a campaign summary: {source}", path.display())]
    Parse {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{}: campaign `{held}`, but {} holds `{first}`", path.display(), first_path.display())]
    OtherCampaign {
        path: PathBuf,
        held: String,
        first_path: PathBuf,
        first: String,
    },
    #[error(
        "{}: made from another definition of campaign `{campaign}` than {} (campaign, rig, scenario or material files differ: sha256 {} vs {}); rerun that shard from the same files",
        path.display(), first_path.display(), short(held), short(first)
    )]
    OtherDefinition {
        path: PathBuf,
        campaign: String,
        held: String,
        first_path: PathBuf,
        first: String,
    },
    #[error(
        "{}: run by another amb ({held}) than {} ({first}); rerun that shard with the same binary",
        path.display(), first_path.display()
    )]
    OtherSoftware {
        path: PathBuf,
        held: String,
        first_path: PathBuf,
        first: String,
    },
    #[error(
        "{}: shard {index} of {count}, but {} is a shard of {first}; merge shards of one split",
        path.display(), first_path.display()
    )]
    OtherSplit {
        path: PathBuf,
        index: usize,
        count: usize,
        first_path: PathBuf,
        first: usize,
    },
    #[error("{}: run {index} ({id}) differs from the same run in {}", path.display(), other.display())]
    Differs {
        path: PathBuf,
        index: usize,
        id: String,
        other: PathBuf,
    },
    #[error(transparent)]
    OutDir(#[from] OutDirError),
    #[error("{0}")]
    Write(String),
}

fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
}

/// A run found in more than one shard (identical; kept once).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Duplicate {
    pub index: usize,
    pub id: String,
    pub shards: Vec<PathBuf>,
}

/// What a merge found besides the merged summary.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MergeReport {
    pub summary: CampaignSummary,
    /// The shards' count N (`None`: summaries that do not record it).
    pub shard_count: Option<usize>,
    /// Shards (I of N) no folder was given for.
    pub missing_shards: Vec<usize>,
    /// Campaign indices of runs no shard has (when the campaign's run count is known).
    pub missing_runs: Vec<usize>,
    pub duplicates: Vec<Duplicate>,
    /// Summaries without provenance (written before it was recorded): not verified.
    pub unverified: Vec<PathBuf>,
    /// The merged report (`report.html`).
    pub report: Option<PathBuf>,
    /// Why there is no merged report.
    pub no_report: Option<String>,
}

/// Why a merge wrote no report (the summary is written regardless).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct NoReport(String);

impl MergeReport {
    /// Every run of the campaign is in the merged summary and finished.
    pub fn complete(&self) -> bool {
        self.missing_shards.is_empty() && self.missing_runs.is_empty() && self.summary.failed == 0
    }

    /// What is incomplete, one line each (empty when complete).
    pub fn problems(&self) -> Vec<String> {
        let mut v = Vec::new();
        if !self.missing_shards.is_empty() {
            v.push(format!(
                "shards not given: {}",
                join(self.missing_shards.iter())
            ));
        }
        if !self.missing_runs.is_empty() {
            let shard = |k: usize| {
                self.shard_count
                    .map_or(String::new(), |n| format!(" ({}/{n})", k % n + 1))
            };
            v.push(format!(
                "{} run(s) missing (campaign index, shard): {}",
                self.missing_runs.len(),
                join(
                    self.missing_runs
                        .iter()
                        .map(|&k| format!("{k}{}", shard(k)))
                )
            ));
        }
        for r in self.summary.runs.iter().filter(|r| !r.ok) {
            v.push(format!(
                "run {} failed: {}",
                r.id,
                r.error.as_deref().unwrap_or("no reason recorded")
            ));
        }
        v
    }
}

fn join<T: std::fmt::Display>(it: impl Iterator<Item = T>) -> String {
    it.map(|x| x.to_string()).collect::<Vec<_>>().join(", ")
}

/// Read one shard's summary.
pub fn read_summary(dir: &Path) -> Result<CampaignSummary, MergeError> {
    let p = dir.join("summary.json");
    let b = std::fs::read(&p).map_err(|source| MergeError::Read {
        path: p.clone(),
        source,
    })?;
    serde_json::from_slice(&b).map_err(|source| MergeError::Parse { path: p, source })
}

/// Merge the shard folders `dirs` into `out` (see the module). `overwrite`: replace a
/// folder that already holds a campaign. A job array's submission folder (it holds
/// `cluster.json` of the same campaign) takes its merged summary without `overwrite`.
pub fn merge(dirs: &[PathBuf], out: &Path, overwrite: bool) -> Result<MergeReport, MergeError> {
    let mut first: Option<(PathBuf, CampaignSummary)> = None;
    let mut runs: BTreeMap<usize, (Outcome, PathBuf)> = BTreeMap::new();
    // Each run's shard folder, for the report's plots.
    let mut run_dirs: std::collections::HashMap<String, PathBuf> = Default::default();
    let mut duplicates: BTreeMap<usize, Duplicate> = BTreeMap::new();
    let mut shards_seen = Vec::new();
    let mut unverified = Vec::new();
    let mut wall = 0.0;
    let mut seed = None;
    for d in dirs {
        let s = read_summary(d)?;
        let p = d.join("summary.json");
        if s.campaign_sha256.is_none() || s.software.is_none() {
            unverified.push(p.clone());
        }
        if let Some((fp, f)) = &first {
            if f.campaign != s.campaign {
                return Err(MergeError::OtherCampaign {
                    path: p,
                    held: s.campaign,
                    first_path: fp.clone(),
                    first: f.campaign.clone(),
                });
            }
            if let (Some(a), Some(b)) = (&f.campaign_sha256, &s.campaign_sha256) {
                if a != b {
                    return Err(MergeError::OtherDefinition {
                        path: p,
                        campaign: s.campaign,
                        held: b.clone(),
                        first_path: fp.clone(),
                        first: a.clone(),
                    });
                }
            }
            if let (Some(a), Some(b)) = (&f.software, &s.software) {
                if a != b {
                    return Err(MergeError::OtherSoftware {
                        path: p,
                        held: b.clone(),
                        first_path: fp.clone(),
                        first: a.clone(),
                    });
                }
            }
            if let (Some(a), Some(b)) = (f.shard, s.shard) {
                if a.count != b.count {
                    return Err(MergeError::OtherSplit {
                        path: p,
                        index: b.index,
                        count: b.count,
                        first_path: fp.clone(),
                        first: a.count,
                    });
                }
            }
        }
        if let Some(sh) = s.shard {
            shards_seen.push(sh);
        }
        wall += s.wall_s;
        seed = seed.or(s.ranking.as_ref().map(|r| r.seed));
        for r in &s.runs {
            if let Some((old, other)) = runs.get(&r.index) {
                if old.id != r.id
                    || old.ok != r.ok
                    || old.peak_force_n.map(f64::to_bits) != r.peak_force_n.map(f64::to_bits)
                    || old.max_d_val.map(f64::to_bits) != r.max_d_val.map(f64::to_bits)
                {
                    return Err(MergeError::Differs {
                        path: p,
                        index: r.index,
                        id: r.id.clone(),
                        other: other.clone(),
                    });
                }
                duplicates
                    .entry(r.index)
                    .or_insert_with(|| Duplicate {
                        index: r.index,
                        id: r.id.clone(),
                        shards: vec![other.clone()],
                    })
                    .shards
                    .push(p.clone());
                continue;
            }
            run_dirs.insert(r.id.clone(), d.join("runs").join(&r.id));
            runs.insert(r.index, (r.clone(), p.clone()));
        }
        if first.is_none() {
            first = Some((p, s));
        }
    }
    let Some((first_path, f)) = first else {
        return Err(MergeError::Write("no shard folders given".into()));
    };
    let total = f.campaign_runs;
    let missing_runs: Vec<usize> = if total > 0 {
        (0..total).filter(|k| !runs.contains_key(k)).collect()
    } else {
        Vec::new()
    };
    let missing_shards: Vec<usize> = match f.shard {
        Some(sh) => (1..=sh.count)
            .filter(|i| !shards_seen.iter().any(|s| s.index == *i))
            .collect(),
        None => Vec::new(),
    };
    let runs: Vec<Outcome> = runs.into_values().map(|(r, _)| r).collect();
    let s = CampaignSummary {
        campaign: f.campaign.clone(),
        failed: runs.iter().filter(|r| !r.ok).count(),
        physics_s: runs.iter().filter_map(|r| r.physics_s).sum(),
        record_bytes: runs.iter().filter_map(|r| r.record_bytes).sum(),
        runs,
        wall_s: wall,
        campaign_runs: total,
        campaign_sha256: f.campaign_sha256.clone(),
        software: f.software.clone(),
        ..CampaignSummary::default()
    };
    let s = super::runner::with_points(s, seed.unwrap_or(0));
    let submission = super::cluster::Submission::read(out)
        .ok()
        .is_some_and(|m| m.campaign == s.campaign);
    out_dir::claim(out, &s.campaign, &first_path, submission, overwrite, false)?;
    super::runner::write_summary(out, &s).map_err(MergeError::Write)?;
    let report = report(dirs, out, &s, &run_dirs);
    Ok(MergeReport {
        no_report: report.as_ref().err().map(|e| e.to_string()),
        report: report.ok(),
        summary: s,
        shard_count: f.shard.map(|sh| sh.count),
        missing_shards,
        missing_runs,
        duplicates: duplicates.into_values().collect(),
        unverified,
    })
}

/// The merged report, when the campaign file the shards name (their `campaign.json`)
/// is still the one they ran (its digest); else why not.
fn report(
    dirs: &[PathBuf],
    out: &Path,
    s: &CampaignSummary,
    run_dirs: &std::collections::HashMap<String, PathBuf>,
) -> Result<PathBuf, NoReport> {
    let no = |e: &dyn std::fmt::Display| NoReport(e.to_string());
    let marker = dirs
        .first()
        .map(|d| d.join(out_dir::MARKER))
        .ok_or_else(|| no(&"no shards"))?;
    let m: out_dir::Marker = serde_json::from_slice(
        &std::fs::read(&marker).map_err(|e| no(&format!("{}: {e}", marker.display())))?,
    )
    .map_err(|e| no(&format!("{}: {e}", marker.display())))?;
    let c = super::spec::Campaign::load(Path::new(&m.spec)).map_err(|e| no(&e))?;
    let now = super::provenance::campaign_sha256(&c).map_err(|e| no(&e))?;
    if s.campaign_sha256.as_deref() != Some(now.as_str()) {
        return Err(no(&format!(
            "{} has changed since the shards ran",
            c.path.display()
        )));
    }
    #[cfg(feature = "plots")]
    {
        super::report::write_with_runs(&c, s, out, &|id| {
            run_dirs
                .get(id)
                .cloned()
                .unwrap_or_else(|| out.join("runs").join(id))
        })
        .map_err(|e| no(&e))
    }
    #[cfg(not(feature = "plots"))]
    {
        let _ = (out, run_dirs);
        Err(no(&"built without plots"))
    }
}
