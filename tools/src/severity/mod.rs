//! Severity analysis of a backup-bearing drop from its MCAP file alone (so it applies
//! to simulated and recorded drops alike): peak loads against C0, ISO 281 life and
//! lifetime utilisation, L10h and its ratio to a reference drop, D_val, displacements,
//! motion phases, whirl, and the synchronisation of races and rollers.
//!
//! - [`record`]: load a file into a [`DropRecord`];
//! - [`loads`]: peak loads, L10, P_m, L10h, utilisation;
//! - [`dval`]: D_val and displacements;
//! - [`motion`]: phases, whirl direction, FFT, synchronisation;
//! - [`wear`]: condition indicators (friction identified, race-speed decay);
//! - [`report`]: the [`Report`] (JSON layout in docs/analyze-json.md) and its printout.
//!
//! [`analyze`] puts them together.

pub mod dval;
pub mod loads;
pub mod motion;
pub mod record;
pub mod report;
pub mod wear;

pub use record::DropRecord;
pub use report::Report;

use record::{interpolate, BearingSeries};
use report::{
    BearingReport, ContactReport, LifeReport, MotionReport, OverallReport, PeakReport,
    PositionReport, RotorReport, SettingsReport, SyncReport, WhirlReport,
};
use std::path::Path;

/// Default dynamic factor on C0: 1.0, the design goal of 001_… 5.4 ("keep peak loads
/// below the static load rating"); under ~2 ms contacts the bearable force is 1.1–1.6 × C0.
pub const DEFAULT_DYNAMIC_FACTOR: f64 = 1.0;
/// Default relative surface-speed tolerance of the synchronisation (5 %).
pub const DEFAULT_SYNC_TOLERANCE: f64 = 0.05;

/// Parameters of the analysis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Peak load limit = C0 × dynamic_factor.
    pub dynamic_factor: f64,
    /// A race or roller is synchronised when its surface speed stays within this
    /// fraction of the rotor's surface speed.
    pub sync_tolerance: f64,
    /// Window of the phase classification, s.
    pub window_s: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            dynamic_factor: DEFAULT_DYNAMIC_FACTOR,
            sync_tolerance: DEFAULT_SYNC_TOLERANCE,
            window_s: motion::DEFAULT_WINDOW_S,
        }
    }
}

impl Settings {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.dynamic_factor.is_finite() && self.dynamic_factor > 0.0) {
            return Err(format!(
                "dynamic factor {} must be a positive number (001_… 5.4: 1.1 to 1.6; 1 = C0 itself)",
                self.dynamic_factor
            ));
        }
        if !(self.sync_tolerance.is_finite()
            && self.sync_tolerance > 0.0
            && self.sync_tolerance < 1.0)
        {
            return Err(format!(
                "sync tolerance {} must be a fraction between 0 and 1 (e.g. 0.05 for 5 %)",
                self.sync_tolerance
            ));
        }
        if !(self.window_s.is_finite() && self.window_s > 0.0) {
            return Err(format!("phase window {} s must be positive", self.window_s));
        }
        Ok(())
    }
}

/// Why `amb analyze` could not give a report.
#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError {
    #[error("{0}")]
    Settings(String),
    #[error(transparent)]
    Load(#[from] record::LoadError),
    #[error("{file}: {message}")]
    Analysis { file: String, message: String },
}

/// Load `path` (and `reference`, if given), either an `amb sim` file or a drop record
/// ([`record::load_any`]), and analyse it.
pub fn analyze_file(
    path: &Path,
    reference: Option<&Path>,
    settings: &Settings,
) -> Result<Report, AnalyzeError> {
    settings.validate().map_err(AnalyzeError::Settings)?;
    let run = |p: &Path, reference: Option<&Report>| -> Result<Report, AnalyzeError> {
        let rec = record::load_any(p)?;
        analyze(&rec, settings, reference).map_err(|message| AnalyzeError::Analysis {
            file: p.display().to_string(),
            message,
        })
    };
    let reference = match reference {
        Some(p) => Some(run(p, None)?),
        None => None,
    };
    run(path, reference.as_ref())
}

