//! A campaign file (`configs/campaigns/*.toml`): the rig, a base scenario (its drive
//! and initial condition), the sequence every run follows, and a grid of drop speeds ×
//! seeds × parameter sets, as in the 35-drop study of 000_… (Table 2: 5 sets × 7
//! speeds). `expand` turns it into the list of runs, in a fixed order, each with a
//! stable id (so that `--resume` and `--shard` agree between invocations).

use amb_controller::DropPattern;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    pub campaign: CampaignInfo,
    #[serde(default)]
    pub sequence: Sequence,
    pub grid: Grid,
    /// Parameter sets; one set named `reference` without overrides when absent.
    #[serde(default)]
    pub sets: Vec<ParamSet>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignInfo {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Rig file, relative to the campaign file.
    pub rig: PathBuf,
    /// Scenario whose `[scenario]` (duration, log rate), `[initial]` and `[drive]` every
    /// run starts from (its steps are replaced by the sequence), relative to the file.
    pub scenario: PathBuf,
    /// Recorder rate, Hz (003_…: 1750).
    #[serde(default = "default_record_rate")]
    pub record_rate_hz: f64,
    /// Recorder window before the drop, s (003_…: 1.28).
    #[serde(default = "default_pretrigger")]
    pub pretrigger_s: f64,
}

fn default_record_rate() -> f64 {
    1750.0
}
fn default_pretrigger() -> f64 {
    0.1
}

/// What each run does: lift off, settle, spin to its speed, hold, drop, brake or coast,
/// end.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sequence {
    /// Levitated this long before the spin-up, s.
    #[serde(default = "d_settle")]
    pub settle_s: f64,
    /// Held at speed before the drop, s.
    #[serde(default = "d_hold")]
    pub hold_s: f64,
    /// At speed: within this fraction of the target.
    #[serde(default = "d_tol")]
    pub speed_tolerance: f64,
    #[serde(default)]
    pub pattern: DropPattern,
    /// After the drop: `brake` (in the coast-down, after the drive-enable delay) or
    /// `coast`.
    #[serde(default)]
    pub after_drop: AfterDrop,
    /// `brake`: time to rest, s (full brake torque without it).
    #[serde(default)]
    pub seconds_to_rest: Option<f64>,
    /// The run (and its record) ends this long after the drop, s; `None`: when the rotor
    /// has landed and stopped.
    #[serde(default)]
    pub end_after_drop_s: Option<f64>,
}

fn d_settle() -> f64 {
    0.1
}
fn d_hold() -> f64 {
    0.1
}
fn d_tol() -> f64 {
    0.003
}

impl Default for Sequence {
    fn default() -> Self {
        Sequence {
            settle_s: d_settle(),
            hold_s: d_hold(),
            speed_tolerance: d_tol(),
            pattern: DropPattern::AllAxes,
            after_drop: AfterDrop::Brake,
            seconds_to_rest: None,
            end_after_drop_s: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AfterDrop {
    #[default]
    Brake,
    Coast,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Drop speeds, rpm.
    pub speed_rpm: Vec<f64>,
    /// Sensor-noise seeds (the base scenario's when absent).
    #[serde(default)]
    pub seeds: Vec<u64>,
}

/// One parameter set: rig values by dotted path (`backup_bearings.0.friction`), and an
/// initial condition.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSet {
    pub name: String,
    #[serde(default)]
    pub rig: toml::Table,
    /// Rotor position relative to the backup-bearing centres at the start, m.
    #[serde(default)]
    pub initial_position_m: Option<[f64; 2]>,
}

/// One run of the campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// `<set>-<rpm>rpm[-s<seed>]`, unique in the campaign.
    pub id: String,
    pub index: usize,
    pub set: usize,
    pub speed_rpm: f64,
    pub seed: Option<u64>,
}

/// A loaded campaign: the file and where its paths point.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub file: CampaignFile,
    pub path: PathBuf,
    pub rig_path: PathBuf,
    pub scenario_path: PathBuf,
}

