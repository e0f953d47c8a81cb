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

    // 5. A campaign on vcan0 and vcan1 at once (tests/fixtures/campaign-vcan.toml, the
    //    quickstart's nominal set): every run recorded and analysed, the same frames as
    //    in-process.
    let camp = json(&dir, "campaign-vcan.json");
    let runs = camp["runs"].as_array().expect("campaign runs");
    assert_eq!(runs.len(), 2, "{camp}");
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
    assert_eq!(rows.len(), 2, "{d}");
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

/// Decode frames with Python cantools and a DBC (tests/python/foreign_dbc_peer.py).
fn cantools_decode(dbc: &Path, frames: &[(&str, &rig_io::Frame)]) -> Vec<Value> {
    use std::io::Write;
    let input: Vec<Value> = frames
        .iter()
        .map(|(m, f)| {
            let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
            serde_json::json!({"message": m, "hex": hex})
        })
        .collect();
    let mut child = Command::new("python3")
        .arg(root().join("tests/python/foreign_dbc_peer.py"))
        .arg("decode")
        .arg(dbc)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3 (pip install cantools)");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(Value::Array(input).to_string().as_bytes())
        .expect("write");
    let out = child.wait_with_output().expect("peer");
    assert!(
        out.status.success(),
        "cantools peer: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice::<Vec<Value>>(&out.stdout).expect("JSON")
}

/// 7.–9.: bus faults as error frames, a flooded transmit queue, a vendor's layout.
#[test]
fn bus_faults_a_flooded_queue_and_a_vendor_layout_on_vcan() {
    let dir = results().join("faults");

    // 7. Error-passive for 0.5 s (> passive_timeout_s 0.1), then bus-off: two bus
    //    faults, the bus alarm, the rotor dropped and not lifted again although the
    //    bus came back (error-active after the restart).
    let c = json(&dir, "fault-ctrl.json");
    assert_eq!(c["bus_faults"], 2, "{c}");
    assert!(
        c["alarms"].as_str().unwrap_or("").contains("bus fault"),
        "{c}"
    );
    assert_eq!(c["final_state"], "Dropped", "{c}");
    let h = &c["bus_health"];
    assert_eq!(h["state"], "error-active", "{h}");
    assert!(h["error_frames"].as_u64().unwrap() >= 4, "{h}");
    assert_eq!(
        (h["bus_off_count"].as_u64(), h["restarts"].as_u64()),
        (Some(1), Some(1)),
        "{h}"
    );
    let lines = c["steps"].to_string();
    for (want, n) in [
        ("bus: error-passive for 0.1", 1),
        ("bus: bus-off (TX errors", 1),
        ("bus: back, error-active", 2),
    ] {
        assert_eq!(lines.matches(want).count(), n, "{want}: {lines}");
    }
    // The record the alarm started: its events and /bus/health, read by Python mcap.
    let rec = dir.join("rec-fault/drop-000001.mcap");
    let out = Command::new("python3")
        .arg(root().join("tests/python/read_record.py"))
        .arg(&rec)
        .output()
        .expect("python3 (pip install mcap mcap-protobuf-support)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let log = r["log"].to_string();
    for want in [
        "bus: channel 0 error-active -> error-passive (TX errors 130",
        "alarm: bus fault",
        "trigger: drop",
        "bus: channel 0 error-active -> bus-off",
        "bus: channel 0 bus-off -> error-active",
    ] {
        assert!(log.contains(want), "{want} not in the record's log: {log}");
    }
    let f = &r["bus_health_first_fault"];
    assert_eq!(
        (f["ch0_state"].as_u64(), f["ch0_tx_errors"].as_u64()),
        (Some(2), Some(130)),
        "{f}"
    );
    let l = &r["bus_health_last"];
    assert_eq!(
        (l["ch0_bus_offs"].as_u64(), l["ch0_restarts"].as_u64()),
        (Some(1), Some(1)),
        "{l}"
    );

    // 8. A 100 kbit/s vcan1 the command stream overflows: the controller's writes find
    //    the queue full and are counted, never waited for: it steps on every sample the
    //    real-time plant sends (its cycles within 1 % of the plant's).
    let fc = json(&dir, "flood-ctrl.json");
    let fp = json(&dir, "flood-plant.json");
    let full = fc["bus_health"]["tx_queue_full"].as_u64().unwrap_or(0);
    assert!(full > 100, "TX queue full {full}: {fc}");
    let (cc, pc) = (
        fc["cycles"].as_f64().unwrap(),
        fp["cycles"].as_f64().unwrap(),
    );
    assert!(pc > 4_000.0, "the plant ran {pc} cycles: {fp}");
    assert!(cc >= 0.99 * pc, "controller {cc} of {pc} cycles: {fc}");
    // The kernel's own count of the frames its full queue refused (tc -s: `dropped N`)
    // is the controller's count, but for the frames of other senders on vcan1.
    let tc = read(&dir, "flood-tc.txt");
    let dropped: u64 = tc
        .split("dropped ")
        .nth(1)
        .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no drop count in {tc}"));
    assert!(
        full <= dropped && dropped - full <= 5 + dropped / 100,
        "controller {full} vs qdisc {dropped} refused frames: {tc}"
    );

    // 9. The vendor layout: lockstep levitation and drop, no sample lost or
    //    implausible, and the dump decoded by cantools with the vendor's DBC.
    let mc = json(&dir, "mapped-ctrl.json");
    let mp = json(&dir, "mapped-plant.json");
    // Dropped all axes, landed, and the scenario's end step ended the run (its end
    // command travels as our frame: the vendor layout has no signal for it).
    assert_eq!(mc["final_state"], "Landed", "{mc}");
    assert!(mc["steps"].to_string().contains("drop all-axes"), "{mc}");
    assert_eq!(
        (mc["rx_lost"].as_u64(), mc["rx_implausible"].as_u64()),
        (Some(0), Some(0)),
        "{mc}"
    );
    assert_eq!(mp["end"], "the controller ended the run", "{mp}");
    assert_eq!(mp["missed_commands"], 0, "{mp}");
    let log = candump::parse_log(&read(&dir, "mapped-dump.log")).expect("mapped dump");
    let frames: Vec<&rig_io::Frame> = log.iter().map(|l| &l.frame).collect();
    let of = |id: u32| {
        frames
            .iter()
            .copied()
            .filter(move |f| f.id == id && !f.extended)
    };
    let cycles = mp["cycles"].as_u64().unwrap() as usize;
    assert_eq!(of(0xC0).count(), cycles, "a SensorBlock per cycle");
    assert!(of(0xD0).count() + 1 >= cycles, "an AmpDemand per cycle");
    // amp_status_every = 20 in the mapped rig's [bus] (the example's note).
    let pages = of(0x1A0).count();
    assert!(
        pages >= 2 * (cycles / 20) && pages <= 2 * (cycles / 20 + 1),
        "{pages} AmpFeedback pages in {cycles} cycles: two every 20th"
    );
    assert_eq!(
        of(layout::SENSOR.fd_id).count(),
        0,
        "our sample frame is not used"
    );
    let dbc = root().join("configs/can/mappings/expander-acme.dbc");
    let mut pick: Vec<(&str, &rig_io::Frame)> = Vec::new();
    pick.extend(of(0xC0).step_by(50).map(|f| ("SensorBlock", f)));
    pick.extend(of(0xD0).step_by(50).map(|f| ("AmpDemand", f)));
    pick.extend(of(0x1A0).step_by(10).map(|f| ("AmpFeedback", f)));
    let d = cantools_decode(&dbc, &pick);
    let mut levitated = 0;
    for (v, (m, _)) in d.iter().zip(&pick) {
        if *m == "SensorBlock" {
            for s in ["DE_X", "DE_Y", "NDE_X", "NDE_Y"] {
                let um = v[s].as_f64().expect("position");
                assert!(um.abs() < 200.0, "{s} {um} µm: outside the probes' range");
            }
            assert!(
                v["Speed"].as_f64().unwrap() < 1.0,
                "{v}: no spin in this run"
            );
        }
        if *m == "AmpDemand" && v["En_DE_X"] == 1.0 {
            levitated += 1;
            let i = v["I_DE_X"].as_f64().unwrap();
            assert!(i.abs() <= 3.0 + 5e-4, "{v}: beyond the 3 A limit");
        }
    }
    assert!(
        levitated >= 3,
        "no levitated command among the decoded frames"
    );
    // The last command after the drop: every axis off.
    let last = of(0xD0).next_back().expect("AmpDemand");
    let v = &cantools_decode(&dbc, &[("AmpDemand", last)])[0];
    for s in ["En_DE_X", "En_DE_Y", "En_NDE_X", "En_NDE_Y"] {
        assert_eq!(v[s], 0.0, "{v}");
    }
}
