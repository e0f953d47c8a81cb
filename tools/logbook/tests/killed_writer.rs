//! A writer killed (SIGKILL) at any point loses nothing committed and leaves nothing
//! half-added: SQLite's rollback journal undoes the transaction it was in when the
//! logbook is next opened. The test runs itself as the writer: a child process that
//! adds records of BATCH rows, one transaction each, and says so after each commit.

mod support;

use amb_logbook::{DropEntry, Logbook};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use support::{entry, new_set};

const CHILD: &str = "AMB_LOGBOOK_WRITER_DB";
const BATCH: usize = 400;

/// The writer: add records until killed.
fn writer(db: &Path) {
    let mut lb = Logbook::open(db).expect("open");
    if lb.sets().expect("sets").is_empty() {
        lb.install(&new_set("a", "S")).expect("install");
    }
    let pid = std::process::id();
    let mut out = std::io::stdout();
    for k in 0.. {
        let e: Vec<DropEntry> = (0..BATCH)
            .map(|i| entry("a", &format!("{pid}-{k}-{i}")))
            .collect();
        lb.add_record(&e).expect("add");
        writeln!(out, "committed")
            .and_then(|_| out.flush())
            .expect("stdout");
    }
}

fn rows(db: &Path) -> usize {
    let lb = Logbook::open(db).expect("the logbook opens after the kill");
    let sets = lb.sets().unwrap();
    lb.rows(sets[0].id).unwrap().len()
}

#[test]
fn a_killed_writer_loses_no_committed_row_and_leaves_no_half_record() {
    if let Ok(db) = std::env::var(CHILD) {
        writer(Path::new(&db));
        return;
    }
    let db: PathBuf =
        std::env::temp_dir().join(format!("amb-logbook-kill-{}.sqlite", std::process::id()));
    let _ = std::fs::remove_file(&db);
    let exe = std::env::current_exe().unwrap();
    let mut committed_total = 0usize;
    let mut hot_journals = 0usize;
    for round in 0..6u64 {
        let mut child = Command::new(&exe)
            .args([
                "--exact",
                "a_killed_writer_loses_no_committed_row_and_leaves_no_half_record",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD, &db)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let mut seen = 0usize;
        while seen < 2 + round as usize {
            match lines.next() {
                Some(Ok(l)) if l == "committed" => seen += 1,
                Some(Ok(_)) => {}
                other => panic!("the writer stopped: {other:?}"),
            }
        }
        // Kill it at a varying moment inside its next records.
        std::thread::sleep(Duration::from_micros(300 * round + 100));
        child.kill().unwrap();
        child.wait().unwrap();
        // Commits the writer said it made (it may have made more before the kill).
        let more = lines
            .filter(|l| l.as_deref().is_ok_and(|l| l == "committed"))
            .count();
        committed_total += seen + more;
        // A kill inside a commit leaves a hot journal, rolled back by the next open.
        if Path::new(&format!("{}-journal", db.display())).exists() {
            hot_journals += 1;
        }
        let n = rows(&db);
        assert_eq!(n % BATCH, 0, "round {round}: {n} rows is not whole records");
        assert!(
            n >= committed_total * BATCH,
            "round {round}: {n} rows < {committed_total} records told"
        );
        assert!(
            n <= (committed_total + round as usize + 1) * BATCH,
            "round {round}: {n}"
        );
    }
    eprintln!("{hot_journals} of 6 kills left a hot journal");
    let _ = std::fs::remove_file(&db);
}
