//! # amb-logbook
//!
//! The bearing logbook: one SQLite file (docs/logbook.md) that keeps, per rig, its
//! backup-bearing sets and one append-only row per drop and bearing — what each drop
//! took from each physical bearing — and judges the history: the Miner sum of the L10
//! use, the overloads, the drops left and the condition changes across drops.
//!
//! - [`schema`]: tables, triggers and versioned migrations;
//! - [`entry`]: the stored types;
//! - [`condition`]: the modified z-score comparison of a drop with its peers;
//! - [`summary`]: a set's summary, advice and trend;
//! - [`time`]: UTC stamps.
//!
//! Every write is one SQLite transaction (rollback journal, `synchronous = FULL`): a
//! writer killed at any point leaves the rows committed before it and none of the
//! record it was adding.

pub mod condition;
pub mod entry;
pub mod error;
pub mod schema;
pub mod summary;
pub mod time;

pub use entry::{Added, BearingSet, DropEntry, DropRow, NewSet};
pub use error::LogbookError;
pub use summary::SetSummary;

use rusqlite::{params, Connection, OptionalExtension, TransactionBehavior};
use std::path::{Path, PathBuf};

/// An open logbook.
pub struct Logbook {
    conn: Connection,
    path: PathBuf,
}

const SET_COLUMNS: &str = "id, rig, bearing, serial, installed_utc, replaced_utc, utilisation_limit, dynamic_factor, max_overloads, max_drops, note";
const ROW_COLUMNS: &str = "id, set_id, added_utc, rig, bearing, record_hash, record_path, record_time_utc, speed_rpm, peak_load_n, load_ratio_c0, utilisation, d_val, v_val, sync_time_s, speed_loss_rpm, friction_coefficient, race_decay_rate_1_s, whirl_onset_s, whirl_frequency_hz, whirl_direction, verdict";

fn set_from(r: &rusqlite::Row<'_>) -> rusqlite::Result<BearingSet> {
    Ok(BearingSet {
        id: r.get(0)?,
        spec: NewSet {
            rig: r.get(1)?,
            bearing: r.get(2)?,
            serial: r.get(3)?,
            installed_utc: r.get(4)?,
            utilisation_limit: r.get(6)?,
            dynamic_factor: r.get(7)?,
            max_overloads: r.get(8)?,
            max_drops: r.get(9)?,
            note: r.get(10)?,
        },
        replaced_utc: r.get(5)?,
    })
}

fn row_from(r: &rusqlite::Row<'_>) -> rusqlite::Result<DropRow> {
    Ok(DropRow {
        id: r.get(0)?,
        set_id: r.get(1)?,
        drop_number: 0,
        added_utc: r.get(2)?,
        entry: DropEntry {
            rig: r.get(3)?,
            bearing: r.get(4)?,
            record_hash: r.get(5)?,
            record_path: r.get(6)?,
            record_time_utc: r.get(7)?,
            speed_rpm: r.get(8)?,
            peak_load_n: r.get(9)?,
            load_ratio_c0: r.get(10)?,
            utilisation: r.get(11)?,
            d_val: r.get(12)?,
            v_val: r.get(13)?,
            sync_time_s: r.get(14)?,
            speed_loss_rpm: r.get(15)?,
            friction_coefficient: r.get(16)?,
            race_decay_rate_1_s: r.get(17)?,
            whirl_onset_s: r.get(18)?,
            whirl_frequency_hz: r.get(19)?,
            whirl_direction: r.get(20)?,
            verdict: r.get(21)?,
        },
    })
}

