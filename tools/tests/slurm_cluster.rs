//! The Slurm test cluster itself (tests/support/slurm.rs, issue 16): on a real
//! single-node cluster a 4-task job array runs each task once with its own
//! `SLURM_ARRAY_TASK_ID` (files t_1..t_4 hold 1..4), a job with
//! `--dependency=afterok:<array>` starts only after all four and sees their files, a
//! job that exits 3 is reported FAILED with exit code 3, and dropping the cluster
//! leaves none of its daemons running.
//!
//! Without Slurm (or without root) the test prints "skipped: Slurm not installed" and
//! passes, unless `AMB_SLURM_REQUIRED=1` (scripts/test-all.sh sets it), when it fails.

mod support;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use support::slurm::{alive, our_daemons, Cluster};

/// `sbatch --parsable` with `args`; the job id.
fn sbatch(c: &Cluster, args: &[&str]) -> u64 {
    let o = c
        .command("sbatch")
        .arg("--parsable")
        .arg(format!("--chdir={}", c.dir.display()))
        .arg(format!("--output={}/slurm-%A_%a.out", c.dir.display()))
        .args(args)
        .output()
        .expect("running sbatch");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "sbatch {args:?} failed: {out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // --parsable prints `id` or `id;cluster`.
    out.trim()
        .split(';')
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("sbatch printed no job id: {out:?}"))
}

/// `squeue -h -t all -j ID -o '%i %T'`: state of each job (array tasks as `ID_N`).
fn states(c: &Cluster, ids: &[u64]) -> BTreeMap<String, String> {
    let list: Vec<String> = ids.iter().map(u64::to_string).collect();
    let o = c
        .command("squeue")
        .args(["-h", "-t", "all", "-j", &list.join(","), "-o", "%i %T"])
        .output()
        .expect("running squeue");
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.split_once(' '))
        .map(|(i, s)| (i.to_string(), s.trim().to_string()))
        .collect()
}

/// Poll every 0.2 s until `expected` job entries are in a final state (bounded, so a
/// stuck cluster fails with its logs rather than hanging).
fn wait_final(c: &Cluster, ids: &[u64], expected: usize) -> BTreeMap<String, String> {
    let t0 = Instant::now();
    loop {
        let s = states(c, ids);
        let done = s
            .values()
            .filter(|v| {
                !matches!(
                    v.as_str(),
                    "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING"
                )
            })
            .count();
        if s.len() >= expected && done == s.len() {
            return s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "jobs {ids:?} not finished after 120 s: {s:?}\n{}",
            c.log_tail()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// `Key=Value` from `scontrol show job ID`.
fn job_field(c: &Cluster, id: u64, key: &str) -> String {
    let o = c
        .command("scontrol")
        .args(["show", "job", &id.to_string()])
        .output()
        .expect("running scontrol");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    text.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")).map(str::to_string))
        .unwrap_or_else(|| panic!("no {key}= in scontrol show job {id}: {text}"))
}

#[test]
fn array_dependency_and_exit_code_on_a_real_cluster() {
    let t0 = Instant::now();
    let cluster = match Cluster::start() {
        Ok(c) => c,
        Err(e)
            if e.is_unavailable() && std::env::var("AMB_SLURM_REQUIRED").as_deref() != Ok("1") =>
        {
            // "skipped: Slurm not installed: ..." or "skipped: ... needs root ..."
            eprintln!("skipped: {e}");
            return;
        }
        Err(e) => panic!("{e}"),
    };
    let up_s = t0.elapsed().as_secs_f64();
    let dir = cluster.dir.clone();
    let d = dir.display();

    let t1 = Instant::now();
    let array = sbatch(
        &cluster,
        &[
            "--array=1-4",
            "--wrap",
            &format!("echo $SLURM_ARRAY_TASK_ID > {d}/t_$SLURM_ARRAY_TASK_ID"),
        ],
    );
    let merge = sbatch(
        &cluster,
        &[
            &format!("--dependency=afterok:{array}"),
            "--wrap",
            &format!("cat {d}/t_1 {d}/t_2 {d}/t_3 {d}/t_4 > {d}/merged"),
        ],
    );
    let failing = sbatch(&cluster, &["--wrap", "exit 3"]);

    let s = wait_final(&cluster, &[array, merge, failing], 6);
    let jobs_s = t1.elapsed().as_secs_f64();
    for n in 1..=4 {
        assert_eq!(
            s.get(&format!("{array}_{n}")).map(String::as_str),
            Some("COMPLETED"),
            "array task {n}: {s:?}\n{}",
            cluster.log_tail()
        );
        let got = std::fs::read_to_string(dir.join(format!("t_{n}")))
            .unwrap_or_else(|e| panic!("t_{n}: {e}"));
        assert_eq!(got.trim(), n.to_string(), "task {n} wrote {got:?}");
    }
    assert_eq!(
        s.get(&merge.to_string()).map(String::as_str),
        Some("COMPLETED"),
        "{s:?}"
    );
    // The merge job ran after all four tasks: it saw every file.
    let merged = std::fs::read_to_string(dir.join("merged")).expect("merged");
    assert_eq!(merged, "1\n2\n3\n4\n");
    assert_eq!(
        s.get(&failing.to_string()).map(String::as_str),
        Some("FAILED"),
        "{s:?}"
    );
    assert_eq!(job_field(&cluster, failing, "JobState"), "FAILED");
    // ExitCode=<exit status>:<signal>
    assert_eq!(job_field(&cluster, failing, "ExitCode"), "3:0");

    let pids = cluster.pids();
    assert!(pids.len() >= 2, "slurmctld and slurmd: {pids:?}");
    let t2 = Instant::now();
    drop(cluster);
    let down_s = t2.elapsed().as_secs_f64();
    for pid in pids {
        assert!(!alive(pid), "pid {pid} still alive after drop");
    }
    assert!(our_daemons().is_empty(), "left over: {:?}", our_daemons());
    assert!(!dir.exists(), "{} not removed", dir.display());
    eprintln!("cluster up {up_s:.2} s, jobs {jobs_s:.2} s, down {down_s:.2} s");
}
