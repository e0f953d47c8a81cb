//! 000_… section 7 (the 35 released drops of the flywheel test rig, Table 2, Figs.
//! 8–14) against `quurck-2017`.

use super::data::{mean, spearman, speed_at, CampaignOut};
use super::{not_run, Check, Verdict};
use std::path::Path;

const P: &str = "000";
const SETS: [&str; 5] = ["reference", "2U", "0.5U", "10v0", "mu0.1"];

/// The upper bearing's rotor-centre speed, m/s, averaged over `window` samples, largest
/// value in the first `until_s` seconds after the trigger.
pub fn max_translational_speed(
    rep: &rig_io::recorder::replay::Replay,
    bearing: usize,
    window: usize,
    until_s: f64,
) -> Option<f64> {
    let t0 = crate::replay_severity::trigger_time_s(rep);
    let tr: Vec<_> = rep
        .truth
        .iter()
        .filter(|x| x.t_s >= t0 && x.t_s <= t0 + until_s)
        .collect();
    let mut best: Option<f64> = None;
    for k in window..tr.len() {
        let (a, b) = (tr[k - window], tr[k]);
        let dx = b.x_m.get(bearing)? - a.x_m.get(bearing)?;
        let dy = b.y_m.get(bearing)? - a.y_m.get(bearing)?;
        let v = dx.hypot(dy) / (b.t_s - a.t_s);
        if v.is_finite() {
            best = Some(best.map_or(v, |m: f64| m.max(v)));
        }
    }
    best
}

