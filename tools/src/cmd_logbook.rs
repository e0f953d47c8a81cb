//! `amb logbook`: the bearing logbook (docs/logbook.md) — `install` a bearing set,
//! `add` drop files, `show` the history and advice, `report` the trend plots.

use crate::logbook::{drop_files, entries_of_file, EntryError};
use crate::severity::Settings;
use amb_logbook::entry::{
    DEFAULT_DYNAMIC_FACTOR, DEFAULT_MAX_OVERLOADS, DEFAULT_UTILISATION_LIMIT,
};
use amb_logbook::{time, Logbook, LogbookError, NewSet, SetSummary};
use std::path::{Path, PathBuf};

/// The logbook file when no `--db` is given.
pub const DEFAULT_DB: &str = "amb-logbook.sqlite";

#[derive(Debug, clap::Args)]
pub struct LogbookArgs {
    /// The logbook file (SQLite), created when missing.
    #[arg(long, global = true, default_value = DEFAULT_DB, value_name = "FILE")]
    pub db: PathBuf,
    #[command(subcommand)]
    pub cmd: LogbookCmd,
}

#[derive(Debug, clap::Subcommand)]
pub enum LogbookCmd {
    /// Start a new bearing set in a bearing position (the set there before is marked
    /// replaced).
    Install {
        /// The rig, as its drop files name it (`[rig] name`, e.g. expander).
        #[arg(long)]
        rig: String,
        /// The bearing position, as the rig names its backup bearing (e.g.
        /// bb-expander-end).
        #[arg(long)]
        bearing: String,
        /// The set's serial number. The serial of the set in place, given again,
        /// corrects that set (date, limits, note) while it holds no drops.
        #[arg(long)]
        serial: String,
        /// Install date, YYYY-MM-DD or YYYY-MM-DDTHH:MM:SSZ (default: now, UTC).
        #[arg(long)]
        date: Option<String>,
        /// Replace at this cumulative L10 use (Miner sum; 1 = the whole L10 life).
        #[arg(long, default_value_t = DEFAULT_UTILISATION_LIMIT)]
        utilisation_limit: f64,
        /// Peak load per bearing above this × C0 is an overload (001_… 5.4: rolling
        /// bearings bear 1.1–1.6 × C0 in contacts under ~2 ms).
        #[arg(long, default_value_t = DEFAULT_DYNAMIC_FACTOR)]
        dynamic_factor: f64,
        /// Replace after this many overloads.
        #[arg(long, default_value_t = DEFAULT_MAX_OVERLOADS)]
        max_overloads: i64,
        /// Replace after this many drops (e.g. the manufacturer's rating).
        #[arg(long)]
        max_drops: Option<i64>,
        /// Free text (supplier, lot, mounting).
        #[arg(long, default_value = "")]
        note: String,
    },
    /// Add drops: drop files (`amb sim` output, recorder drop-NNNNNN.mcap) or folders
    /// of them (a campaign's output, a recorder's folder), each record counted once.
    Add {
        #[arg(required = true, value_name = "RECORD|DIR")]
        inputs: Vec<PathBuf>,
        /// Print what was added as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The bearing sets in use: cumulative utilisation, overloads, drops left, advice,
    /// trend and condition changes.
    Show {
        /// Only this bearing position.
        #[arg(long)]
        bearing: Option<String>,
        /// Also the replaced sets.
        #[arg(long)]
        all: bool,
        #[arg(long)]
        json: bool,
    },
    /// One HTML file with each set's trend plots against drop number.
    Report {
        #[arg(long, value_name = "F.html")]
        out: PathBuf,
        #[arg(long)]
        bearing: Option<String>,
        #[arg(long)]
        all: bool,
        /// Replace an existing --out file.
        #[arg(long)]
        overwrite: bool,
    },
}

#[derive(Debug, thiserror::Error)]
pub enum LogbookCmdError {
    #[error(transparent)]
    Logbook(#[from] LogbookError),
    #[error(transparent)]
    Entry(#[from] EntryError),
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    #[error("{0}")]
    Plot(String),
    #[error("JSON output: {0}")]
    Json(#[from] serde_json::Error),
    #[error("{failed} of {total} files could not be added (see above); the others were")]
    SomeFailed { failed: usize, total: usize },
}

/// What `add` did with one file.
#[derive(Debug, serde::Serialize)]
struct FileOutcome {
    file: String,
    rows: usize,
    duplicates: usize,
    error: Option<String>,
}

/// Analyse and add each drop file; a file that cannot be read or analysed, or whose
/// bearing has no set, is reported and the others are still added.
pub fn add_files(
    lb: &mut Logbook,
    files: &[PathBuf],
    settings: &Settings,
) -> Vec<(PathBuf, Result<amb_logbook::Added, LogbookCmdError>)> {
    files
        .iter()
        .map(|f| {
            let r = entries_of_file(f, settings)
                .map_err(LogbookCmdError::from)
                .and_then(|e| lb.add_record(&e).map_err(LogbookCmdError::from));
            (f.clone(), r)
        })
        .collect()
}

fn print_summary(s: &SetSummary) {
    let set = &s.set;
    println!(
        "{} / {}: serial {}, installed {}{}",
        set.spec.rig,
        set.spec.bearing,
        set.spec.serial,
        set.spec.installed_utc,
        set.replaced_utc
            .as_ref()
            .map_or(String::new(), |r| format!(", replaced {r}"))
    );
    println!(
        "  {} drops; cumulative utilisation {:.4e} of {} (Miner sum of the per-drop L10 use{})",
        s.drops,
        s.utilisation_sum,
        set.spec.utilisation_limit,
        if s.drops_without_utilisation > 0 {
            format!("; {} drops have none", s.drops_without_utilisation)
        } else {
            String::new()
        }
    );
    println!(
        "  {} above C0, {} above the dynamic limit {} x C0 (replace at {}); drops left: {} by count, {} by utilisation",
        s.above_c0,
        s.above_dynamic_limit,
        set.spec.dynamic_factor,
        set.spec.max_overloads,
        s.remaining_drops_by_count
            .map_or_else(|| "-".into(), |v| v.to_string()),
        s.remaining_drops_by_utilisation
            .map_or_else(|| "-".into(), |v| format!("{v:.0}"))
    );
    let t = &s.trend;
    let f = |v: Option<f64>, scale: f64, unit: &str| {
        v.map_or_else(|| "-".into(), |x| format!("{:+.3e}{unit}", x * scale))
    };
    println!(
        "  trend per drop: L10 use {}, D_val {}, V_val {}, sync time {}, friction {}",
        f(t.utilisation_per_drop, 1.0, ""),
        f(t.d_val_per_drop, 1.0, ""),
        f(t.v_val_per_drop, 1.0, " 1/s"),
        f(t.sync_time_s_per_drop, 1e3, " ms"),
        f(t.friction_per_drop, 1.0, "")
    );
    for c in &s.last_drop {
        println!(
            "  last drop: {} = {:.6} (median of {} peers {:.6}, M = {:+.2}{})",
            c.indicator.name(),
            c.value,
            c.peers,
            c.peer_median,
            c.z,
            if c.flagged { ", CHANGED" } else { "" }
        );
    }
    if s.flags.is_empty() {
        println!("  condition: no change flagged");
    }
    for fl in &s.flags {
        println!(
            "  condition change at drop {} ({}): {} = {:.6}; {}",
            fl.drop_number,
            fl.record_path,
            fl.change.indicator.name(),
            fl.change.value,
            fl.statistic
        );
    }
    for a in &s.advice {
        println!("  ADVICE: {a}");
    }
}

pub fn cmd_logbook(a: &LogbookArgs) -> Result<(), LogbookCmdError> {
    match &a.cmd {
        LogbookCmd::Install {
            rig,
            bearing,
            serial,
            date,
            utilisation_limit,
            dynamic_factor,
            max_overloads,
            max_drops,
            note,
        } => {
            let new = NewSet {
                rig: rig.clone(),
                bearing: bearing.clone(),
                serial: serial.clone(),
                installed_utc: date.clone().unwrap_or_else(time::now_utc),
                utilisation_limit: *utilisation_limit,
                dynamic_factor: *dynamic_factor,
                max_overloads: *max_overloads,
                max_drops: *max_drops,
                note: note.clone(),
            };
            // Refused before the logbook file is created or touched.
            new.validate()?;
            let mut lb = Logbook::open(&a.db)?;
            let again = lb.sets()?.iter().any(|x| {
                (&x.spec.rig, &x.spec.bearing, &x.spec.serial)
                    == (&new.rig, &new.bearing, &new.serial)
                    && x.replaced_utc.is_none()
            });
            let set = lb.install(&new)?;
            println!(
                "{}: bearing set {} {} in {} / {} on {}",
                a.db.display(),
                if again { "corrected" } else { "installed" },
                set.spec.serial,
                set.spec.rig,
                set.spec.bearing,
                set.spec.installed_utc
            );
            Ok(())
        }
        LogbookCmd::Add { inputs, json } => {
            let mut lb = Logbook::open(&a.db)?;
            let files = drop_files(inputs)?;
            let done = add_files(&mut lb, &files, &Settings::default());
            let mut failed = 0;
            let mut out = Vec::new();
            for (f, r) in &done {
                let o = match r {
                    Ok(ad) => FileOutcome {
                        file: f.display().to_string(),
                        rows: ad.rows,
                        duplicates: ad.duplicates,
                        error: None,
                    },
                    Err(e) => {
                        failed += 1;
                        FileOutcome {
                            file: f.display().to_string(),
                            rows: 0,
                            duplicates: 0,
                            error: Some(e.to_string()),
                        }
                    }
                };
                if !json {
                    match &o.error {
                        Some(e) => eprintln!("amb: {}: not added: {e}", o.file),
                        None if o.rows == 0 => {
                            println!(
                                "{}: already in the logbook ({} bearings)",
                                o.file, o.duplicates
                            )
                        }
                        None => println!("{}: {} bearing rows added", o.file, o.rows),
                    }
                }
                out.push(o);
            }
            if *json {
                let text = serde_json::to_string_pretty(&out)?;
                println!("{text}");
            }
            if failed > 0 {
                return Err(LogbookCmdError::SomeFailed {
                    failed,
                    total: done.len(),
                });
            }
            Ok(())
        }
        LogbookCmd::Show { bearing, all, json } => {
            let lb = open_existing(&a.db)?;
            let sums = lb.summaries(bearing.as_deref(), *all)?;
            if *json {
                let text = serde_json::to_string_pretty(&sums)?;
                println!("{text}");
            } else if sums.is_empty() {
                println!("{}: no bearing set installed yet", a.db.display());
            } else {
                for s in &sums {
                    print_summary(s);
                }
            }
            Ok(())
        }
        LogbookCmd::Report {
            out,
            bearing,
            all,
            overwrite,
        } => report(&a.db, out, bearing.as_deref(), *all, *overwrite),
    }
}

/// Reading commands do not create a logbook that is not there.
fn open_existing(db: &Path) -> Result<Logbook, LogbookCmdError> {
    if !db.exists() {
        return Err(LogbookError::Open {
            path: db.to_path_buf(),
            detail: "no such logbook (amb logbook install creates one; --db names another)".into(),
        }
        .into());
    }
    Ok(Logbook::open(db)?)
}

#[cfg(feature = "plots")]
fn report(
    db: &Path,
    out: &Path,
    bearing: Option<&str>,
    all: bool,
    overwrite: bool,
) -> Result<(), LogbookCmdError> {
    use std::io::Write;
    let pending = crate::output::PendingFile::new(out, overwrite, "--out")?;
    let lb = open_existing(db)?;
    let sums = lb.summaries(bearing, all)?;
    let mut sets = Vec::new();
    for s in sums {
        let rows = lb.rows(s.set.id)?;
        sets.push((s, rows));
    }
    let png = pending.tmp_path().with_extension("png");
    let html = crate::logbook::report::html(db, &sets, &png);
    let _ = std::fs::remove_file(&png);
    let html = html.map_err(|e| LogbookCmdError::Plot(e.to_string()))?;
    let mut f = pending.create()?;
    f.write_all(html.as_bytes())
        .map_err(|source| crate::output::OutputError::Io {
            path: pending.tmp_path().to_path_buf(),
            source,
        })?;
    drop(f);
    pending.commit()?;
    println!("{}: {} bearing sets", out.display(), sets.len());
    Ok(())
}

#[cfg(not(feature = "plots"))]
fn report(
    _db: &Path,
    _out: &Path,
    _bearing: Option<&str>,
    _all: bool,
    _overwrite: bool,
) -> Result<(), LogbookCmdError> {
    Err(LogbookCmdError::Plot(
        "this amb was built without the `plots` feature: the report needs it".into(),
    ))
}
