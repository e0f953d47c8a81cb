//! `amb bus dump` and `amb bus play`: any bus to a candump `-L` log and a log back onto
//! a bus, paced by its timestamps like can-utils' canplayer (or as fast as possible).

use super::signals;
use rig_io::candump;
use rig_io::Bus;
use std::io::Write;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Log every frame on `bus` to `out` until `duration_s` (wall), `max_frames` or a
/// signal. Returns the number of frames written.
pub fn dump<B: Bus>(
    bus: &mut B,
    interface: &str,
    out: &mut dyn Write,
    duration_s: Option<f64>,
    max_frames: Option<u64>,
) -> Result<u64, String> {
    let start = Instant::now();
    let mut n = 0u64;
    loop {
        if signals::stop_requested() {
            break;
        }
        if duration_s.is_some_and(|d| start.elapsed().as_secs_f64() >= d) {
            break;
        }
        if max_frames.is_some_and(|m| n >= m) {
            break;
        }
        if let Some(f) = bus
            .recv(Some(Duration::from_millis(20)))
            .map_err(|e| e.to_string())?
        {
            let t = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_secs_f64())
                .unwrap_or(0.0);
            writeln!(out, "{}", candump::format_line(t, interface, &f))
                .map_err(|e| format!("write: {e}"))?;
            n += 1;
        }
    }
    out.flush().map_err(|e| format!("write: {e}"))?;
    Ok(n)
}

/// Send the frames of a candump log onto `bus`; `rate` 1 replays at the logged pace,
/// larger is faster, `None` as fast as possible. Returns the frames sent.
pub fn play<B: Bus>(bus: &mut B, log: &str, rate: Option<f64>) -> Result<u64, String> {
    let lines = candump::parse_log(log).map_err(|e| e.to_string())?;
    if let Some(r) = rate {
        if !(r > 0.0 && r.is_finite()) {
            return Err(format!("--rate {r}: must be a positive factor or `max`"));
        }
    }
    let Some(first) = lines.first() else {
        return Ok(0);
    };
    let t0 = first.time_s;
    let start = Instant::now();
    let mut n = 0u64;
    for l in &lines {
        if signals::stop_requested() {
            break;
        }
        if let Some(r) = rate {
            let due = Duration::from_secs_f64(((l.time_s - t0) / r).max(0.0));
            let now = start.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        bus.send(&l.frame).map_err(|e| e.to_string())?;
        n += 1;
    }
    Ok(n)
}