/// Correct the set `id` in place in `s`'s position, installed at `was` (see
/// [`Logbook::install`]): refused once it holds drops, or when the new date would
/// take a drop from the set before it.
fn correct_set(tx: &Connection, s: &NewSet, id: i64, was: &str) -> Result<(), LogbookError> {
    let drops: i64 = tx.query_row(
        "SELECT count(*) FROM drop_row WHERE set_id = ?1",
        [id],
        |r| r.get(0),
    )?;
    if drops > 0 {
        return Err(LogbookError::input(
            "serial",
            format!(
                "`{}` is the set in {} / {} since {was} and holds {drops} drops: its date and limits stay as they were judged (a new set needs a new serial)",
                s.serial, s.rig, s.bearing
            ),
        ));
    }
    let before: Option<String> = tx.query_row(
        "SELECT max(installed_utc) FROM bearing_set WHERE rig = ?1 AND bearing = ?2 AND replaced_utc IS NOT NULL",
        params![s.rig, s.bearing],
        |r| r.get(0),
    )?;
    if let Some(b) = before.filter(|b| s.installed_utc <= *b) {
        return Err(LogbookError::input(
            "install date",
            format!(
                "{} is not after {b}, when the set before `{}` in {} / {} was installed",
                s.installed_utc, s.serial, s.rig, s.bearing
            ),
        ));
    }
    // The set before keeps its drops: none of them may fall after the new date.
    let later: i64 = tx.query_row(
        "SELECT count(*) FROM drop_row d JOIN bearing_set b ON d.set_id = b.id
         WHERE b.rig = ?1 AND b.bearing = ?2 AND b.replaced_utc = ?3 AND d.record_time_utc >= ?4",
        params![s.rig, s.bearing, was, s.installed_utc],
        |r| r.get(0),
    )?;
    if later > 0 {
        return Err(LogbookError::input(
            "install date",
            format!(
                "{}: {later} drops of the set before `{}` in {} / {} were recorded at or after it",
                s.installed_utc, s.serial, s.rig, s.bearing
            ),
        ));
    }
    tx.execute(
        "UPDATE bearing_set SET replaced_utc = ?3 WHERE rig = ?1 AND bearing = ?2 AND replaced_utc = ?4",
        params![s.rig, s.bearing, s.installed_utc, was],
    )?;
    tx.execute(
        "UPDATE bearing_set SET installed_utc = ?2, utilisation_limit = ?3, dynamic_factor = ?4, max_overloads = ?5, max_drops = ?6, note = ?7 WHERE id = ?1",
        params![
            id,
            s.installed_utc,
            s.utilisation_limit,
            s.dynamic_factor,
            s.max_overloads,
            s.max_drops,
            s.note
        ],
    )?;
    Ok(())
}

/// Insert `s` as a new set, replacing the one in its position (installed at
/// `in_place_since`, if any); its row id.
fn insert_set(
    tx: &Connection,
    s: &NewSet,
    in_place_since: Option<String>,
) -> Result<i64, LogbookError> {
    let serial_taken: Option<i64> = tx
        .query_row(
            "SELECT id FROM bearing_set WHERE rig = ?1 AND serial = ?2",
            params![s.rig, s.serial],
            |r| r.get(0),
        )
        .optional()?;
    if serial_taken.is_some() {
        return Err(LogbookError::input(
            "serial",
            format!(
                "`{}` is already in this logbook for rig `{}`",
                s.serial, s.rig
            ),
        ));
    }
    if let Some(c) = in_place_since.filter(|c| s.installed_utc <= *c) {
        return Err(LogbookError::input(
            "install date",
            format!(
                "{} is not after {}, when the set now in {} / {} was installed",
                s.installed_utc, c, s.rig, s.bearing
            ),
        ));
    }
    tx.execute(
        "UPDATE bearing_set SET replaced_utc = ?3 WHERE rig = ?1 AND bearing = ?2 AND replaced_utc IS NULL",
        params![s.rig, s.bearing, s.installed_utc],
    )?;
    tx.execute(
        "INSERT INTO bearing_set (rig, bearing, serial, installed_utc, utilisation_limit, dynamic_factor, max_overloads, max_drops, note) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
        params![
            s.rig,
            s.bearing,
            s.serial,
            s.installed_utc,
            s.utilisation_limit,
            s.dynamic_factor,
            s.max_overloads,
            s.max_drops,
            s.note
        ],
    )?;
    Ok(tx.last_insert_rowid())
}

