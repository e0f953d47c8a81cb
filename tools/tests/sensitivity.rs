//! The sensitivity of the expander's loop measured in the co-simulated rig (the plant's
//! full nonlinear model: PM-bias actuators, coil lags, sensor noise and delays) with the
//! controller's own excitation, against the prediction of the linearised closed loop
//! (`stability::predicted_sensitivity`), per ISO 14839-3: levitated at rest, a multisine
//! of 0.1 A on AMB 0's x axis from 10 Hz to 2 kHz; at every line where the coherence is
//! at least 0.95 the measured |S| agrees with the prediction within 1 dB, and so do the
//! peaks (issue 18: "within 1 dB where coherence is high").

use amb_controller::excitation::{ExcitationSpec, Shape};
use amb_controller::State;
use amb_tools::closed_loop::{ClosedLoop, LinkConfig};
use amb_tools::cosim::setup::RigSetup;
use amb_tools::cosim::Scenario;
use amb_tools::sensitivity::estimate::{estimate, peak, Zone};
use amb_tools::stability::{predicted_sensitivity, CheckOptions};
use std::path::Path;

#[test]
fn measured_sensitivity_matches_the_linear_prediction() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let setup =
        RigSetup::load(&root.join("configs/rigs/expander.toml")).unwrap_or_else(|e| panic!("{e}"));
    let dir = std::env::temp_dir().join(format!("amb-sens-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sc_path = dir.join("hold.toml");
    std::fs::write(
        &sc_path,
        r#"
[scenario]
name = "hold"
rig = "expander"
duration_s = 4.0
seed = 2
on_refusal = "stop"
[initial]
position_m = [0.0, -0.09e-3]
[[steps]]
at = { time_s = 0.05 }
do = "arm"
[[steps]]
do = "levitate"
"#,
    )
    .unwrap();
    let sc = Scenario::load(&sc_path).unwrap();
    let link = LinkConfig {
        bus: setup.bus.clone(),
        ..LinkConfig::default()
    };
    let mut cl =
        ClosedLoop::with_link(&setup.rig, &setup.controller, &sc, &setup.file(), link).unwrap();
    // Levitated and settled.
    cl.run_until(0.8, &mut |_, _, _| Ok(())).unwrap();
    assert_eq!(cl.controller().state(), State::Levitated);
    let spec = ExcitationSpec {
        axis: 0,
        amplitude_a: 0.1,
        shape: Shape::Multisine {
            start_hz: 10.0,
            stop_hz: 2000.0,
            lines: 40,
            period_s: 0.2,
            periods: 8,
        },
    };
    {
        let (_, c) = cl.sides();
        c.controller_mut().start_excitation(spec).unwrap();
    }
    let exc = cl.controller().excitation().unwrap().clone();
    let (mut e, mut v) = (Vec::new(), Vec::new());
    cl.run_until(0.8 + 1.7, &mut |_, cmd, _| {
        if let Some((axis, x)) = cmd.excitation {
            e.push(x);
            v.push(cmd.current_a[axis]);
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(e.len() as u64, exc.total_cycles());
    let pts = estimate(&exc, &e, &v).unwrap();
    let freqs: Vec<f64> = pts.iter().map(|p| p.frequency_hz).collect();
    let pred = predicted_sensitivity(
        &setup.rig,
        &setup.controller,
        CheckOptions::at_speed(0.0),
        0,
        &freqs,
    )
    .unwrap();
    let mut good = 0;
    for (p, (re, im)) in pts.iter().zip(&pred) {
        let want = 20.0 * re.hypot(*im).log10();
        eprintln!(
            "{:7.1} Hz measured {:6.2} dB predicted {:6.2} dB coherence {:.3}",
            p.frequency_hz, p.magnitude_db, want, p.coherence
        );
        if p.coherence >= 0.95 {
            good += 1;
            assert!(
                (p.magnitude_db - want).abs() < 1.0,
                "{} Hz: {} vs {want} dB",
                p.frequency_hz,
                p.magnitude_db
            );
        }
    }
    assert!(good >= 30, "{good} lines of 40 with coherence ≥ 0.95");
    let m = peak(&pts, 0.95).unwrap();
    let pp = pred
        .iter()
        .zip(&pts)
        .filter(|(_, p)| p.coherence >= 0.95)
        .map(|((re, im), p)| (20.0 * re.hypot(*im).log10(), p.frequency_hz))
        .fold(
            (f64::NEG_INFINITY, 0.0),
            |a, b| if b.0 > a.0 { b } else { a },
        );
    eprintln!(
        "peak measured {:.2} dB at {:.1} Hz, predicted {:.2} dB at {:.1} Hz, zone {:?}",
        m.magnitude_db,
        m.frequency_hz,
        pp.0,
        pp.1,
        Zone::of_peak(10f64.powf(m.magnitude_db / 20.0))
    );
    assert!((m.magnitude_db - pp.0).abs() < 1.0);
    let _ = std::fs::remove_dir_all(&dir);
}
