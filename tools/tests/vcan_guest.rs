//! The bus on SocketCAN (vcan): `scripts/vcan-tests.sh` boots a QEMU guest whose
//! kernel has CAN (the host's has not), runs the plant, the controller, the lockstep
//! bus tests, candump and canplayer there, and brings the results back; this test
//! asserts on them. AMB_VCAN_OUT names a folder of results already made (CI runs the
//! script once before the tests); without it the test runs the script itself.

use rig_io::candump;
use rig_io::codec::{layout_of, Decoder, Shape};
use rig_io::layout;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn results() -> PathBuf {
    if let Some(d) = std::env::var_os("AMB_VCAN_OUT") {
        return PathBuf::from(d);
    }
    let out = root().join("target/vcan-out");
    let st = Command::new(root().join("scripts/vcan-tests.sh"))
        .arg(&out)
        .current_dir(root())
        .status()
        .expect("run scripts/vcan-tests.sh");
    assert!(st.success(), "scripts/vcan-tests.sh failed: {st}");
    out
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name))
        .unwrap_or_else(|e| panic!("{}: {e} (see guest.log there)", dir.join(name).display()))
}

fn json(dir: &Path, name: &str) -> Value {
    serde_json::from_str(&read(dir, name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn plant_and_controller_on_vcan() {
    let dir = results();

    // 1. Lockstep over vcan0+vcan1 gives the frames of the in-process loop.
    let p = json(&dir, "plant.json");
    let c = json(&dir, "ctrl.json");
    let inproc = read(&dir, "guest-digest.txt").trim().to_string();
    assert_eq!(inproc.len(), 16, "no in-process digest");
    assert_eq!(p["digest"].as_str(), Some(inproc.as_str()), "plant {p}");
    assert_eq!(p["missed_commands"], 0);
    assert_eq!(p["end"], "the controller ended the run");
    assert_eq!(c["end"], "scenario ended");
    assert_eq!(p["bus"], "vcan0+vcan1");

    // 5. The quickstart campaign on vcan0: every run recorded and analysed, the same
    //    physics as on shared memory (tools/tests/campaign.rs).
    let camp = json(&dir, "campaign-vcan.json");
    let runs = camp["runs"].as_array().expect("campaign runs");
    assert_eq!(runs.len(), 4, "{camp}");
    for r in runs {
        assert_eq!(r["ok"], true, "{r}");
        let peak = r["peak_force_n"].as_f64().unwrap();
        assert!(peak > 100.0 && peak < 30_500.0, "{r}");
    }
    assert_eq!(camp["jobs"], 2, "{camp}");
    assert_eq!(camp["link"], "vcan0,vcan1", "{camp}");
    let cp = json(&dir, "campaign-vcan-plant.json");
    assert!(cp["bus"] == "vcan0" || cp["bus"] == "vcan1", "{cp}");
    assert_eq!(cp["missed_commands"], 0, "{cp}");
    // Every run carried the frames of the same run in-process (the default link).
    let d = read(&dir, "campaign-digests.txt");
    let rows: Vec<Vec<&str>> = d.lines().map(|l| l.split(' ').collect()).collect();
    assert_eq!(rows.len(), 4, "{d}");
    for r in &rows {
        assert_eq!(r.len(), 3, "{d}");
        assert_eq!(r[1].len(), 16, "{d}");
        assert_eq!(r[1], r[2], "{}: vcan vs in-process digest", r[0]);
    }

    // 6. `amb bus check` on vcan0+vcan1: vcan, up, the FD MTU the guest sets (72), no
    //    bit timing, so the load is that of the [bus] profile (`amb bus load`); only
    //    warnings. With vcan1 down: refused (exit 1), and so is the controller's start.
    let bc = json(&dir, "bus-check.json");
    assert!(read(&dir, "bus-check.err").contains("rc=0"), "{bc}");
    assert_eq!(bc["ok"], true, "{bc}");
    let want = rig_io::load::load(&rig_io::load::BusProfile::default(), 10_000.0).unwrap();
    for (k, name) in ["vcan0", "vcan1"].into_iter().enumerate() {
        let i = &bc["interfaces"][k];
        assert_eq!(i["name"], name, "{bc}");
        assert_eq!(i["exists"], true, "{i}");
        assert_eq!(i["kind"], "vcan", "{i}");
        assert_eq!(i["link_type"], "can", "{i}");
        assert_eq!(i["up"], true, "{i}");
        assert_eq!(i["mtu"], 72, "{i}");
        for none in [
            "bitrate_bps",
            "data_bitrate_bps",
            "state",
            "berr_counter",
            "restart_ms",
        ] {
            assert!(i[none].is_null(), "{none}: {i}");
        }
        assert!(i["stats"]["tx_packets"].as_u64().unwrap() > 0, "{i}");
        let l = &bc["loads"][k];
        assert_eq!(l["rates"], "profile", "{l}");
        assert_eq!(l["load"].as_f64(), Some(want.channel_load[k]), "{l}");
    }
    // The parser read what the guest's iproute2 printed (not only our fixtures).
    let raw = read(&dir, "ip-vcan0.json");
    let v0 = rig_io::link_check::parse_ip_json("vcan0", &raw).unwrap();
    assert_eq!(v0.kind, Some(rig_io::link_check::LinkKind::Vcan), "{raw}");
    assert_eq!(v0.mtu, Some(72), "{raw}");
    let findings = bc["findings"].as_array().unwrap();
    assert!(findings.iter().all(|f| f["severity"] == "warning"), "{bc}");
    for name in ["vcan0", "vcan1"] {
        assert!(
            findings
                .iter()
                .any(|f| f["interface"] == name && f["code"] == "virtual"),
            "{bc}"
        );
    }
    let down = json(&dir, "bus-check-down.json");
    assert!(read(&dir, "bus-check-down.err").contains("rc=1"), "{down}");
    assert_eq!(down["ok"], false, "{down}");
    assert_eq!(down["interfaces"][1]["up"], false, "{down}");
    let errors: Vec<&Value> = down["findings"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["severity"] == "error")
        .collect();
    assert_eq!(errors.len(), 1, "{down}");
    assert_eq!(errors[0]["interface"], "vcan1", "{down}");
    assert_eq!(errors[0]["code"], "down", "{down}");
    let e = read(&dir, "ctrl-down.err");
    assert!(e.contains("rc=1"), "{e}");
    assert!(
        e.contains("the controller refuses the bus vcan0+vcan1"),
        "{e}"
    );
    assert!(e.contains("vcan1: the interface is down"), "{e}");

    // 2. The lockstep bus tests, run on vcan inside the guest.
    let t = read(&dir, "tests.txt");
    assert!(t.contains("test result: ok. 4 passed"), "{t}");
    for name in ["no-alloc.txt", "async.txt"] {
        let t = read(&dir, name);
        assert!(t.contains("test result: ok. 1 passed"), "{name}: {t}");
    }

    // The channels carry what the profile says: rig frames on vcan0, the rest on vcan1.
    let cycles = p["cycles"].as_u64().unwrap() as usize;
    for (name, rig_side) in [("candump-vcan0.log", true), ("candump-vcan1.log", false)] {
        let log = candump::parse_log(&read(&dir, name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut dec = Decoder::new(Shape::Fd);
        let mut sensors = 0;
        let mut commands = 0;
        for l in &log {
            let lay = layout_of(l.frame.id).expect("a protocol id");
            assert_eq!(
                lay.sender == layout::Sender::Rig,
                rig_side,
                "{name}: {:?}",
                l.frame
            );
            assert!(
                dec.decode(&l.frame).is_ok(),
                "{name}: refused {:?}",
                l.frame
            );
            sensors += (lay.fd_id == layout::SENSOR.fd_id) as usize;
            commands += (lay.fd_id == layout::COMMAND.fd_id) as usize;
        }
        // candump may lose frames under load (vcan-vm.md); most must be there.
        let n = if rig_side { sensors } else { commands };
        assert!(
            n * 10 >= cycles * 9,
            "{name}: {n} of {cycles} cycles logged"
        );
        assert_eq!(dec.stats.crc_errors, 0);
    }

    // 3. cantools decodes the captured frames against the committed DBC and agrees
    //    with our CRCs.
    let out = Command::new("python3")
        .arg(root().join("tests/python/decode_candump.py"))
        .arg(root().join("configs/can/amb-hil.dbc"))
        .arg(dir.join("short.log"))
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "decode_candump.py (pip install cantools): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(lines.len(), 3000);
    let short = candump::parse_log(&read(&dir, "short.log")).unwrap();
    let mut dec = Decoder::new(Shape::Fd);
    for (l, f) in lines.iter().zip(&short) {
        assert!(l.get("error").is_none(), "{l}");
        assert_eq!(l["crc_ok"], true, "{l}");
        // Spot check: the sample's cycle as cantools reads it is ours.
        if let Ok(Some(rig_io::Message::Sensor(m))) = dec.decode(&f.frame) {
            assert_eq!(l["signals"]["Cycle"].as_f64(), Some(m.cycle as f64), "{l}");
            let x = l["signals"]["Radial0X"].as_f64().unwrap();
            assert!(
                (x - m.radial_m[0][0]).abs() <= 0.5 * layout::POSITION_LSB_M,
                "{l}"
            );
        }
    }

    // 4. candump/canplayer interop: `amb bus play` of a candump log, captured by
    //    candump, and canplayer of the same log, captured by `amb bus dump`: the same
    //    frames in the same order; `amb bus play --rate 1` keeps the logged pacing.
    for name in ["played-by-amb.log", "dumped-by-amb.log"] {
        let got = candump::parse_log(&read(&dir, name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(got.len(), short.len(), "{name}");
        for (a, b) in got.iter().zip(&short) {
            assert_eq!(a.frame, b.frame, "{name}");
        }
    }
    let span = |v: &[candump::LogLine]| v[v.len() - 1].time_s - v[0].time_s;
    let played = candump::parse_log(&read(&dir, "played-by-amb.log")).unwrap();
    let (a, b) = (span(&played), span(&short));
    assert!(
        (a - b).abs() <= 0.1 * b + 0.05,
        "paced {a:.3} s for a {b:.3} s log"
    );
}
