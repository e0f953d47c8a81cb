//! The excitation in the record (issue 18, part 1: "It records the excitation and the
//! signals around the summing point"): the in-process expander levitates and gets a
//! multisine on axis 0. The record (protobuf and JSON) holds the excitation E and the
//! axis's output V_out at every cycle on `/amb/excitation`, read by the Python `mcap`
//! peer, with the spec at its first cycle. The sensitivity estimated from the record
//! equals the one from the live loop to the bit, and `amb replay --controller` starts
//! the same excitation at the same cycle: the run replays bit-identically. Without the
//! start, the replay first differs exactly at that cycle, on that axis.

mod support;

use amb_controller::excitation::{ExcitationSpec, Shape};
use amb_tools::cosim::setup::RigSetup;
use amb_tools::cosim::Scenario;
use amb_tools::sensitivity::estimate::estimate;
use rig_io::recorder::mcap_out::RecordEncoding;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

const HOLD: &str = r#"
[scenario]
name = "hold"
rig = "expander"
duration_s = 1.6
seed = 2
on_refusal = "stop"
[initial]
position_m = [0.0, -0.09e-3]
[[steps]]
at = { time_s = 0.05 }
do = "arm"
[[steps]]
do = "levitate"
"#;

#[test]
fn the_excitation_is_recorded_and_replays_bit_identically() {
    let setup = RigSetup::load(&root().join("configs/rigs/expander.toml")).unwrap();
    let scenario = Scenario::from_toml_str(HOLD, "hold").unwrap();
    let spec = ExcitationSpec {
        axis: 0,
        amplitude_a: 0.12,
        shape: Shape::Multisine {
            start_hz: 10.0,
            stop_hz: 2000.0,
            lines: 20,
            period_s: 0.1,
            periods: 5,
        },
    };
    for encoding in [RecordEncoding::Protobuf, RecordEncoding::Json] {
        let dir = std::env::temp_dir().join(format!(
            "amb-exc-record-{}-{encoding:?}",
            std::process::id()
        ));
        let mut cl = support::recorded_from_start(&setup, &scenario, encoding, &dir);
        cl.run_until(0.8, &mut |_, _, _| Ok(())).unwrap();
        cl.sides().1.start_excitation(spec).unwrap();
        let exc = cl.controller().excitation().unwrap().clone();
        let mut live: Vec<(u32, f64, f64)> = Vec::new();
        cl.run_until(2.0, &mut |_, cmd, _| {
            if let Some((a, x)) = cmd.excitation {
                live.push((cmd.cycle, x, cmd.current_a[a]));
            }
            Ok(())
        })
        .unwrap();
        assert_eq!(live.len() as u64, exc.total_cycles());
        let (_, c) = cl.sides();
        let summary = c.finish("in-process", 0.0, "test".into());
        let rec = summary.recorder.unwrap();
        assert_eq!(rec.records.len(), 1, "{rec:?}");
        let path = PathBuf::from(&rec.records[0].1);

        // The Python peer reads one message per excited cycle.
        let o = std::process::Command::new("python3")
            .arg(root().join("tests/python/read_record.py"))
            .arg(&path)
            .output()
            .expect("python3");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(
            r["topics"]["/amb/excitation"]["count"].as_u64(),
            Some(live.len() as u64),
            "{}",
            r["topics"]
        );

        let buf = std::fs::read(&path).unwrap();
        let mut rep = rig_io::recorder::replay::read(&buf).unwrap();
        let recorded: Vec<_> = rep
            .samples
            .iter()
            .filter_map(|s| s.excitation.as_ref().map(|x| (s.cycle, x.clone())))
            .collect();
        assert_eq!(recorded.len(), live.len());
        let start_cycle = recorded[0].0;
        assert_eq!(start_cycle, u64::from(live[0].0));
        assert_eq!(recorded[0].1.start, Some(spec));
        assert!(recorded[1..].iter().all(|(_, x)| x.start.is_none()));
        for ((cycle, x), (lc, e, v)) in recorded.iter().zip(&live) {
            assert_eq!(*cycle, u64::from(*lc));
            assert_eq!(x.excitation_a.map(f64::to_bits), Some(e.to_bits()));
            assert_eq!(x.output_a.map(f64::to_bits), Some(v.to_bits()));
        }
        // S from the record is S from the live loop.
        let (e, v): (Vec<f64>, Vec<f64>) = live.iter().map(|l| (l.1, l.2)).unzip();
        let re: Vec<f64> = recorded.iter().filter_map(|x| x.1.excitation_a).collect();
        let rv: Vec<f64> = recorded.iter().filter_map(|x| x.1.output_a).collect();
        let a = estimate(&exc, &e, &v).unwrap();
        let b = estimate(&exc, &re, &rv).unwrap();
        assert_eq!(a, b);
        assert!(a.iter().filter(|p| p.coherence > 0.95).count() >= 14);

        let d = amb_tools::replay_controller::diff(&rep, &setup.controller).unwrap();
        assert!(d.identical, "{}", d.text());
        assert_eq!(d.excitations_replayed, 1);

        // Without the start: the first difference is its cycle, on axis 0.
        for s in &mut rep.samples {
            if let Some(x) = &mut s.excitation {
                x.start = None;
            }
        }
        let d = amb_tools::replay_controller::diff(&rep, &setup.controller).unwrap();
        assert!(!d.identical);
        let first = d.first.as_ref().unwrap();
        assert_eq!(first.cycle, start_cycle, "{}", d.text());
        assert!(first.what.ends_with(&rep.axes[0]), "{}", d.text());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
