//! The plot of `amb sensitivity`: per axis, |S| in dB, its phase and the coherence
//! over a logarithmic frequency axis, measured lines (dots) against the linearised
//! closed loop's prediction (line), with the ISO 14839-3 zone limits drawn on the
//! magnitude panel (9.5, 12 and 14 dB: |S| = 3, 4, 5).

use super::measure::AxisSensitivity;
use crate::plot::{frequency_panels, FreqPanel, FreqSeries, PlotError};
use std::path::Path;

/// The zone limits as (dB, label).
pub fn zone_limits_db() -> [(f64, &'static str); 3] {
    [
        (20.0 * 3f64.log10(), "A|B"),
        (20.0 * 4f64.log10(), "B|C"),
        (20.0 * 5f64.log10(), "C|D"),
    ]
}

/// One PNG for one axis.
pub fn plot_axis(
    path: &Path,
    rig: &str,
    a: &AxisSensitivity,
    band_hz: (f64, f64),
) -> Result<(), PlotError> {
    let mf: Vec<f64> = a.measured.iter().map(|p| p.frequency_hz).collect();
    let mdb: Vec<f64> = a.measured.iter().map(|p| p.magnitude_db).collect();
    let mph: Vec<f64> = a.measured.iter().map(|p| p.phase_deg).collect();
    let mco: Vec<f64> = a.measured.iter().map(|p| p.coherence).collect();
    let pf: Vec<f64> = a.predicted.iter().map(|p| p.0).collect();
    let pdb: Vec<f64> = a.predicted.iter().map(|p| p.1).collect();
    let pph: Vec<f64> = a.predicted.iter().map(|p| p.2).collect();
    let title = format!(
        "{rig}: sensitivity of axis {} ({}) at {:.0} rpm; peak {:.2} dB at {:.0} Hz, zone {:?} (predicted {:.2} dB at {:.0} Hz, zone {:?})",
        a.axis, a.name, a.speed_rpm, a.peak_db, a.peak_hz, a.zone, a.predicted_peak_db, a.predicted_peak_hz, a.predicted_zone
    );
    let panels = [
        FreqPanel {
            title: "|S|",
            y_label: "|S| (dB)",
            y_range: None,
            series: vec![
                FreqSeries {
                    label: "predicted",
                    x_hz: &pf,
                    v: &pdb,
                    markers: false,
                },
                FreqSeries {
                    label: "measured",
                    x_hz: &mf,
                    v: &mdb,
                    markers: true,
                },
            ],
            references: zone_limits_db().to_vec(),
        },
        FreqPanel {
            title: "phase of S",
            y_label: "phase (deg)",
            y_range: Some((-180.0, 180.0)),
            series: vec![
                FreqSeries {
                    label: "predicted",
                    x_hz: &pf,
                    v: &pph,
                    markers: false,
                },
                FreqSeries {
                    label: "measured",
                    x_hz: &mf,
                    v: &mph,
                    markers: true,
                },
            ],
            references: vec![],
        },
        FreqPanel {
            title: "coherence",
            y_label: "coherence",
            y_range: Some((0.0, 1.05)),
            series: vec![FreqSeries {
                label: "measured",
                x_hz: &mf,
                v: &mco,
                markers: true,
            }],
            references: vec![(a.min_coherence, "trusted above")],
        },
    ];
    frequency_panels(path, &title, band_hz, &panels)
}
