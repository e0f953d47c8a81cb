//! What the process tests share: the shared-memory files iceoryx2 leaves behind, and
//! their removal once a test's bus is gone (entries that appeared while it ran and
//! that no live process holds; another test's bus, still in use, is left alone), and
//! reading a process's `--json` output. Each test file uses part of it.
#![allow(dead_code)]

/// A real single-node Slurm cluster (issue 16, `amb campaign` on Slurm).
pub mod slurm;

use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Output};

/// Every file under the shared-memory places iceoryx2 uses.
pub fn shm_entries() -> BTreeSet<PathBuf> {
    fn walk(p: &Path, out: &mut BTreeSet<PathBuf>) {
        if let Ok(rd) = std::fs::read_dir(p) {
            for e in rd.flatten() {
                let path = e.path();
                if path.is_dir() {
                    walk(&path, out);
                }
                out.insert(path);
            }
        }
    }
    let mut out = BTreeSet::new();
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with("iox2_") {
                out.insert(e.path());
            }
        }
    }
    walk(Path::new("/tmp/iceoryx2"), &mut out);
    out
}

/// Paths some live process has open or mapped (another test's bus still running).
fn in_use() -> BTreeSet<PathBuf> {
    let mut used = BTreeSet::new();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return used;
    };
    for p in procs.flatten() {
        let dir = p.path();
        if let Ok(fds) = std::fs::read_dir(dir.join("fd")) {
            for fd in fds.flatten() {
                if let Ok(t) = std::fs::read_link(fd.path()) {
                    used.insert(t);
                }
            }
        }
        if let Ok(maps) = std::fs::read_to_string(dir.join("maps")) {
            for l in maps.lines() {
                if let Some(i) = l.find('/') {
                    used.insert(PathBuf::from(l[i..].trim_end_matches(" (deleted)")));
                }
            }
        }
    }
    used
}

/// Remove what appeared since `before` (a [`shm_entries`] snapshot) and no live
/// process holds. Call it after the test's processes are stopped.
pub fn remove_leftovers(before: &BTreeSet<PathBuf>) {
    rig_io::transport::shm::remove_dead_nodes();
    let used = in_use();
    let new: Vec<PathBuf> = shm_entries()
        .difference(before)
        .filter(|p| !used.contains(*p))
        .cloned()
        .collect();
    for p in new.iter().filter(|p| !p.is_dir()) {
        let _ = std::fs::remove_file(p);
    }
    for p in new.iter().rev().filter(|p| p.is_dir()) {
        let _ = std::fs::remove_dir(p);
    }
}

/// Kill and reap `children`, then [`remove_leftovers`] since `before`: the `Drop` of a
/// test's bus.
pub fn stop(children: &mut [Child], before: &BTreeSet<PathBuf>) {
    for c in children.iter_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    remove_leftovers(before);
}

/// The `--json` summary a process printed; `what` names it when it failed or printed
/// something else.
pub fn json(o: &Output, what: &str) -> Value {
    assert!(
        o.status.success(),
        "{what} failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "{what}: not JSON ({e}): {}",
            String::from_utf8_lossy(&o.stdout)
        )
    })
}

/// The in-process closed loop of `setup` running `scenario`, with the drop recorder at
/// the loop rate writing into `dir` (emptied first) from cycle 0 until the run stops:
/// a record that `amb replay --controller` reproduces to the bit.
pub fn recorded_from_start(
    setup: &amb_tools::cosim::setup::RigSetup,
    scenario: &amb_tools::cosim::Scenario,
    encoding: rig_io::recorder::mcap_out::RecordEncoding,
    dir: &Path,
) -> amb_tools::closed_loop::ClosedLoop {
    let _ = std::fs::remove_dir_all(dir);
    let loop_hz = setup.controller.loop_rate_hz;
    let settings = amb_tools::cosim::setup::RecordSettings {
        dir: dir.to_path_buf(),
        rate_hz: loop_hz,
        pretrigger_s: 0.0,
        length_s: 2.0,
        until_stopped: true,
        from_start: true,
        encoding,
        compression: rig_io::recorder::mcap_out::RecordCompression::None,
        keep: 10,
    };
    let record = amb_tools::cosim::setup::recorder_config(
        &settings,
        &setup.rig,
        setup.text.clone(),
        loop_hz,
    )
    .unwrap();
    amb_tools::closed_loop::ClosedLoop::with_link(
        &setup.rig,
        &setup.controller,
        scenario,
        &setup.file(),
        amb_tools::closed_loop::run::LinkConfig {
            bus: setup.bus.clone(),
            record: Some(record),
            ..Default::default()
        },
    )
    .unwrap()
}
