//! Running a campaign: every run in-process by default (both sides of the
//! co-simulation cycle on the worker's thread, the drop recorder on, nothing
//! spinning), or as two processes on a bus (`--bus shm`: a private shared-memory bus
//! per run; `--bus vcan0,vcan1`: one SocketCAN interface per job) for HIL-like runs;
//! the frames are the same either way. Then its record is analysed with the severity
//! analysis. `--jobs N` runs N at a time; a run whose `outcome.json` says it finished
//! and whose `inputs.sha256` matches its inputs now is not run again (`--resume`); a
//! stale one is; `--shard I/N` takes
//! every N-th run from the I-th on, for a cluster's job array.

use super::generate;
pub use super::outcome::{CampaignSummary, Outcome, Verdict};
use super::points::{self, METRICS};
use super::spec::{Campaign, RunPlan, Start};
use crate::closed_loop::{ClosedLoop, LinkConfig};
use crate::cosim::controller_side::ControllerSummary;
use crate::cosim::plant_side::PlantSummary;
use crate::cosim::setup::{recorder_config, RecordSettings};
use crate::cosim::{RigSetup, Scenario};
use rig_io::recorder::mcap_out::{RecordCompression, RecordEncoding};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Settings of a campaign run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    pub jobs: usize,
    pub resume: bool,
    /// Start afresh in a folder that holds a campaign (its files removed first).
    pub overwrite: bool,
    /// This invocation's shard (`None`: every run).
    pub shard: Option<super::shard::Shard>,
    /// A failed run is recorded in the summary but does not make the invocation fail
    /// (a job array's task: its merge reports the failed runs).
    pub failed_runs_ok: bool,
    /// The `amb` binary to start the processes with.
    pub exe: PathBuf,
    /// Wall-time limit of one run, s.
    pub run_timeout_s: f64,
    /// How the runs link plant and controller.
    pub link: RunLink,
    /// Chunk compression of the records.
    pub record_compression: RecordCompression,
}

/// How a campaign's runs link plant and controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunLink {
    /// One thread per run, no transport (the default).
    InProcess,
    /// `amb plant` + `amb controller` on a private shared-memory bus per run.
    Shm,
    /// `amb plant` + `amb controller` on SocketCAN; one interface (or `a+b` pair) per
    /// job, so N interfaces run N jobs at once.
    Can(Vec<String>),
}

impl RunLink {
    /// `in-process`, `shm`, or a comma-separated list of SocketCAN interfaces.
    pub fn parse(s: &str) -> Result<RunLink, String> {
        match s.trim() {
            "in-process" => Ok(RunLink::InProcess),
            "shm" => Ok(RunLink::Shm),
            "" => Err("--bus: empty".into()),
            list => {
                let v: Vec<String> = list.split(',').map(|x| x.trim().to_string()).collect();
                if let Some(bad) = v.iter().find(|x| x.is_empty() || x.starts_with("shm")) {
                    return Err(format!(
                        "--bus `{list}`: `in-process`, `shm`, or SocketCAN interfaces separated by commas (bad entry `{bad}`)"
                    ));
                }
                Ok(RunLink::Can(v))
            }
        }
    }

    /// Runs at a time this link allows for `jobs` asked for.
    pub fn jobs(&self, jobs: usize) -> usize {
        match self {
            RunLink::Can(v) => jobs.min(v.len()),
            _ => jobs,
        }
    }

    pub fn name(&self) -> String {
        match self {
            RunLink::InProcess => "in-process".into(),
            RunLink::Shm => "shm".into(),
            RunLink::Can(v) => v.join(","),
        }
    }
}

