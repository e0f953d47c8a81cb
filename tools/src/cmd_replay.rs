//! `amb replay`: what a drop record holds (its trigger metadata, channels, whether it
//! is whole), and `--recover` for a record whose writer was killed.

use rig_io::recorder::recover;
use std::path::{Path, PathBuf};

pub fn cmd_replay(
    file: &Path,
    recover_to: Option<Option<PathBuf>>,
    json: bool,
) -> Result<(), String> {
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
