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
