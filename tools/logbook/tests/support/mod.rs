//! The drop row and bearing set the logbook's tests and benches write: an expander
//! drop from 6000 rpm on rig `rig`, and a set installed on 2026-12-01.

use amb_logbook::{DropEntry, NewSet};

pub fn entry(bearing: &str, hash: &str) -> DropEntry {
    DropEntry {
        rig: "rig".into(),
        bearing: bearing.into(),
        record_hash: hash.into(),
        record_path: format!("{hash}.mcap"),
        record_time_utc: "2026-12-25T00:00:00Z".into(),
        speed_rpm: 6000.0,
        peak_load_n: Some(1500.0),
        load_ratio_c0: Some(0.05),
        utilisation: Some(1e-6),
        d_val: 80.0,
        v_val: 5e4,
        sync_time_s: Some(0.16),
        speed_loss_rpm: Some(80.0),
        friction_coefficient: Some(0.1),
        race_decay_rate_1_s: Some(0.014),
        whirl_onset_s: None,
        whirl_frequency_hz: None,
        whirl_direction: None,
        verdict: "pass".into(),
    }
}

pub fn new_set(bearing: &str, serial: &str) -> NewSet {
    NewSet {
        rig: "rig".into(),
        bearing: bearing.into(),
        serial: serial.into(),
        installed_utc: "2026-12-01".into(),
        utilisation_limit: 1.0,
        dynamic_factor: 1.6,
        max_overloads: 1,
        max_drops: None,
        note: String::new(),
    }
}
