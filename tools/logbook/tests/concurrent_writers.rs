//! Two writers on one logbook (the controller's logbook thread and a hand-run
//! `amb logbook add`): each transaction takes the write lock when it begins and waits
//! for the other, so neither fails with "database is locked" and every record lands.

use amb_logbook::{DropEntry, Logbook, NewSet};

fn entry(bearing: &str, hash: &str) -> DropEntry {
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

#[test]
fn two_writers_both_land_every_record() {
    let db = std::env::temp_dir().join(format!("amb-logbook-two-{}.sqlite", std::process::id()));
    let _ = std::fs::remove_file(&db);
    let mut lb = Logbook::open(&db).unwrap();
    for (b, s) in [("a", "A"), ("b", "B")] {
        lb.install(&NewSet {
            rig: "rig".into(),
            bearing: b.into(),
            serial: s.into(),
            installed_utc: "2026-12-01".into(),
            utilisation_limit: 1.0,
            dynamic_factor: 1.6,
            max_overloads: 1,
            max_drops: None,
            note: String::new(),
        })
        .unwrap();
    }
    drop(lb);
    let writers: Vec<_> = (0..2)
        .map(|w| {
            let db = db.clone();
            std::thread::spawn(move || {
                let mut lb = Logbook::open(&db).unwrap();
                for k in 0..60 {
                    let h = format!("w{w}-{k}");
                    lb.add_record(&[entry("a", &h), entry("b", &h)])
                        .unwrap_or_else(|e| panic!("writer {w}, record {k}: {e}"));
                }
            })
        })
        .collect();
    for w in writers {
        w.join().unwrap();
    }
    let lb = Logbook::open(&db).unwrap();
    for s in lb.sets().unwrap() {
        assert_eq!(lb.rows(s.id).unwrap().len(), 120, "bearing {}", s.bearing);
    }
    let _ = std::fs::remove_file(&db);
}
