//! From drop files to logbook rows (amb-logbook): a record's hash, its time, and one
//! [`DropEntry`] per backup bearing from its severity report; [`report`]: the trend
//! report (`amb logbook report`).

#[cfg(feature = "plots")]
pub mod report;

use crate::severity::{analyze_file, AnalyzeError, Report, Settings};
use amb_logbook::{time, DropEntry};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum EntryError {
    #[error("{path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Analyze(#[from] AnalyzeError),
    #[error("{0}: the file names no rig (no `rig` in its metadata)")]
    NoRig(String),
}

/// SHA-256 of the file's bytes, hex: the same drop is the same record wherever it is.
pub fn record_hash(bytes: &[u8]) -> String {
    rig_io::recorder::mcap_out::sha256_hex(bytes)
}

/// When the drop happened: the record's trigger wall time (drop records), else the
/// file's modification time.
fn record_time(report: &Report, path: &Path) -> String {
    if let Some(ns) = report
        .run
        .get("trigger_wall_time_unix_ns")
        .and_then(|s| s.parse::<i128>().ok())
    {
        return time::utc((ns / 1_000_000_000) as i64);
    }
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or_else(time::now_utc, |d| time::utc(d.as_secs() as i64))
}

/// One entry per bearing of the drop `report` of the file at `path` with hash `hash`.
pub fn entries(report: &Report, path: &Path, hash: &str) -> Result<Vec<DropEntry>, EntryError> {
    let rig = report
        .run
        .get("rig")
        .filter(|r| !r.is_empty())
        .ok_or_else(|| EntryError::NoRig(path.display().to_string()))?;
    let when = record_time(report, path);
    Ok(report
        .bearings
        .iter()
        .map(|b| {
            let fails = [b.peak.pass, b.position.displacement_pass];
            let verdict = if fails.contains(&Some(false)) {
                "fail"
            } else if fails.iter().all(Option::is_none) {
                "unknown"
            } else {
                "pass"
            };
            let whirl = b.motion.whirl.as_ref();
            DropEntry {
                rig: rig.clone(),
                bearing: b.name.clone(),
                record_hash: hash.to_string(),
                record_path: path.display().to_string(),
                record_time_utc: when.clone(),
                speed_rpm: b.motion.sync.speed_at_drop_rpm,
                peak_load_n: Some(b.peak.load_per_bearing_n),
                load_ratio_c0: b.peak.load_ratio_c0,
                utilisation: b.life.utilisation,
                d_val: b.position.d_val,
                v_val: b.position.v_val,
                sync_time_s: b.motion.sync.last_sync_time_s,
                speed_loss_rpm: b.motion.sync.speed_loss_rpm,
                friction_coefficient: b.condition.friction_coefficient,
                race_decay_rate_1_s: b.condition.race_decay_rate_1_s,
                whirl_onset_s: whirl.map(|w| w.start_s),
                whirl_frequency_hz: whirl.and_then(|w| w.frequency_hz),
                whirl_direction: whirl
                    .and_then(|w| w.direction)
                    .map(|d| d.as_str().to_string()),
                verdict: verdict.to_string(),
            }
        })
        .collect())
}