fn wait_limited(
    mut c: std::process::Child,
    limit: Duration,
) -> Result<std::process::Output, String> {
    let t0 = Instant::now();
    loop {
        match c.try_wait() {
            Ok(Some(_)) => return c.wait_with_output().map_err(|e| e.to_string()),
            Ok(None) if t0.elapsed() > limit => {
                let _ = c.kill();
                let _ = c.wait();
                return Err(format!(
                    "did not finish within {:.0} s",
                    limit.as_secs_f64()
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(e.to_string()),
        }
    }
}

/// Run one run into `out/runs/<id>/`.
pub fn run_one(
    c: &Campaign,
    rig_base: &str,
    sc_base: &str,
    run: &RunPlan,
    o: &RunOptions,
    worker: usize,
) -> Outcome {
    let t0 = Instant::now();
    let set = c.file.sets[run.set].name.clone();
    let mut out = Outcome {
        id: run.id.clone(),
        index: run.index,
        set,
        speed_rpm: run.speed_rpm,
        seed: run.seed,
        family: c.file.sets[run.set].family.as_ref().map(|f| f.0.clone()),
        sweep_value: c.file.sets[run.set].family.as_ref().map(|f| f.1),
        max_displacement_m: None,
        ok: false,
        error: None,
        record: None,
        peak_force_n: None,
        max_load_ratio_c0: None,
        max_d_val: None,
        utilisation: None,
        l10h_h: None,
        pass: None,
        static_verdict: Verdict::NotChecked,
        displacement_verdict: Verdict::NotChecked,
        point: run.point.clone(),
        repeat: run.repeat,
        variation: run.variation,
        initial_velocity_m_s: run.initial_velocity_m_s,
        wall_s: 0.0,
        physics_s: None,
        record_bytes: None,
    };
    let r = (|| -> Result<(), String> {
        let dir = o.out.join("runs").join(&run.id);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let rig = dir.join("rig.toml");
        let sc = dir.join("scenario.toml");
        let (rig_text, sc_text) = (
            generate::rig_text(c, rig_base, run)?,
            generate::scenario_text(c, sc_base, run)?,
        );
        std::fs::write(&rig, &rig_text).map_err(|e| e.to_string())?;
        std::fs::write(&sc, &sc_text).map_err(|e| e.to_string())?;
        // What the run is made of, for `--resume` to tell a finished run from a stale one.
        std::fs::write(
            dir.join(INPUTS_FILE),
            inputs_digest(c, &rig_text, &sc_text)?,
        )
        .map_err(|e| e.to_string())?;
        let rec = dir.join("record");
        let q = c.sequence_for(run.set);
        let f = &c.file.campaign;
        let settings = RecordSettings {
            dir: rec.clone(),
            rate_hz: f.record_rate_hz,
            pretrigger_s: f.pretrigger_s,
            length_s: match q.end_after_drop_s {
                Some(t) => f.pretrigger_s + t + 1.0,
                None => f.pretrigger_s + 1.0,
            },
            until_stopped: q.end_after_drop_s.is_none(),
            from_start: q.start == Start::Released,
            encoding: RecordEncoding::Protobuf,
            compression: o.record_compression,
            keep: 100,
        };
        let (ps, cs) = match &o.link {
            RunLink::InProcess => run_in_process(&rig, &sc, &settings)?,
            RunLink::Shm => {
                let bus = format!("shm:camp{}-{}", std::process::id(), run.index);
                run_processes(&rig, &sc, &bus, &settings, o)?
            }
            RunLink::Can(v) => run_processes(&rig, &sc, &v[worker % v.len()], &settings, o)?,
        };
        let pj = serde_json::to_vec_pretty(&ps).map_err(|e| e.to_string())?;
        let cj = serde_json::to_vec_pretty(&cs).map_err(|e| e.to_string())?;
        std::fs::write(dir.join("plant.json"), pj).map_err(|e| e.to_string())?;
        std::fs::write(dir.join("controller.json"), cj).map_err(|e| e.to_string())?;
        out.physics_s = Some(ps.physics_s);
        let recs = cs
            .recorder
            .as_ref()
            .map(|r| r.records.clone())
            .unwrap_or_default();
        out.record_bytes = Some(
            recs.iter()
                .filter_map(|r| std::fs::metadata(&r.1).ok())
                .map(|m| m.len())
                .sum(),
        );
        let path = recs
            .first()
            .map(|r| r.1.clone())
            .ok_or("the run left no drop record (did the drop happen? see controller.json)")?;
        out.record = Some(path.clone());
        let buf = std::fs::read(&path).map_err(|e| format!("{path}: {e}"))?;
        let rep = rig_io::recorder::replay::read(&buf).map_err(|e| format!("{path}: {e}"))?;
        let drop = crate::replay_severity::drop_record(&rep, &path)?
            .ok_or("the record has no plant truth")?;
        let report = crate::severity::analyze(&drop, &crate::severity::Settings::default(), None)
            .map_err(|e| format!("{path}: severity: {e}"))?;
        let json = serde_json::to_vec_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(dir.join("analysis.json"), json).map_err(|e| e.to_string())?;
        #[cfg(feature = "plots")]
        crate::cmd_replay::write_plots(&rep, &dir.join("plots"))?;
        out.peak_force_n = report
            .bearings
            .iter()
            .map(|b| b.peak.resultant_peak_n)
            .reduce(f64::max);
        out.max_displacement_m = report
            .bearings
            .iter()
            .map(|b| b.position.max_displacement_m)
            .reduce(f64::max);
        out.max_load_ratio_c0 = report.overall.max_load_ratio_c0;
        out.max_d_val = Some(report.overall.max_d_val);
        out.utilisation = report.overall.utilisation;
        out.l10h_h = report.overall.l10h_h;
        out.static_verdict = Verdict::of(report.overall.static_pass);
        out.displacement_verdict = Verdict::of(report.overall.displacement_pass);
        out.pass =
            Some(out.static_verdict != Verdict::Fail && out.displacement_verdict != Verdict::Fail);
        Ok(())
    })();
    out.ok = r.is_ok();
    out.error = r.err();
    out.wall_s = t0.elapsed().as_secs_f64();
    let file = o.out.join("runs").join(&run.id).join("outcome.json");
    if let Ok(j) = serde_json::to_vec_pretty(&out) {
        let _ = crate::output::write_atomic(&file, &j);
    }
    out
}

/// One run in-process: the rig file resolved, both sides on this thread with the
/// drop recorder (which waits for its writer rather than lose a sample).
fn run_in_process(
    rig: &Path,
    sc: &Path,
    settings: &RecordSettings,
) -> Result<(PlantSummary, ControllerSummary), String> {
    let t0 = Instant::now();
    let setup = RigSetup::load(rig).map_err(|e| e.to_string())?;
    let scenario = Scenario::load(sc).map_err(|e| e.to_string())?;
    let record = recorder_config(
        settings,
        &setup.rig,
        setup.text.clone(),
        setup.controller.loop_rate_hz,
    )
    .map_err(|e| format!("recorder: {e}"))?;
    let link = LinkConfig {
        bus: setup.bus.clone(),
        mapping: setup.mapping.clone(),
        truth: true,
        record: Some(record),
        ..LinkConfig::default()
    };
    let mut cl = ClosedLoop::with_link(
        &setup.rig,
        &setup.controller,
        &scenario,
        &setup.file(),
        link,
    )
    .map_err(|e| e.to_string())?;
    // SIGINT / SIGTERM: the run stops at the next cycle and counts as failed, so that
    // `--resume` runs it again.
    let end = cl
        .run_until(f64::INFINITY, &mut |_, _, _| {
            if crate::rig_link::signals::stop_requested() {
                return Err(INTERRUPTED.into());
            }
            Ok(())
        })
        .map_err(|e| e.to_string())?;
    let wall = t0.elapsed().as_secs_f64();
    let rig_name = setup.rig.rig.name.clone();
    let (p, c) = cl.sides();
    let ps = p.summary(
        &rig_name,
        "in-process",
        "lockstep",
        wall,
        end.describe().into(),
    );
    let cs = c.finish("in-process", wall, end.describe().into());
    Ok((ps, cs))
}

/// Why a run stopped when the campaign was interrupted.
pub const INTERRUPTED: &str = "interrupted by a signal (run again with --resume)";

/// One run as `amb plant` (lockstep) and `amb controller` processes on `bus`.
fn run_processes(
    rig: &Path,
    sc: &Path,
    bus: &str,
    st: &RecordSettings,
    o: &RunOptions,
) -> Result<(PlantSummary, ControllerSummary), String> {
    let mut ctrl = Command::new(&o.exe);
    ctrl.args(["controller"])
        .arg(rig)
        .args(["--bus", bus, "--scenario"])
        .arg(sc);
    ctrl.args(["--json", "--record-lossless", "--record"])
        .arg(&st.dir);
    ctrl.args(["--record-rate", &st.rate_hz.to_string()]);
    ctrl.args(["--pretrigger", &st.pretrigger_s.to_string()]);
    ctrl.args(["--record-length", &st.length_s.to_string()]);
    let compression = match st.compression {
        RecordCompression::None => "none",
        RecordCompression::Lz4 => "lz4",
        RecordCompression::Zstd => "zstd",
    };
    ctrl.args(["--record-compression", compression]);
    if st.from_start {
        ctrl.arg("--record-from-start");
    }
    if st.until_stopped {
        ctrl.arg("--until-stopped");
    }
    let ctrl = ctrl
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}: {e}", o.exe.display()))?;
    let plant = Command::new(&o.exe)
        .args(["plant"])
        .arg(rig)
        .args(["--bus", bus, "--scenario"])
        .arg(sc)
        .arg("--json")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}: {e}", o.exe.display()))?;
    let limit = Duration::from_secs_f64(o.run_timeout_s);
    let p = wait_limited(plant, limit).map_err(|e| format!("amb plant {e}"))?;
    let cc = wait_limited(ctrl, limit).map_err(|e| format!("amb controller {e}"))?;
    for (name, o) in [("amb plant", &p), ("amb controller", &cc)] {
        if !o.status.success() {
            return Err(format!(
                "{name}: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
    }
    let ps: PlantSummary =
        serde_json::from_slice(&p.stdout).map_err(|e| format!("plant summary: {e}"))?;
    let cs: ControllerSummary =
        serde_json::from_slice(&cc.stdout).map_err(|e| format!("controller summary: {e}"))?;
    Ok((ps, cs))
}

/// The file in a run's folder with the digest of its inputs.
const INPUTS_FILE: &str = "inputs.sha256";

/// A material file that could not be read for a run's input digest.
#[derive(Debug, thiserror::Error)]
#[error("material file {}: {source}", path.display())]
pub struct InputsError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// For the runner's callers, whose errors are still text.
impl From<InputsError> for String {
    fn from(e: InputsError) -> String {
        e.to_string()
    }
}

/// SHA-256 of everything a run is made of: its rig and scenario files as generated,
/// the material files they may name, the record's settings and this program's version.
pub fn inputs_digest(c: &Campaign, rig_text: &str, sc_text: &str) -> Result<String, InputsError> {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    let mut part = |name: &str, bytes: &[u8]| {
        h.update(name.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    part("version", env!("CARGO_PKG_VERSION").as_bytes());
    part("rig", rig_text.as_bytes());
    part("scenario", sc_text.as_bytes());
    let f = &c.file.campaign;
    part(
        "record",
        format!("{:?} {:?}", f.record_rate_hz, f.pretrigger_s).as_bytes(),
    );
    for p in material_files(c) {
        let b = std::fs::read(&p).map_err(|source| InputsError {
            path: p.clone(),
            source,
        })?;
        part(
            &p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            &b,
        );
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// A run an earlier invocation finished, its point coordinates from the plan (rows
/// written before repeats have none) and its verdicts from its analysis (rows written
/// before the per-check verdicts have none).
fn finished(o: &RunOptions, run: &RunPlan, inputs: &str) -> Option<Outcome> {
    let dir = o.out.join("runs").join(&run.id);
    // A run made of other inputs (a changed set, rig, scenario, material file, record
    // settings or version) is stale: it is run again.
    if std::fs::read_to_string(dir.join(INPUTS_FILE)).ok()? != inputs {
        return None;
    }
    let b = std::fs::read(dir.join("outcome.json")).ok()?;
    let mut v: Outcome = serde_json::from_slice(&b).ok()?;
    if !v.ok {
        return None;
    }
    v.point = run.point.clone();
    v.repeat = run.repeat;
    v.variation = run.variation;
    v.initial_velocity_m_s = run.initial_velocity_m_s;
    if let Some(a) = std::fs::read(dir.join("analysis.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
    {
        let verdict = |k: &str| Verdict::of(a["overall"][k].as_bool());
        v.static_verdict = verdict("static_pass");
        v.displacement_verdict = verdict("displacement_pass");
    }
    Some(v)
}

/// Where the campaign's rig finds the material files it names (`<rig dir>/../materials`).
fn materials_dir(c: &Campaign) -> PathBuf {
    c.rig_path
        .parent()
        .unwrap_or(Path::new("."))
        .join("..")
        .join("materials")
}

/// The material files a campaign's runs may name (`*.toml` in [`materials_dir`]), in
/// name order: what the digests of a run's inputs and of the campaign cover.
pub(super) fn material_files(c: &Campaign) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(materials_dir(c))
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    files.retain(|p| p.extension().is_some_and(|x| x == "toml"));
    files.sort();
    files
}

/// The elastomer material files beside the rig's folder (`<rig dir>/../materials`),
/// copied to `runs/materials`: every run's rig file is in `runs/<id>/` and finds them
/// where the original finds its own.
fn copy_materials(c: &Campaign, runs: &Path) -> Result<(), String> {
    let Ok(dir) = std::fs::read_dir(materials_dir(c)) else {
        return Ok(());
    };
    let dst = runs.join("materials");
    std::fs::create_dir_all(&dst).map_err(|e| format!("{}: {e}", dst.display()))?;
    for e in dir.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "toml") {
            if let Some(name) = p.file_name() {
                std::fs::copy(&p, dst.join(name)).map_err(|e| format!("{}: {e}", p.display()))?;
            }
        }
    }
    Ok(())
}

/// Run the campaign (the runs of this shard); `progress` is told of every finished run.
pub fn run_all(
    c: &Campaign,
    o: &RunOptions,
    progress: &(dyn Fn(&Outcome, usize, usize) + Sync),
) -> Result<CampaignSummary, String> {
    let t0 = Instant::now();
    // Every run's files generated and checked before any is written (a bad set fails
    // at once); what each run is made of, for the resume below.
    let p = super::plan::plan(c, o.shard)?;
    let (rig_base, sc_base, runs, inputs) = (p.rig_base, p.sc_base, p.runs, p.inputs);
    super::out_dir::claim(
        &o.out,
        &c.file.campaign.name,
        &c.path,
        o.resume,
        o.overwrite,
        false,
    )
    .map_err(|e| e.to_string())?;
    crate::output::check_space(&o.out, p.bytes_estimate).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(o.out.join("runs")).map_err(|e| format!("{}: {e}", o.out.display()))?;
    copy_materials(c, &o.out.join("runs"))?;
    let results: Mutex<Vec<Outcome>> = Mutex::new(Vec::new());
    let mut resumed = 0;
    let mut todo = Vec::new();
    for (r, inputs) in runs.iter().zip(&inputs) {
        match o.resume.then(|| finished(o, r, inputs)).flatten() {
            Some(v) => {
                resumed += 1;
                results.lock().map_err(|e| e.to_string())?.push(v);
            }
            None => todo.push(r.clone()),
        }
    }
    let next = AtomicUsize::new(0);
    let total = runs.len();
    let done = AtomicUsize::new(resumed);
    std::thread::scope(|s| {
        for worker in 0..o.link.jobs(o.jobs).max(1).min(todo.len().max(1)) {
            let (next, done, results, todo) = (&next, &done, &results, &todo);
            let (rig_base, sc_base) = (&rig_base, &sc_base);
            s.spawn(move || loop {
                // Interrupted: no new run starts; the runs going on stop (and fail).
                if crate::rig_link::signals::stop_requested() {
                    break;
                }
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(run) = todo.get(k) else { break };
                let v = run_one(c, rig_base, sc_base, run, o, worker);
                let d = done.fetch_add(1, Ordering::SeqCst) + 1;
                progress(&v, d, total);
                if let Ok(mut r) = results.lock() {
                    r.push(v);
                }
            });
        }
    });
    let mut runs_out = results.into_inner().map_err(|e| e.to_string())?;
    runs_out.sort_by_key(|r| r.index);
    let failed = runs_out.iter().filter(|r| !r.ok).count();
    let fresh = |r: &&Outcome| !o.resume || todo.iter().any(|t| t.index == r.index);
    let physics_s = runs_out
        .iter()
        .filter(fresh)
        .filter_map(|r| r.physics_s)
        .sum();
    let record_bytes = runs_out.iter().filter_map(|r| r.record_bytes).sum();
    let s = CampaignSummary {
        campaign: c.file.campaign.name.clone(),
        runs: runs_out,
        resumed,
        failed,
        wall_s: t0.elapsed().as_secs_f64(),
        jobs: o.link.jobs(o.jobs).max(1).min(todo.len().max(1)),
        link: o.link.name(),
        physics_s,
        record_bytes,
        points: Vec::new(),
        ranking: None,
        shard: o.shard,
        campaign_runs: c.run_count(),
        campaign_sha256: Some(super::provenance::campaign_sha256(c).map_err(|e| e.to_string())?),
        software: Some(super::provenance::software().to_string()),
    };
    let s = with_points(s, c.variation_seed);
    write_summary(&o.out, &s)?;
    #[cfg(feature = "plots")]
    super::report::write(c, &s, &o.out)?;
    Ok(s)
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

/// The summary with its points and ranking computed from its runs (the bootstrap
/// seeded by `seed`: the campaign's variation seed).
pub fn with_points(mut s: CampaignSummary, seed: u64) -> CampaignSummary {
    s.points = points::points(&s.runs);
    s.ranking = points::ranking(&s.runs, seed);
    s
}

/// `points.csv`: one row per point, for every metric N, min, p10, median, p90, max and
/// mean (the summary's units: N, m, h), then the verdicts' pass/fail/not-checked counts.
pub fn points_csv(s: &CampaignSummary) -> String {
    let mut csv = String::from("point,set,family,sweep_value,speed_rpm,v0_x_m_s,v0_y_m_s,runs,ok");
    for m in &METRICS {
        for q in ["n", "min", "p10", "median", "p90", "max", "mean"] {
            csv.push_str(&format!(",{}_{q}", m.key));
        }
    }
    csv.push_str(",static_pass,static_fail,static_not_checked,displacement_pass,displacement_fail,displacement_not_checked\n");
    for p in &s.points {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}",
            p.point,
            p.set,
            p.family.clone().unwrap_or_default(),
            opt(p.sweep_value),
            p.speed_rpm,
            opt(p.initial_velocity_m_s.map(|v| v[0])),
            opt(p.initial_velocity_m_s.map(|v| v[1])),
            p.runs,
            p.ok
        ));
        for m in &METRICS {
            match p.metric(m.key) {
                Some(d) => csv.push_str(&format!(
                    ",{},{},{},{},{},{},{}",
                    d.n, d.min, d.p10, d.median, d.p90, d.max, d.mean
                )),
                None => csv.push_str(",0,,,,,,"),
            }
        }
        let (a, b) = (&p.static_load, &p.displacement);
        csv.push_str(&format!(
            ",{},{},{},{},{},{}\n",
            a.pass, a.fail, a.not_checked, b.pass, b.fail, b.not_checked
        ));
    }
    csv
}

/// `summary.json` and `summary.csv` in `out`.
pub fn write_summary(out: &Path, s: &CampaignSummary) -> Result<(), String> {
    let j = serde_json::to_vec_pretty(s).map_err(|e| e.to_string())?;
    let put = |name: &str, data: &[u8]| {
        crate::output::write_atomic(&out.join(name), data).map_err(|e| e.to_string())
    };
    put("summary.json", &j)?;
    let mut csv = String::from(
        "id,point,repeat,set,family,sweep_value,speed_rpm,speed_offset_rpm,unbalance_phase_deg,v0_rotation_deg,seed,ok,peak_force_n,max_load_ratio_c0,max_d_val,max_displacement_m,utilisation,l10h_h,pass,static,displacement,wall_s,error\n",
    );
    for r in &s.runs {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3},\"{}\"\n",
            r.id,
            points::point_of(r),
            r.repeat,
            r.set,
            r.family.clone().unwrap_or_default(),
            opt(r.sweep_value),
            r.speed_rpm,
            opt(r.variation.map(|v| v.speed_offset_rpm)),
            opt(r.variation.map(|v| v.unbalance_phase_deg)),
            opt(r.variation.map(|v| v.v0_rotation_deg)),
            r.seed.map(|x| x.to_string()).unwrap_or_default(),
            r.ok,
            opt(r.peak_force_n),
            opt(r.max_load_ratio_c0),
            opt(r.max_d_val),
            opt(r.max_displacement_m),
            opt(r.utilisation),
            opt(r.l10h_h),
            r.pass
                .map(|p| if p { "pass" } else { "fail" })
                .unwrap_or(""),
            r.static_verdict.name(),
            r.displacement_verdict.name(),
            r.wall_s,
            r.error.clone().unwrap_or_default().replace('"', "'")
        ));
    }
    put("summary.csv", csv.as_bytes())?;
    put("points.csv", points_csv(s).as_bytes())
}
