//! 001_… section 5 (elastomer rings in the planetary touch-down bearings, Figs. 6–12)
//! against `schuessler-2021`.

use super::data::{mean, median, CampaignOut};
use super::{not_run, Check, Verdict};
use std::path::Path;

const P: &str = "001";
/// 001_… section 5.3: accepted stiffnesses give at most 430 µm total displacement;
/// FKM lowers the force above 5e6 N/m.
const ACCEPTED_MIN_N_M: f64 = 5e6;

pub fn checks(dir: &Path) -> Vec<Check> {
    let c = match CampaignOut::load(dir) {
        Ok(c) => c,
        Err(e) => {
            return vec![not_run(
                P,
                "the elastomer study",
                "001_… section 5",
                format!("run `amb validate` (schuessler-2021): {e}"),
            )]
        }
    };
    let mut v = Vec::new();
    let at20 = |r: &&crate::campaign::runner::Outcome| (r.speed_rpm - 20000.0).abs() < 10.0;
    let reference: Vec<f64> = c
        .ok()
        .filter(|r| r.family.is_none())
        .filter(at20)
        .filter_map(|r| r.peak_force_n)
        .collect();
    let ref_l10h = mean(
        &c.ok()
            .filter(|r| r.family.is_none())
            .filter(at20)
            .filter_map(|r| r.l10h_h)
            .collect::<Vec<_>>(),
    );
    // The exemplary drop: FKM, lowest stiffness, 20 000 rpm, 0.049 m/s (Figs. 6–8).
    let id = "FKM-500000-20000rpm-v1";
    match c.analysis(id) {
        Ok(a) => {
            let sync = a["overall"]["last_sync_time_s"].as_f64();
            let first = a["bearings"][0]["motion"]["phases"][0]["kind"]
                .as_str()
                .unwrap_or("?")
                .to_string();
            let all = a["bearings"]
                .as_array()
                .map(|b| {
                    b.iter().all(|x| {
                        x["motion"]["sync"]["synchronised"] == x["motion"]["sync"]["contacts"]
                    })
                })
                .unwrap_or(false);
            let first_sync = a["bearings"]
                .as_array()
                .and_then(|b| {
                    b.iter()
                        .flat_map(|x| x["contacts"].as_array().cloned().unwrap_or_default())
                        .filter_map(|u| u["sync_time_s"].as_f64())
                        .reduce(f64::min)
                })
                .unwrap_or(f64::NAN);
            v.push(Check {
                paper: P,
                claim: "three phases: jumping with little unit acceleration, synchronisation, slow motion".into(),
                published: "0–2 s jumping, then about 1 s of synchronisation (Fig. 6)".into(),
                ours: format!(
                    "first phase {first}; first unit synchronised at {first_sync:.2} s, all by {} s{}",
                    sync.map_or("–".into(), |s| format!("{s:.2}")),
                    if all { "" } else { " (not all)" }
                ),
                tolerance: "starts bouncing; units synchronised between 0.5 and 5 s".into(),
                verdict: Verdict::of(first == "bouncing" && all && (0.5..=5.0).contains(&first_sync)),
            });
        }
        Err(e) => v.push(not_run(P, "three phases", "Fig. 6", e)),
    }
    // Whirl frequency.
    let whirl: Vec<f64> = c
        .ok()
        .filter(at20)
        .filter_map(|r| c.analysis(&r.id).ok())
        .flat_map(|a| {
            a["bearings"]
                .as_array()
                .cloned()
                .unwrap_or_default()
                .into_iter()
                .filter_map(|b| b["motion"]["whirl"]["frequency_hz"].as_f64())
        })
        .collect();
    if let Some(f) = median(&whirl) {
        v.push(Check {
            paper: P,
            claim: "the whirl stays below the first coupled rotor–stator eigenfrequency".into(),
            published: "whirl near 90 Hz (Fig. 8), below the first coupled eigenfrequency".into(),
            ours: format!(
                "median whirl frequency {f:.0} Hz over {} bearing planes at 20 000 rpm",
                whirl.len()
            ),
            tolerance: "60 … 120 Hz".into(),
            verdict: Verdict::of((60.0..=120.0).contains(&f)),
        });
    }
    // FKM against the reference over the accepted stiffness range.
    let fkm: Vec<(f64, f64)> = c
        .ok()
        .filter(at20)
        .filter(|r| r.family.as_deref() == Some("FKM"))
        .filter_map(|r| Some((r.sweep_value?, r.peak_force_n?)))
        .filter(|x| x.0 >= ACCEPTED_MIN_N_M)
        .collect();
    if let (Some(rm), false) = (mean(&reference), fkm.is_empty()) {
        let below = fkm.iter().filter(|x| x.1 < rm).count();
        let mf = mean(&fkm.iter().map(|x| x.1).collect::<Vec<_>>()).unwrap_or(f64::NAN);
        v.push(Check {
            paper: P,
            claim: "FKM rings lower the maximum force against the reference set over the accepted stiffness range (≥ 5e6 N/m)".into(),
            published: "all FKM runs above 5e6 N/m below the reference; up to −43 % (Fig. 11)".into(),
            ours: format!(
                "{below} of {} FKM runs below the reference mean {:.1} kN; FKM mean {:.1} kN ({:+.0} %)",
                fkm.len(),
                rm * 1e-3,
                mf * 1e-3,
                (mf / rm - 1.0) * 100.0
            ),
            tolerance: "at least 80 % of the runs below".into(),
            verdict: Verdict::of(below as f64 >= 0.8 * fkm.len() as f64),
        });
    }
    // Related L10h at high stiffness.
    let hi: Vec<f64> = c
        .ok()
        .filter(at20)
        .filter(|r| r.family.is_some() && r.sweep_value.is_some_and(|k| k >= 1e8))
        .filter_map(|r| r.l10h_h)
        .collect();
    if let (Some(h), Some(rl)) = (mean(&hi), ref_l10h) {
        v.push(Check {
            paper: P,
            claim: "related L10h (against the reference) above 1 at high ring stiffness".into(),
            published: "above 1 for most stiffnesses ≥ 1e8 N/m; FKM +50 % on average (Fig. 12)"
                .into(),
            ours: format!(
                "mean L10h of all rings ≥ 1e8 N/m over the reference's: {:.2}",
                h / rl
            ),
            tolerance: "> 1".into(),
            verdict: Verdict::of(h / rl > 1.0),
        });
    }
    if c.partial {
        let n = c.summary.runs.len();
        for x in &mut v {
            x.ours
                .push_str(&format!(" — partial campaign: {n} runs finished so far"));
        }
    }
    v
}
