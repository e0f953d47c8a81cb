//! The severity report: a serde-serialisable structure whose JSON layout is documented
//! in docs/analyze-json.md (every key is always present; a value that cannot be
//! computed is `null` and a `*reason` key says why), and its text printout.

use super::motion::{Phase, PhaseKind, WhirlDirection};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Value of the `format` key; changes when the layout changes incompatibly.
pub const FORMAT: &str = "amb_hil.analyze/1";

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub format: String,
    /// The analysed file.
    pub file: String,
    /// The `amb_hil.run` metadata record as written (empty object if none).
    pub run: BTreeMap<String, String>,
    pub settings: SettingsReport,
    /// Time covered by the rotor channel, s.
    pub duration_s: f64,
    pub rotor: RotorReport,
    pub bearings: Vec<BearingReport>,
    pub overall: OverallReport,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingsReport {
    /// Peak load limit = C0 × dynamic_factor.
    pub dynamic_factor: f64,
    /// Relative surface-speed tolerance of the synchronisation.
    pub sync_tolerance: f64,
    /// Window of the phase classification, s.
    pub window_s: f64,
    /// p in L10 = (C/P)^p.
    pub life_exponent: f64,
    pub whirl_contact_fraction: f64,
    pub rocking_contact_fraction: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RotorReport {
    pub samples: usize,
    pub initial_speed_rpm: f64,
    pub final_speed_rpm: f64,
    /// Rotor revolutions during the record.
    pub revolutions: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BearingReport {
    pub name: String,
    pub kind: String,
    pub clearance_m: f64,
    pub contact_radius_m: f64,
    pub spin_radius_m: f64,
    pub units: usize,
    pub bearings_per_contact: u32,
    pub static_load_rating_n: Option<f64>,
    pub dynamic_load_rating_n: Option<f64>,
    pub allowed_displacement_m: Option<f64>,
    /// Samples of the bearing channel.
    pub samples: usize,
    pub position: PositionReport,
    pub peak: PeakReport,
    pub contacts: Vec<ContactReport>,
    pub life: LifeReport,
    pub motion: MotionReport,
    /// Condition indicators the logbook compares across drops.
    pub condition: super::wear::ConditionReport,
}

/// D_val and displacements (000_… 6.1, 001_… 5.3).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PositionReport {
    /// Σ |Δr| of the rotor centre in this bearing plane, m.
    pub trajectory_length_m: f64,
    /// trajectory_length_m / clearance_m.
    pub d_val: f64,
    /// Hodograph length of the rotor centre / clearance_m, 1/s (`dval::v_val`).
    pub v_val: f64,
    /// Largest √(x² + y²), m.
    pub max_displacement_m: f64,
    pub max_displacement_time_s: f64,
    /// Largest penetration of the bearing channel, m.
    pub max_penetration_m: f64,
    pub max_penetration_time_s: f64,
    /// allowed − max displacement, m.
    pub displacement_margin_m: Option<f64>,
    pub displacement_pass: Option<bool>,
    pub reason: Option<String>,
}

/// Peak load of the most loaded contact against C0 × dynamic factor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeakReport {
    /// Peak of the bearing channel's normal force (for a planetary bearing: the
    /// resultant of its units), N.
    pub resultant_peak_n: f64,
    pub resultant_peak_time_s: f64,
    /// The most loaded contact (`race`, `bushing`, `unit <k>`).
    pub contact: String,
    /// Its peak normal force, N.
    pub contact_force_n: f64,
    pub time_s: f64,
    /// contact_force_n / bearings_per_contact, N.
    pub load_per_bearing_n: f64,
    pub load_ratio_c0: Option<f64>,
    /// C0 × dynamic factor, N.
    pub limit_n: Option<f64>,
    /// limit_n − load_per_bearing_n, N.
    pub margin_n: Option<f64>,
    pub pass: Option<bool>,
    pub reason: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactReport {
    pub contact: String,
    pub peak_force_n: f64,
    pub peak_time_s: f64,
    pub peak_load_per_bearing_n: f64,
    pub load_ratio_c0: Option<f64>,
    pub static_pass: Option<bool>,
    pub max_penetration_m: f64,
    /// Revolutions of the race or roller, ∫|ω| dt / 2π.
    pub revolutions: f64,
    /// n_m, rpm.
    pub mean_speed_rpm: f64,
    /// P_m = P_eq of one ball bearing, N.
    pub equivalent_load_n: Option<f64>,
    /// L10, millions of revolutions.
    pub l10_mrev: Option<f64>,
    /// L10h, hours.
    pub l10h_h: Option<f64>,
    /// revolutions / (L10 · 10⁶).
    pub utilisation: Option<f64>,
    pub life_reason: Option<String>,
    pub sync_time_s: Option<f64>,
    pub sync_reason: Option<String>,
}

/// The most critical contact of the bearing (highest lifetime utilisation, which is
/// also the lowest L10h).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LifeReport {
    pub critical_contact: Option<String>,
    pub utilisation: Option<f64>,
    pub l10_mrev: Option<f64>,
    pub l10h_h: Option<f64>,
    pub equivalent_load_n: Option<f64>,
    /// L10h of the bearing of the same name in the reference drop, h.
    pub reference_l10h_h: Option<f64>,
    /// l10h_h / reference_l10h_h (001_… Fig. 12).
    pub l10h_ratio: Option<f64>,
    pub reason: Option<String>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PhaseTimes {
    pub free: f64,
    pub bouncing: f64,
    pub rocking: f64,
    pub whirl: f64,
}

/// The longest whirl phase.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WhirlReport {
    pub direction: Option<WhirlDirection>,
    pub frequency_hz: Option<f64>,
    pub start_s: f64,
    pub duration_s: f64,
    /// Signed orbit turns (counter-clockwise positive).
    pub turns: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SyncReport {
    pub contacts: usize,
    pub synchronised: usize,
    /// The contact that synchronised last.
    pub last_contact: Option<String>,
    pub last_sync_time_s: Option<f64>,
    pub speed_at_drop_rpm: f64,
    pub speed_at_sync_rpm: Option<f64>,
    /// |Ω(drop)| − |Ω(last sync)|, rpm.
    pub speed_loss_rpm: Option<f64>,
    /// speed_loss_rpm / |Ω(drop)|.
    pub speed_loss_fraction: Option<f64>,
    pub reason: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionReport {
    /// Share of the samples in contact.
    pub contact_fraction: f64,
    pub time_in_phase_s: PhaseTimes,
    pub whirl: Option<WhirlReport>,
    /// Dominant frequency of the longest rocking phase, Hz.
    pub rocking_frequency_hz: Option<f64>,
    /// Dominant frequency of the longest bouncing phase, Hz.
    pub bouncing_frequency_hz: Option<f64>,
    pub phases: Vec<Phase>,
    pub sync: SyncReport,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverallReport {
    /// No known check failed (static load, displacement).
    pub pass: bool,
    /// All peaks within C0 × dynamic factor (`null`: no bearing has a C0).
    pub static_pass: Option<bool>,
    /// All displacements within the allowed (`null`: none is given).
    pub displacement_pass: Option<bool>,
    pub max_load_ratio_c0: Option<f64>,
    pub max_load_ratio_bearing: Option<String>,
    pub max_d_val: f64,
    pub max_d_val_bearing: String,
    /// The most critical contact of the drop (highest utilisation).
    pub critical_bearing: Option<String>,
    pub critical_contact: Option<String>,
    pub utilisation: Option<f64>,
    pub l10_mrev: Option<f64>,
    pub l10h_h: Option<f64>,
    pub reference_file: Option<String>,
    pub reference_l10h_h: Option<f64>,
    pub l10h_ratio: Option<f64>,
    pub life_reason: Option<String>,
    /// The last synchronisation of any contact of any bearing.
    pub last_sync_bearing: Option<String>,
    pub last_sync_time_s: Option<f64>,
    pub speed_loss_rpm: Option<f64>,
    pub speed_loss_fraction: Option<f64>,
    pub sync_reason: Option<String>,
}

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or_else(|| "-".to_string(), f)
}

fn verdict(p: Option<bool>) -> &'static str {
    match p {
        Some(true) => "PASS",
        Some(false) => "FAIL",
        None => "not checked",
    }
}

/// Scientific notation for values spanning many decades.
fn sci(v: f64) -> String {
    format!("{v:.3e}")
}

impl Report {
    /// Human-readable printout.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let w = &mut s;
        let rig = self.run.get("rig").map_or("?", |r| r.as_str());
        let _ = writeln!(
            w,
            "drop {} (rig {rig}): {:.3} s, {:.0} rpm -> {:.0} rpm, {} rotor samples",
            self.file,
            self.duration_s,
            self.rotor.initial_speed_rpm,
            self.rotor.final_speed_rpm,
            self.rotor.samples
        );
        let st = &self.settings;
        let _ = writeln!(
            w,
            "settings: peak limit C0 x {:.2}, sync tolerance {:.1} %, phase windows {:.0} ms, L10 exponent {}",
            st.dynamic_factor,
            st.sync_tolerance * 100.0,
            st.window_s * 1e3,
            st.life_exponent
        );
        for b in &self.bearings {
            let _ = writeln!(w);
            let _ = writeln!(
                w,
                "bearing {} ({}{}, clearance {:.4} mm, C0 {}, C {}, {} bearing(s) per contact)",
                b.name,
                b.kind,
                if b.units > 0 {
                    format!(", {} units", b.units)
                } else {
                    String::new()
                },
                b.clearance_m * 1e3,
                opt(b.static_load_rating_n, |v| format!("{v:.0} N")),
                opt(b.dynamic_load_rating_n, |v| format!("{v:.0} N")),
                b.bearings_per_contact
            );
            let p = &b.position;
            let _ = writeln!(
                w,
                "  position: D_val {:.1} (trajectory {:.2} mm), V_val {:.0} 1/s, max displacement {:.4} mm at {:.4} s, max penetration {:.4} mm at {:.4} s, allowed {}: {}",
                p.d_val,
                p.trajectory_length_m * 1e3,
                p.v_val,
                p.max_displacement_m * 1e3,
                p.max_displacement_time_s,
                p.max_penetration_m * 1e3,
                p.max_penetration_time_s,
                opt(b.allowed_displacement_m, |v| format!("{:.4} mm", v * 1e3)),
                verdict(p.displacement_pass)
            );
            let k = &b.peak;
            let _ = writeln!(
                w,
                "  peak load: {:.1} N per bearing ({}, {:.1} N at {:.4} s; resultant {:.1} N), {} of C0, limit {}, margin {}: {}",
                k.load_per_bearing_n,
                k.contact,
                k.contact_force_n,
                k.time_s,
                k.resultant_peak_n,
                opt(k.load_ratio_c0, |v| format!("{:.1} %", v * 100.0)),
                opt(k.limit_n, |v| format!("{v:.0} N")),
                opt(k.margin_n, |v| format!("{v:.0} N")),
                verdict(k.pass)
            );
            let _ = writeln!(
                w,
                "  {:<9} {:>11} {:>9} {:>10} {:>10} {:>10} {:>11} {:>11} {:>11} {:>9}",
                "contact",
                "peak F [N]",
                "t [s]",
                "revs",
                "n_m [rpm]",
                "P_m [N]",
                "L10 [Mrev]",
                "L10h [h]",
                "utilis.",
                "sync [s]"
            );
            for c in &b.contacts {
                let _ = writeln!(
                    w,
                    "  {:<9} {:>11.1} {:>9.4} {:>10.1} {:>10.0} {:>10} {:>11} {:>11} {:>11} {:>9}",
                    c.contact,
                    c.peak_force_n,
                    c.peak_time_s,
                    c.revolutions,
                    c.mean_speed_rpm,
                    opt(c.equivalent_load_n, |v| format!("{v:.1}")),
                    opt(c.l10_mrev, sci),
                    opt(c.l10h_h, sci),
                    opt(c.utilisation, sci),
                    opt(c.sync_time_s, |v| format!("{v:.4}")),
                );
            }
            for c in &b.contacts {
                if let Some(r) = &c.life_reason {
                    let _ = writeln!(w, "  {}: life: {r}", c.contact);
                }
                if let Some(r) = &c.sync_reason {
                    let _ = writeln!(w, "  {}: sync: {r}", c.contact);
                }
            }
            let l = &b.life;
            let _ = writeln!(
                w,
                "  life: critical {} utilisation {}, L10 {} Mrev, L10h {} h, ratio to reference {}{}",
                l.critical_contact.as_deref().unwrap_or("-"),
                opt(l.utilisation, sci),
                opt(l.l10_mrev, sci),
                opt(l.l10h_h, sci),
                opt(l.l10h_ratio, |v| format!("{v:.3}")),
                l.reason
                    .as_ref()
                    .map_or(String::new(), |r| format!(" ({r})"))
            );
            let m = &b.motion;
            let pt = &m.time_in_phase_s;
            let _ = writeln!(
                w,
                "  motion: in contact {:.1} % of the samples; time free {:.3} s, bouncing {:.3} s, rocking {:.3} s, whirl {:.3} s",
                m.contact_fraction * 100.0,
                pt.free,
                pt.bouncing,
                pt.rocking,
                pt.whirl
            );
            match &m.whirl {
                Some(wh) => {
                    let _ = writeln!(
                        w,
                        "  whirl: {} at {} Hz from {:.3} s for {:.3} s ({:+.1} turns)",
                        wh.direction.map_or("-", |d| d.as_str()),
                        opt(wh.frequency_hz, |v| format!("{v:.1}")),
                        wh.start_s,
                        wh.duration_s,
                        wh.turns
                    );
                }
                None => {
                    let _ = writeln!(
                        w,
                        "  whirl: none (no full turn around the clearance in contact)"
                    );
                }
            }
            let _ = writeln!(
                w,
                "  rocking frequency {} Hz, bouncing frequency {} Hz (longest phase of each)",
                opt(m.rocking_frequency_hz, |v| format!("{v:.1}")),
                opt(m.bouncing_frequency_hz, |v| format!("{v:.1}"))
            );
            let sy = &m.sync;
            let _ = writeln!(
                w,
                "  sync: {}/{} contacts synchronised; last {} at {} s; rotor {:.0} -> {} rpm (loss {}){}",
                sy.synchronised,
                sy.contacts,
                sy.last_contact.as_deref().unwrap_or("-"),
                opt(sy.last_sync_time_s, |v| format!("{v:.4}")),
                sy.speed_at_drop_rpm,
                opt(sy.speed_at_sync_rpm, |v| format!("{v:.0}")),
                opt(sy.speed_loss_fraction, |v| format!("{:.2} %", v * 100.0)),
                sy.reason
                    .as_ref()
                    .map_or(String::new(), |r| format!(" ({r})"))
            );
            let cd = &b.condition;
            let _ = writeln!(
                w,
                "  condition: friction {}{}; race-speed decay {}{}",
                opt(cd.friction_coefficient, |v| format!("{v:.4}")),
                cd.friction_reason
                    .as_ref()
                    .map_or(String::new(), |r| format!(" ({r})")),
                opt(cd.race_decay_rate_1_s, |v| format!("{v:.4} 1/s")),
                cd.decay_reason
                    .as_ref()
                    .map_or(String::new(), |r| format!(" ({r})"))
            );
            const MAX_PHASES: usize = 40;
            let _ = writeln!(
                w,
                "  {:>3} {:<9} {:>9} {:>9} {:>8} {:>8} {:>9} {:>10}",
                "#", "phase", "start [s]", "end [s]", "contact", "turns", "whirl", "f [Hz]"
            );
            for (i, ph) in m.phases.iter().enumerate().take(MAX_PHASES) {
                let _ = writeln!(
                    w,
                    "  {:>3} {:<9} {:>9.4} {:>9.4} {:>7.0}% {:>+8.2} {:>9} {:>10}",
                    i + 1,
                    ph.kind.as_str(),
                    ph.start_s,
                    ph.end_s,
                    ph.contact_fraction * 100.0,
                    ph.orbit_turns,
                    ph.whirl_direction.map_or("", |d| d.as_str()),
                    opt(ph.dominant_frequency_hz, |v| format!("{v:.1}"))
                );
            }
            if m.phases.len() > MAX_PHASES {
                let _ = writeln!(
                    w,
                    "  ... {} more phases (all in --json)",
                    m.phases.len() - MAX_PHASES
                );
            }
        }
        let o = &self.overall;
        let _ = writeln!(w);
        let _ = writeln!(
            w,
            "overall: {}; static load {} (max {} of C0 at {}), displacement {}, max D_val {:.1} ({})",
            if o.pass { "PASS" } else { "FAIL" },
            verdict(o.static_pass),
            opt(o.max_load_ratio_c0, |v| format!("{:.1} %", v * 100.0)),
            o.max_load_ratio_bearing.as_deref().unwrap_or("-"),
            verdict(o.displacement_pass),
            o.max_d_val,
            o.max_d_val_bearing
        );
        let _ = writeln!(
            w,
            "  most critical contact: {} {}, utilisation {}, L10 {} Mrev, L10h {} h{}",
            o.critical_bearing.as_deref().unwrap_or("-"),
            o.critical_contact.as_deref().unwrap_or(""),
            opt(o.utilisation, sci),
            opt(o.l10_mrev, sci),
            opt(o.l10h_h, sci),
            o.life_reason
                .as_ref()
                .map_or(String::new(), |r| format!(" ({r})"))
        );
        if let Some(f) = &o.reference_file {
            let _ = writeln!(
                w,
                "  reference {f}: L10h {} h, ratio L10h / L10h_ref = {}",
                opt(o.reference_l10h_h, sci),
                opt(o.l10h_ratio, |v| format!("{v:.3}"))
            );
        }
        let _ = writeln!(
            w,
            "  synchronisation: last at {} s ({}), rotor speed loss since the drop {} rpm ({}){}",
            opt(o.last_sync_time_s, |v| format!("{v:.4}")),
            o.last_sync_bearing.as_deref().unwrap_or("-"),
            opt(o.speed_loss_rpm, |v| format!("{v:.0}")),
            opt(o.speed_loss_fraction, |v| format!("{:.2} %", v * 100.0)),
            o.sync_reason
                .as_ref()
                .map_or(String::new(), |r| format!("; {r}"))
        );
        s
    }
}

/// Total time spent in each kind of phase.
pub fn phase_times(phases: &[Phase]) -> PhaseTimes {
    let mut t = PhaseTimes::default();
    for p in phases {
        let d = p.duration_s();
        match p.kind {
            PhaseKind::Free => t.free += d,
            PhaseKind::Bouncing => t.bouncing += d,
            PhaseKind::Rocking => t.rocking += d,
            PhaseKind::Whirl => t.whirl += d,
        }
    }
    t
}