fn bearing_report(
    b: &BearingSeries,
    rec: &DropRecord,
    s: &Settings,
    reference: Option<&Report>,
) -> BearingReport {
    let info = &b.info;
    let spin_at_b = interpolate(&rec.rotor.t_s, &rec.rotor.speed_rad_s, &b.t_s);

    // Position.
    let length = dval::trajectory_length(&b.x_m, &b.y_m);
    let (max_r, i_r) = dval::max_displacement(&b.x_m, &b.y_m).unwrap_or((0.0, 0));
    let pen = loads::peak(&b.t_s, &b.penetration_m).unwrap_or(loads::Peak {
        value: 0.0,
        time_s: 0.0,
        index: 0,
    });
    let position = PositionReport {
        trajectory_length_m: length,
        d_val: length / info.clearance_m,
        v_val: dval::v_val(&b.t_s, &b.x_m, &b.y_m, info.clearance_m),
        max_displacement_m: max_r,
        max_displacement_time_s: b.t_s[i_r],
        max_penetration_m: pen.value,
        max_penetration_time_s: pen.time_s,
        displacement_margin_m: info.allowed_displacement_m.map(|a| a - max_r),
        displacement_pass: info.allowed_displacement_m.map(|a| max_r <= a),
        reason: info
            .allowed_displacement_m
            .is_none()
            .then(|| "allowed displacement unknown (allowed_displacement_m empty in the bearing metadata)".to_string()),
    };

    // Contacts: loads, life, synchronisation.
    let bushing = info.kind == "bushing";
    let share = 1.0 / f64::from(info.bearings_per_contact.max(1));
    let mut contacts = Vec::new();
    let mut sync_times: Vec<Option<f64>> = Vec::new();
    for c in b.contacts() {
        let label = c.label(&info.kind);
        let pk = loads::peak(c.t_s, c.peak_series()).unwrap_or(loads::Peak {
            value: 0.0,
            time_s: 0.0,
            index: 0,
        });
        let check = loads::static_check(
            pk.value * share,
            info.static_load_rating_n,
            s.dynamic_factor,
        );
        let max_pen = c
            .penetration_m
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let life = if bushing {
            loads::Life {
                revolutions: loads::revolutions(c.t_s, c.speed_rad_s),
                mean_speed_rpm: loads::mean_speed_rpm(c.t_s, c.speed_rad_s),
                equivalent_load_n: None,
                l10_mrev: None,
                l10h_h: None,
                utilisation: None,
                reason: Some("a bushing has no rolling elements: no ISO 281 life".into()),
            }
        } else {
            loads::life(
                c.t_s,
                c.normal_force_n,
                c.speed_rad_s,
                info.bearings_per_contact,
                info.dynamic_load_rating_n,
            )
        };
        let (sync, sync_reason) = if bushing {
            (None, Some("a bushing has no spinning part".to_string()))
        } else {
            let spin = interpolate(&rec.rotor.t_s, &rec.rotor.speed_rad_s, c.t_s);
            let rotor_surface: Vec<f64> = spin
                .iter()
                .map(|w| w.abs() * info.contact_radius_m)
                .collect();
            let spin_surface: Vec<f64> = c
                .speed_rad_s
                .iter()
                .map(|w| w.abs() * info.spin_radius_m)
                .collect();
            let t = motion::sync_time(c.t_s, &spin_surface, &rotor_surface, s.sync_tolerance);
            let reason = t.is_none().then(|| {
                format!(
                    "surface speed not within {:.1} % of the rotor's at the end of the record",
                    s.sync_tolerance * 100.0
                )
            });
            (t, reason)
        };
        if !bushing {
            sync_times.push(sync);
        }
        contacts.push(ContactReport {
            contact: label,
            peak_force_n: pk.value,
            peak_time_s: pk.time_s,
            peak_load_per_bearing_n: check.load_n,
            load_ratio_c0: check.load_ratio_c0,
            static_pass: check.pass,
            max_penetration_m: max_pen,
            revolutions: life.revolutions,
            mean_speed_rpm: life.mean_speed_rpm,
            equivalent_load_n: life.equivalent_load_n,
            l10_mrev: life.l10_mrev,
            l10h_h: life.l10h_h,
            utilisation: life.utilisation,
            life_reason: life.reason,
            sync_time_s: sync,
            sync_reason,
        });
    }

    // The most loaded contact.
    let top = contacts.iter().enumerate().fold(0usize, |best, (i, c)| {
        if c.peak_force_n > contacts[best].peak_force_n {
            i
        } else {
            best
        }
    });
    let resultant = if b.peak_normal_force_n.len() == b.t_s.len() {
        &b.peak_normal_force_n
    } else {
        &b.normal_force_n
    };
    let res = loads::peak(&b.t_s, resultant).unwrap_or(loads::Peak {
        value: 0.0,
        time_s: 0.0,
        index: 0,
    });
    let tc = &contacts[top];
    let check = loads::static_check(
        tc.peak_force_n * share,
        info.static_load_rating_n,
        s.dynamic_factor,
    );
    let peak = PeakReport {
        resultant_peak_n: res.value,
        resultant_peak_time_s: res.time_s,
        contact: tc.contact.clone(),
        contact_force_n: tc.peak_force_n,
        time_s: tc.peak_time_s,
        load_per_bearing_n: check.load_n,
        load_ratio_c0: check.load_ratio_c0,
        limit_n: check.limit_n,
        margin_n: check.margin_n,
        pass: check.pass,
        reason: check.reason,
    };

    // The most critical contact for life.
    let critical = contacts.iter().filter(|c| c.utilisation.is_some()).fold(
        None::<&ContactReport>,
        |best, c| match best {
            Some(b) if b.utilisation >= c.utilisation => Some(b),
            _ => Some(c),
        },
    );
    let reference_l10h = reference.and_then(|r| {
        r.bearings
            .iter()
            .find(|rb| rb.name == info.name)
            .and_then(|rb| rb.life.l10h_h)
    });
    let life = match critical {
        Some(c) => {
            let ratio = match (c.l10h_h, reference_l10h) {
                (Some(a), Some(r)) if r > 0.0 => Some(a / r),
                _ => None,
            };
            let reason = if reference.is_some() && ratio.is_none() {
                Some(if reference_l10h.is_none() {
                    format!("the reference drop has no L10h for bearing `{}`", info.name)
                } else {
                    "no L10h to compare with the reference".to_string()
                })
            } else {
                c.life_reason.clone()
            };
            LifeReport {
                critical_contact: Some(c.contact.clone()),
                utilisation: c.utilisation,
                l10_mrev: c.l10_mrev,
                l10h_h: c.l10h_h,
                equivalent_load_n: c.equivalent_load_n,
                reference_l10h_h: reference_l10h,
                l10h_ratio: ratio,
                reason,
            }
        }
        None => LifeReport {
            critical_contact: None,
            utilisation: None,
            l10_mrev: None,
            l10h_h: None,
            equivalent_load_n: None,
            reference_l10h_h: reference_l10h,
            l10h_ratio: None,
            reason: contacts
                .iter()
                .find_map(|c| c.life_reason.clone())
                .or_else(|| Some("no life computed".into())),
        },
    };

    // Motion.
    let in_contact = b.in_contact();
    let contact_fraction =
        in_contact.iter().filter(|c| **c).count() as f64 / in_contact.len().max(1) as f64;
    let phases = motion::phases(&b.t_s, &b.x_m, &b.y_m, &in_contact, &spin_at_b, s.window_s);
    let longest = |k: motion::PhaseKind| {
        phases
            .iter()
            .filter(|p| p.kind == k)
            .fold(None::<&motion::Phase>, |best, p| match best {
                Some(b) if b.duration_s() >= p.duration_s() => Some(b),
                _ => Some(p),
            })
    };
    let whirl = longest(motion::PhaseKind::Whirl).map(|p| WhirlReport {
        direction: p.whirl_direction,
        frequency_hz: p.dominant_frequency_hz,
        start_s: p.start_s,
        duration_s: p.duration_s(),
        turns: p.orbit_turns,
    });
    let speed_at_drop = rec.rotor.speed_rad_s[0].abs();
    let mut last_sync: Option<(usize, f64)> = None;
    let n_sync = sync_times.iter().filter(|t| t.is_some()).count();
    let sync = if sync_times.is_empty() {
        SyncReport {
            contacts: 0,
            synchronised: 0,
            last_contact: None,
            last_sync_time_s: None,
            speed_at_drop_rpm: amb_units::rad_s_to_rpm(speed_at_drop),
            speed_at_sync_rpm: None,
            speed_loss_rpm: None,
            speed_loss_fraction: None,
            reason: Some("no spinning race or roller".into()),
        }
    } else if n_sync < sync_times.len() {
        let missing: Vec<&str> = contacts
            .iter()
            .filter(|c| c.sync_time_s.is_none())
            .map(|c| c.contact.as_str())
            .collect();
        SyncReport {
            contacts: sync_times.len(),
            synchronised: n_sync,
            last_contact: None,
            last_sync_time_s: None,
            speed_at_drop_rpm: amb_units::rad_s_to_rpm(speed_at_drop),
            speed_at_sync_rpm: None,
            speed_loss_rpm: None,
            speed_loss_fraction: None,
            reason: Some(format!(
                "not synchronised by the end of the record: {}",
                missing.join(", ")
            )),
        }
    } else {
        let (ilast, tlast) = contacts
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.sync_time_s.map(|t| (i, t)))
            .fold(
                (0usize, f64::NEG_INFINITY),
                |a, b| if b.1 > a.1 { b } else { a },
            );
        last_sync = Some((ilast, tlast));
        let w = interpolate(&rec.rotor.t_s, &rec.rotor.speed_rad_s, &[tlast])[0].abs();
        let loss = speed_at_drop - w;
        SyncReport {
            contacts: sync_times.len(),
            synchronised: n_sync,
            last_contact: Some(contacts[ilast].contact.clone()),
            last_sync_time_s: Some(tlast),
            speed_at_drop_rpm: amb_units::rad_s_to_rpm(speed_at_drop),
            speed_at_sync_rpm: Some(amb_units::rad_s_to_rpm(w)),
            speed_loss_rpm: Some(amb_units::rad_s_to_rpm(loss)),
            speed_loss_fraction: (speed_at_drop > 0.0).then(|| loss / speed_at_drop),
            reason: None,
        }
    };
    let motion = MotionReport {
        contact_fraction,
        time_in_phase_s: report::phase_times(&phases),
        whirl,
        rocking_frequency_hz: longest(motion::PhaseKind::Rocking)
            .and_then(|p| p.dominant_frequency_hz),
        bouncing_frequency_hz: longest(motion::PhaseKind::Bouncing)
            .and_then(|p| p.dominant_frequency_hz),
        phases,
        sync,
    };
    let condition = wear::condition(b, bushing, &sync_times, last_sync);

    BearingReport {
        name: info.name.clone(),
        kind: info.kind.clone(),
        clearance_m: info.clearance_m,
        contact_radius_m: info.contact_radius_m,
        spin_radius_m: info.spin_radius_m,
        units: info.units,
        bearings_per_contact: info.bearings_per_contact,
        static_load_rating_n: info.static_load_rating_n,
        dynamic_load_rating_n: info.dynamic_load_rating_n,
        allowed_displacement_m: info.allowed_displacement_m,
        samples: b.t_s.len(),
        position,
        peak,
        contacts,
        life,
        motion,
        condition,
    }
}