impl Logbook {
    /// Open the logbook at `path`, creating it (and migrating its schema) as needed. A
    /// file that is not a logbook, or is damaged, or has a newer schema is refused and
    /// left as it is.
    pub fn open(path: &Path) -> Result<Logbook, LogbookError> {
        let corrupt = |e: rusqlite::Error| LogbookError::Corrupt {
            path: path.to_path_buf(),
            detail: e.to_string(),
        };
        let mut conn = Connection::open(path).map_err(|e| LogbookError::Open {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        // Another writer's commit holds the file briefly: wait for it (a busy file is
        // not a damaged one).
        conn.busy_timeout(std::time::Duration::from_secs(10))?;
        // A damaged file shows here: SQLite reads the header and checks every page.
        let check: String = conn
            .query_row("PRAGMA quick_check", [], |r| r.get(0))
            .map_err(corrupt)?;
        if check != "ok" {
            return Err(LogbookError::Corrupt {
                path: path.to_path_buf(),
                detail: format!("integrity check: {check}"),
            });
        }
        let v = schema::version(&conn).map_err(corrupt)?;
        if v > schema::VERSION {
            return Err(LogbookError::NewerSchema {
                path: path.to_path_buf(),
                found: v,
                known: schema::VERSION,
            });
        }
        if v == 0 {
            // A version-0 file must be empty (a new file): anything else is not ours.
            let tables: i64 = conn
                .query_row("SELECT count(*) FROM sqlite_master", [], |r| r.get(0))
                .map_err(corrupt)?;
            if tables > 0 {
                return Err(LogbookError::Corrupt {
                    path: path.to_path_buf(),
                    detail: "an SQLite database, but not an amb logbook (no schema version)".into(),
                });
            }
        }
        // Only now, with the file known to be ours, the settings that may write to it.
        conn.pragma_update(None, "journal_mode", "DELETE")
            .map_err(corrupt)?;
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(corrupt)?;
        conn.pragma_update(None, "foreign_keys", "ON")
            .map_err(corrupt)?;
        schema::migrate(&mut conn, v)?;
        Ok(Logbook {
            conn,
            path: path.to_path_buf(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Start a new bearing set in its position; the set installed there before (if
    /// any) is marked replaced at the new one's install time.
    ///
    /// Installing again the serial of the set in place corrects that set (its date,
    /// limits and note) as long as no drop has been added to it: a set entered with
    /// the wrong date, or with today's default when earlier drops are still to be
    /// added, is put right without a new logbook. Once it holds drops it is refused.
    pub fn install(&mut self, s: &NewSet) -> Result<BearingSet, LogbookError> {
        s.validate()?;
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        let in_place: Option<(i64, String, String)> = tx
            .query_row(
                "SELECT id, serial, installed_utc FROM bearing_set WHERE rig = ?1 AND bearing = ?2 AND replaced_utc IS NULL",
                params![s.rig, s.bearing],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()?;
        let id = match in_place {
            Some((id, serial, was)) if serial == s.serial => {
                correct_set(&tx, s, id, &was)?;
                id
            }
            other => insert_set(&tx, s, other.map(|p| p.2))?,
        };
        let set = tx.query_row(
            &format!("SELECT {SET_COLUMNS} FROM bearing_set WHERE id = ?1"),
            [id],
            set_from,
        )?;
        tx.commit()?;
        Ok(set)
    }

    /// Add the entries of one record (one per bearing) in one transaction: all or
    /// none. An entry whose record the position already holds is counted as a
    /// duplicate and not added again. Each entry goes to the set that was in its
    /// position at the record's time (installed at or before it, not yet replaced);
    /// a record older than every set of its position, or a position without a set, is
    /// refused.
    pub fn add_record(&mut self, entries: &[DropEntry]) -> Result<Added, LogbookError> {
        for e in entries {
            e.validate()?;
        }
        let added_utc = time::now_utc();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        let mut out = Added::default();
        for e in entries {
            // The set that was in the position when the drop happened.
            let set: Option<i64> = tx
                .query_row(
                    "SELECT id FROM bearing_set WHERE rig = ?1 AND bearing = ?2 AND installed_utc <= ?3
                     AND (replaced_utc IS NULL OR ?3 < replaced_utc) ORDER BY installed_utc DESC LIMIT 1",
                    params![e.rig, e.bearing, e.record_time_utc],
                    |r| r.get(0),
                )
                .optional()?;
            let Some(set) = set else {
                let first: Option<String> = tx.query_row(
                    "SELECT min(installed_utc) FROM bearing_set WHERE rig = ?1 AND bearing = ?2",
                    params![e.rig, e.bearing],
                    |r| r.get(0),
                )?;
                return Err(match first {
                    Some(first) => LogbookError::BeforeFirstSet {
                        rig: e.rig.clone(),
                        bearing: e.bearing.clone(),
                        record: e.record_path.clone(),
                        time: e.record_time_utc.clone(),
                        first,
                    },
                    None => LogbookError::NoBearingSet {
                        rig: e.rig.clone(),
                        bearing: e.bearing.clone(),
                    },
                });
            };
            let n = tx.execute(
                "INSERT INTO drop_row (set_id, rig, bearing, record_hash, record_path, record_time_utc, added_utc, speed_rpm, peak_load_n, load_ratio_c0, utilisation, d_val, v_val, sync_time_s, speed_loss_rpm, friction_coefficient, race_decay_rate_1_s, whirl_onset_s, whirl_frequency_hz, whirl_direction, verdict)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21)
                 ON CONFLICT (rig, bearing, record_hash) DO NOTHING",
                params![
                    set,
                    e.rig,
                    e.bearing,
                    e.record_hash,
                    e.record_path,
                    e.record_time_utc,
                    added_utc,
                    e.speed_rpm,
                    e.peak_load_n,
                    e.load_ratio_c0,
                    e.utilisation,
                    e.d_val,
                    e.v_val,
                    e.sync_time_s,
                    e.speed_loss_rpm,
                    e.friction_coefficient,
                    e.race_decay_rate_1_s,
                    e.whirl_onset_s,
                    e.whirl_frequency_hz,
                    e.whirl_direction,
                    e.verdict
                ],
            )?;
            if n == 0 {
                out.duplicates += 1;
            } else {
                out.rows += 1;
            }
        }
        tx.commit()?;
        Ok(out)
    }

    /// Every bearing set, installed and replaced, by rig, bearing and install order.
    pub fn sets(&self) -> Result<Vec<BearingSet>, LogbookError> {
        let mut st = self.conn.prepare(&format!(
            "SELECT {SET_COLUMNS} FROM bearing_set ORDER BY rig, bearing, id"
        ))?;
        let v = st.query_map([], set_from)?.collect::<Result<Vec<_>, _>>()?;
        Ok(v)
    }

    /// The drops of a set in the order they were added, numbered from 1.
    pub fn rows(&self, set_id: i64) -> Result<Vec<DropRow>, LogbookError> {
        let mut st = self.conn.prepare(&format!(
            "SELECT {ROW_COLUMNS} FROM drop_row WHERE set_id = ?1 ORDER BY id"
        ))?;
        let mut v = st
            .query_map([set_id], row_from)?
            .collect::<Result<Vec<_>, _>>()?;
        for (i, r) in v.iter_mut().enumerate() {
            r.drop_number = i + 1;
        }
        Ok(v)
    }

    /// The summaries of the sets in use (or, with `all`, of every set), optionally
    /// only of one bearing position.
    pub fn summaries(
        &self,
        bearing: Option<&str>,
        all: bool,
    ) -> Result<Vec<SetSummary>, LogbookError> {
        let sets = self.sets()?;
        if let Some(b) = bearing {
            if !sets.iter().any(|s| s.spec.bearing == b) {
                let mut known: Vec<String> = sets.iter().map(|s| s.spec.bearing.clone()).collect();
                known.sort();
                known.dedup();
                return Err(LogbookError::UnknownBearing {
                    rig: None,
                    bearing: b.into(),
                    known: if known.is_empty() {
                        "none yet".into()
                    } else {
                        known.join(", ")
                    },
                });
            }
        }
        let mut out = Vec::new();
        for s in sets {
            if bearing.is_some_and(|b| b != s.spec.bearing) || (!all && s.replaced_utc.is_some()) {
                continue;
            }
            let rows = self.rows(s.id)?;
            out.push(summary::summarise(&s, &rows));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn entry(bearing: &str, hash: &str, u: f64) -> DropEntry {
        DropEntry {
            rig: "rig".into(),
            bearing: bearing.into(),
            record_hash: hash.into(),
            record_path: format!("{hash}.mcap"),
            record_time_utc: "2026-12-25T00:00:00Z".into(),
            speed_rpm: 6000.0,
            peak_load_n: Some(1000.0),
            load_ratio_c0: Some(0.5),
            utilisation: Some(u),
            d_val: 10.0,
            v_val: 100.0,
            sync_time_s: Some(0.1),
            speed_loss_rpm: Some(10.0),
            friction_coefficient: Some(0.1),
            race_decay_rate_1_s: None,
            whirl_onset_s: None,
            whirl_frequency_hz: None,
            whirl_direction: None,
            verdict: "pass".into(),
        }
    }

    pub(crate) fn new_set(bearing: &str, serial: &str) -> NewSet {
        NewSet {
            rig: "rig".into(),
            bearing: bearing.into(),
            serial: serial.into(),
            installed_utc: "2026-12-01".into(),
            utilisation_limit: 1.0,
            dynamic_factor: 1.6,
            max_overloads: 1,
            max_drops: Some(3),
            note: String::new(),
        }
    }

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("amb-logbook-{}-{name}", std::process::id()));
        let _ = std::fs::remove_file(&d);
        d
    }

    /// A new logbook at `temp(name)` with set S1 in position `a`.
    fn with_set(name: &str) -> (PathBuf, Logbook) {
        let p = temp(name);
        let mut lb = Logbook::open(&p).unwrap();
        lb.install(&new_set("a", "S1")).unwrap();
        (p, lb)
    }

    #[test]
    fn rows_are_append_only_and_counted_once() {
        let (p, mut lb) = with_set("append");
        assert_eq!(lb.add_record(&[entry("a", "h1", 0.01)]).unwrap().rows, 1);
        let again = lb.add_record(&[entry("a", "h1", 0.01)]).unwrap();
        assert_eq!((again.rows, again.duplicates), (0, 1));
        for sql in [
            "UPDATE drop_row SET utilisation = 0",
            "DELETE FROM drop_row",
        ] {
            let e = lb.conn.execute(sql, []).unwrap_err().to_string();
            assert!(e.contains("append-only"), "{e}");
        }
        // A new set in the position: the old one is replaced; the same record is still
        // a duplicate there.
        let mut second = new_set("a", "S2");
        second.installed_utc = "2026-12-02".into();
        lb.install(&second).unwrap();
        let mut late = entry("a", "h1", 0.01);
        late.record_time_utc = "2026-12-03T00:00:00Z".into();
        assert_eq!(lb.add_record(&[late]).unwrap().duplicates, 1);
        let sets = lb.sets().unwrap();
        assert_eq!(sets.len(), 2);
        assert_eq!(sets[0].replaced_utc.as_deref(), Some("2026-12-02"));
        assert!(
            lb.install(&new_set("b", "S2")).is_err(),
            "a serial is one set"
        );
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn a_record_is_all_or_nothing() {
        let (p, mut lb) = with_set("atomic");
        // `b` has no set: the whole record is refused, `a`'s entry included.
        let e = lb
            .add_record(&[entry("a", "h1", 0.01), entry("b", "h1", 0.01)])
            .unwrap_err();
        assert!(matches!(e, LogbookError::NoBearingSet { .. }), "{e}");
        assert_eq!(lb.rows(1).unwrap().len(), 0);
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn advice_at_the_limits() {
        let (p, mut lb) = with_set("advice");
        for (k, u) in [0.2, 0.3].iter().enumerate() {
            lb.add_record(&[entry("a", &format!("h{k}"), *u)]).unwrap();
        }
        let s = &lb.summaries(None, false).unwrap()[0];
        assert!((s.utilisation_sum - 0.5).abs() < 1e-12);
        assert_eq!(s.remaining_drops_by_count, Some(1));
        assert!((s.remaining_drops_by_utilisation.unwrap() - 2.0).abs() < 1e-12);
        assert!(s.advice.is_empty());
        let mut over = entry("a", "h9", 0.1);
        over.load_ratio_c0 = Some(1.7);
        lb.add_record(&[over]).unwrap();
        let s = &lb.summaries(Some("a"), false).unwrap()[0];
        assert_eq!((s.above_c0, s.above_dynamic_limit), (1, 1));
        assert_eq!(s.advice.len(), 2, "{:?}", s.advice);
        assert!(lb.summaries(Some("zz"), false).is_err());
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn a_drop_goes_to_the_set_that_was_in_place_at_its_time() {
        let (p, mut lb) = with_set("by-time");
        let mut second = new_set("a", "S2");
        second.installed_utc = "2026-12-20".into();
        lb.install(&second).unwrap();
        // Recorded on the first set, added after the replacement.
        let mut old = entry("a", "h-old", 0.01);
        old.record_time_utc = "2026-12-10T08:00:00Z".into();
        lb.add_record(&[old]).unwrap();
        lb.add_record(&[entry("a", "h-new", 0.02)]).unwrap();
        assert_eq!(lb.rows(1).unwrap()[0].entry.record_hash, "h-old");
        assert_eq!(lb.rows(2).unwrap()[0].entry.record_hash, "h-new");
        // Older than every set of the position: refused, naming the record.
        let mut older = entry("a", "h-older", 0.01);
        older.record_time_utc = "2026-11-01T00:00:00Z".into();
        let e = lb.add_record(&[older]).unwrap_err();
        assert!(matches!(e, LogbookError::BeforeFirstSet { .. }), "{e}");
        // A new set must come after the one in place.
        let mut early = new_set("a", "S3");
        early.installed_utc = "2026-12-15".into();
        assert!(lb
            .install(&early)
            .unwrap_err()
            .to_string()
            .contains("not after"));
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn a_set_without_drops_can_be_corrected_and_one_with_drops_cannot() {
        let (p, mut lb) = with_set("amend");
        let mut s1 = entry("a", "h1", 0.01);
        s1.record_time_utc = "2026-12-05T00:00:00Z".into();
        lb.add_record(&[s1]).unwrap();
        // S2 entered with a date too late for a drop recorded on it.
        let mut s2 = new_set("a", "S2");
        s2.installed_utc = "2026-12-20".into();
        lb.install(&s2).unwrap();
        let mut on_s2 = entry("a", "h2", 0.01);
        on_s2.record_time_utc = "2026-12-10T00:00:00Z".into();
        // Not before the drop of S1 it would take over.
        s2.installed_utc = "2026-12-04".into();
        let e = lb.install(&s2).unwrap_err().to_string();
        assert!(e.contains("1 drops of the set before"), "{e}");
        s2.installed_utc = "2026-12-08".into();
        s2.max_drops = Some(9);
        let set = lb.install(&s2).unwrap();
        assert_eq!(
            (set.id, set.spec.installed_utc.as_str(), set.spec.max_drops),
            (2, "2026-12-08", Some(9))
        );
        assert_eq!(
            lb.sets().unwrap()[0].replaced_utc.as_deref(),
            Some("2026-12-08")
        );
        lb.add_record(&[on_s2]).unwrap();
        assert_eq!(lb.rows(2).unwrap().len(), 1);
        // Now S2 holds a drop: its date stays.
        s2.installed_utc = "2026-12-07".into();
        let e = lb.install(&s2).unwrap_err().to_string();
        assert!(e.contains("holds 1 drops"), "{e}");
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn rows_that_would_corrupt_the_sums_are_refused() {
        let (p, mut lb) = with_set("finite");
        let cases: [fn(&mut DropEntry); 4] = [
            |e| e.utilisation = Some(f64::INFINITY),
            |e| e.load_ratio_c0 = Some(f64::NAN),
            |e| e.utilisation = Some(-1e-3),
            |e| e.record_time_utc = "yesterday".into(),
        ];
        for (k, f) in cases.iter().enumerate() {
            let mut e = entry("a", &format!("h{k}"), 0.01);
            f(&mut e);
            assert!(
                matches!(lb.add_record(&[e]), Err(LogbookError::Input { .. })),
                "case {k}"
            );
        }
        assert!(lb.rows(1).unwrap().is_empty());
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn damaged_and_foreign_files_are_refused_and_kept() {
        let p = temp("garbage");
        std::fs::write(&p, vec![0x5au8; 8192]).unwrap();
        let e = Logbook::open(&p).err().unwrap();
        assert!(matches!(e, LogbookError::Corrupt { .. }), "{e}");
        assert!(e.to_string().contains(&p.display().to_string()));
        assert_eq!(std::fs::read(&p).unwrap(), vec![0x5au8; 8192]);
        let _ = std::fs::remove_file(&p);
        // A foreign database in WAL mode: refused without a byte changed (setting the
        // journal mode before the check would rewrite its header).
        let c = Connection::open(&p).unwrap();
        let _: String = c
            .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
            .unwrap();
        c.execute_batch("CREATE TABLE t(x); INSERT INTO t VALUES (1)")
            .unwrap();
        drop(c);
        let before = std::fs::read(&p).unwrap();
        assert!(matches!(
            Logbook::open(&p),
            Err(LogbookError::Corrupt { .. })
        ));
        assert_eq!(std::fs::read(&p).unwrap(), before);
        let _ = std::fs::remove_file(&p);
        let c = Connection::open(&p).unwrap();
        c.pragma_update(None, "user_version", 99).unwrap();
        drop(c);
        assert!(matches!(
            Logbook::open(&p),
            Err(LogbookError::NewerSchema { found: 99, .. })
        ));
        let _ = std::fs::remove_file(&p);
    }
}
