//! Live changes in the record and its replay (issue 18: "A live kp change takes effect
//! at the next cycle boundary and appears in the record", "Replay of a run with changes
//! is bit-identical"): the in-process expander levitates, takes a kp change and a
//! filter change on axis 2 and refuses an unstable kp on axis 0 (scenario steps,
//! judged by the linear loop). The record (protobuf and JSON) holds each change on
//! `/amb/tuning` at the cycle it took effect, readable by the Python `mcap` peer;
//! `amb replay --controller` applies them at the same cycles and is identical to the
//! bit. Without the kp event the replay first differs exactly at its cycle (the first
//! step with the new gain), and only on axis 2.

mod support;

use amb_tools::cosim::setup::RigSetup;
use amb_tools::cosim::Scenario;
use rig_io::recorder::mcap_out::RecordEncoding;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn a_run_with_live_changes_is_recorded_and_replays_bit_identically() {
    let setup = RigSetup::load(&root().join("configs/rigs/expander.toml")).unwrap();
    let scenario = Scenario::load(&root().join("tests/fixtures/expander-tune.toml")).unwrap();
    for encoding in [RecordEncoding::Protobuf, RecordEncoding::Json] {
        let dir = std::env::temp_dir().join(format!(
            "amb-tune-record-{}-{encoding:?}",
            std::process::id()
        ));
        let mut cl = support::recorded_from_start(&setup, &scenario, encoding, &dir);
        cl.run_until(2.0, &mut |_, _, _| Ok(())).unwrap();
        let (_, c) = cl.sides();
        let lines = c.lines().join("\n");
        assert!(c.ended().is_some(), "{lines}");
        assert_eq!(c.config().ambs[1].x.kp_a_per_m, 24_000.0, "{lines}");
        assert_eq!(
            c.controller().gains(2).unwrap().kp_a_per_m,
            24_000.0,
            "{lines}"
        );
        assert_eq!(c.controller().gains(0).unwrap().kp_a_per_m, 20_000.0);
        assert!(
            lines.contains("scenario-refused: step 4: gain 0 kp 4000.0: unstable"),
            "{lines}"
        );
        let summary = c.finish("in-process", 0.0, "test".into());
        let rec = summary.recorder.unwrap();
        assert_eq!(rec.records.len(), 1, "{rec:?}");
        let path = PathBuf::from(&rec.records[0].1);

        // The Python peer reads the tuning channel (JSON in either encoding).
        let o = std::process::Command::new("python3")
            .arg(root().join("tests/python/read_record.py"))
            .arg(&path)
            .output()
            .expect("python3");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(r["topics"]["/amb/tuning"]["count"], 3, "{}", r["topics"]);

        let buf = std::fs::read(&path).unwrap();
        let mut rep = rig_io::recorder::replay::read(&buf).unwrap();
        assert_eq!(rep.samples[0].cycle, 0);
        let tunes: Vec<_> = rep
            .samples
            .iter()
            .flat_map(|s| s.tunes.iter().map(move |t| (s.cycle, t.clone())))
            .collect();
        assert_eq!(tunes.len(), 3, "{tunes:?}");
        assert_eq!(tunes[0].1.change, "gain 2 kp 24000.0");
        assert_eq!(tunes[1].1.change, "filter 2 0 frequency_hz 900.0");
        assert_eq!(tunes[2].1.change, "gain 0 kp 4000.0");
        assert!(tunes[0].1.accepted && tunes[1].1.accepted && !tunes[2].1.accepted);
        assert_eq!(tunes[2].1.code, rig_io::convert::TUNE_UNSTABLE);
        assert!(tunes[2].1.result.contains("unstable"), "{:?}", tunes[2]);
        // 50 ms apart at the loop rate, plus the cycle a step's trigger starts after the
        // previous step fired.
        assert_eq!(tunes[1].0 - tunes[0].0, 501, "{tunes:?}");

        let d = amb_tools::replay_controller::diff(&rep, &setup.controller).unwrap();
        assert!(d.identical, "{}", d.text());
        assert_eq!(d.tunes_replayed, 2);

        // Without the kp event: the first difference is the event's own cycle, axis 2.
        let kp_cycle = tunes[0].0;
        for s in &mut rep.samples {
            s.tunes.retain(|t| !t.change.starts_with("gain 2 kp"));
        }
        let d = amb_tools::replay_controller::diff(&rep, &setup.controller).unwrap();
        assert!(!d.identical, "without the kp event the replay differs");
        let first = d.first.as_ref().unwrap();
        assert_eq!(first.cycle, kp_cycle, "{}", d.text());
        assert!(first.what.ends_with(&rep.axes[2]), "{}", d.text());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
