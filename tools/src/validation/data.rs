//! A campaign's outputs as the checks read them: the summary, a run's analysis JSON and
//! its record; and the small statistics the checks use.

use crate::campaign::runner::{CampaignSummary, Outcome};
use rig_io::recorder::replay::Replay;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A finished campaign folder.
pub struct CampaignOut {
    pub dir: PathBuf,
    pub summary: CampaignSummary,
    /// No summary yet: only the runs finished so far.
    pub partial: bool,
}

impl CampaignOut {
    /// The summary, or for a campaign still running (or interrupted) the runs that
    /// have finished (`runs/*/outcome.json`); `partial` tells which.
    pub fn load(dir: &Path) -> Result<CampaignOut, String> {
        let p = dir.join("summary.json");
        let summary: CampaignSummary = match std::fs::read(&p) {
            Ok(b) => serde_json::from_slice(&b).map_err(|e| format!("{}: {e}", p.display()))?,
            Err(e) => {
                let runs_dir = dir.join("runs");
                let mut runs: Vec<Outcome> = std::fs::read_dir(&runs_dir)
                    .map_err(|_| format!("{}: {e}", p.display()))?
                    .flatten()
                    .filter_map(|d| std::fs::read(d.path().join("outcome.json")).ok())
                    .filter_map(|b| serde_json::from_slice(&b).ok())
                    .collect();
                if runs.is_empty() {
                    return Err(format!("{}: {e}, and no finished run", p.display()));
                }
                runs.sort_by_key(|r| r.index);
                CampaignSummary {
                    campaign: String::new(),
                    failed: runs.iter().filter(|r| !r.ok).count(),
                    runs,
                    resumed: 0,
                    wall_s: 0.0,
                    jobs: 0,
                    link: String::new(),
                    physics_s: 0.0,
                    record_bytes: 0,
                    points: Vec::new(),
                    ranking: None,
                    ..CampaignSummary::default()
                }
            }
        };
        let partial = !p.is_file();
        Ok(CampaignOut {
            dir: dir.to_path_buf(),
            summary,
            partial,
        })
    }

    /// The finished runs.
    pub fn ok(&self) -> impl Iterator<Item = &Outcome> {
        self.summary.runs.iter().filter(|r| r.ok)
    }

    pub fn run(&self, id: &str) -> Result<&Outcome, String> {
        self.ok()
            .find(|r| r.id == id)
            .ok_or_else(|| format!("run {id} missing or failed in {}", self.dir.display()))
    }

    pub fn analysis(&self, id: &str) -> Result<Value, String> {
        let p = self.dir.join("runs").join(id).join("analysis.json");
        let b = std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_slice(&b).map_err(|e| format!("{}: {e}", p.display()))
    }

    /// The run's (first) drop record.
    pub fn record(&self, id: &str) -> Result<Replay, String> {
        let d = self.dir.join("runs").join(id).join("record");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&d)
            .map_err(|e| format!("{}: {e}", d.display()))?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        files.sort();
        let p = files
            .first()
            .ok_or_else(|| format!("{}: no record", d.display()))?;
        let b = std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))?;
        rig_io::recorder::replay::read(&b).map_err(|e| format!("{}: {e}", p.display()))
    }
}

/// One grid point's drops: a set (and sweep value) at one nominal speed, all repeats.
pub struct Point<'a> {
    pub key: &'a str,
    pub set: &'a str,
    /// A swept set's family (`FKM` for the sets `FKM-<value>`).
    pub family: Option<&'a str>,
    pub sweep_value: Option<f64>,
    /// The nominal drop speed (the repeats' own offsets are in their `variation`), rpm.
    pub speed_rpm: f64,
    pub runs: Vec<&'a Outcome>,
}

impl Point<'_> {
    /// The finite values of one metric over the point's drops.
    pub fn values(&self, f: impl Fn(&Outcome) -> Option<f64>) -> Vec<f64> {
        self.runs
            .iter()
            .filter_map(|r| f(r))
            .filter(|x| x.is_finite())
            .collect()
    }
}

impl CampaignOut {
    /// The finished runs grouped by grid point, in run order.
    pub fn points(&self) -> Vec<Point<'_>> {
        let mut out: Vec<Point<'_>> = Vec::new();
        for r in self.ok() {
            // Rows written before repeats have no point: their id is it.
            let key = if r.point.is_empty() {
                r.id.as_str()
            } else {
                r.point.as_str()
            };
            match out.iter_mut().find(|p| p.key == key) {
                Some(p) => p.runs.push(r),
                None => out.push(Point {
                    key,
                    set: &r.set,
                    family: r.family.as_deref(),
                    sweep_value: r.sweep_value,
                    speed_rpm: r.speed_rpm,
                    runs: vec![r],
                }),
            }
        }
        out
    }

    /// The points of one set, by nominal speed.
    pub fn points_of(&self, set: &str) -> Vec<Point<'_>> {
        let mut v: Vec<Point<'_>> = self.points().into_iter().filter(|p| p.set == set).collect();
        v.sort_by(|a, b| a.speed_rpm.total_cmp(&b.speed_rpm));
        v
    }
}

pub fn mean(v: &[f64]) -> Option<f64> {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    (!f.is_empty()).then(|| f.iter().sum::<f64>() / f.len() as f64)
}

/// The median of the finite values (`stats::median`), `None` when there are none.
pub fn median(v: &[f64]) -> Option<f64> {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    crate::stats::median(&f).ok()
}

fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    for (k, &i) in idx.iter().enumerate() {
        r[i] = k as f64;
    }
    r
}

/// Spearman's rank correlation of x and y (no ties expected).
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 3 {
        return None;
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let mx = mean(&rx)?;
    let my = mean(&ry)?;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..x.len() {
        sxy += (rx[i] - mx) * (ry[i] - my);
        sxx += (rx[i] - mx).powi(2);
        syy += (ry[i] - my).powi(2);
    }
    Some(sxy / (sxx * syy).sqrt())
}

/// Least-squares line y = a + b x: (a, b, R²).
pub fn line_fit(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64)> {
    if x.len() != y.len() || x.len() < 3 {
        return None;
    }
    let mx = mean(x)?;
    let my = mean(y)?;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..x.len() {
        sxy += (x[i] - mx) * (y[i] - my);
        sxx += (x[i] - mx).powi(2);
        syy += (y[i] - my).powi(2);
    }
    let b = sxy / sxx;
    let r2 = if syy > 0.0 {
        sxy * sxy / (sxx * syy)
    } else {
        1.0
    };
    Some((my - b * mx, b, r2))
}

/// The rotor speed of a record at time `t` after the trigger, rad/s.
pub fn speed_at(rep: &Replay, t: f64) -> Option<f64> {
    let t0 = crate::replay_severity::trigger_time_s(rep);
    let i = rep.samples.partition_point(|s| s.time_s < t0 + t);
    rep.samples.get(i).map(|s| s.speed_rad_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics() {
        assert_eq!(
            spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 15.0, 40.0]),
            Some(0.8)
        );
        let (a, b, r2) = line_fit(&[0.0, 1.0, 2.0], &[1.0, 3.0, 5.0]).unwrap();
        assert!((a - 1.0).abs() < 1e-12 && (b - 2.0).abs() < 1e-12 && (r2 - 1.0).abs() < 1e-12);
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }
}
