//! `amb replay`: what a drop record holds (its trigger metadata, channels, whether it
//! is whole), and `--recover` for a record whose writer was killed.

use rig_io::recorder::recover;
use std::path::{Path, PathBuf};

/// Play the recorded sensor samples onto a bus as sensor frames, paced by their rig
/// time (`rate` 1 = as recorded, `None` = as fast as possible), like canplayer.
pub fn to_bus(file: &Path, spec: &str, rate: Option<f64>) -> Result<u64, String> {
    use rig_io::codec::{Encoder, Frames, Shape};
    use rig_io::message::{Message, SensorMsg};
    use rig_io::Bus;
    let buf = std::fs::read(file).map_err(|e| format!("{}: {e}", file.display()))?;
    let samples = rig_io::recorder::replay::sensor_stream(&buf)
        .map_err(|e| format!("{}: {e}", file.display()))?;
    if let Some(r) = rate {
        if !(r > 0.0 && r.is_finite()) {
            return Err(format!("--rate {r}: a positive factor or `max`"));
        }
    }
    let mut bus = rig_io::transport::open(spec, 0x7D).map_err(|e| e.to_string())?;
    let mut enc = Encoder::new(Shape::Fd);
    let mut frames = Frames::new();
    let Some(first) = samples.first() else {
        return Ok(0);
    };
    let t0 = first.time_s;
    let start = std::time::Instant::now();
    let mut n = 0;
    for s in &samples {
        if crate::rig_link::signals::stop_requested() {
            break;
        }
        if let Some(r) = rate {
            let due = std::time::Duration::from_secs_f64(((s.time_s - t0) / r).max(0.0));
            let now = start.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        let mut m = SensorMsg {
            cycle: s.cycle as u32,
            speed_rad_s: s.speed_rad_s,
            speed_valid: true,
            ..SensorMsg::default()
        };
        for j in 0..s.planes.min(2) {
            m.radial_m[j] = [s.sensor_m[2 * j], s.sensor_m[2 * j + 1]];
            m.radial_valid[j] = [true, true];
        }
        enc.encode(&Message::Sensor(m), &mut frames);
        for f in frames.iter() {
            bus.send(f).map_err(|e| e.to_string())?;
        }
        n += 1;
    }
    Ok(n)
}

pub fn cmd_replay(
    file: &Path,
    recover_to: Option<Option<PathBuf>>,
    json: bool,
    bus: Option<&str>,
    rate: &str,
) -> Result<(), String> {
    if let Some(spec) = bus {
        crate::rig_link::signals::install();
        let rate = match rate {
            "max" => None,
            r => Some(
                r.parse::<f64>()
                    .map_err(|_| format!("--rate `{r}`: a factor (1 = as recorded) or `max`"))?,
            ),
        };
        let n = to_bus(file, spec, rate)?;
        eprintln!("{n} sensor samples sent to {spec}");
        return Ok(());
    }
    let buf = std::fs::read(file).map_err(|e| format!("{}: {e}", file.display()))?;
    let f = file.display();
    if let Some(out) = recover_to {
        let out = out.unwrap_or_else(|| file.with_extension("recovered.mcap"));
        let w = std::fs::File::create(&out)
            .map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
        let ins =
            recover::recover(&buf, std::io::BufWriter::new(w)).map_err(|e| format!("{f}: {e}"))?;
        let n: u64 = ins.topics.values().sum();
        println!(
            "{f}: {} ({} messages, {} metadata records, {} attachments) rewritten whole to {}",
            match &ins.error {
                Some(e) => format!("damaged: {e}"),
                None => "whole".into(),
            },
            n,
            ins.metadata.len(),
            ins.attachments.len(),
            out.display()
        );
        return Ok(());
    }
    let ins = recover::inspect(&buf).map_err(|e| format!("{f}: {e}"))?;
    if let Some(e) = &ins.error {
        return Err(format!(
            "{f}: {e}; `amb replay --recover {f}` rewrites what is readable"
        ));
    }
    let Some(meta) = ins.metadata.get("amb_hil.record") else {
        return Err(format!(
            "{f}: not an amb-hil drop record (no amb_hil.record metadata; `amb analyze` reads simulated drops)"
        ));
    };
    if json {
        let v = serde_json::json!({
            "file": f.to_string(),
            "record": meta,
            "end": ins.metadata.get("amb_hil.record_end"),
            "topics": ins.topics,
            "attachments": ins.attachments,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    let g = |k: &str| meta.get(k).map(String::as_str).unwrap_or("?");
    println!(
        "{f}: drop {} of rig {}, trigger {} at t = {} s (cycle {}), {} s before and {} s after at {} Hz ({} pretrigger samples)",
        g("drop_counter"),
        g("rig"),
        g("trigger_cause"),
        g("trigger_time_s"),
        g("trigger_cycle"),
        g("pretrigger_s"),
        g("posttrigger_s"),
        g("sample_rate_hz"),
        g("pretrigger_samples")
    );
    if let Some(end) = ins.metadata.get("amb_hil.record_end") {
        println!(
            "  ended: {} ({} samples)",
            end.get("end_reason").map(String::as_str).unwrap_or("?"),
            end.get("samples").map(String::as_str).unwrap_or("?")
        );
    }
    for (t, n) in &ins.topics {
        println!("  {t:<24} {n:>8} messages");
    }
    Ok(())
}
