//! The runs of one invocation (the whole campaign or one `--shard`), generated and
//! checked before anything is written: every run's rig and scenario text, the digest
//! of its inputs for `--resume`, and the first run of each set built as a run builds
//! it (materials, `[controller]`, wiring, scenario), so that `--dry-run` refuses what a
//! run would refuse. Also the size the runs will take on disk.

use super::generate;
use super::spec::{Campaign, RunPlan};
use crate::cosim::{RigSetup, Scenario};
use std::path::Path;

/// Record-seconds of a run whose end is not fixed (`end_after_drop_s` unset), for the
/// size estimate.
const OPEN_ENDED_RECORD_S: f64 = 10.0;
/// Bytes on disk per second of drop record, a run's plots and files, measured on the
/// seed campaigns (2–14 MB per run for 1.5–20 s of record, 2 kHz): an upper figure,
/// the estimate is for the free-disk check.
const BYTES_PER_RECORD_S: f64 = 1.0e6;
const BYTES_PER_RUN: f64 = 1.0e6;

/// Why a campaign's runs cannot be planned.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The campaign's rig or scenario file cannot be read (`key`: the campaign key
    /// that names it).
    #[error("{}: campaign.{key} {}: {source}", campaign.display(), path.display())]
    Read {
        campaign: std::path::PathBuf,
        key: &'static str,
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A run's rig or scenario cannot be generated (the message names the set, the
    /// run and the key).
    #[error("{0}")]
    Generate(String),
    /// A run's rig, controller, wiring or scenario does not build.
    #[error("{label}: {message}")]
    Check { label: String, message: String },
    #[error(transparent)]
    Inputs(#[from] super::runner::InputsError),
}

impl From<PlanError> for String {
    fn from(e: PlanError) -> String {
        e.to_string()
    }
}

/// What one invocation will run.
#[derive(Debug)]
pub struct Plan {
    /// The campaign's rig and scenario files as read.
    pub rig_base: String,
    pub sc_base: String,
    /// This invocation's runs (the shard's), in campaign order.
    pub runs: Vec<RunPlan>,
    /// Per run: the digest of what it is made of (`runs/<id>/inputs.sha256`).
    pub inputs: Vec<String>,
    /// About how many bytes the runs will write.
    pub bytes_estimate: u64,
}

/// Generate and check every run of `c` in `shard` (I, N).
pub fn plan(c: &Campaign, shard: Option<super::shard::Shard>) -> Result<Plan, PlanError> {
    let read = |p: &Path, key: &'static str| {
        std::fs::read_to_string(p).map_err(|source| PlanError::Read {
            campaign: c.path.clone(),
            key,
            path: p.to_path_buf(),
            source,
        })
    };
    let rig_base = read(&c.rig_path, "rig")?;
    let sc_base = read(&c.scenario_path, "scenario")?;
    let mut runs = c.expand();
    if let Some(sh) = shard {
        runs.retain(|r| sh.contains(r.index));
    }
    let mut inputs = Vec::with_capacity(runs.len());
    let mut checked = vec![false; c.file.sets.len()];
    let mut bytes = 0.0;
    for r in &runs {
        let rig = generate::rig_text(c, &rig_base, r).map_err(PlanError::Generate)?;
        let sc = generate::scenario_text(c, &sc_base, r).map_err(PlanError::Generate)?;
        if !checked[r.set] {
            checked[r.set] = true;
            check_run(c, r, &rig, &sc)?;
        }
        inputs.push(super::runner::inputs_digest(c, &rig, &sc)?);
        let q = c.sequence_for(r.set);
        let record_s =
            c.file.campaign.pretrigger_s + 1.0 + q.end_after_drop_s.unwrap_or(OPEN_ENDED_RECORD_S);
        bytes += BYTES_PER_RUN + record_s * BYTES_PER_RECORD_S;
    }
    Ok(Plan {
        rig_base,
        sc_base,
        runs,
        inputs,
        bytes_estimate: bytes as u64,
    })
}

/// Build run `r` as the runner will: the rig with its material files, its
/// `[controller]` and wiring, and the scenario.
fn check_run(c: &Campaign, r: &RunPlan, rig: &str, sc: &str) -> Result<(), PlanError> {
    let set = &c.file.sets[r.set].name;
    let label = format!("{}: sets `{set}`: run `{}`", c.path.display(), r.id);
    // The loaders' own errors already name the file (here: the label).
    let named = |e: &dyn std::fmt::Display| PlanError::Generate(e.to_string());
    let cfg = plant_model::RigConfig::from_toml_str_at(rig, &label, c.rig_path.parent())
        .map_err(|e| named(&e))?;
    RigSetup::from_config(Path::new(&label), rig.to_string(), cfg).map_err(|e| {
        PlanError::Check {
            label: label.clone(),
            message: e.to_string(),
        }
    })?;
    Scenario::from_toml_str(sc, &format!("{label} (scenario)")).map_err(|e| named(&e))?;
    Ok(())
}
