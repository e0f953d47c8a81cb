//! What a campaign gives: one row per run ([`Outcome`], its `outcome.json`) and the
//! invocation's summary ([`CampaignSummary`], `summary.json`: the runs, the points'
//! distributions and the ranking of the sets, see [`super::points`]). The runner
//! writes them, the report and the validation read them.

use super::points::{PointSummary, Ranking};
use super::spec::StartVariation;
use serde::{Deserialize, Serialize};

/// The verdict of one check of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    Pass,
    Fail,
    /// The check could not be made: the rig gives no limit (no C0 for the static load,
    /// no `allowed_displacement_m` for the displacement), or the run has no analysis.
    #[default]
    NotChecked,
}

impl Verdict {
    /// From a severity verdict (`None`: nothing to check against).
    pub fn of(v: Option<bool>) -> Verdict {
        match v {
            Some(true) => Verdict::Pass,
            Some(false) => Verdict::Fail,
            None => Verdict::NotChecked,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Fail => "fail",
            Verdict::NotChecked => "not checked",
        }
    }
}

/// What the static-load verdict checks.
pub const STATIC_CHECK: &str = "every bearing's peak load per rolling element ≤ C0 × the dynamic factor (severity analysis, 000_… eq. 5); not checked when no bearing has a C0";
/// What the displacement verdict checks.
pub const DISPLACEMENT_CHECK: &str = "the rotor's largest radial displacement from each backup-bearing centre ≤ the rig's allowed_displacement_m; not checked when the rig gives none";

/// What one run gave (a row of the summary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub id: String,
    pub index: usize,
    pub set: String,
    pub speed_rpm: f64,
    pub seed: Option<u64>,
    /// A swept set's name and value (the report plots against it).
    #[serde(default)]
    pub family: Option<String>,
    #[serde(default)]
    pub sweep_value: Option<f64>,
    /// Largest radial displacement of the rotor from a backup-bearing centre, m.
    #[serde(default)]
    pub max_displacement_m: Option<f64>,
    /// The run finished and its record was analysed.
    pub ok: bool,
    pub error: Option<String>,
    pub record: Option<String>,
    /// Largest contact force of any bearing after the drop, N.
    pub peak_force_n: Option<f64>,
    pub max_load_ratio_c0: Option<f64>,
    pub max_d_val: Option<f64>,
    pub utilisation: Option<f64>,
    pub l10h_h: Option<f64>,
    /// No check failed (static load, displacement; a check not made does not fail):
    /// see the two verdicts for what was checked. `None`: the run has no analysis.
    pub pass: Option<bool>,
    /// Static load: [`STATIC_CHECK`].
    #[serde(default)]
    pub static_verdict: Verdict,
    /// Displacement: [`DISPLACEMENT_CHECK`].
    #[serde(default)]
    pub displacement_verdict: Verdict,
    /// The point the run repeats (spec: set × speed × starting velocity); its id for
    /// rows written before repeats.
    #[serde(default)]
    pub point: String,
    /// Repeat k of the point (0: the nominal start).
    #[serde(default)]
    pub repeat: usize,
    /// How the run's start differs from the point's nominal one.
    #[serde(default)]
    pub variation: Option<StartVariation>,
    /// The grid's starting velocity of the run (a point coordinate), m/s.
    #[serde(default)]
    pub initial_velocity_m_s: Option<[f64; 2]>,
    pub wall_s: f64,
    /// Wall time spent integrating the plant, s (in-process runs).
    #[serde(default)]
    pub physics_s: Option<f64>,
    /// Bytes the run's records take on disk.
    #[serde(default)]
    pub record_bytes: Option<u64>,
}

/// What a campaign invocation did.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CampaignSummary {
    pub campaign: String,
    pub runs: Vec<Outcome>,
    /// Runs taken from an earlier invocation (`--resume`).
    pub resumed: usize,
    pub failed: usize,
    pub wall_s: f64,
    /// Runs at a time and how they were linked (this invocation).
    #[serde(default)]
    pub jobs: usize,
    #[serde(default)]
    pub link: String,
    /// Plant integration time of this invocation's runs, s (the physics share is this
    /// against `wall_s` × `jobs`).
    #[serde(default)]
    pub physics_s: f64,
    /// Bytes of all runs' records on disk.
    #[serde(default)]
    pub record_bytes: u64,
    /// Every point's distributions over its runs (set × speed × starting velocity).
    #[serde(default)]
    pub points: Vec<PointSummary>,
    /// The sets against the reference set, per metric.
    #[serde(default)]
    pub ranking: Option<Ranking>,
    /// The shard this invocation ran (`None`: the whole campaign, or a merge).
    #[serde(default)]
    pub shard: Option<super::shard::Shard>,
    /// Runs of the whole campaign (all shards); 0 in summaries written before it was
    /// recorded.
    #[serde(default)]
    pub campaign_runs: usize,
    /// [`super::provenance::campaign_sha256`] of the campaign file and what it names.
    #[serde(default)]
    pub campaign_sha256: Option<String>,
    /// [`super::provenance::software`]: the version and digest of the `amb` binary.
    #[serde(default)]
    pub software: Option<String>,
}
