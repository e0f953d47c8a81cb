//! Campaigns on a cluster (issue 16), on the quickstart campaign (expander, 4 runs).
//!
//! - Without a scheduler: shards run with `--shard auto` from a Slurm array's and a
//!   Kubernetes Indexed Job's variables merge into the summary of a single-machine run,
//!   bit for bit; the merge refuses shards of another definition or binary and reports
//!   shards and runs missing and runs present twice.
//! - On a real single-node Slurm cluster (support::slurm; skipped when Slurm is not
//!   installed unless AMB_SLURM_REQUIRED=1, as CI sets it): `amb campaign submit
//!   --shards 3 --wait` gives the local result; a run forced to fail is reported by
//!   `status` and the merge, and `--retry-failed` runs only it and completes the
//!   campaign.
//! - `#[ignore]`d: the figures (Slurm's overhead, a 100-run campaign over the slots).

mod support;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;
use support::slurm::Cluster;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .unwrap()
}

fn spec(name: &str) -> PathBuf {
    root().join("configs/campaigns").join(name)
}

/// A fresh folder under the system's temporary folder (absolute, no spaces).
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-cluster-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn amb(env: &[(String, String)]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_amb"));
    c.current_dir(root());
    // The variables of the job array this test may itself run in are not the shards'.
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_MAX",
        "SLURM_ARRAY_TASK_COUNT",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(v);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c
}

