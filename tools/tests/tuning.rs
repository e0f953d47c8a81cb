//! Live changes judged by the linear closed loop (issue 18: "An unstable change is
//! refused"): on the expander (PM bias, negative stiffness ks = 1.93e6 N/m per axis,
//! ki = 198 N/A) a kp whose stiffness ki·kp is below the negative stiffness
//! (kp < ks/ki = 9.75e3 A/m) cannot hold the rotor and is refused with the divergent
//! mode; a modest kp change is accepted with every radial axis in zone A to C; a kd
//! too small to damp the rigid-body mode leaves it stable but with a peak |S| in zone
//! D, and is refused with the axis, the peak and the zone.

use amb_controller::tuning::Change;
use amb_tools::cosim::setup::RigSetup;
use amb_tools::sensitivity::estimate::Zone;
use amb_tools::tuning::{judge, TuneRefusal, TUNE_UNSTABLE, TUNE_ZONE_D};
use std::path::Path;

fn expander() -> RigSetup {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    RigSetup::load(&root.join("configs/rigs/expander.toml")).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn an_unstable_change_is_refused() {
    let s = expander();
    let kp_crit = 1.93e6 / 198.0;
    let c = Change::parse(&format!("gain 0 kp {}", 0.5 * kp_crit)).unwrap();
    let e = judge(&s.rig, &s.controller, &c, 0.0).unwrap_err();
    assert_eq!(e.code(), TUNE_UNSTABLE, "{e}");
    let TuneRefusal::Unstable {
        abs_z, speed_rad_s, ..
    } = &e
    else {
        panic!("{e}");
    };
    assert!(*abs_z > 1.0 && *speed_rad_s == 0.0, "{e}");
    assert!(e.to_string().contains("divergent"), "{e}");
}

#[test]
fn a_modest_change_is_accepted_and_a_zone_d_one_refused() {
    let s = expander();
    // kp × 1.2 on axis 0, at rest and at 10 000 rpm.
    let c = Change::parse("gain 0 kp 24000").unwrap();
    let a = judge(&s.rig, &s.controller, &c, 1047.2).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.config.ambs[0].x.kp_a_per_m, 24_000.0);
    assert_eq!(a.set.gains.kp_a_per_m, 24_000.0);
    assert_eq!(a.zones.len(), 4);
    assert!(a.zones.iter().all(|z| z.2 <= Zone::C), "{:?}", a.zones);
    // kd from 27 to 15 A s/m: ζ of the ≈ 64 Hz rigid-body mode falls by about half, the
    // peak of S rises above 5 (14 dB).
    let c = Change::parse("gain 0 kd 15").unwrap();
    let e = judge(&s.rig, &s.controller, &c, 0.0).unwrap_err();
    assert_eq!(e.code(), TUNE_ZONE_D, "{e}");
    let TuneRefusal::ZoneD {
        axis,
        peak_db,
        peak_hz,
        ..
    } = e
    else {
        panic!("{e}");
    };
    assert_eq!(axis, 0);
    assert!(peak_db >= 20.0 * 5f64.log10(), "{peak_db}");
    assert!((40.0..100.0).contains(&peak_hz), "{peak_hz}");
    // A change that does not fit is refused before any check.
    let c = Change::parse("filter 0 5 frequency_hz 900").unwrap();
    assert!(matches!(
        judge(&s.rig, &s.controller, &c, 0.0),
        Err(TuneRefusal::Change(_))
    ));
}

/// `gains save`: the running set (here with two accepted changes) written as a
/// `[controller]` TOML loads back through the rig loader's `[controller]` reader to the
/// same configuration, every f64 to the bit; and spliced into the rig file in place of
/// its `[controller]`, the rig loads with the same gains.
#[test]
fn gains_save_writes_a_controller_toml_that_loads_back() {
    use amb_tools::tuning::{gains_toml, load_gains, save_gains};
    let s = expander();
    let mut cfg = s.controller.clone();
    for t in ["gain 2 kp 24000.000000000004", "filter 3 0 width_hz 140.3"] {
        cfg = Change::parse(t).unwrap().apply(&cfg).unwrap();
    }
    let dir = std::env::temp_dir().join(format!("amb-gains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gains.toml");
    save_gains(&cfg, &path).unwrap();
    let back = load_gains(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, cfg);
    assert_eq!(
        back.ambs[1].x.kp_a_per_m.to_bits(),
        24_000.000_000_000_004f64.to_bits()
    );
    // In a rig file: the rig's text up to its [controller], then the saved section.
    let at = s.text.find("\n[controller]").unwrap();
    let rig_text = format!("{}\n{}", &s.text[..at], gains_toml(&cfg).unwrap());
    let rig_path = dir.join("expander-tuned.toml");
    std::fs::write(&rig_path, rig_text).unwrap();
    let rig = plant_model::RigConfig::load(&rig_path).unwrap_or_else(|e| panic!("{e}"));
    let c = amb_tools::cosim::setup::controller_config(&rig, "expander-tuned.toml").unwrap();
    assert_eq!(c, cfg);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A scenario step's change is read when the scenario loads: a bad one is refused
/// with the step's key and what is wrong.
#[test]
fn a_bad_scenario_change_names_the_step_and_the_word() {
    let text = |action: &str| {
        format!(
            "[scenario]\nname = \"t\"\nrig = \"expander\"\nduration_s = 1.0\n[[steps]]\ndo = \"{action}\"\n"
        )
    };
    let ok = amb_tools::cosim::Scenario::from_toml_str(&text("gain 2 kp 1.2e4"), "t.toml").unwrap();
    assert_eq!(ok.steps[0].describe(), "gain 2 kp 12000.0");
    let e = amb_tools::cosim::Scenario::from_toml_str(&text("gain 2 kq 1.2e4"), "t.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("steps") && e.contains("unknown gain `kq`"),
        "{e}"
    );
    let e = amb_tools::cosim::Scenario::from_toml_str(&text("filter 2 0 freq 900"), "t.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown filter parameter `freq`"), "{e}");
}
