//! The logbook's schema and its migrations, versioned by SQLite's `user_version`.
//!
//! Version 1:
//! - `bearing_set`: one physical set of backup bearings in one bearing position of a
//!   rig (`rig`, `bearing` as the drop records name them), with its serial number
//!   (once per rig), installed and replaced times and the limits its advice is judged
//!   against. At most one set per position is installed (not replaced) at a time.
//! - `drop_row`: one row per drop and bearing, append-only (triggers refuse UPDATE and
//!   DELETE); `UNIQUE(rig, bearing, record_hash)` counts a record once per position,
//!   whichever set it was added to.
//!
//! A migration runs in one transaction with the version bump; a file of a newer
//! version is refused, never rewritten.

use rusqlite::Connection;

/// The newest schema this build knows.
pub const VERSION: i64 = 1;

const V1: &str = "
CREATE TABLE bearing_set (
    id INTEGER PRIMARY KEY,
    rig TEXT NOT NULL,
    bearing TEXT NOT NULL,
    serial TEXT NOT NULL,
    installed_utc TEXT NOT NULL,
    replaced_utc TEXT,
    utilisation_limit REAL NOT NULL CHECK (utilisation_limit > 0),
    dynamic_factor REAL NOT NULL CHECK (dynamic_factor > 0),
    max_overloads INTEGER NOT NULL CHECK (max_overloads >= 1),
    max_drops INTEGER CHECK (max_drops IS NULL OR max_drops >= 1),
    note TEXT NOT NULL DEFAULT ''
);
CREATE UNIQUE INDEX bearing_set_installed ON bearing_set (rig, bearing) WHERE replaced_utc IS NULL;
CREATE UNIQUE INDEX bearing_set_serial ON bearing_set (rig, serial);

CREATE TABLE drop_row (
    id INTEGER PRIMARY KEY,
    set_id INTEGER NOT NULL REFERENCES bearing_set (id),
    rig TEXT NOT NULL,
    bearing TEXT NOT NULL,
    record_hash TEXT NOT NULL,
    record_path TEXT NOT NULL,
    record_time_utc TEXT NOT NULL,
    added_utc TEXT NOT NULL,
    speed_rpm REAL NOT NULL,
    peak_load_n REAL,
    load_ratio_c0 REAL,
    utilisation REAL,
    d_val REAL NOT NULL,
    v_val REAL NOT NULL,
    sync_time_s REAL,
    speed_loss_rpm REAL,
    friction_coefficient REAL,
    race_decay_rate_1_s REAL,
    whirl_onset_s REAL,
    whirl_frequency_hz REAL,
    whirl_direction TEXT,
    verdict TEXT NOT NULL CHECK (verdict IN ('pass', 'fail', 'unknown')),
    UNIQUE (rig, bearing, record_hash)
);
CREATE INDEX drop_row_set ON drop_row (set_id, id);

CREATE TRIGGER drop_row_append_only_update BEFORE UPDATE ON drop_row
BEGIN SELECT RAISE(ABORT, 'drop rows are append-only'); END;
CREATE TRIGGER drop_row_append_only_delete BEFORE DELETE ON drop_row
BEGIN SELECT RAISE(ABORT, 'drop rows are append-only'); END;
";

/// The migrations, `MIGRATIONS[k]` taking version k to k + 1.
const MIGRATIONS: [&str; VERSION as usize] = [V1];

/// The file's schema version.
pub fn version(c: &Connection) -> rusqlite::Result<i64> {
    c.pragma_query_value(None, "user_version", |r| r.get(0))
}

/// Bring the schema from `from` up to [`VERSION`], one transaction per step.
pub fn migrate(c: &mut Connection, from: i64) -> rusqlite::Result<()> {
    for v in from..VERSION {
        let tx = c.transaction()?;
        tx.execute_batch(MIGRATIONS[v as usize])?;
        tx.pragma_update(None, "user_version", v + 1)?;
        tx.commit()?;
    }
    Ok(())
}
