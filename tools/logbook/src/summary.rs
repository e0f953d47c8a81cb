//! What a bearing set has been through: the Miner sum of its drops' L10 use, the
//! overload counts, the drops left to its limits, the replacement advice, the trend of
//! its severity and the condition changes (crate::condition).

use crate::condition::{self, Change, Indicator, Point};
use crate::entry::{BearingSet, DropRow};
use serde::Serialize;

/// Least-squares slope of `y` against the drop number (1, 2, …), per drop.
pub fn slope_per_drop(y: &[(usize, f64)]) -> Option<f64> {
    if y.len() < 2 {
        return None;
    }
    let n = y.len() as f64;
    let mx = y.iter().map(|p| p.0 as f64).sum::<f64>() / n;
    let my = y.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = y.iter().map(|p| (p.0 as f64 - mx).powi(2)).sum();
    let sxy: f64 = y.iter().map(|p| (p.0 as f64 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// A flagged change of one drop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Flag {
    pub drop_number: usize,
    pub record_path: String,
    #[serde(flatten)]
    pub change: Change,
    /// How the statistic was formed, for the reader.
    pub statistic: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trend {
    /// Slope of the per-drop L10 use, per drop.
    pub utilisation_per_drop: Option<f64>,
    pub d_val_per_drop: Option<f64>,
    pub v_val_per_drop: Option<f64>,
    pub sync_time_s_per_drop: Option<f64>,
    pub friction_per_drop: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetSummary {
    pub set: BearingSet,
    pub drops: usize,
    /// Σ of the per-drop L10 use (Palmgren–Miner), over the drops that have one.
    pub utilisation_sum: f64,
    /// Drops without an L10 use (no C in the metadata, a bushing).
    pub drops_without_utilisation: usize,
    /// Drops whose peak load per bearing exceeded C0.
    pub above_c0: usize,
    /// Drops above `dynamic_factor` × C0.
    pub above_dynamic_limit: usize,
    /// max_drops − drops, if a count is set.
    pub remaining_drops_by_count: Option<i64>,
    /// (utilisation_limit − sum) / mean per-drop use: drops like the ones so far left.
    pub remaining_drops_by_utilisation: Option<f64>,
    /// Why the set should be replaced (empty: keep it).
    pub advice: Vec<String>,
    pub trend: Trend,
    /// Statistics of the last drop on each indicator that has one.
    pub last_drop: Vec<Change>,
    /// Every flagged change, in drop order.
    pub flags: Vec<Flag>,
}

fn statistic_text(c: &Change) -> String {
    format!(
        "modified z-score (Iglewicz & Hoaglin) against {} earlier drops within ±{:.0} % of the speed: median {:.6}, s {:.6} ({}), M = {:.2}, limit |M| > {}",
        c.peers,
        condition::SPEED_BAND * 100.0,
        c.peer_median,
        c.scale,
        c.scale_from,
        c.z,
        condition::Z_LIMIT
    )
}

/// The summary of `set` from its rows (in drop order).
pub fn summarise(set: &BearingSet, rows: &[DropRow]) -> SetSummary {
    let uses: Vec<f64> = rows.iter().filter_map(|r| r.entry.utilisation).collect();
    let utilisation_sum: f64 = uses.iter().sum();
    let above = |k: f64| {
        rows.iter()
            .filter(|r| r.entry.load_ratio_c0.is_some_and(|x| x > k))
            .count()
    };
    let above_c0 = above(1.0);
    let above_dynamic_limit = above(set.spec.dynamic_factor);
    let drops = rows.len();
    let remaining_drops_by_count = set.spec.max_drops.map(|m| m - drops as i64);
    let mean_use = (!uses.is_empty()).then(|| utilisation_sum / uses.len() as f64);
    let remaining_drops_by_utilisation = mean_use
        .filter(|m| *m > 0.0)
        .map(|m| ((set.spec.utilisation_limit - utilisation_sum) / m).max(0.0));
    let mut advice = Vec::new();
    if utilisation_sum >= set.spec.utilisation_limit {
        advice.push(format!(
            "replace: cumulative utilisation {:.3} has reached the limit {}",
            utilisation_sum, set.spec.utilisation_limit
        ));
    }
    if above_dynamic_limit as i64 >= set.spec.max_overloads {
        advice.push(format!(
            "replace: {} drop(s) above the dynamic limit {} × C0 (limit {} overload(s))",
            above_dynamic_limit, set.spec.dynamic_factor, set.spec.max_overloads
        ));
    }
    if let Some(m) = set.spec.max_drops {
        if drops as i64 >= m {
            advice.push(format!("replace: {drops} drops reach the limit of {m}"));
        }
    }
    let series = |f: &dyn Fn(&DropRow) -> Option<f64>| -> Vec<(usize, f64)> {
        rows.iter()
            .filter_map(|r| f(r).map(|v| (r.drop_number, v)))
            .collect()
    };
    let trend = Trend {
        utilisation_per_drop: slope_per_drop(&series(&|r| r.entry.utilisation)),
        d_val_per_drop: slope_per_drop(&series(&|r| Some(r.entry.d_val))),
        v_val_per_drop: slope_per_drop(&series(&|r| Some(r.entry.v_val))),
        sync_time_s_per_drop: slope_per_drop(&series(&|r| r.entry.sync_time_s)),
        friction_per_drop: slope_per_drop(&series(&|r| r.entry.friction_coefficient)),
    };
    let mut flags = Vec::new();
    let mut last_drop = Vec::new();
    for ind in Indicator::ALL {
        let points: Vec<Point> = rows
            .iter()
            .map(|r| Point {
                speed_rpm: r.entry.speed_rpm,
                value: indicator_value(r, ind),
            })
            .collect();
        let ch = condition::changes(ind, &points);
        for (r, c) in rows.iter().zip(&ch) {
            if let Some(c) = c.as_ref().filter(|c| c.flagged) {
                flags.push(Flag {
                    drop_number: r.drop_number,
                    record_path: r.entry.record_path.clone(),
                    statistic: statistic_text(c),
                    change: c.clone(),
                });
            }
        }
        if let Some(Some(c)) = ch.last() {
            last_drop.push(c.clone());
        }
    }
    flags.sort_by_key(|f| f.drop_number);
    SetSummary {
        set: set.clone(),
        drops,
        utilisation_sum,
        drops_without_utilisation: drops - uses.len(),
        above_c0,
        above_dynamic_limit,
        remaining_drops_by_count,
        remaining_drops_by_utilisation,
        advice,
        trend,
        last_drop,
        flags,
    }
}

/// The value of `ind` in a row.
pub fn indicator_value(r: &DropRow, ind: Indicator) -> Option<f64> {
    match ind {
        Indicator::SyncTime => r.entry.sync_time_s,
        Indicator::Friction => r.entry.friction_coefficient,
        Indicator::RaceDecay => r.entry.race_decay_rate_1_s,
        Indicator::WhirlOnset => r.entry.whirl_onset_s,
    }
}
