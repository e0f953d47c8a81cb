//! `amb sensitivity` (issue 18): each shipped rig's sensitivity measured in the
//! co-simulated loop (the plant's full nonlinear model: PM-bias or bias-current
//! actuators, coil lags, sensor noise and delays) with the controller's own multisine
//! at the summing point, against the prediction of the linearised closed loop at the
//! same lines (ISO 14839-3; the issue: "within 1 dB where coherence is high").

mod support;

use amb_tools::cosim::setup::RigSetup;
use amb_tools::rig_link::plant_node::{PlantNode, PlantOptions};
use amb_tools::sensitivity::estimate::Zone;
use amb_tools::sensitivity::measure::{
    measure, measure_on_bus, AxisSensitivity, MeasureOptions, Session,
};
use std::path::{Path, PathBuf};

fn rig(name: &str) -> RigSetup {
    let p: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("configs/rigs")
        .join(format!("{name}.toml"));
    RigSetup::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn show(rig: &str, a: &AxisSensitivity) {
    eprintln!(
        "{rig} {:>5.0} rpm axis {} ({}): measured {:.2} dB at {:.0} Hz zone {:?}; predicted at the lines {:.2} dB, over the band {:.2} dB at {:.1} Hz zone {:?}; largest line difference {:.2} dB; {} low-coherence lines",
        a.speed_rpm, a.axis, a.name, a.peak_db, a.peak_hz, a.zone, a.predicted_peak_at_lines_db,
        a.predicted_peak_db, a.predicted_peak_hz, a.predicted_zone, a.largest_difference_db,
        a.low_coherence_hz.len()
    );
}

/// Every shipped rig at rest, every radial axis: the measured peak within 1 dB of the
/// predicted one at the same lines, most lines coherent, and every rig's shipped gains
/// in zone A or B (no retune needed; a rig in C or D would fail here).
#[test]
fn every_shipped_rig_measures_its_predicted_peak_at_rest() {
    for name in ["expander", "eta290", "flywheel-rig", "motor-9t"] {
        let setup = rig(name);
        let axes =
            measure(&setup, &MeasureOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(axes.len(), 4, "{name}");
        for a in &axes {
            show(name, a);
            assert!(
                (a.peak_db - a.predicted_peak_at_lines_db).abs() < 1.0,
                "{name} axis {}: {} vs {} dB",
                a.axis,
                a.peak_db,
                a.predicted_peak_at_lines_db
            );
            let coherent = a.measured.len() - a.low_coherence_hz.len();
            assert!(
                coherent >= 24,
                "{name} axis {}: {coherent} of 40 lines coherent",
                a.axis
            );
            assert!(
                a.zone <= Zone::B && a.predicted_zone <= Zone::B,
                "{name} axis {}: {:?}",
                a.axis,
                a.zone
            );
        }
    }
}

/// The 9 t rotor hangs in its AMBs with steady control currents, which raise their
/// negative stiffness (ks = 4k(i0² + i_s²)/g0³): linearised at the unloaded centre the
/// prediction was 2 dB below the measurement at 5–15 Hz; at the loaded operating point
/// every coherent line agrees within 1 dB.
#[test]
fn the_9t_rotors_low_frequency_sensitivity_needs_its_weight_in_the_linear_model() {
    let setup = rig("motor-9t");
    let o = MeasureOptions {
        axis: Some(0),
        ..MeasureOptions::default()
    };
    let a = &measure(&setup, &o).unwrap()[0];
    show("motor-9t", a);
    for (p, q) in a.measured.iter().zip(&a.predicted_at_lines) {
        if p.frequency_hz <= 30.0 {
            eprintln!(
                "{:5.0} Hz measured {:6.2} dB predicted {:6.2} dB coherence {:.3}",
                p.frequency_hz, p.magnitude_db, q.1, p.coherence
            );
            assert!(p.coherence >= 0.98);
            assert!((p.magnitude_db - q.1).abs() < 1.0, "{} Hz", p.frequency_hz);
        }
    }
    assert!(a.largest_difference_db < 1.0);
}

/// Gyroscopics move the peaks: the expander's generator-end peak falls from about
/// 10 dB at rest to about 8.4 dB at 30 000 rpm in the prediction, and the measurement
/// follows within 0.5 dB; the line at the rotation frequency (500 Hz, where the
/// unbalance response is as periodic as the excitation) is left out.
#[test]
fn gyroscopics_move_the_expanders_peak_and_the_measurement_follows() {
    let setup = rig("expander");
    let at = |speed_rpm: f64| {
        let o = MeasureOptions {
            axis: Some(2),
            speed_rpm,
            ..MeasureOptions::default()
        };
        measure(&setup, &o).unwrap().remove(0)
    };
    let (rest, spin) = (at(0.0), at(30000.0));
    show("expander", &rest);
    show("expander", &spin);
    let predicted = rest.predicted_peak_at_lines_db - spin.predicted_peak_at_lines_db;
    let measured = rest.peak_db - spin.peak_db;
    assert!(predicted > 1.0, "predicted shift {predicted} dB");
    assert!(
        (measured - predicted).abs() < 0.5,
        "{measured} vs {predicted} dB"
    );
    assert_eq!(spin.synchronous_hz, vec![500.0]);
    assert!(rest.synchronous_hz.is_empty());
}

/// The same measurement with the loop closed over shared memory (the plant node on a
/// thread, this process's controller node on the bus, in lockstep) equals the
/// in-process one to the bit.
#[test]
fn the_measurement_over_shared_memory_equals_the_in_process_one() {
    let before = support::shm_entries();
    let setup = rig("expander");
    let o = MeasureOptions {
        axis: Some(1),
        ..MeasureOptions::default()
    };
    let here = measure(&setup, &o).unwrap();
    let (_, sc) = Session::new(&setup, &o).unwrap();
    let name = format!("shm:sens-{}", std::process::id());
    let ctrl_bus = rig_io::transport::open(&name, 2).unwrap();
    let plant = {
        let (rig, ctrl, file, text) = (
            setup.rig.clone(),
            setup.controller.clone(),
            setup.file(),
            setup.text.clone(),
        );
        let opts = PlantOptions {
            shape: setup.bus.shape,
            amp_status_every: setup.bus.amp_status_every,
            truth: false,
            ..PlantOptions::default()
        };
        let name = name.clone();
        std::thread::spawn(move || {
            let plant_bus = rig_io::transport::open(&name, 1).map_err(|e| e.to_string())?;
            PlantNode::new(plant_bus, &rig, &ctrl, &sc, &file, &text, opts)
                .and_then(|n| n.run())
                .map(|s| s.end)
        })
    };
    let there = measure_on_bus(&setup, &o, ctrl_bus).unwrap();
    let end = plant.join().unwrap().unwrap();
    support::remove_leftovers(&before);
    assert_eq!(end, "the controller ended the run");
    assert_eq!(here.len(), 1);
    let (a, b) = (&here[0], &there[0]);
    show("expander (in-process)", a);
    show("expander (shm)", b);
    assert_eq!(a.measured.len(), b.measured.len());
    for (p, q) in a.measured.iter().zip(&b.measured) {
        assert_eq!(p.re.to_bits(), q.re.to_bits(), "{} Hz", p.frequency_hz);
        assert_eq!(p.im.to_bits(), q.im.to_bits(), "{} Hz", p.frequency_hz);
        assert_eq!(p.coherence.to_bits(), q.coherence.to_bits());
    }
    assert_eq!(a.peak_db.to_bits(), b.peak_db.to_bits());
}