/// Analyse a drop. With `reference` (the report of a reference drop analysed with the
/// same settings) the L10h of each bearing and of the drop are related to it.
pub fn analyze(
    rec: &DropRecord,
    settings: &Settings,
    reference: Option<&Report>,
) -> Result<Report, String> {
    settings.validate()?;
    rec.validate()?;
    let bearings: Vec<BearingReport> = rec
        .bearings
        .iter()
        .map(|b| bearing_report(b, rec, settings, reference))
        .collect();

    let rotor = RotorReport {
        samples: rec.rotor.t_s.len(),
        initial_speed_rpm: amb_units::rad_s_to_rpm(rec.rotor.speed_rad_s[0]),
        final_speed_rpm: amb_units::rad_s_to_rpm(
            rec.rotor.speed_rad_s[rec.rotor.speed_rad_s.len() - 1],
        ),
        revolutions: loads::revolutions(&rec.rotor.t_s, &rec.rotor.speed_rad_s),
    };

    // Overall verdicts.
    let all = |f: &dyn Fn(&BearingReport) -> Option<bool>| -> Option<bool> {
        let known: Vec<bool> = bearings.iter().filter_map(f).collect();
        (!known.is_empty()).then(|| known.iter().all(|p| *p))
    };
    let static_pass = all(&|b| b.peak.pass);
    let displacement_pass = all(&|b| b.position.displacement_pass);
    let worst_load = bearings
        .iter()
        .filter_map(|b| b.peak.load_ratio_c0.map(|r| (r, b.name.clone())))
        .fold(None::<(f64, String)>, |a, b| match a {
            Some(a) if a.0 >= b.0 => Some(a),
            _ => Some(b),
        });
    let worst_dval = bearings
        .iter()
        .map(|b| (b.position.d_val, b.name.clone()))
        .fold((f64::NEG_INFINITY, String::new()), |a, b| {
            if b.0 > a.0 {
                b
            } else {
                a
            }
        });
    let critical = bearings
        .iter()
        .filter(|b| b.life.utilisation.is_some())
        .fold(None::<&BearingReport>, |a, b| match a {
            Some(a) if a.life.utilisation >= b.life.utilisation => Some(a),
            _ => Some(b),
        });
    let reference_l10h = reference.and_then(|r| r.overall.l10h_h);
    let l10h = critical.and_then(|b| b.life.l10h_h);
    let l10h_ratio = match (l10h, reference_l10h) {
        (Some(a), Some(r)) if r > 0.0 => Some(a / r),
        _ => None,
    };
    let life_reason = if critical.is_none() {
        bearings
            .iter()
            .find_map(|b| b.life.reason.clone())
            .or_else(|| Some("no life computed".into()))
    } else if reference.is_some() && l10h_ratio.is_none() {
        Some("no L10h ratio: L10h missing in this drop or in the reference".into())
    } else {
        None
    };
    let spinning: Vec<&BearingReport> = bearings
        .iter()
        .filter(|b| b.motion.sync.contacts > 0)
        .collect();
    let (last_sync_bearing, last_sync, loss, loss_frac, sync_reason) = if spinning.is_empty() {
        (
            None,
            None,
            None,
            None,
            Some("no spinning race or roller".to_string()),
        )
    } else if let Some(b) = spinning
        .iter()
        .find(|b| b.motion.sync.last_sync_time_s.is_none())
    {
        (
            None,
            None,
            None,
            None,
            Some(format!(
                "bearing `{}`: {}",
                b.name,
                b.motion
                    .sync
                    .reason
                    .as_deref()
                    .unwrap_or("not synchronised")
            )),
        )
    } else {
        let b = spinning.iter().fold(spinning[0], |a, b| {
            if b.motion.sync.last_sync_time_s > a.motion.sync.last_sync_time_s {
                b
            } else {
                a
            }
        });
        (
            Some(b.name.clone()),
            b.motion.sync.last_sync_time_s,
            b.motion.sync.speed_loss_rpm,
            b.motion.sync.speed_loss_fraction,
            None,
        )
    };
    let overall = OverallReport {
        pass: static_pass != Some(false) && displacement_pass != Some(false),
        static_pass,
        displacement_pass,
        max_load_ratio_c0: worst_load.as_ref().map(|w| w.0),
        max_load_ratio_bearing: worst_load.map(|w| w.1),
        max_d_val: worst_dval.0,
        max_d_val_bearing: worst_dval.1,
        critical_bearing: critical.map(|b| b.name.clone()),
        critical_contact: critical.and_then(|b| b.life.critical_contact.clone()),
        utilisation: critical.and_then(|b| b.life.utilisation),
        l10_mrev: critical.and_then(|b| b.life.l10_mrev),
        l10h_h: l10h,
        reference_file: reference.map(|r| r.file.clone()),
        reference_l10h_h: reference_l10h,
        l10h_ratio,
        life_reason,
        last_sync_bearing,
        last_sync_time_s: last_sync,
        speed_loss_rpm: loss,
        speed_loss_fraction: loss_frac,
        sync_reason,
    };
    Ok(Report {
        format: report::FORMAT.to_string(),
        file: rec.source.clone(),
        run: rec.run.clone(),
        settings: SettingsReport {
            dynamic_factor: settings.dynamic_factor,
            sync_tolerance: settings.sync_tolerance,
            window_s: settings.window_s,
            life_exponent: loads::BALL_BEARING_EXPONENT,
            whirl_contact_fraction: motion::WHIRL_CONTACT_FRACTION,
            rocking_contact_fraction: motion::ROCKING_CONTACT_FRACTION,
        },
        duration_s: rec.duration_s(),
        rotor,
        bearings,
        overall,
    })
}