pub fn checks(dir: &Path) -> Vec<Check> {
    let c = match CampaignOut::load(dir) {
        Ok(c) => c,
        Err(e) => {
            return vec![not_run(
                P,
                "the 35-drop study",
                "000_… section 7",
                format!("run `amb validate` (quurck-2017): {e}"),
            )]
        }
    };
    let mut v = Vec::new();
    let fmax = |set: &str| -> (Vec<f64>, Vec<f64>) {
        let mut r: Vec<(f64, f64)> = c
            .ok()
            .filter(|r| r.set == set)
            .filter_map(|r| Some((r.speed_rpm, r.peak_force_n?)))
            .collect();
        r.sort_by(|a, b| a.0.total_cmp(&b.0));
        r.into_iter().unzip()
    };
    // F_max against drop speed.
    let mut rising = 0;
    let mut rhos = Vec::new();
    for s in SETS {
        let (x, y) = fmax(s);
        if let Some(rho) = spearman(&x, &y) {
            rhos.push(format!("{s} {rho:+.2}"));
            if rho > 0.0 {
                rising += 1;
            }
        }
    }
    v.push(Check {
        paper: P,
        claim: "F_max rises with the drop speed".into(),
        published: "\"in almost every simulation set\" (Fig. 11)".into(),
        ours: format!("Spearman ρ(F_max, speed) per set: {}", rhos.join(", ")),
        tolerance: "ρ > 0 in at least 4 of 5 sets".into(),
        verdict: Verdict::of(rising >= 4),
    });
    // Ranking of the unbalance sets.
    let means: Vec<(&str, f64)> = SETS
        .iter()
        .filter_map(|s| Some((*s, mean(&fmax(s).1)?)))
        .collect();
    let get = |s: &str| means.iter().find(|m| m.0 == s).map(|m| m.1);
    let txt = means
        .iter()
        .map(|(s, m)| format!("{s} {:.1} kN", m * 1e-3))
        .collect::<Vec<_>>()
        .join(", ");
    if let (Some(u2), Some(u05), Some(r), Some(v10), Some(mu)) = (
        get("2U"),
        get("0.5U"),
        get("reference"),
        get("10v0"),
        get("mu0.1"),
    ) {
        v.push(Check {
            paper: P,
            claim: "set 2U gives the highest loads, 0.5U the lowest (μ = 0.15 sets)".into(),
            published: "Fig. 11".into(),
            ours: format!("mean F_max over the 7 speeds: {txt}"),
            tolerance: "2U highest and 0.5U lowest of reference, 2U, 0.5U, 10v0".into(),
            verdict: Verdict::of(u2 >= r.max(u05).max(v10) && u05 <= r.min(u2).min(v10)),
        });
        let others = (r + u2 + u05 + v10) / 4.0;
        let ratio = mu / others;
        v.push(Check {
            paper: P,
            claim: "μ = 0.1 lowers F_max by roughly half".into(),
            published: "−50 % against the average of the other sets (section 7)".into(),
            ours: format!(
                "{:+.0} % ({:.1} kN against {:.1} kN)",
                (ratio - 1.0) * 100.0,
                mu * 1e-3,
                others * 1e-3
            ),
            tolerance: "−30 … −70 %".into(),
            verdict: Verdict::of((0.3..=0.7).contains(&ratio)),
        });
    }
    // The reference drop from 20 000 rpm (Figs. 8–10).
    let id = "reference-20000rpm";
    match c.record(id) {
        Ok(rep) => {
            let w0 = speed_at(&rep, 0.0);
            let w1 = speed_at(&rep, 1.0);
            let w10 = speed_at(&rep, 9.99);
            if let (Some(w0), Some(w1), Some(w10)) = (w0, w1, w10) {
                let loss1 = 1.0 - w1 / w0;
                v.push(Check {
                    paper: P,
                    claim: "the rotor loses speed in the first second while the units synchronise (reference, 20 000 rpm)".into(),
                    published: "7 % in 1 s".into(),
                    ours: format!("{:.1} % in 1 s", loss1 * 100.0),
                    tolerance: "4 … 10 %".into(),
                    verdict: Verdict::of((0.04..=0.10).contains(&loss1)),
                });
                let loss9 = 1.0 - w10 / w1;
                v.push(Check {
                    paper: P,
                    claim: "after synchronisation rotor and units slow down slowly".into(),
                    published: "3 % in the next 9 s".into(),
                    ours: format!("{:.1} % from 1 s to 10 s", loss9 * 100.0),
                    tolerance: "1.5 … 4.5 %".into(),
                    verdict: Verdict::of((0.015..=0.045).contains(&loss9)),
                });
            }
            // 2.5 ms (5 samples at 2 kHz) follows an 80 Hz whirl (a fifth of its period)
            // and smooths the 0.1 ms impacts; 10 ms is shown beside it.
            if let (Some(v5), Some(v20)) = (
                max_translational_speed(&rep, 1, 5, 3.0),
                max_translational_speed(&rep, 1, 20, 3.0),
            ) {
                v.push(Check {
                    paper: P,
                    claim: "highest translational speeds in the friction phase".into(),
                    published: "around 0.2 m/s (Fig. 9)".into(),
                    ours: format!("{v5:.2} m/s (upper plane, largest 2.5 ms mean in the first 3 s; {v20:.2} m/s over 10 ms)"),
                    tolerance: "0.1 … 0.4 m/s (2.5 ms mean)".into(),
                    verdict: Verdict::of((0.1..=0.4).contains(&v5)),
                });
            }
        }
        Err(e) => v.push(not_run(
            P,
            "speed loss, translational speed",
            "Figs. 8–10",
            e,
        )),
    }
    match c.analysis(id) {
        Ok(a) => {
            let dirs: Vec<String> = a["bearings"]
                .as_array()
                .map(|b| {
                    b.iter()
                        .map(|x| {
                            x["motion"]["whirl"]["direction"]
                                .as_str()
                                .unwrap_or("none")
                                .to_string()
                        })
                        .collect()
                })
                .unwrap_or_default();
            v.push(Check {
                paper: P,
                claim: "the friction drives a backward whirl".into(),
                published: "clockwise backward whirl (Fig. 8)".into(),
                ours: format!("whirl per bearing: {}", dirs.join(", ")),
                tolerance: "backward in both planes".into(),
                verdict: Verdict::of(!dirs.is_empty() && dirs.iter().all(|d| d == "backward")),
            });
        }
        Err(e) => v.push(not_run(P, "backward whirl", "Fig. 8", e)),
    }
    v
}
