//! The expander on a vendor's own CAN layout (`configs/can/mappings/expander-acme.toml`:
//! other ids, Motorola and Intel signals, µm / rpm / other current scalings, a
//! multiplexed amplifier status, alive counters and a CRC), co-simulated end to end:
//! the plant speaks the vendor's frames, the controller reads and answers them.
//!
//! - `a_mapped_rig_levitates_and_drops_like_ours`: over 4 seeds each, the rig on the
//!   mapped layout and on amb-hil's own protocol lift off, hold 0.4 s, and drop all
//!   axes. Both hold the rotor's backup-bearing planes within 10 % of the 0.09 mm
//!   clearance of 003_… Table 1 (RMS, as `tests/closed_loop.rs` holds the orbit; here
//!   about 6.5 µm, the levitated rotor's offset at the bearing planes) and land it on
//!   both bearings (contact force, r beyond the clearance by the mount's deflection).
//!   The medians of the levitated RMS agree within 0.2 µm and the medians of the
//!   landing's peak contact force (about 2.1 kN) within 5 %: the layouts differ only in
//!   quantisation (0.01 / 0.02 µm probes, 0.5 rpm, 0.5 / 1 mA currents), far below the
//!   probes' noise. No sample is lost, none is implausible.
//! - `a_rig_with_a_bad_mapping_is_refused_with_the_key`: the rig file's `[bus] mapping`
//!   with an unknown signal is refused at load, naming the file and the key.

use amb_controller::State;
use amb_tools::closed_loop::{ClosedLoop, LinkConfig};
use amb_tools::cosim::setup::RigSetup;
use amb_tools::cosim::Scenario;
use std::path::{Path, PathBuf};

/// 003_… Table 1: radial clearance of both expander backup bearings.
const CLEARANCE_M: f64 = 0.09e-3;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-mapped-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The expander rig file with `[bus] mapping` set (absolute, so it can live anywhere).
fn mapped_rig(dir: &Path, mapping: &Path) -> PathBuf {
    let text = std::fs::read_to_string(configs().join("rigs/expander.toml")).expect("rig");
    let p = dir.join("expander-mapped.toml");
    std::fs::write(
        &p,
        format!(
            "{text}\n[bus]\nmapping = \"{}\"\namp_status_every = 20\n",
            mapping.display()
        ),
    )
    .expect("write rig");
    p
}

