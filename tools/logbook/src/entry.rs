//! What the logbook stores: bearing sets and drop rows.

use crate::error::LogbookError;
use crate::time;
use serde::Serialize;

/// Defaults of a new bearing set's limits.
pub const DEFAULT_UTILISATION_LIMIT: f64 = 1.0;
/// Dynamic limit on C0: 1.6 × C0, the top of the 1.1–1.6 × C0 that rolling bearings
/// bear under contacts shorter than ~2 ms (001_… 5.4).
pub const DEFAULT_DYNAMIC_FACTOR: f64 = 1.6;
pub const DEFAULT_MAX_OVERLOADS: i64 = 1;

/// A new bearing set (`amb logbook install`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NewSet {
    pub rig: String,
    pub bearing: String,
    pub serial: String,
    /// `YYYY-MM-DD` or `YYYY-MM-DDTHH:MM:SSZ`.
    pub installed_utc: String,
    /// Replace when the Miner sum of the per-drop L10 use reaches this (1 = the whole
    /// L10 life; a lab may set less).
    pub utilisation_limit: f64,
    /// Peak load per bearing above this × C0 is an overload ("above the dynamic limit").
    pub dynamic_factor: f64,
    /// Replace after this many overloads.
    pub max_overloads: i64,
    /// Replace after this many drops (the manufacturer's or the lab's count), if any.
    pub max_drops: Option<i64>,
    pub note: String,
}

/// A bearing set as stored: what was installed, its row id and when it was replaced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BearingSet {
    pub id: i64,
    #[serde(flatten)]
    pub spec: NewSet,
    pub replaced_utc: Option<String>,
}

/// What one drop did to one bearing (from its severity report).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DropEntry {
    pub rig: String,
    pub bearing: String,
    /// SHA-256 of the record file, hex.
    pub record_hash: String,
    pub record_path: String,
    /// When the drop happened (the record's time stamp, or its file time).
    pub record_time_utc: String,
    /// Rotor speed at the drop, rpm.
    pub speed_rpm: f64,
    /// Peak load of one ball bearing of the most loaded contact, N.
    pub peak_load_n: Option<f64>,
    /// peak_load_n / C0.
    pub load_ratio_c0: Option<f64>,
    /// L10 use of the drop: revolutions / L10 of the most critical contact.
    pub utilisation: Option<f64>,
    pub d_val: f64,
    /// 1/s.
    pub v_val: f64,
    pub sync_time_s: Option<f64>,
    pub speed_loss_rpm: Option<f64>,
    pub friction_coefficient: Option<f64>,
    pub race_decay_rate_1_s: Option<f64>,
    pub whirl_onset_s: Option<f64>,
    pub whirl_frequency_hz: Option<f64>,
    pub whirl_direction: Option<String>,
    /// `pass`, `fail` or `unknown` (the severity analysis's verdict for this bearing).
    pub verdict: String,
}

/// A stored drop row: the entry, its set and its place in the set's history.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DropRow {
    pub id: i64,
    pub set_id: i64,
    /// 1-based drop number on this bearing set.
    pub drop_number: usize,
    pub added_utc: String,
    #[serde(flatten)]
    pub entry: DropEntry,
}

/// What `add` did with a record's entries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Added {
    pub rows: usize,
    /// Entries whose record the logbook already holds for that bearing position.
    pub duplicates: usize,
}

impl NewSet {
    /// Refuse what cannot describe a set: empty names, a date that is not UTC, limits
    /// that are not positive finite numbers.
    pub fn validate(&self) -> Result<(), LogbookError> {
        for (what, v) in [
            ("rig", &self.rig),
            ("bearing", &self.bearing),
            ("serial", &self.serial),
        ] {
            if v.trim().is_empty() {
                return Err(LogbookError::input(what, "must not be empty".into()));
            }
        }
        if !time::is_utc_stamp(&self.installed_utc) {
            return Err(LogbookError::input(
                "install date",
                format!(
                    "`{}` is not YYYY-MM-DD or YYYY-MM-DDTHH:MM:SSZ",
                    self.installed_utc
                ),
            ));
        }
        for (what, v) in [
            ("utilisation limit", self.utilisation_limit),
            ("dynamic factor", self.dynamic_factor),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LogbookError::input(
                    what,
                    format!("{v} must be a positive number"),
                ));
            }
        }
        if self.max_overloads < 1 {
            return Err(LogbookError::input(
                "max overloads",
                format!("{} must be at least 1", self.max_overloads),
            ));
        }
        if self.max_drops.is_some_and(|m| m < 1) {
            return Err(LogbookError::input(
                "max drops",
                "must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

impl DropEntry {
    /// Refuse a row that would corrupt the sums: a number that is not finite, a
    /// negative load or use, a verdict the schema does not know, a time that is not UTC.
    pub fn validate(&self) -> Result<(), LogbookError> {
        let what = |k: &str| format!("{k} of bearing `{}` in {}", self.bearing, self.record_path);
        let values = [
            ("speed", Some(self.speed_rpm)),
            ("D_val", Some(self.d_val)),
            ("V_val", Some(self.v_val)),
            ("peak load", self.peak_load_n),
            ("load ratio", self.load_ratio_c0),
            ("utilisation", self.utilisation),
            ("sync time", self.sync_time_s),
            ("speed loss", self.speed_loss_rpm),
            ("friction coefficient", self.friction_coefficient),
            ("race decay rate", self.race_decay_rate_1_s),
            ("whirl onset", self.whirl_onset_s),
            ("whirl frequency", self.whirl_frequency_hz),
        ];
        for (k, v) in values {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return Err(LogbookError::input(
                    &what(k),
                    format!("{v} is not a finite number"),
                ));
            }
        }
        for (k, v) in [
            ("peak load", self.peak_load_n),
            ("load ratio", self.load_ratio_c0),
            ("utilisation", self.utilisation),
        ] {
            if v.is_some_and(|v| v < 0.0) {
                return Err(LogbookError::input(&what(k), "must not be negative".into()));
            }
        }
        if !matches!(self.verdict.as_str(), "pass" | "fail" | "unknown") {
            return Err(LogbookError::input(
                &what("verdict"),
                format!("`{}` is not pass, fail or unknown", self.verdict),
            ));
        }
        if !time::is_utc_stamp(&self.record_time_utc) {
            return Err(LogbookError::input(
                &what("record time"),
                format!("`{}` is not a UTC time", self.record_time_utc),
            ));
        }
        Ok(())
    }
}
