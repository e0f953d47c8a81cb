//! `amb plant` and `amb controller` as separate processes on a shared-memory bus:
//! bit-identity with the in-process loop, faults, a killed controller, operator
//! commands from a third process. (The same on vcan runs in a QEMU guest:
//! `scripts/vcan-tests.sh`.)

mod support;

use amb_tools::closed_loop::ClosedLoop;
use amb_tools::cosim::setup::controller_config;
use amb_tools::cosim::Scenario;
use plant_model::RigConfig;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// The repository (AMB_ROOT overrides it: the vcan guest runs this binary elsewhere).
fn root() -> PathBuf {
    match std::env::var_os("AMB_ROOT") {
        Some(r) => PathBuf::from(r),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join(".."),
    }
}

fn rig() -> PathBuf {
    root().join("configs/rigs/expander.toml")
}

fn fixture(name: &str) -> PathBuf {
    root().join("tests/fixtures").join(name)
}

/// One pair of processes at a time: the machine has two cores and a real-time plant
/// must not compete with another test's lockstep pair.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// One test at a time; when the test ends (its processes waited for), what its buses
/// left in /dev/shm and /tmp/iceoryx2 is removed.
struct Serial {
    before: std::collections::BTreeSet<PathBuf>,
    _one: std::sync::MutexGuard<'static, ()>,
}

impl Drop for Serial {
    fn drop(&mut self) {
        support::remove_leftovers(&self.before);
    }
}

fn serial() -> Serial {
    let one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    Serial {
        before: support::shm_entries(),
        _one: one,
    }
}

/// A bus name of this test alone: shared memory, or the CAN interfaces in
/// AMB_TEST_CAN (`vcan0+vcan1`; the tests run one at a time, so they can share them).
fn bus() -> String {
    if let Ok(can) = std::env::var("AMB_TEST_CAN") {
        return can;
    }
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "shm:t{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

fn amb(args: &[&str]) -> Command {
    let exe = std::env::var_os("AMB_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_amb")));
    let mut c = Command::new(exe);
    c.args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn spawn(args: &[&str]) -> Child {
    amb(args).spawn().expect("start amb")
}