fn text(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn summary(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

/// The figures of a run that must agree bit for bit between two summaries.
const FIGURES: [&str; 6] = [
    "peak_force_n",
    "max_load_ratio_c0",
    "max_d_val",
    "max_displacement_m",
    "utilisation",
    "l10h_h",
];

/// `got` has the runs of `want`, the same ids and bit-identical figures, verdicts,
/// points and ranking.
fn assert_same_campaign(want: &Value, got: &Value) {
    let (w, g) = (
        want["runs"].as_array().unwrap(),
        got["runs"].as_array().unwrap(),
    );
    assert_eq!(w.len(), g.len(), "run count");
    for (a, b) in w.iter().zip(g) {
        assert_eq!(a["id"], b["id"]);
        assert_eq!(a["index"], b["index"]);
        assert_eq!(b["ok"], true, "{}: {}", b["id"], b["error"]);
        for k in FIGURES {
            let bits = |v: &Value| v[k].as_f64().map(f64::to_bits);
            assert_eq!(bits(a), bits(b), "{} {k}: {} vs {}", a["id"], a[k], b[k]);
        }
        for k in ["pass", "static_verdict", "displacement_verdict", "seed"] {
            assert_eq!(a[k], b[k], "{} {k}", a["id"]);
        }
    }
    assert_eq!(want["points"], got["points"], "points");
    assert_eq!(want["ranking"], got["ranking"], "ranking");
    assert_eq!(want["campaign_sha256"], got["campaign_sha256"]);
    assert_eq!(want["software"], got["software"]);
}

fn local_reference(dir: &Path) -> Value {
    let o = amb(&[])
        .arg("campaign")
        .arg(spec("quickstart.toml"))
        .arg("--out")
        .arg(dir)
        .args(["--jobs", "2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    summary(dir)
}

fn env(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn merge(dirs: &[PathBuf], out: &Path) -> Output {
    amb(&[])
        .args(["campaign", "merge"])
        .args(dirs)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn shards_from_scheduler_variables_merge_to_the_local_run_and_bad_merges_are_refused() {
    let d = scratch("auto");
    let local = local_reference(&d.join("local"));
    assert_eq!(local["campaign_runs"], 4);
    // Shard 1 and 3 from a Slurm array (--array=1-3), shard 2 from a Kubernetes
    // Indexed Job (0-based index 1, completions given).
    let shards: Vec<PathBuf> = (1..=3).map(|i| d.join(format!("s{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        let i = i + 1;
        let (vars, form) = if i == 2 {
            (env(&[("JOB_COMPLETION_INDEX", "1")]), "auto/3")
        } else {
            let id = i.to_string();
            (
                env(&[
                    ("SLURM_ARRAY_TASK_ID", &id),
                    ("SLURM_ARRAY_TASK_MIN", "1"),
                    ("SLURM_ARRAY_TASK_MAX", "3"),
                    ("SLURM_ARRAY_TASK_COUNT", "3"),
                ]),
                "auto",
            )
        };
        let o = amb(&vars)
            .arg("campaign")
            .arg(spec("quickstart.toml"))
            .arg("--out")
            .arg(dir)
            .args(["--shard", form, "--jobs", "1"])
            .output()
            .unwrap();
        assert!(o.status.success(), "shard {i}: {}", text(&o));
        let s = summary(dir);
        assert_eq!(s["shard"]["index"], i);
        assert_eq!(s["shard"]["count"], 3);
        // Run k is in shard k mod 3 + 1.
        let idx: Vec<u64> = s["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["index"].as_u64().unwrap())
            .collect();
        let want: Vec<u64> = (0..4).filter(|k| k % 3 == (i as u64 - 1)).collect();
        assert_eq!(idx, want, "shard {i}");
    }
    // Without the variables, auto is refused naming them.
    let o = amb(&[])
        .arg("campaign")
        .arg(spec("quickstart.toml"))
        .arg("--out")
        .arg(d.join("none"))
        .args(["--shard", "auto", "--dry-run"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("SLURM_ARRAY_TASK_ID"), "{}", text(&o));

    let m = d.join("merged");
    let o = merge(&shards, &m);
    assert!(o.status.success(), "{}", text(&o));
    assert_same_campaign(&local, &summary(&m));

    // A shard missing: the summary has what there is, the run and the shard are named,
    // exit 1.
    let o = merge(&shards[..2], &d.join("partial"));
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("shards not given: 3"), "{t}");
    assert!(
        t.contains("1 run(s) missing (campaign index, shard): 2 (3/3)"),
        "{t}"
    );
    assert_eq!(
        summary(&d.join("partial"))["runs"]
            .as_array()
            .unwrap()
            .len(),
        3
    );

    // A shard given twice: its runs are kept once, and the merge says so.
    let twice = [shards.clone(), vec![shards[0].clone()]].concat();
    let o = merge(&twice, &d.join("twice"));
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("run 0 (nominal-3000rpm) is in 2 shards, identical"),
        "{}",
        text(&o)
    );
    assert_same_campaign(&local, &summary(&d.join("twice")));

    // A shard of another definition (its campaign file changed) or another binary.
    for (key, what) in [
        ("campaign_sha256", "another definition"),
        ("software", "run by another amb"),
    ] {
        let t = d.join(format!("tampered-{key}"));
        std::fs::create_dir_all(&t).unwrap();
        let mut s = summary(&shards[2]);
        s[key] = Value::String(format!("{} changed", s[key].as_str().unwrap()));
        std::fs::write(t.join("summary.json"), serde_json::to_vec(&s).unwrap()).unwrap();
        let out = d.join(format!("refused-{key}"));
        let o = merge(&[shards[0].clone(), shards[1].clone(), t], &out);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains(what), "{key}: {}", text(&o));
        assert!(
            !out.join("summary.json").exists(),
            "a refused merge writes nothing"
        );
    }
    // Bad submissions are refused naming what is wrong (exit 2), before a file is
    // written or a job submitted.
    let no_sbatch = std::env::temp_dir().join(format!("amb-cluster-{}-nopath", std::process::id()));
    std::fs::create_dir_all(&no_sbatch).unwrap();
    type Case<'a> = (Vec<String>, Vec<(String, String)>, &'a str);
    let cases: Vec<Case> = vec![
        (
            vec!["--shards".into(), "0".into()],
            vec![],
            "--shards 0: between 1 and the campaign's 4 runs",
        ),
        (vec!["--shards".into(), "5".into()], vec![], "--shards 5"),
        (
            vec!["--scheduler".into(), "pbs".into()],
            vec![],
            "only `slurm`",
        ),
        (
            vec!["--sbatch-arg=--array=1-9".into()],
            vec![],
            "sets --array itself",
        ),
        (
            vec!["--sbatch-arg=account".into()],
            vec![],
            "one sbatch option",
        ),
        (
            vec!["--time".into(), "soon".into()],
            vec![],
            "--time `soon`",
        ),
        (
            vec!["--cpus-per-task".into(), "0".into()],
            vec![],
            "--cpus-per-task 0",
        ),
        (
            vec![],
            vec![("PATH".into(), no_sbatch.display().to_string())],
            "`sbatch` not found on PATH",
        ),
    ];
    for (args, vars, want) in cases {
        let out = d.join("refused-submit");
        let o = amb(&vars)
            .args(["campaign", "submit"])
            .arg(spec("quickstart.toml"))
            .arg("--out")
            .arg(&out)
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(
            text(&o).contains(want),
            "{args:?}: want `{want}`: {}",
            text(&o)
        );
        assert!(
            !out.exists(),
            "{args:?}: a refused submission writes nothing"
        );
    }
    let spaced = d.join("with space");
    let o = amb(&[])
        .args(["campaign", "submit"])
        .arg(spec("quickstart.toml"))
        .arg("--out")
        .arg(&spaced)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("cannot go into an #SBATCH line"),
        "{}",
        text(&o)
    );
    assert!(!spaced.exists());
    // `status` of a folder that is not a submission.
    let o = amb(&[])
        .args(["campaign", "status"])
        .arg(&m)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("not a submission folder"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&no_sbatch);
    let _ = std::fs::remove_dir_all(&d);
}

/// A cluster, or `None` (skipped) when Slurm is not installed and not required.
fn cluster() -> Option<Cluster> {
    match Cluster::start() {
        Ok(c) => Some(c),
        Err(e) if e.is_unavailable() && std::env::var_os("AMB_SLURM_REQUIRED").is_none() => {
            eprintln!("skipped: {e}");
            None
        }
        Err(e) => panic!("the Slurm test cluster did not start: {e}"),
    }
}

fn jobs_of(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("cluster.json")).unwrap()).unwrap()
}

fn status_json(cl: &Cluster, dir: &Path) -> Value {
    let o = amb(&cl.env())
        .args(["campaign", "status"])
        .arg(dir)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn run_states(st: &Value) -> Vec<(String, String)> {
    st["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["id"].as_str().unwrap().to_string(),
                r["state"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn a_campaign_on_slurm_equals_the_local_run_and_retry_completes_a_failed_run() {
    let Some(cl) = cluster() else { return };
    let d = scratch("slurm");
    let t = Instant::now();
    let local = local_reference(&d.join("local"));
    let local_s = t.elapsed().as_secs_f64();

    // The whole campaign as 3 array tasks and the merge.
    let sub = d.join("submitted");
    let t = Instant::now();
    let o = amb(&cl.env())
        .args(["campaign", "submit"])
        .arg(spec("quickstart.toml"))
        .arg("--out")
        .arg(&sub)
        .args(["--scheduler", "slurm", "--shards", "3", "--partition"])
        .arg(&cl.partition)
        .args(["--time", "00:20:00", "--wait"])
        .output()
        .unwrap();
    let slurm_s = t.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}\n{}", text(&o), cl.log_tail());
    let out = String::from_utf8_lossy(&o.stdout);
    let j = jobs_of(&sub);
    let at = &j["attempts"][0];
    assert!(
        out.contains(&format!(
            "array job {}, merge job {}",
            at["array_job"].as_str().unwrap(),
            at["merge_job"].as_str().unwrap()
        )),
        "{out}"
    );
    eprintln!(
        "figures: quickstart (4 runs) locally with 2 jobs {local_s:.1} s; on Slurm as 3 shards, submission to merged result {slurm_s:.1} s"
    );
    assert_same_campaign(&local, &summary(&sub));
    // The scripts: absolute paths, the shard from the array, a merge after it.
    let array = std::fs::read_to_string(sub.join("slurm/array.sbatch")).unwrap();
    assert!(array.contains("#SBATCH --array=1-3"), "{array}");
    assert!(
        array.contains(&format!("#SBATCH --partition={}", cl.partition)),
        "{array}"
    );
    assert!(array.contains("#SBATCH --time=00:20:00"), "{array}");
    assert!(
        array.contains("--shard auto/3 --resume --failed-runs-ok"),
        "{array}"
    );
    assert!(
        array.contains(&format!("'{}'", env!("CARGO_BIN_EXE_amb"))) || array.contains("/amb'"),
        "{array}"
    );
    assert!(
        array.contains(&format!("'{}'", spec("quickstart.toml").display())),
        "{array}"
    );
    let merge_script = std::fs::read_to_string(sub.join("slurm/merge.sbatch")).unwrap();
    assert!(
        merge_script.contains("--kill-on-invalid-dep=yes"),
        "{merge_script}"
    );
    for i in 1..=3 {
        let s = summary(&sub.join(format!("shards/{i}")));
        assert_eq!(s["shard"]["index"], i);
    }
    let st = status_json(&cl, &sub);
    assert!(run_states(&st).iter().all(|(_, s)| s == "done"), "{st}");
    assert_eq!(st["merge"]["state"], "COMPLETED", "{st}");
    assert_eq!(st["merged"]["complete"], true, "{st}");

    // The failure case. The jobs are held so that a run can be made to fail before its
    // task starts: a file where shard 2's only run (campaign index 1) makes its folder.
    let fail = d.join("failing");
    let o = amb(&cl.env())
        .args(["campaign", "submit"])
        .arg(spec("quickstart.toml"))
        .arg("--out")
        .arg(&fail)
        .args(["--shards", "3", "--sbatch-arg=--hold"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let failing_id = local["runs"][1]["id"].as_str().unwrap().to_string();
    let blocker = fail.join("shards/2/runs").join(&failing_id);
    std::fs::create_dir_all(blocker.parent().unwrap()).unwrap();
    std::fs::write(&blocker, "in the way").unwrap();
    let j = jobs_of(&fail);
    for k in ["array_job", "merge_job"] {
        let id = j["attempts"][0][k].as_str().unwrap();
        let r = cl
            .command("scontrol")
            .args(["release", id])
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", text(&r));
    }
    let o = amb(&cl.env())
        .args(["campaign", "status"])
        .arg(&fail)
        .arg("--wait")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains(&format!("{failing_id} (shard 2): failed")),
        "{t}"
    );
    assert!(t.contains("--retry-failed"), "{t}");
    let st = status_json(&cl, &fail);
    for (id, state) in run_states(&st) {
        assert_eq!(
            state,
            if id == failing_id { "failed" } else { "done" },
            "{id}: {st}"
        );
    }
    let why = st["runs"][1]["reason"].as_str().unwrap();
    assert!(
        why.contains("File exists") && why.contains(&failing_id),
        "{why}"
    );
    // The tasks succeeded (the failure is the merge's to report); the merge reported it.
    assert_eq!(st["shards"][1]["task"]["state"], "COMPLETED", "{st}");
    assert_eq!(st["merge"]["state"], "FAILED", "{st}");
    let merge_log = fail.join(format!(
        "slurm/logs/merge-{}.out",
        j["attempts"][0]["merge_job"].as_str().unwrap()
    ));
    let log = std::fs::read_to_string(&merge_log).unwrap();
    assert!(log.contains(&format!("run {failing_id} failed")), "{log}");
    assert_eq!(summary(&fail)["failed"], 1);

    // Retry: only shard 2, only its failed run; the others keep their files.
    std::fs::remove_file(&blocker).unwrap();
    let kept = fail
        .join("shards/1/runs")
        .join(local["runs"][0]["id"].as_str().unwrap());
    let before = std::fs::metadata(kept.join("outcome.json"))
        .unwrap()
        .modified()
        .unwrap();
    let o = amb(&cl.env())
        .args(["campaign", "submit", "--retry-failed"])
        .arg(&fail)
        .args(["--sbatch-arg=--comment=retry", "--wait"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}\n{}", text(&o), cl.log_tail());
    assert!(
        text(&o).contains(&format!("retry of 1 run(s) ({failing_id}) in shard(s) [2]")),
        "{}",
        text(&o)
    );
    let j = jobs_of(&fail);
    assert_eq!(j["attempts"].as_array().unwrap().len(), 2);
    assert_eq!(j["attempts"][1]["shards"], serde_json::json!([2]));
    let after = std::fs::metadata(kept.join("outcome.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(
        before, after,
        "a finished run of another shard was run again"
    );
    assert_same_campaign(&local, &summary(&fail));
    // Nothing left to retry.
    let o = amb(&cl.env())
        .args(["campaign", "submit", "--retry-failed"])
        .arg(&fail)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("nothing to retry"), "{}", text(&o));
    drop(cl);
    let _ = std::fs::remove_dir_all(&d);
}

/// The figures of README and docs/cluster.md: a 100-run campaign locally with 1 and 2
/// jobs, and on Slurm as 1, 2 and 4 shards of one CPU each.
/// `cargo test --release -p amb-tools --test campaign_cluster -- --ignored --nocapture`
#[test]
#[ignore]
fn figures_of_a_100_run_campaign_over_the_slots() {
    let Some(cl) = cluster() else { return };
    let d = scratch("scaling");
    let mut lines = Vec::new();
    let mut reference: Option<Value> = None;
    for jobs in [1, 2] {
        let out = d.join(format!("local-{jobs}"));
        let t = Instant::now();
        let o = amb(&[])
            .arg("campaign")
            .arg(spec("scaling-100.toml"))
            .arg("--out")
            .arg(&out)
            .args(["--jobs", &jobs.to_string()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        lines.push(format!(
            "local, --jobs {jobs}: {:.1} s",
            t.elapsed().as_secs_f64()
        ));
        reference.get_or_insert(summary(&out));
    }
    for shards in [1, 2, 4] {
        let out = d.join(format!("slurm-{shards}"));
        let t = Instant::now();
        let o = amb(&cl.env())
            .args(["campaign", "submit"])
            .arg(spec("scaling-100.toml"))
            .arg("--out")
            .arg(&out)
            .args(["--shards", &shards.to_string(), "--wait"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        lines.push(format!(
            "Slurm, {shards} shard(s) × 1 CPU: {:.1} s submission to merged result",
            t.elapsed().as_secs_f64()
        ));
        if let Some(r) = &reference {
            assert_same_campaign(r, &summary(&out));
        }
    }
    for l in &lines {
        eprintln!("figures: {l}");
    }
    drop(cl);
    let _ = std::fs::remove_dir_all(&d);
}
