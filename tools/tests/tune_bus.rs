//! Live changes over a bus (issue 18): an operator node sends `TuneRequest`s to the
//! controller node on shared memory while a rig thread plays the sensor samples in
//! lockstep. The node hands each request to its worker thread (the linear check
//! allocates and takes 0.1–1 s, far beyond a 100 µs cycle), keeps cycling, and applies
//! the verdict at a later cycle boundary: kp × 1.2 on axis 0 is accepted and runs,
//! a kp below the expander's negative stiffness (ki·kp < ks) is refused as unstable
//! and the operator prints the reason in words. The controller keeps answering every
//! sample meanwhile.

use amb_controller::tuning::Change;
use amb_tools::cosim::setup::controller_config;
use amb_tools::rig_link::controller_node::{ControllerNode, ControllerOptions};
use amb_tools::rig_link::operator::Operator;
use amb_tools::tuning::Tuner;
use plant_model::RigConfig;
use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::message::{Message, SensorMsg};
use rig_io::{transport, Bus};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[test]
fn a_bus_tune_request_is_judged_off_the_cycle_and_answered() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let rig = RigConfig::load(&root.join("configs/rigs/expander.toml")).unwrap();
    let ctrl = controller_config(&rig, "expander.toml").unwrap();
    let spec = format!("shm:tune-{}", std::process::id());
    let bus = transport::open(&spec, 2).unwrap();
    let opts = ControllerOptions {
        tuner: Some(Tuner::new(Arc::new(rig.clone()))),
        ..ControllerOptions::default()
    };
    let mut node = ControllerNode::new(bus, &ctrl, None, opts).unwrap();
    let stop = Arc::new(AtomicBool::new(false));

    let rig_stop = stop.clone();
    let rig_spec = spec.clone();
    let rig_side = std::thread::spawn(move || {
        let mut bus = transport::open(&rig_spec, 1).unwrap();
        let mut enc = Encoder::new(Shape::Fd);
        let mut dec = Decoder::new(Shape::Fd);
        let mut frames = Frames::new();
        let mut k = 0u32;
        while !rig_stop.load(Ordering::SeqCst) {
            let s = SensorMsg {
                cycle: k,
                radial_valid: [[true; 2]; 2],
                speed_valid: true,
                ..SensorMsg::default()
            };
            enc.encode(&Message::Sensor(s), &mut frames);
            for f in frames.iter() {
                bus.send(f).unwrap();
            }
            loop {
                match bus.recv(Some(Duration::from_secs(5))).unwrap() {
                    Some(f) => {
                        if let Ok(Some(Message::Command(c))) = dec.decode(&f) {
                            if c.cycle == k {
                                break;
                            }
                        }
                    }
                    None => panic!("no command for cycle {k}"),
                }
            }
            k += 1;
        }
        k
    });

    let op_stop = stop.clone();
    let op_spec = spec.clone();
    let operator = std::thread::spawn(move || {
        let bus = transport::open(&op_spec, 16).unwrap();
        let mut op = Operator::new(bus, Shape::Fd, 16);
        let t = Duration::from_secs(60);
        let ok = op.tune(&Change::parse("gain 0 kp 24000").unwrap(), t);
        let bad = op.tune(&Change::parse("gain 0 kp 4000").unwrap(), t);
        op_stop.store(true, Ordering::SeqCst);
        (ok, bad)
    });

    while !stop.load(Ordering::SeqCst) {
        assert!(node.poll().unwrap().is_none());
    }
    for _ in 0..20 {
        let _ = node.poll();
    }
    let (ok, bad) = operator.join().unwrap();
    let cycles = rig_side.join().unwrap();
    assert_eq!(ok, Ok((true, "accepted".to_string())));
    let (accepted, text) = bad.unwrap();
    assert!(!accepted);
    assert!(text.contains("unstable"), "{text}");
    let side = node.side();
    assert_eq!(side.controller().gains(0).unwrap().kp_a_per_m, 24_000.0);
    assert_eq!(side.config().ambs[0].x.kp_a_per_m, 24_000.0);
    let lines = side.lines().join("\n");
    assert!(
        lines.contains("tuning: gain 0 kp 24000.0: accepted"),
        "{lines}"
    );
    assert!(
        lines.contains("tuning: gain 0 kp 4000.0: refused: unstable at 0 rpm"),
        "{lines}"
    );
    // The loop kept cycling while the worker judged (each judgement ≥ tens of ms).
    assert!(cycles > 100, "{cycles} cycles");
}
