//! What the logbook stores: bearing sets and drop rows.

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

/// A bearing set as stored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BearingSet {
    pub id: i64,
    pub rig: String,
    pub bearing: String,
    pub serial: String,
    pub installed_utc: String,
    pub replaced_utc: Option<String>,
    pub utilisation_limit: f64,
    pub dynamic_factor: f64,
    pub max_overloads: i64,
    pub max_drops: Option<i64>,
    pub note: String,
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
