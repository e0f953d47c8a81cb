//! Two writers on one logbook (the controller's logbook thread and a hand-run
//! `amb logbook add`): each transaction takes the write lock when it begins and waits
//! for the other, so neither fails with "database is locked" and every record lands.

mod support;

use amb_logbook::Logbook;
use support::{entry, new_set};

#[test]
fn two_writers_both_land_every_record() {
    let db = std::env::temp_dir().join(format!("amb-logbook-two-{}.sqlite", std::process::id()));
    let _ = std::fs::remove_file(&db);
    let mut lb = Logbook::open(&db).unwrap();
    for (b, s) in [("a", "A"), ("b", "B")] {
        lb.install(&new_set(b, s)).unwrap();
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
        assert_eq!(
            lb.rows(s.id).unwrap().len(),
            120,
            "bearing {}",
            s.spec.bearing
        );
    }
    let _ = std::fs::remove_file(&db);
}
