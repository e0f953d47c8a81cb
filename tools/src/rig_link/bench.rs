//! `amb bus bench`: lockstep cycles per second of a bus itself. This process plays the
//! rig (sends a sensor frame, waits for the answer), a child `amb bus echo` plays the
//! controller (answers each sample with a command frame); both go through the E2E
//! codec, with no plant and no control law. It is the ceiling the transport puts on a
//! lockstep co-simulation.

use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::message::{CommandMsg, Message, SensorMsg};
use rig_io::Bus;
use std::time::{Duration, Instant};

/// What a benchmark run measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchResult {
    pub bus: String,
    pub cycles: u64,
    pub wall_s: f64,
    pub cycles_per_s: f64,
    /// Round trip sample → command, ns: p50, p99, max.
    pub round_trip_ns: [u64; 3],
    pub timed_out: u64,
}

fn send<B: Bus>(
    bus: &mut B,
    enc: &mut Encoder,
    frames: &mut Frames,
    m: &Message,
) -> Result<(), String> {
    enc.encode(m, frames);
    for f in frames.iter() {
        bus.send(f).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The controller side: answer every sample until `cycles` answers or 2 s of silence.
pub fn echo<B: Bus>(mut bus: B, cycles: u64) -> Result<(), String> {
    let mut dec = Decoder::new(Shape::Fd);
    let mut enc = Encoder::new(Shape::Fd);
    let mut frames = Frames::new();
    let mut answered = 0u64;
    let mut last_beat = Instant::now() - Duration::from_secs(1);
    let mut last_heard = Instant::now();
    while answered < cycles {
        match bus
            .recv(Some(Duration::from_millis(5)))
            .map_err(|e| e.to_string())?
        {
            Some(f) => {
                last_heard = Instant::now();
                if let Ok(Some(Message::Sensor(s))) = dec.decode(&f) {
                    let c = CommandMsg {
                        cycle: s.cycle,
                        current_a: [s.radial_m[0][0] * 1e4, 0.1, 0.2, 0.3, 0.0],
                        enable_mask: 0x0F,
                        ..CommandMsg::default()
                    };
                    send(&mut bus, &mut enc, &mut frames, &Message::Command(c))?;
                    answered += 1;
                }
            }
            None => {
                if answered == 0 && last_beat.elapsed() > Duration::from_millis(5) {
                    send(
                        &mut bus,
                        &mut enc,
                        &mut frames,
                        &Message::Command(CommandMsg::default()),
                    )?;
                    last_beat = Instant::now();
                }
                if last_heard.elapsed() > Duration::from_secs(2) {
                    break;
                }
            }
        }
    }
    Ok(())
}

/// The rig side; `spawn_echo` starts the controller side (another process).
pub fn run<B: Bus>(mut bus: B, cycles: u64) -> Result<BenchResult, String> {
    if cycles == 0 {
        return Err("--cycles must be at least 1".into());
    }
    let mut enc = Encoder::new(Shape::Fd);
    let mut dec = Decoder::new(Shape::Fd);
    let mut frames = Frames::new();
    // The echo's heartbeat says it listens.
    loop {
        match bus
            .recv(Some(Duration::from_secs(10)))
            .map_err(|e| e.to_string())?
        {
            Some(f) => {
                if dec.decode(&f).is_ok() {
                    break;
                }
            }
            None => return Err(format!("no echo process on {}", bus.name())),
        }
    }
    dec.reset_counters();
    let mut rtt = Vec::with_capacity(cycles as usize);
    let mut timed_out = 0u64;
    let start = Instant::now();
    for k in 0..cycles {
        let s = SensorMsg {
            cycle: k as u32,
            radial_m: [[1e-6 * (k % 100) as f64, 0.0], [0.0, 0.0]],
            ..SensorMsg::default()
        };
        let t0 = Instant::now();
        send(&mut bus, &mut enc, &mut frames, &Message::Sensor(s))?;
        loop {
            match bus
                .recv(Some(Duration::from_millis(200)))
                .map_err(|e| e.to_string())?
            {
                Some(f) => {
                    if let Ok(Some(Message::Command(c))) = dec.decode(&f) {
                        if c.cycle == k as u32 {
                            break;
                        }
                    }
                }
                None => {
                    timed_out += 1;
                    break;
                }
            }
        }
        rtt.push(t0.elapsed().as_nanos() as u64);
    }
    let wall_s = start.elapsed().as_secs_f64();
    rtt.sort_unstable();
    let q = |p: f64| rtt[((p / 100.0) * (rtt.len() - 1) as f64) as usize];
    Ok(BenchResult {
        bus: bus.name().to_string(),
        cycles,
        wall_s,
        cycles_per_s: cycles as f64 / wall_s,
        round_trip_ns: [q(50.0), q(99.0), rtt[rtt.len() - 1]],
        timed_out,
    })
}
