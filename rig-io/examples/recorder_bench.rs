//! Recorder throughput: 10 s of a 10 kHz loop, every cycle recorded (all channels,
//! with the co-simulated plant's truth of two planetary backup bearings),
//! one 10 s record, through the lock-free hand-off and the writer thread, as fast as
//! the writer goes (the producer waits for a free slot, so the wall time is the
//! writer's). Prints the real-time factor (target ≥ 50×).
//!
//!     cargo run --release -p rig-io --example recorder_bench [protobuf|json] [none|lz4|zstd]
//!
//! (the defaults are those of `amb controller --record`: protobuf, uncompressed).

use rig_io::recorder::mcap_out::{McapRecorder, RecordCompression, RecordEncoding, RecordInfo};
use rig_io::recorder::run::{Recorder, RecorderConfig};
use rig_io::recorder::sample::{BearingTruth, RecordSample, EV_DROP};
use rig_io::recorder::window::{RecordSink, TriggerCause, WindowConfig};
use std::time::Instant;

/// Cycle `k` of the benchmark loop: every channel, the plant truth of two planetary
/// bearings.
fn sample(k: u64, rate: f64, trigger: u64) -> RecordSample {
    let x = 1e-6 * (k as f64 * 0.01).sin();
    RecordSample {
        cycle: k,
        time_s: k as f64 / rate,
        sensor_m: [[x, -x], [0.5 * x, x]],
        position_m: [x, -x, 0.5 * x, x, 0.0],
        current_cmd_a: [0.1, 0.2, -0.1, 0.3, 0.0],
        current_meas_a: [0.1, 0.2, -0.1, 0.3, 0.0],
        speed_rad_s: 3141.0,
        enable_mask: 0x0F,
        amp_enabled: 0x0F,
        state: 3,
        events: if k == trigger { EV_DROP } else { 0 },
        // Co-simulated: both backup bearings' truth, three planetary units each.
        truth: Some(
            [BearingTruth {
                peak_force_n: 1300.0 * x.abs() * 1e6,
                normal_force_n: 1234.5 * x.abs() * 1e6,
                tangential_force_n: 123.4,
                penetration_m: 1e-6 * x.abs(),
                race_speed_rad_s: 3000.0 + x,
                unit_force_n: [1000.0 * x * 1e6, 2.0, 3.0, 0.0, 5.0, 6.0],
                roller_speed_rad_s: [1e4, 1.1e4 + x, 9e3, 0.0, 1.2e4, 8e3],
                x_m: x,
                y_m: -x,
                units: 3,
            }; 2],
        ),
        truth_bearings: 2,
        ..RecordSample::default()
    }
}

fn main() {
    let rate = 10_000.0;
    let seconds = 10.0;
    let dir = std::env::temp_dir().join(format!("amb-recbench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = RecorderConfig {
        dir: dir.clone(),
        window: WindowConfig {
            sample_rate_hz: rate,
            pretrigger_s: 1.28,
            record_s: seconds,
            until_stopped: false,
            max_record_s: 600.0,
        },
        keep: 2,
        delevitation_m: 1.0,
        stopped_below_rad_s: 1.0,
        trigger_at_start: false,
        notify: None,
    };
    let info = RecordInfo {
        rig: "bench".into(),
        rig_text: "[rig]\nname = \"bench\"\n".into(),
        loop_rate_hz: rate,
        sample_rate_hz: rate,
        pretrigger_s: 1.28,
        record_s: seconds,
        axis_names: ["a-x", "a-y", "b-x", "b-y"].map(String::from).to_vec(),
        plane_names: vec!["a".into(), "b".into()],
        encoding: match std::env::args().nth(1).as_deref() {
            Some("json") => RecordEncoding::Json,
            _ => RecordEncoding::Protobuf,
        },
        compression: std::env::args()
            .nth(2)
            .map(|c| RecordCompression::parse(&c).expect("none, lz4 or zstd"))
            .unwrap_or_default(),
    };
    let info_for_sink = info.clone();
    let mut r = Recorder::start(cfg, info).expect("recorder");
    let n = (rate * (seconds + 1.28)) as u64;
    let trigger = (rate * 1.28) as u64;
    let t0 = Instant::now();
    let mut push_ns = 0u128;
    let mut waits = 0u64;
    for k in 0..n {
        let s = sample(k, rate, trigger);
        // Back-pressure only for the benchmark: wait for the writer so that every
        // sample is written and the wall time is the writer's (the loop never waits).
        let a = Instant::now();
        while !r.offer(&s) {
            waits += 1;
            std::thread::yield_now();
        }
        push_ns += a.elapsed().as_nanos();
    }
    let sum = r.finish();
    let wall = t0.elapsed().as_secs_f64();
    let (_, path, samples, _) = &sum.records[0];
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    println!(
        "{} cycles ({:.2} s at 10 kHz), {} samples recorded ({} pretrigger + record), {} overflows, {} waits for the writer, in {:.3} s wall: {:.1}x real time; push incl. waits {:.0} ns mean; {:.1} MB file ({:.0} B/sample)",
        n,
        n as f64 / rate,
        samples,
        trigger,
        sum.overflows,
        waits,
        wall,
        (n as f64 / rate) / wall,
        push_ns as f64 / n as f64,
        bytes as f64 / 1e6,
        bytes as f64 / *samples as f64
    );
    // The writer alone (encoding, chunking, LZ4, file), on this thread: what the
    // recorder does per sample once the loop has handed it over.
    let mut sink = McapRecorder::new(info_for_sink);
    let path = dir.join("alone.mcap");
    sink.set_next(1, &path);
    let pre: Vec<RecordSample> = (0..trigger).map(|k| sample(k, rate, trigger)).collect();
    let t1 = Instant::now();
    sink.start(TriggerCause::Drop, &pre, &sample(trigger, rate, trigger))
        .expect("start");
    for k in trigger + 1..n {
        sink.append(&sample(k, rate, trigger)).expect("append");
    }
    sink.finish("bench").expect("finish");
    let w = t1.elapsed().as_secs_f64();
    println!(
        "writer alone (one thread, no hand-off): {} samples in {:.3} s: {:.1}x real time, {:.2} µs per sample",
        n,
        w,
        (n as f64 / rate) / w,
        w / n as f64 * 1e6
    );
    let _ = std::fs::remove_dir_all(&dir);
}
