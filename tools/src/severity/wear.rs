//! Indicators of a backup bearing's condition, compared drop by drop in the logbook
//! (amb-logbook `condition`): the friction coefficient identified in the coast-down's
//! slip phase and the decay rate of the race speed once it has synchronised.
//!
//! - **Friction coefficient** μ̂ = ∫|F_t| dt / ∫F_n dt over the samples in contact
//!   before each contact synchronises (while its race or roller still slips on the
//!   rotor surface, so that the tangential force is the Coulomb friction μ·F_n of the
//!   contact law, 000_… section 4); a contact that never synchronises slips through the
//!   whole record and counts all of it. A planetary bearing sums its units, each up to
//!   its own synchronisation. Worn races and degraded
//!   lubrication raise it (Janse van Rensburg's D_val correlation, 000_… 6.1, is
//!   explained by "the continuous growing of inner friction inside the bearing").
//! - **Race-speed decay rate** λ̂ = −d ln|ω| / dt, the least-squares slope of ln|ω| of
//!   the contact that synchronised last, after its synchronisation: the rate at which
//!   the race and rotor coast down together, which the bearing's drag sets.

use super::record::BearingSeries;
use serde::Serialize;

/// Fewest samples (and shortest span, s) of a decay-rate fit.
pub const MIN_DECAY_SAMPLES: usize = 20;
pub const MIN_DECAY_SPAN_S: f64 = 0.05;

/// Why an indicator has no value (its text is the report's `*_reason`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Unavailable {
    #[error("the record has no tangential contact force (a controller record carries normal forces only)")]
    NoTangentialForce,
    #[error("no contact before the synchronisation")]
    NoSlipContact,
    #[error("{samples} samples over {span_s:.3} s after the synchronisation (a fit needs {MIN_DECAY_SAMPLES} over {MIN_DECAY_SPAN_S} s)")]
    ShortDecay { samples: usize, span_s: f64 },
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConditionReport {
    /// μ̂ of the slip phase (dimensionless).
    pub friction_coefficient: Option<f64>,
    pub friction_reason: Option<String>,
    /// λ̂ after synchronisation, 1/s.
    pub race_decay_rate_1_s: Option<f64>,
    pub decay_reason: Option<String>,
}

/// ∫|F_t| dt and ∫F_n dt (rectangle rule on the sample times) over samples with
/// F_n > 0 and t < `until_s`.
fn friction_integrals(t: &[f64], fn_n: &[f64], ft_n: &[f64], until_s: f64) -> (f64, f64) {
    let n = t.len().min(fn_n.len()).min(ft_n.len());
    let (mut num, mut den) = (0.0, 0.0);
    for i in 1..n {
        let dt = t[i] - t[i - 1];
        if t[i] >= until_s || dt <= 0.0 || fn_n[i] <= 0.0 {
            continue;
        }
        num += ft_n[i].abs() * dt;
        den += fn_n[i] * dt;
    }
    (num, den)
}

/// μ̂ of the bearing `b`; `sync_s[k]` ends the slip phase of contact k (in the order
/// of `b.contacts()`; missing or `None`: the contact slips through the whole record).
pub fn friction_coefficient(b: &BearingSeries, sync_s: &[Option<f64>]) -> Result<f64, Unavailable> {
    let until = |k: usize| sync_s.get(k).copied().flatten().unwrap_or(f64::INFINITY);
    let (mut num, mut den) = (0.0, 0.0);
    let mut any_tangential = false;
    if b.units.is_empty() {
        any_tangential |= b.tangential_force_n.iter().any(|f| *f != 0.0);
        let (a, c) = friction_integrals(&b.t_s, &b.normal_force_n, &b.tangential_force_n, until(0));
        num += a;
        den += c;
    } else {
        for (k, u) in b.units.iter().enumerate() {
            any_tangential |= u.tangential_force_n.iter().any(|f| *f != 0.0);
            let (a, c) =
                friction_integrals(&u.t_s, &u.normal_force_n, &u.tangential_force_n, until(k));
            num += a;
            den += c;
        }
    }
    if !any_tangential {
        return Err(Unavailable::NoTangentialForce);
    }
    if den <= 0.0 {
        return Err(Unavailable::NoSlipContact);
    }
    Ok(num / den)
}

/// λ̂ from the speed series `w` at times `t` after `from_s`.
pub fn decay_rate(t: &[f64], w: &[f64], from_s: f64) -> Result<f64, Unavailable> {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(w)
        .filter(|(ti, wi)| **ti >= from_s && wi.abs() > 0.0 && wi.is_finite())
        .map(|(ti, wi)| (*ti, wi.abs().ln()))
        .collect();
    let span = match (pts.first(), pts.last()) {
        (Some(a), Some(b)) => b.0 - a.0,
        _ => 0.0,
    };
    if pts.len() < MIN_DECAY_SAMPLES || span < MIN_DECAY_SPAN_S {
        return Err(Unavailable::ShortDecay {
            samples: pts.len(),
            span_s: span,
        });
    }
    let n = pts.len() as f64;
    let mt = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mt) * (p.0 - mt)).sum();
    Ok(-sxy / sxx)
}

/// The condition indicators of `b`: `contact_sync[k]` is the synchronisation time of
/// contact k (empty for a bushing), `last` the index and time of the contact that
/// synchronised last when all did.
pub fn condition(
    b: &BearingSeries,
    bushing: bool,
    contact_sync: &[Option<f64>],
    last: Option<(usize, f64)>,
) -> ConditionReport {
    let (friction, friction_reason) = match friction_coefficient(b, contact_sync) {
        Ok(m) => (Some(m), None),
        Err(e) => (None, Some(e.to_string())),
    };
    let (decay, decay_reason) = if bushing {
        (None, Some("a bushing has no spinning part".to_string()))
    } else {
        match last {
            None => (
                None,
                Some("not synchronised by the end of the record".to_string()),
            ),
            Some((i, ts)) => {
                let contacts = b.contacts();
                match contacts.get(i) {
                    Some(c) => match decay_rate(c.t_s, c.speed_rad_s, ts) {
                        Ok(l) => (Some(l), None),
                        Err(e) => (None, Some(e.to_string())),
                    },
                    None => (None, Some("no such contact".to_string())),
                }
            }
        }
    };
    ConditionReport {
        friction_coefficient: friction,
        friction_reason,
        race_decay_rate_1_s: decay,
        decay_reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decay_rate_of_an_exponential_coast_down() {
        let t: Vec<f64> = (0..500).map(|i| i as f64 * 1e-3).collect();
        let w: Vec<f64> = t.iter().map(|t| 600.0 * (-0.8 * t).exp()).collect();
        let l = decay_rate(&t, &w, 0.1).unwrap();
        assert!((l - 0.8).abs() < 1e-9, "{l}");
        assert!(decay_rate(&t, &w, 0.49).is_err());
    }

    #[test]
    fn friction_integrals_give_the_coulomb_coefficient_of_the_slip_phase() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 1e-3).collect();
        let f: Vec<f64> = t
            .iter()
            .map(|t| if *t < 0.05 { 100.0 + 1e3 * t } else { 50.0 })
            .collect();
        // μ = 0.15 while slipping, rolling resistance 0.002 after t = 0.05 s.
        let ft: Vec<f64> = t
            .iter()
            .zip(&f)
            .map(|(t, f)| if *t < 0.05 { -0.15 * f } else { 0.002 * f })
            .collect();
        let (a, b) = friction_integrals(&t, &f, &ft, 0.05);
        assert!((a / b - 0.15).abs() < 1e-12);
    }
}