impl Campaign {
    pub fn load(path: &Path) -> Result<Campaign, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Campaign::from_toml_str(&text, path)
    }

    pub fn from_toml_str(text: &str, path: &Path) -> Result<Campaign, String> {
        let p = path.display();
        let de = toml::Deserializer::parse(text).map_err(|e| format!("{p}: {e}"))?;
        let mut file: CampaignFile = serde_path_to_error::deserialize(de)
            .map_err(|e| format!("{p}: {}: {}", e.path(), e.inner()))?;
        if file.sets.is_empty() {
            file.sets.push(ParamSet {
                name: "reference".into(),
                rig: toml::Table::new(),
                initial_position_m: None,
            });
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let c = Campaign {
            rig_path: dir.join(&file.campaign.rig),
            scenario_path: dir.join(&file.campaign.scenario),
            file,
            path: path.to_path_buf(),
        };
        c.validate()?;
        Ok(c)
    }

    fn validate(&self) -> Result<(), String> {
        let p = self.path.display();
        let f = &self.file;
        let bad = |k: &str, m: String| Err(format!("{p}: {k}: {m}"));
        if f.grid.speed_rpm.is_empty() {
            return bad("grid.speed_rpm", "no drop speed".into());
        }
        for (i, s) in f.grid.speed_rpm.iter().enumerate() {
            if !(s.is_finite() && *s > 0.0 && *s < 1e6) {
                return bad(
                    &format!("grid.speed_rpm[{i}]"),
                    format!("{s} is not a speed in rpm"),
                );
            }
        }
        let sq = &f.sequence;
        for (k, v) in [
            ("sequence.settle_s", sq.settle_s),
            ("sequence.hold_s", sq.hold_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("{v} must be ≥ 0"));
            }
        }
        if !(sq.speed_tolerance > 0.0 && sq.speed_tolerance < 0.5) {
            return bad(
                "sequence.speed_tolerance",
                format!("{} must be in (0, 0.5)", sq.speed_tolerance),
            );
        }
        if let Some(t) = sq.end_after_drop_s {
            if !(t.is_finite() && t > 0.0) {
                return bad("sequence.end_after_drop_s", format!("{t} must be positive"));
            }
        }
        if let Some(t) = sq.seconds_to_rest {
            if !(t.is_finite() && t > 0.0) {
                return bad("sequence.seconds_to_rest", format!("{t} must be positive"));
            }
        }
        if !(f.campaign.record_rate_hz >= 1750.0 && f.campaign.record_rate_hz.is_finite()) {
            return bad(
                "campaign.record_rate_hz",
                format!("{} must be at least 1750 Hz", f.campaign.record_rate_hz),
            );
        }
        if !(f.campaign.pretrigger_s >= 0.0 && f.campaign.pretrigger_s.is_finite()) {
            return bad(
                "campaign.pretrigger_s",
                format!("{} must be ≥ 0", f.campaign.pretrigger_s),
            );
        }
        let mut names = std::collections::BTreeSet::new();
        for (i, s) in f.sets.iter().enumerate() {
            if s.name.is_empty()
                || !s
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return bad(
                    &format!("sets[{i}].name"),
                    format!("`{}`: letters, digits, - and _ only", s.name),
                );
            }
            if !names.insert(s.name.clone()) {
                return bad(&format!("sets[{i}].name"), format!("`{}` twice", s.name));
            }
        }
        Ok(())
    }

    /// Every run: sets × speeds × seeds, in that order.
    pub fn expand(&self) -> Vec<RunPlan> {
        let f = &self.file;
        let seeds: Vec<Option<u64>> = if f.grid.seeds.is_empty() {
            vec![None]
        } else {
            f.grid.seeds.iter().map(|s| Some(*s)).collect()
        };
        let mut v = Vec::new();
        for (si, set) in f.sets.iter().enumerate() {
            for &rpm in &f.grid.speed_rpm {
                for &seed in &seeds {
                    let mut id = format!("{}-{}rpm", set.name, rpm.round() as u64);
                    if let Some(s) = seed {
                        if seeds.len() > 1 {
                            id.push_str(&format!("-s{s}"));
                        }
                    }
                    v.push(RunPlan {
                        id,
                        index: v.len(),
                        set: si,
                        speed_rpm: rpm,
                        seed,
                    });
                }
            }
        }
        v
    }
}
