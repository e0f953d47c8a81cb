//! Lockstep cycles per second of the bus itself: a "rig" process sends a sensor
//! frame, an "controller" process answers each with a command frame, both through the
//! E2E codec, no plant and no control law. This is the ceiling the transport puts on a
//! lockstep co-simulation (`amb bench` reports the whole loop with the plant).
//!
//!     cargo run --release -p rig-io --example lockstep_bench -- shm:bench 200000
//!     cargo run --release -p rig-io --example lockstep_bench -- vcan0 100000
//!
//! Prints cycles/s and the round-trip percentiles.

use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::message::{CommandMsg, Message, SensorMsg};
use rig_io::{transport, Bus};
use std::time::{Duration, Instant};

fn echo(spec: &str, cycles: u64) {
    let mut bus = transport::open(spec, 2).expect("open bus");
    let mut dec = Decoder::new(Shape::Fd);
    let mut enc = Encoder::new(Shape::Fd);
    let mut frames = Frames::new();
    // heartbeat until the rig talks
    let mut answered = 0u64;
    let mut last_beat = Instant::now() - Duration::from_secs(1);
    let mut last_heard = Instant::now();
    while answered < cycles {
        match bus.recv(Some(Duration::from_millis(5))).expect("recv") {
            Some(f) => {
                last_heard = Instant::now();
                if let Ok(Some(Message::Sensor(s))) = dec.decode(&f) {
                    let c = CommandMsg {
                        cycle: s.cycle,
                        current_a: [s.radial_m[0][0] * 1e4, 0.1, 0.2, 0.3, 0.0],
                        enable_mask: 0x0F,
                        ..CommandMsg::default()
                    };
                    enc.encode(&Message::Command(c), &mut frames);
                    for f in frames.iter() {
                        bus.send(f).expect("send");
                    }
                    answered += 1;
                }
            }
            None => {
                if answered == 0 && last_beat.elapsed() > Duration::from_millis(5) {
                    enc.encode(&Message::Command(CommandMsg::default()), &mut frames);
                    for f in frames.iter() {
                        bus.send(f).expect("send");
                    }
                    last_beat = Instant::now();
                }
                if last_heard.elapsed() > Duration::from_secs(2) {
                    break;
                }
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let spec = args.get(1).cloned().unwrap_or_else(|| "shm:bench".into());
    let cycles: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    if args.get(3).map(String::as_str) == Some("--echo") {
        echo(&spec, cycles);
        return;
    }
    let exe = std::env::current_exe().expect("exe");
    let mut child = std::process::Command::new(exe)
        .args([&spec, &cycles.to_string(), "--echo"])
        .spawn()
        .expect("spawn echo");
    let mut bus = transport::open(&spec, 1).expect("open bus");
    let mut enc = Encoder::new(Shape::Fd);
    let mut dec = Decoder::new(Shape::Fd);
    let mut frames = Frames::new();
    // wait for the echo's heartbeat
    loop {
        if let Some(f) = bus.recv(Some(Duration::from_secs(10))).expect("recv") {
            if dec.decode(&f).is_ok() {
                break;
            }
        } else {
            panic!("no echo process");
        }
    }
    dec.reset_counters();
    let mut rtt = Vec::with_capacity(cycles as usize);
    let start = Instant::now();
    let mut missed = 0u64;
    for k in 0..cycles {
        let s = SensorMsg {
            cycle: k as u32,
            radial_m: [[1e-6 * (k % 100) as f64, 0.0], [0.0, 0.0]],
            ..SensorMsg::default()
        };
        let t0 = Instant::now();
        enc.encode(&Message::Sensor(s), &mut frames);
        for f in frames.iter() {
            bus.send(f).expect("send");
        }
        loop {
            match bus.recv(Some(Duration::from_millis(200))).expect("recv") {
                Some(f) => {
                    if let Ok(Some(Message::Command(c))) = dec.decode(&f) {
                        if c.cycle == k as u32 {
                            break;
                        }
                    }
                }
                None => {
                    missed += 1;
                    break;
                }
            }
        }
        rtt.push(t0.elapsed().as_nanos() as u64);
    }
    let wall = start.elapsed().as_secs_f64();
    let _ = child.wait();
    rtt.sort_unstable();
    let q = |p: f64| rtt[((p / 100.0) * (rtt.len() - 1) as f64) as usize];
    println!(
        "{spec}: {cycles} lockstep cycles in {wall:.3} s = {:.0} cycles/s; round trip p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; {missed} timed out",
        cycles as f64 / wall,
        q(50.0) as f64 / 1e3,
        q(99.0) as f64 / 1e3,
        rtt[rtt.len() - 1] as f64 / 1e3
    );
}
