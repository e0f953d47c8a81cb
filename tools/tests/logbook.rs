//! The bearing logbook end to end (`amb logbook`, `amb controller --logbook`): a wear
//! sweep is flagged at the run where the friction rises, a record counts once, the
//! cumulative utilisation is the sum of the drops' analyses, a damaged logbook is
//! refused and kept, and the controller's recorder adds its drops by itself.

mod support;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn amb(dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_amb"));
    c.current_dir(dir);
    c
}

fn ok(o: Output, what: &str) -> Output {
    assert!(
        o.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-logbook-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The expander rig with the backup bearings' friction coefficient set to `mu`.
fn rig_with_friction(dir: &Path, mu: f64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/rigs/expander.toml")).unwrap();
    let mut n = 0;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("friction_coefficient = 0.1 ") {
                n += 1;
                format!("friction_coefficient = {mu}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert_eq!(n, 2, "both backup bearings' friction lines");
    let p = dir.join(format!("expander-mu{mu}.toml"));
    std::fs::write(&p, out.join("\n")).unwrap();
    p
}

/// A 0.5 s open-loop drop from 6000 rpm, started with a small lateral velocity `vx`
/// (the drop-to-drop scatter a rig has), into `out`.
fn drop_run(dir: &Path, rig: &Path, vx: f64, out: &str) {
    if let Some(d) = Path::new(out).parent() {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    ok(
        amb(dir)
            .args([
                "sim",
                rig.to_str().unwrap(),
                "--speed",
                "6000",
                "--duration",
                "0.5",
            ])
            .arg(format!("--from=0,0,{vx},0"))
            .args(["--out", out])
            .output()
            .unwrap(),
        "amb sim",
    );
}

fn install(dir: &Path) {
    for (b, s) in [("expander-end", "E-001"), ("generator-end", "G-001")] {
        ok(
            amb(dir)
                .args(["logbook", "install", "--rig", "expander", "--bearing", b])
                .args(["--serial", s, "--date", "2026-12-01", "--max-drops", "50"])
                .output()
                .unwrap(),
            "install",
        );
    }
}

fn show(dir: &Path) -> Vec<Value> {
    let o = ok(
        amb(dir)
            .args(["logbook", "show", "--json"])
            .output()
            .unwrap(),
        "show",
    );
    serde_json::from_slice::<Value>(&o.stdout)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

fn flags_of(s: &Value, indicator: &str) -> Vec<u64> {
    s["flags"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["indicator"] == indicator)
        .map(|f| f["drop_number"].as_u64().unwrap())
        .collect()
}

/// Every set holds `drops` drops and its Miner sum is the sum of its bearing's
/// utilisation over the `amb analyze` reports `analyses`, to 1e-12.
fn assert_sums_are_the_analyses(sets: &[Value], drops: u64, analyses: &[Value]) {
    let mut expect = std::collections::BTreeMap::<String, f64>::new();
    for r in analyses {
        for b in r["bearings"].as_array().unwrap() {
            *expect
                .entry(b["name"].as_str().unwrap().into())
                .or_default() += b["life"]["utilisation"].as_f64().unwrap();
        }
    }
    assert_eq!(sets.len(), expect.len(), "{sets:?}");
    for s in sets {
        assert_eq!(s["drops"], drops, "{s}");
        let name = s["set"]["bearing"].as_str().unwrap();
        let (got, want) = (s["utilisation_sum"].as_f64().unwrap(), expect[name]);
        assert!(want > 0.0, "{name}");
        assert!(
            (got - want).abs() <= 1e-12 * want,
            "{name}: {got} vs {want}"
        );
    }
}

/// Six drops on a new bearing (μ = 0.10), then the friction rises run by run (0.12,
/// 0.14): the first flagged run is the seventh, on the friction identified and on the
/// synchronisation time, at both bearings; nothing is flagged before it.
#[test]
fn a_wear_sweep_is_flagged_at_the_run_where_the_friction_rises() {
    let dir = tmp("wear");
    let mus = [0.10, 0.10, 0.10, 0.10, 0.10, 0.10, 0.12, 0.14];
    for (k, mu) in mus.iter().enumerate() {
        let rig = rig_with_friction(&dir, *mu);
        drop_run(
            &dir,
            &rig,
            0.002 * (k + 1) as f64,
            &format!("runs/drop-{:02}.mcap", k + 1),
        );
    }
    install(&dir);
    ok(
        amb(&dir).args(["logbook", "add", "runs"]).output().unwrap(),
        "add",
    );
    let sets = show(&dir);
    assert_eq!(sets.len(), 2);
    for s in &sets {
        let name = s["set"]["bearing"].as_str().unwrap();
        assert_eq!(s["drops"], 8, "{name}");
        assert_eq!(s["remaining_drops_by_count"], 42, "{name}");
        for ind in ["friction_coefficient", "sync_time_s"] {
            let f = flags_of(s, ind);
            assert_eq!(f.first(), Some(&7), "{name} {ind}: flagged at {f:?}");
        }
        let first = s["flags"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["drop_number"].as_u64().unwrap())
            .min();
        assert_eq!(
            first,
            Some(7),
            "{name}: nothing before run 7: {}",
            s["flags"]
        );
    }
    // The friction identified is the contact law's coefficient (the slip phase's
    // tangential force over its normal force), drop by drop.
    let o = ok(
        amb(&dir)
            .args(["analyze", "runs/drop-07.mcap", "--json"])
            .output()
            .unwrap(),
        "analyze",
    );
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    for b in r["bearings"].as_array().unwrap() {
        let mu = b["condition"]["friction_coefficient"].as_f64().unwrap();
        assert!((mu - 0.12).abs() < 0.12 * 0.01, "{}: {mu}", b["name"]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same record added twice, and a copy of it under another name, counts once;
/// the cumulative utilisation equals the sum of the per-drop analyses' L10 use.
#[test]
fn a_record_counts_once_and_the_sum_is_the_analyses_sum() {
    let dir = tmp("once");
    let rig = root().join("configs/rigs/expander.toml");
    for k in 0..3 {
        drop_run(&dir, &rig, 0.003 * k as f64, &format!("d{k}.mcap"));
    }
    install(&dir);
    ok(
        amb(&dir)
            .args(["logbook", "add", "d0.mcap", "d1.mcap", "d2.mcap"])
            .output()
            .unwrap(),
        "add",
    );
    std::fs::copy(dir.join("d1.mcap"), dir.join("copy-of-d1.mcap")).unwrap();
    let o = ok(
        amb(&dir)
            .args(["logbook", "add", "d1.mcap", "copy-of-d1.mcap", "--json"])
            .output()
            .unwrap(),
        "add again",
    );
    let again: Value = serde_json::from_slice(&o.stdout).unwrap();
    for f in again.as_array().unwrap() {
        assert_eq!(
            (f["rows"].as_u64(), f["duplicates"].as_u64()),
            (Some(0), Some(2)),
            "{f}"
        );
    }
    let analyses: Vec<Value> = (0..3)
        .map(|k| {
            let o = ok(
                amb(&dir)
                    .args(["analyze", &format!("d{k}.mcap"), "--json"])
                    .output()
                    .unwrap(),
                "analyze",
            );
            serde_json::from_slice(&o.stdout).unwrap()
        })
        .collect();
    assert_sums_are_the_analyses(&show(&dir), 3, &analyses);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A real `amb campaign` output folder (tests/fixtures/campaign-vcan.toml: closed-loop
/// lift-off, spin-up, drop and brake at 3000 and 6000 rpm): `amb logbook add DIR` takes
/// each run's record once, the Miner sum is the sum of the runs' own analyses
/// (`runs/*/analysis.json`, written by the campaign), and the folder added again adds
/// nothing.
#[test]
fn a_campaign_folder_adds_each_runs_drop_once() {
    let dir = tmp("campaign");
    ok(
        amb(&dir)
            .arg("campaign")
            .arg(root().join("tests/fixtures/campaign-vcan.toml"))
            .args(["--out", "camp", "--jobs", "2"])
            .output()
            .unwrap(),
        "amb campaign",
    );
    install(&dir);
    let add = |what: &str| -> Vec<Value> {
        let o = ok(
            amb(&dir)
                .args(["logbook", "add", "camp", "--json"])
                .output()
                .unwrap(),
            what,
        );
        serde_json::from_slice::<Value>(&o.stdout)
            .unwrap()
            .as_array()
            .unwrap()
            .clone()
    };
    let first = add("add the campaign");
    assert_eq!(first.len(), 2, "{first:?}");
    for f in &first {
        assert!(f["file"].as_str().unwrap().ends_with(".mcap"), "{f}");
        assert_eq!(
            (f["rows"].as_u64(), f["duplicates"].as_u64()),
            (Some(2), Some(0)),
            "{f}"
        );
    }
    let analyses: Vec<Value> = ["nominal-3000rpm", "nominal-6000rpm"]
        .iter()
        .map(|run| {
            let p = dir.join("camp/runs").join(run).join("analysis.json");
            serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap()
        })
        .collect();
    assert_sums_are_the_analyses(&show(&dir), 2, &analyses);
    for f in add("add the campaign again") {
        assert_eq!(
            (f["rows"].as_u64(), f["duplicates"].as_u64()),
            (Some(0), Some(2)),
            "{f}"
        );
    }
    assert!(show(&dir).iter().all(|s| s["drops"] == 2));
    let _ = std::fs::remove_dir_all(&dir);
}
/// A logbook file that is not one (or is damaged) is refused with its name, exit 2,
/// and left byte for byte as it was.
#[test]
fn a_damaged_logbook_is_refused_and_kept() {
    let dir = tmp("bad");
    let db = dir.join("amb-logbook.sqlite");
    let junk: Vec<u8> = (0..16384u32).map(|i| (i * 7 % 251) as u8).collect();
    std::fs::write(&db, &junk).unwrap();
    for args in [
        vec!["logbook", "show"],
        vec!["logbook", "add", "nothing.mcap"],
    ] {
        let o = amb(&dir).args(&args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("amb-logbook.sqlite") && e.contains("not a readable logbook"),
            "{e}"
        );
    }
    assert_eq!(std::fs::read(&db).unwrap(), junk);
    // A drop of a bearing position with no set is refused naming the fix, and
    // nothing of the record is added.
    let db2 = dir.join("two.sqlite");
    let rig = root().join("configs/rigs/expander.toml");
    drop_run(&dir, &rig, 0.0, "d.mcap");
    ok(
        amb(&dir)
            .args([
                "logbook",
                "--db",
                "two.sqlite",
                "install",
                "--rig",
                "expander",
            ])
            .args(["--bearing", "expander-end", "--serial", "E-9"])
            .args(["--date", "2026-01-01"])
            .output()
            .unwrap(),
        "install",
    );
    let o = amb(&dir)
        .args(["logbook", "--db", "two.sqlite", "add", "d.mcap"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("generator-end") && e.contains("amb logbook install"),
        "{e}"
    );
    let o = ok(
        amb(&dir)
            .args(["logbook", "--db", "two.sqlite", "show", "--json"])
            .output()
            .unwrap(),
        "show",
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v[0]["drops"], 0, "{v}");
    assert!(db2.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Hostile install values are refused with what is wrong, exit 2, and nothing is
/// written: no logbook file is created.
#[test]
fn bad_install_values_are_refused() {
    let dir = tmp("install");
    let base = [
        "logbook",
        "install",
        "--rig",
        "expander",
        "--bearing",
        "expander-end",
    ];
    for (extra, says) in [
        (
            vec!["--serial", "S", "--utilisation-limit", "nan"],
            "utilisation limit",
        ),
        (
            vec!["--serial", "S", "--dynamic-factor=-1"],
            "dynamic factor",
        ),
        (
            vec!["--serial", "S", "--date", "2026-13-40"],
            "install date",
        ),
        (
            vec!["--serial", "S", "--max-overloads", "0"],
            "max overloads",
        ),
        (vec!["--serial", " "], "serial"),
    ] {
        let o = amb(&dir).args(base).args(&extra).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{extra:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains(says) && !e.contains("panicked"),
            "{extra:?}: {e}"
        );
    }
    // Refused before the logbook file is opened: none was created.
    assert!(!dir.join("amb-logbook.sqlite").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The report: one HTML file with a trend plot (an embedded PNG) per bearing set.
#[test]
fn the_report_embeds_a_trend_plot_per_set() {
    let dir = tmp("report");
    let rig = root().join("configs/rigs/expander.toml");
    for k in 0..2 {
        drop_run(&dir, &rig, 0.002 * k as f64, &format!("d{k}.mcap"));
    }
    install(&dir);
    ok(
        amb(&dir).args(["logbook", "add", "."]).output().unwrap(),
        "add",
    );
    ok(
        amb(&dir)
            .args(["logbook", "report", "--out", "lb.html"])
            .output()
            .unwrap(),
        "report",
    );
    let h = std::fs::read_to_string(dir.join("lb.html")).unwrap();
    assert_eq!(h.matches("src=\"data:image/png;base64,").count(), 2);
    assert!(h.contains("E-001") && h.contains("G-001"));
    // An existing report is kept without --overwrite.
    let o = amb(&dir)
        .args(["logbook", "report", "--out", "lb.html"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `amb controller --record DIR --logbook FILE`: the drop of the short expander
/// scenario over shared memory lands in the logbook by itself, one row per bearing,
/// with the same figures `amb logbook add` gives for the record.
#[test]
fn the_controller_adds_its_drops_by_itself() {
    let dir = tmp("ctl");
    let before = support::shm_entries();
    install(&dir);
    let bus = format!("shm:lb-{}", std::process::id());
    let rig = root().join("configs/rigs/expander.toml");
    let sc = root().join("tests/fixtures/expander-bus-short.toml");
    let c = amb(&dir)
        .args([
            "controller",
            rig.to_str().unwrap(),
            "--bus",
            &bus,
            "--scenario",
        ])
        .arg(&sc)
        .args([
            "--record",
            "rec",
            "--record-rate",
            "2000",
            "--pretrigger",
            "0.1",
        ])
        .args([
            "--record-length",
            "0.25",
            "--logbook",
            "amb-logbook.sqlite",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    ok(
        amb(&dir)
            .args(["plant", rig.to_str().unwrap(), "--bus", &bus, "--scenario"])
            .arg(&sc)
            .output()
            .unwrap(),
        "plant",
    );
    let o = ok(c.wait_with_output().unwrap(), "controller");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("drop 1") && e.contains("2 bearing rows added"),
        "{e}"
    );
    let sets = show(&dir);
    for s in &sets {
        assert_eq!(s["drops"], 1, "{s}");
    }
    // Adding the record by hand now finds it there.
    let o = ok(
        amb(&dir)
            .args(["logbook", "add", "rec", "--json"])
            .output()
            .unwrap(),
        "add",
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v[0]["duplicates"], 2, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
    support::remove_leftovers(&before);
}

/// A set entered with today's default date, while an older record is still to be
/// added: the record is refused naming both times, the set's date is corrected by
/// installing its serial again, and the record then lands on it.
#[test]
fn an_older_record_is_refused_until_the_set_date_is_corrected() {
    let dir = tmp("corrected");
    let rig = root().join("configs/rigs/expander.toml");
    drop_run(&dir, &rig, 0.0, "old.mcap");
    let f = std::fs::File::options()
        .write(true)
        .open(dir.join("old.mcap"))
        .unwrap();
    // 2026-12-20T00:00:00Z
    f.set_modified(std::time::UNIX_EPOCH + std::time::Duration::from_secs(1_797_724_800))
        .unwrap();
    drop(f);
    let install = |b: &str, s: &str, date: Option<&str>| {
        let mut c = amb(&dir);
        c.args(["logbook", "install", "--rig", "expander", "--bearing", b])
            .args(["--serial", s]);
        if let Some(d) = date {
            c.args(["--date", d]);
        }
        ok(c.output().unwrap(), "install")
    };
    for (b, s) in [("expander-end", "E-1"), ("generator-end", "G-1")] {
        install(b, s, None);
    }
    let o = amb(&dir)
        .args(["logbook", "add", "old.mcap"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("2026-12-20T00:00:00Z") && e.contains("before the first bearing set"),
        "{e}"
    );
    for (b, s) in [("expander-end", "E-1"), ("generator-end", "G-1")] {
        let o = install(b, s, Some("2026-12-19"));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            out.contains("corrected") && out.contains("2026-12-19"),
            "{out}"
        );
    }
    ok(
        amb(&dir)
            .args(["logbook", "add", "old.mcap"])
            .output()
            .unwrap(),
        "add",
    );
    let o = ok(
        amb(&dir)
            .args(["logbook", "show", "--json"])
            .output()
            .unwrap(),
        "show",
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v.as_array().map(Vec::len), Some(2), "{v}");
    for s in v.as_array().unwrap() {
        assert_eq!(s["drops"], 1, "{s}");
        assert_eq!(s["set"]["installed_utc"], "2026-12-19", "{s}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