/// Read, hash and analyse the drop file `path` into its entries.
pub fn entries_of_file(path: &Path, settings: &Settings) -> Result<Vec<DropEntry>, EntryError> {
    let bytes = std::fs::read(path).map_err(|source| EntryError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let hash = record_hash(&bytes);
    let report = analyze_file(path, None, settings)?;
    entries(&report, path, &hash)
}

/// The drop files named by `inputs`: files as given; a campaign's output folder (it
/// holds `campaign.json`, wherever it is found) gives its runs' records,
/// `runs/<id>/record/drop-*.mcap`; any other folder (a recorder's) is walked for
/// `*.mcap`. Hidden files (a writer's `.NAME.partial-PID`) and symbolic links to
/// folders are skipped; each folder's entries come in name order.
pub fn drop_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, EntryError> {
    fn is_record(f: &Path) -> bool {
        let in_record = f
            .parent()
            .and_then(Path::file_name)
            .is_some_and(|n| n == "record");
        let drop = f
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("drop-"));
        in_record && drop
    }
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), EntryError> {
        if dir.join(crate::campaign::out_dir::MARKER).is_file() {
            let mut all = Vec::new();
            walk_plain(&dir.join("runs"), &mut all)?;
            out.extend(all.into_iter().filter(|f| is_record(f)));
            return Ok(());
        }
        walk_plain(dir, out)
    }
    fn walk_plain(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), EntryError> {
        let read = |e| EntryError::Read {
            path: dir.display().to_string(),
            source: e,
        };
        let mut items: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(read)?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(read)?;
        items.sort();
        for p in items {
            let hidden = p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'));
            let link = p
                .symlink_metadata()
                .is_ok_and(|m| m.file_type().is_symlink());
            if hidden || (link && p.is_dir()) {
                continue;
            }
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|e| e == "mcap") {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            walk(p, &mut out)?;
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Why the controller's logbook could not start.
#[derive(Debug, thiserror::Error)]
pub enum FollowError {
    #[error(transparent)]
    Logbook(#[from] amb_logbook::LogbookError),
    #[error("cannot start the logbook thread: {0}")]
    Thread(std::io::Error),
}

/// The logbook side of `amb controller --record DIR --logbook FILE`: a thread that
/// adds each record the recorder reports complete (`RecorderConfig::notify`), off the
/// control loop and the recorder's writer.
pub struct Follower {
    thread: std::thread::JoinHandle<()>,
}

impl Follower {
    /// Open the logbook now (a damaged or foreign file refuses the start) and follow
    /// the records sent to the returned sender. Each added or refused record is told on
    /// stderr, prefixed with `who`.
    pub fn start(
        db: &Path,
        who: &'static str,
    ) -> Result<(std::sync::mpsc::Sender<(u64, PathBuf)>, Follower), FollowError> {
        let mut lb = amb_logbook::Logbook::open(db)?;
        let (tx, rx) = std::sync::mpsc::channel::<(u64, PathBuf)>();
        let db = db.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("amb-logbook".into())
            .spawn(move || {
                let settings = Settings::default();
                for (n, path) in rx {
                    let r = entries_of_file(&path, &settings)
                        .map_err(|e| e.to_string())
                        .and_then(|e| lb.add_record(&e).map_err(|e| e.to_string()));
                    match r {
                        Ok(a) => eprintln!(
                            "{who}: logbook {}: drop {n} ({}): {} bearing rows added{}",
                            db.display(),
                            path.display(),
                            a.rows,
                            if a.duplicates > 0 {
                                format!(", {} already there", a.duplicates)
                            } else {
                                String::new()
                            }
                        ),
                        Err(e) => eprintln!(
                            "{who}: logbook {}: drop {n} ({}) not added: {e}",
                            db.display(),
                            path.display()
                        ),
                    }
                }
            })
            .map_err(FollowError::Thread)?;
        Ok((tx, Follower { thread }))
    }

    /// Wait until every record sent before the senders were dropped is added.
    pub fn finish(self) {
        if self.thread.join().is_err() {
            eprintln!("the logbook thread panicked");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_campaign_folder_gives_its_runs_records_only() {
        let d = std::env::temp_dir().join(format!("amb-lb-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let touch = |p: &str| {
            let p = d.join(p);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, b"x").unwrap();
        };
        touch("camp/campaign.json");
        touch("camp/runs/b/record/drop-000001.mcap");
        touch("camp/runs/a/record/drop-000002.mcap");
        touch("camp/runs/a/record/drop-000001.mcap");
        touch("camp/runs/a/plant.mcap");
        touch("camp/runs/a/record/.drop-000003.mcap.partial-7");
        touch("rec/drop-000009.mcap");
        touch("rec/notes.txt");
        touch("rec/.hidden.mcap");
        // A campaign inside a folder is still a campaign; a link back up is no loop.
        touch("outer/c2/campaign.json");
        touch("outer/c2/runs/x/record/drop-000001.mcap");
        touch("outer/c2/runs/x/plant.mcap");
        std::os::unix::fs::symlink(&d, d.join("outer/loop")).unwrap();
        let got = drop_files(&[
            d.join("camp"),
            d.join("rec"),
            d.join("one.mcap"),
            d.join("outer"),
        ])
        .unwrap();
        let rel: Vec<String> = got
            .iter()
            .map(|p| p.strip_prefix(&d).unwrap().display().to_string())
            .collect();
        assert_eq!(
            rel,
            [
                "camp/runs/a/record/drop-000001.mcap",
                "camp/runs/a/record/drop-000002.mcap",
                "camp/runs/b/record/drop-000001.mcap",
                "rec/drop-000009.mcap",
                "one.mcap",
                "outer/c2/runs/x/record/drop-000001.mcap"
            ]
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_hash_is_sha256() {
        // FIPS 180-2 test vector.
        assert_eq!(
            record_hash(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