/// Wait for a child with a deadline (kill it after).
fn wait(mut c: Child, limit: Duration, what: &str) -> Output {
    let t0 = Instant::now();
    loop {
        if let Ok(Some(_)) = c.try_wait() {
            return c.wait_with_output().expect("output");
        }
        if t0.elapsed() > limit {
            let _ = c.kill();
            let o = c.wait_with_output().expect("output");
            panic!(
                "{what} did not finish within {limit:?}:\n{}\n{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

use support::json;

fn write_faults(name: &str, text: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("amb-faults-{}-{name}.toml", std::process::id()));
    std::fs::write(&p, text).expect("write faults");
    p
}

/// Controller and plant on one bus; returns (controller JSON, plant JSON).
fn run_pair(ctrl_extra: &[&str], plant_extra: &[&str], limit: Duration) -> (Value, Value) {
    let b = bus();
    let r = rig();
    let r = r.to_str().unwrap();
    let mut ca = vec!["controller", r, "--bus", &b, "--json"];
    ca.extend_from_slice(ctrl_extra);
    let mut pa = vec!["plant", r, "--bus", &b, "--json"];
    pa.extend_from_slice(plant_extra);
    let c = spawn(&ca);
    let p = spawn(&pa);
    let po = wait(p, limit, "amb plant");
    let co = wait(c, limit, "amb controller");
    (json(&co, "amb controller"), json(&po, "amb plant"))
}

/// Lift off and hold for 1 s in lockstep, with `faults` on the controller's receive
/// path; the plant counts a command missing after 20 ms (wall) and steps on.
fn hold_with_faults(name: &str, faults: &str) -> (Value, Value) {
    let f = write_faults(name, faults);
    let sc = fixture("expander-bus-hold.toml");
    let sc = sc.to_str().unwrap();
    run_pair(
        &["--scenario", sc, "--faults", f.to_str().unwrap()],
        &["--scenario", sc, "--lockstep-wait", "0.02"],
        Duration::from_secs(120),
    )
}

fn clearance_m() -> f64 {
    // expander: 0.09 mm radial backup clearance (003_… Table 1)
    0.09e-3
}

#[test]
fn lockstep_over_shared_memory_is_bit_identical_to_the_in_process_loop() {
    let _one = serial();
    let sc_path = fixture("expander-bus-short.toml");
    let sc_s = sc_path.to_str().unwrap();
    let (c, p) = run_pair(
        &["--scenario", sc_s],
        &["--scenario", sc_s],
        Duration::from_secs(60),
    );
    // The same run in one process.
    let cfg = RigConfig::load(&rig()).unwrap();
    let ctrl = controller_config(&cfg, "expander.toml").unwrap();
    let sc = Scenario::load(&sc_path).unwrap();
    let mut cl = ClosedLoop::new(&cfg, &ctrl, &sc, "expander.toml").unwrap();
    cl.run_until(f64::INFINITY, &mut |_, _, _| Ok(())).unwrap();
    let digest = format!("{:016x}", cl.link_digest().0);
    assert_eq!(p["digest"].as_str(), Some(digest.as_str()), "plant {p}");
    assert_eq!(p["end"], "the controller ended the run");
    assert_eq!(c["end"], "scenario ended");
    assert_eq!(p["missed_commands"], 0);
    // Bit-identical plant state, not just close.
    let out = cl.plant().output();
    assert_eq!(p["final_speed_rad_s"].as_f64(), Some(out.speed_rad_s));
    for (k, b) in out.bearings.iter().enumerate() {
        assert_eq!(p["final_bearing_xy_m"][k][0].as_f64(), Some(b.x_m));
        assert_eq!(p["final_bearing_xy_m"][k][1].as_f64(), Some(b.y_m));
    }
    assert_eq!(c["cycles"].as_u64(), p["cycles"].as_u64());
    assert_eq!(c["final_state"], "Dropped");
}

#[test]
fn levitation_survives_one_percent_random_sample_loss() {
    let _one = serial();
    let (c, p) = hold_with_faults("loss", "seed = 3\nloss = 0.01\n");
    let cycles = p["cycles"].as_f64().unwrap();
    // The controller counts the samples it lost (the seeded faults, the same on every
    // machine). Sensor frames are 5 of every 6 frames the controller receives, and a
    // cycle with any of its frames lost is a lost sample: ~0.8-1.2 % of cycles.
    let lost = c["samples_missed"].as_f64().unwrap();
    assert!(
        (0.004..0.02).contains(&(lost / cycles)),
        "lost {lost} of {cycles} samples: {c}"
    );
    // The plant waits 20 ms of wall time for each answer. Every lost sample costs one
    // answer; on a loaded machine (CI's QEMU guest) a few late answers count as missed
    // too, so the plant's count is at least the controller's, never a timing figure.
    let missed = p["missed_commands"].as_f64().unwrap();
    assert!(missed >= lost, "plant missed {missed} < {lost} lost: {p}");
    assert_eq!(c["final_state"], "Levitated", "{c}");
    assert_eq!(c["alarms"], "none", "{c}");
    assert!(c["samples_missed"].as_f64().unwrap() > 0.0);
    assert!(p["amp_trips_s"].as_array().unwrap().is_empty());
    // Still held near the centre: within a third of the clearance.
    for xy in p["final_bearing_xy_m"].as_array().unwrap() {
        let r = xy[0].as_f64().unwrap().hypot(xy[1].as_f64().unwrap());
        assert!(r < clearance_m() / 3.0, "{r} m from the centre: {p}");
    }
}

#[test]
fn corrupted_and_duplicated_frames_are_counted_and_dropped() {
    let _one = serial();
    let (c, p) = hold_with_faults("corrupt", "seed = 9\ncorrupt = 0.02\nduplicate = 0.02\n");
    let crc = c["rx_crc_errors"].as_f64().unwrap();
    let rep = c["rx_repeated"].as_f64().unwrap();
    let n = c["rx_accepted"].as_f64().unwrap();
    // 2 % of all frames each (binomial: well inside 1-3 %).
    assert!((0.01..0.03).contains(&(crc / n)), "crc {crc} of {n}");
    assert!((0.01..0.03).contains(&(rep / n)), "repeated {rep} of {n}");
    assert_eq!(c["final_state"], "Levitated", "{c}");
    assert_eq!(c["alarms"], "none", "{c}");
    let _ = p;
}

#[test]
fn a_loss_burst_longer_than_the_watchdog_raises_the_alarm_and_drops_the_rotor() {
    let _one = serial();
    // 40 frames ≈ 33 sensor samples, far beyond max_consecutive_missed = 3.
    let f = write_faults("burst", "burst_at_frame = 8000\nburst_frames = 40\n");
    let sc = fixture("expander-bus-levitate.toml");
    let (c, p) = run_pair(
        &[
            "--scenario",
            sc.to_str().unwrap(),
            "--faults",
            f.to_str().unwrap(),
        ],
        &[
            "--scenario",
            sc.to_str().unwrap(),
            "--lockstep-wait",
            "0.005",
            "--duration",
            "1.5",
        ],
        Duration::from_secs(120),
    );
    assert!(c["alarms"].as_str().unwrap().contains("watchdog"), "{c}");
    // alarm_action = "drop-all": the rotor is down at the end.
    let s = c["final_state"].as_str().unwrap();
    assert!(matches!(s, "Dropped" | "CoastDown" | "Landed"), "{s}");
    for xy in p["final_bearing_xy_m"].as_array().unwrap() {
        let r = xy[0].as_f64().unwrap().hypot(xy[1].as_f64().unwrap());
        assert!(r > 0.8 * clearance_m(), "not landed: {r} m: {p}");
    }
}

#[test]
fn a_killed_controller_makes_the_amplifiers_switch_off_and_the_rotor_drops() {
    let _one = serial();
    let b = bus();
    let r = rig();
    let r = r.to_str().unwrap();
    let sc = fixture("expander-bus-levitate.toml");
    let sc = sc.to_str().unwrap();
    let mut c = spawn(&["controller", r, "--bus", &b, "--scenario", sc, "--json"]);
    let p = spawn(&[
        "plant",
        r,
        "--bus",
        &b,
        "--scenario",
        sc,
        "--clock",
        "realtime",
        "--duration",
        "2.0",
        // 20 ms: a controller stalled by this busy machine for a few ms (its p99.9
        // timer lateness is above 2 ms) must not count as dead.
        "--amp-timeout",
        "0.02",
        "--json",
    ]);
    // Levitated after ~0.2 s; kill the controller at ~1 s wall.
    std::thread::sleep(Duration::from_millis(1000));
    c.kill().expect("kill controller");
    let _ = c.wait();
    let p = json(&wait(p, Duration::from_secs(30), "amb plant"), "amb plant");
    let trips = p["amp_trips_s"].as_array().unwrap();
    assert!(!trips.is_empty(), "{p}");
    // The last trip is the dead controller's (an earlier one would be a stall): it
    // comes after the kill at ~1 s wall, so only while the plant kept real time (a
    // machine overloaded by other work stretches 2 s of plant time over many seconds
    // and starves the controller; the trip and the landing are still checked).
    let t = trips[trips.len() - 1].as_f64().unwrap();
    let wall = p["wall_s"].as_f64().unwrap();
    if wall < 1.5 * p["simulated_s"].as_f64().unwrap() {
        assert!((0.4..1.9).contains(&t), "tripped at {t} s: {p}");
    } else {
        eprintln!("plant fell behind real time ({wall} s wall): trip time not checked");
    }
    for xy in p["final_bearing_xy_m"].as_array().unwrap() {
        let y = xy[1].as_f64().unwrap();
        assert!(y < -0.8 * clearance_m(), "not on the backup bearing: {p}");
    }
}

#[test]
fn operator_commands_come_from_a_third_process_and_only_the_operator_node_is_obeyed() {
    let _one = serial();
    let b = bus();
    let r = rig();
    let r = r.to_str().unwrap();
    let sc = fixture("expander-bus-rest.toml");
    let sc = sc.to_str().unwrap();
    let c = spawn(&["controller", r, "--bus", &b, "--json"]);
    let p = spawn(&[
        "plant",
        r,
        "--bus",
        &b,
        "--scenario",
        sc,
        "--clock",
        "realtime",
        "--amp-timeout",
        "0.02",
        "--json",
    ]);
    // Refused before arming, with the supervisor's reason.
    let o = amb(&["operator", "--bus", &b, "--exec", "levitate"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    assert!(text.contains("not armed"), "{text}");
    // Another node is refused.
    let o = amb(&["operator", "--bus", &b, "--node", "5", "--exec", "arm"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && text.contains("not the controller's operator node"),
        "{text}"
    );
    // The operator node levitates and drops it.
    let o = amb(&[
        "operator",
        "--bus",
        &b,
        "--exec",
        "wait ready within 10; arm; levitate; wait levitated within 3; status; drop all; wait dropped within 2",
    ])
    .output()
    .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    if !o.status.success() {
        let out = |o: Output| String::from_utf8_lossy(&o.stdout).to_string();
        let p = out(wait(p, Duration::from_secs(30), "amb plant"));
        let c = out(wait(c, Duration::from_secs(30), "amb controller"));
        panic!("{text}\nplant: {p}\ncontroller: {c}");
    }
    assert!(
        text.contains("reached levitated") && text.contains("drop all: accepted"),
        "{text}"
    );
    let p = json(&wait(p, Duration::from_secs(30), "amb plant"), "amb plant");
    let c = json(
        &wait(c, Duration::from_secs(30), "amb controller"),
        "amb controller",
    );
    assert_eq!(c["foreign_operator_commands"], 1, "{c}");
    assert!(c["operator_refused"].as_u64().unwrap() >= 1);
    assert_eq!(p["end"], "duration reached");
    assert_eq!(c["end"], "the rig stopped");
}

#[test]
fn bad_bus_input_is_refused_with_what_is_wrong() {
    let r = rig();
    let r = r.to_str().unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["plant".into(), r.into(), "--bus".into(), "shm:a/b".into()],
            "shared-memory bus name",
        ),
        (
            vec![
                "controller".into(),
                r.into(),
                "--bus".into(),
                "vcan0+vcan1+vcan2".into(),
            ],
            "two joined by +",
        ),
        (
            vec![
                "operator".into(),
                "--bus".into(),
                "shm:x".into(),
                "--exec".into(),
                "spin fast".into(),
            ],
            "`fast` is not a number",
        ),
    ];
    for (args, want) in cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = amb(&a).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    // A candump log with a bad line: its number and the problem.
    let log = std::env::temp_dir().join(format!("amb-bad-{}.log", std::process::id()));
    std::fs::write(&log, "(1.0) vcan0 100#0011\n(1.1) vcan0 1000#00\n").unwrap();
    let o = amb(&[
        "bus",
        "play",
        log.to_str().unwrap(),
        "--bus",
        "shm:bad-play",
    ])
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("line 2") && err.contains("3 or 8 hex digits"),
        "{err}"
    );
    // Fault files: a probability above 1, an unknown key.
    for (name, text, want) in [
        ("bad", "loss = 1.5\n", "faults.loss = 1.5"),
        ("bad2", "los = 0.1\n", "unknown field `los`"),
    ] {
        let f = write_faults(name, text);
        let b = format!("shm:{name}");
        let o = amb(&[
            "controller",
            r,
            "--bus",
            &b,
            "--faults",
            f.to_str().unwrap(),
        ])
        .output()
        .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{err}");
    }
    // A [bus] profile that cannot carry the 10 kHz loop.
    let rig_text = std::fs::read_to_string(rig()).unwrap() + "\n[bus]\nchannels = 1\n";
    let rp = std::env::temp_dir().join(format!("amb-onebus-{}.toml", std::process::id()));
    std::fs::write(&rp, rig_text).unwrap();
    let o = amb(&["bus", "load", rp.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("174.1 %") && err.contains("at most 5665 Hz"),
        "{err}"
    );
}