fn scenario(dir: &Path, seed: u64) -> Scenario {
    let p = dir.join(format!("drop-{seed}.toml"));
    std::fs::write(
        &p,
        format!(
            r#"
[scenario]
name = "mapped-drop"
rig = "expander"
duration_s = 1.2
seed = {seed}
on_refusal = "stop"

[initial]
position_m = [0.0, -0.09e-3]

[[steps]]
at = {{ time_s = 0.05 }}
do = "arm"
[[steps]]
do = "levitate"
[[steps]]
at = {{ state = "levitated", after_s = 0.4 }}
do = "drop"
pattern = {{ kind = "all-axes" }}
"#
        ),
    )
    .expect("write scenario");
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

struct Run {
    levitated_rms_m: f64,
    landed_radius_m: [f64; 2],
    resting_force_n: [f64; 2],
    peak_force_n: f64,
    lost: u64,
    implausible: u64,
    final_state: State,
}

fn run(rig: &Path, sc: &Scenario) -> Run {
    let setup = RigSetup::load(rig).unwrap_or_else(|e| panic!("{e}"));
    let link = LinkConfig {
        bus: setup.bus.clone(),
        mapping: setup.mapping.clone(),
        ..LinkConfig::default()
    };
    let mut cl = ClosedLoop::with_link(&setup.rig, &setup.controller, sc, &setup.file(), link)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut sum_sq = 0.0;
    let mut n = 0u64;
    let mut peak = 0.0f64;
    let mut dropped_at = None;
    cl.run_until(f64::INFINITY, &mut |out, cmd, _| {
        let levitated = cmd.enable_mask.0 != 0;
        if levitated && dropped_at.is_none() && out.time_s > 0.4 {
            for b in &out.bearings {
                sum_sq += b.x_m * b.x_m + b.y_m * b.y_m;
                n += 1;
            }
        }
        if !levitated && n > 0 && dropped_at.is_none() {
            dropped_at = Some(out.time_s);
        }
        if dropped_at.is_some() {
            for b in &out.bearings {
                peak = peak.max(b.step_peak_normal_force_n);
            }
        }
        Ok(())
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let (landed_radius_m, resting_force_n) = {
        let out = cl.plant().output();
        (
            [0, 1].map(|k| out.bearings[k].x_m.hypot(out.bearings[k].y_m)),
            [0, 1].map(|k| out.bearings[k].normal_force_n),
        )
    };
    let (_, c) = cl.sides();
    let rx = c.rx_stats();
    Run {
        levitated_rms_m: (sum_sq / n.max(1) as f64).sqrt(),
        landed_radius_m,
        resting_force_n,
        peak_force_n: peak,
        lost: rx.lost,
        implausible: rx.implausible,
        final_state: c.state(),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn a_mapped_rig_levitates_and_drops_like_ours() {
    let dir = tmp("drop");
    let mapped = mapped_rig(&dir, &configs().join("can/mappings/expander-acme.toml"));
    let ours = configs().join("rigs/expander.toml");
    let mut m_rms = Vec::new();
    let mut o_rms = Vec::new();
    let mut m_peak = Vec::new();
    let mut o_peak = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let sc = scenario(&dir, seed);
        for (rig, rms, peak) in [
            (&ours, &mut o_rms, &mut o_peak),
            (&mapped, &mut m_rms, &mut m_peak),
        ] {
            let r = run(rig, &sc);
            let what = format!("{} seed {seed}", rig.display());
            assert_eq!(r.final_state, State::Dropped, "{what}");
            assert!(
                r.levitated_rms_m < 0.1 * CLEARANCE_M,
                "{what}: levitated RMS {:.3e} m",
                r.levitated_rms_m
            );
            for (k, (rad, f)) in r.landed_radius_m.iter().zip(r.resting_force_n).enumerate() {
                assert!(
                    *rad > CLEARANCE_M && f > 0.0,
                    "{what}: bearing {k} at r = {rad:.3e} m with {f} N after the drop"
                );
            }
            assert!(r.peak_force_n > 0.0, "{what}: no landing impact");
            assert_eq!((r.lost, r.implausible), (0, 0), "{what}");
            rms.push(r.levitated_rms_m);
            peak.push(r.peak_force_n);
        }
    }
    let (mr, or) = (median(m_rms.clone()), median(o_rms.clone()));
    let (mp, op) = (median(m_peak.clone()), median(o_peak.clone()));
    eprintln!("levitated RMS mapped {m_rms:?} ours {o_rms:?}; peak force mapped {m_peak:?} ours {o_peak:?}");
    assert!(
        (mr - or).abs() < 0.2e-6,
        "levitated RMS medians {mr:.3e} vs {or:.3e} m"
    );
    assert!(
        (mp - op).abs() < 0.05 * op,
        "peak force medians {mp:.1} vs {op:.1} N"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rig_with_a_bad_mapping_is_refused_with_the_key() {
    let dir = tmp("bad");
    let text = std::fs::read_to_string(configs().join("can/mappings/expander-acme.toml"))
        .expect("mapping")
        .replace("AmpDemand.I_NDE_Y\"", "AmpDemand.I_NDE_Z\"")
        .replace(
            "dbc = \"expander-acme.dbc\"",
            &format!(
                "dbc = \"{}\"",
                configs().join("can/mappings/expander-acme.dbc").display()
            ),
        );
    let m = dir.join("bad.toml");
    std::fs::write(&m, text).expect("write");
    let rig = mapped_rig(&dir, &m);
    let e = RigSetup::load(&rig).map(|_| ()).unwrap_err().to_string();
    assert!(
        e.contains("expander-mapped.toml")
            && e.contains("bus.mapping")
            && e.contains("command.current[3]")
            && e.contains("I_NDE_Z"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
