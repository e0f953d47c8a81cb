//! A bus-off reaches the record (issue 17), in-process, no CAN needed: the expander
//! levitates with two healthy CAN channels reported, then the link reports channel 1
//! bus-off. The controller raises its bus alarm, drops the rotor with the rig's alarm
//! action (`drop-all`) and the recorder starts a record; the record (read by the Python
//! `mcap` package, no project code, in both encodings) has the bus health on
//! `/bus/health` with channel 1 bus-off and the fault, the transition on the
//! `foxglove.Log` channel, and `amb replay --controller` (the library's diff) replays
//! it bit-identically because the record carries the bus-fault input of every step.

use amb_controller::{AlarmFlags, State};
use amb_tools::closed_loop::run::LinkConfig;
use amb_tools::closed_loop::ClosedLoop;
use amb_tools::cosim::setup::{recorder_config, RecordSettings, RigSetup};
use amb_tools::cosim::Scenario;
use rig_io::bus_health::{BusFaultPolicy, BusHealth, BusState, ChannelsHealth};
use rig_io::recorder::mcap_out::{RecordCompression, RecordEncoding};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn python_read(p: &Path) -> Value {
    let o = std::process::Command::new("python3")
        .arg(root().join("tests/python/read_record.py"))
        .arg(p)
        .output()
        .expect("python3");
    assert!(
        o.status.success(),
        "read_record.py (pip install mcap mcap-protobuf-support): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn a_bus_off_raises_the_alarm_drops_and_is_in_the_record() {
    let setup = RigSetup::load(&root().join("configs/rigs/expander.toml")).unwrap();
    let scenario = Scenario::load(&root().join("tests/fixtures/expander-bus-hold.toml")).unwrap();
    let loop_hz = setup.controller.loop_rate_hz;
    for encoding in [RecordEncoding::Protobuf, RecordEncoding::Json] {
        let dir = std::env::temp_dir().join(format!(
            "amb-bus-fault-record-{}-{encoding:?}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        // At the loop rate with a pretrigger back to cycle 0: a record the replay
        // reproduces to the bit.
        let settings = RecordSettings {
            dir: dir.clone(),
            rate_hz: loop_hz,
            pretrigger_s: 1.0,
            length_s: 1.1,
            until_stopped: false,
            from_start: false,
            encoding,
            compression: RecordCompression::None,
            keep: 10,
        };
        let record = recorder_config(&settings, &setup.rig, setup.text.clone(), loop_hz).unwrap();
        let mut cl = ClosedLoop::with_link(
            &setup.rig,
            &setup.controller,
            &scenario,
            &setup.file(),
            LinkConfig {
                bus: setup.bus.clone(),
                truth: true,
                record: Some(record),
                ..LinkConfig::default()
            },
        )
        .unwrap();
        let policy = BusFaultPolicy::default();
        let healthy = ChannelsHealth::of(&[BusHealth::default(); 2]);
        cl.sides()
            .1
            .note_bus_health(healthy, &policy, Duration::ZERO);
        cl.run_until(0.8, &mut |_, _, _| Ok(())).unwrap();
        assert_eq!(cl.controller().state(), State::Levitated);
        assert!(cl.last_command().alarms.is_empty());
        // Channel 1 (the controller's frames) goes bus-off.
        let off = ChannelsHealth::of(&[
            BusHealth::default(),
            BusHealth {
                state: BusState::BusOff,
                tx_errors: 255,
                error_frames: 3,
                bus_off_count: 1,
                since: Some(Duration::from_millis(800)),
                ..BusHealth::default()
            },
        ]);
        let fault_cycle = cl.sides().1.counts().last_cycle + 1;
        cl.sides()
            .1
            .note_bus_health(off, &policy, Duration::from_millis(800));
        cl.run_until(0.85, &mut |_, _, _| Ok(())).unwrap();
        // The alarm and the drop (the rig's alarm action: drop-all, coast down).
        let cmd = cl.last_command().clone();
        assert!(cmd.alarms.contains(AlarmFlags::BUS), "{}", cmd.alarms);
        assert!(
            matches!(cmd.state, State::Dropped | State::CoastDown),
            "{:?}",
            cmd.state
        );
        assert_eq!(cmd.enable_mask.0, 0, "every axis dropped");
        let (_, c) = cl.sides();
        assert!(
            c.lines()
                .iter()
                .any(|l| l.contains("bus: bus-off (TX errors 255, RX errors 0): bus alarm")),
            "{:?}",
            c.lines()
        );
        let summary = c.finish("in-process", 0.0, "test".into());
        assert_eq!(summary.bus_faults, 1);
        let rec = summary.recorder.unwrap();
        assert_eq!(rec.records.len(), 1, "{rec:?}");
        assert_eq!((rec.overflows, rec.write_errors), (0, 0), "{rec:?}");
        let path = PathBuf::from(&rec.records[0].1);

        // Python mcap alone.
        let r = python_read(&path);
        let meta = &r["metadata"]["amb_hil.record"];
        assert_eq!(
            meta["trigger_cycle"].as_str().unwrap(),
            fault_cycle.to_string(),
            "the record starts at the bus alarm's cycle: {meta}"
        );
        // The alarm action's drop in the same cycle names the cause.
        assert_eq!(meta["trigger_cause"], "drop", "{meta}");
        let first = &r["bus_health_first"];
        assert_eq!(first["channels"], 2, "{first}");
        assert_eq!(
            (&first["ch1_state"], &first["fault"]),
            (&0.into(), &0.into())
        );
        let f = &r["bus_health_first_fault"];
        assert_eq!(f["cycle"].as_u64(), Some(fault_cycle), "{f}");
        assert_eq!(f["ch1_state"], 3, "bus-off is code 3: {f}");
        assert_eq!(f["ch1_tx_errors"], 255);
        assert_eq!(f["ch1_error_frames"], 3);
        assert_eq!(f["ch1_bus_offs"], 1);
        assert_eq!(f["ch0_state"], 0);
        assert_eq!(r["bus_health_last"]["fault"], 1);
        let count = |t: &str| r["topics"][t]["count"].as_u64().unwrap();
        assert_eq!(
            count("/bus/health"),
            count("/amb/position"),
            "one per sample"
        );
        let log: Vec<&str> = r["log"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l[3].as_str().unwrap())
            .collect();
        for want in [
            "bus: channel 1 error-active -> bus-off (TX errors 255, RX errors 0)",
            "bus: fault: the bus alarm's condition ([bus.faults])",
            "alarm: bus fault",
        ] {
            assert!(log.contains(&want), "no `{want}` in {log:?}");
        }

        // The replay through this build's controller: identical, because the record
        // feeds the bus-fault input back; without it the alarm never comes.
        let buf = std::fs::read(&path).unwrap();
        let mut rep = rig_io::recorder::replay::read(&buf).unwrap();
        assert_eq!(rep.samples[0].cycle, 0);
        let s = rep.samples.iter().find(|s| s.cycle == fault_cycle).unwrap();
        assert!(s.bus_fault);
        assert_eq!(
            s.bus.unwrap().channels()[1].state,
            BusState::BusOff,
            "read back by the replay"
        );
        let d = amb_tools::replay_controller::diff(&rep, &setup.controller).unwrap();
        assert!(d.identical, "{}", d.text());
        for s in &mut rep.samples {
            s.bus_fault = false;
        }
        let d = amb_tools::replay_controller::diff(&rep, &setup.controller).unwrap();
        assert!(
            !d.identical,
            "without the recorded bus fault the replay differs"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
