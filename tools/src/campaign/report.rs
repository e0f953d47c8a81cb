//! The campaign report: one self-contained HTML file (`report.html`, PNG plots embedded
//! as data URLs, readable offline) with the campaign's figures against drop speed per
//! parameter set (000_… Figs. 11–14: F_max, lifetime utilisation, D_val, L10h) as
//! medians with their p10–p90 bands over each point's repeats, the points' table, the
//! ranking of the sets against the reference with its test, the table of runs with
//! each check's verdict, and the orbit and contact plots of each point's nominal drop
//! (repeat 0; the repeats' plots stay in `runs/<id>/plots/`).

use super::outcome::{CampaignSummary, Outcome, Verdict, DISPLACEMENT_CHECK, STATIC_CHECK};
use super::points::{PointSummary, VerdictShare, METRICS};
use super::spec::Campaign;
use crate::plot::{band_panels, BandPanel, BandSeries, YScale};
use crate::stats::{Distribution, MwMethod};
use base64::Engine;
use std::fmt::Write;
use std::path::{Path, PathBuf};

pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

pub(crate) fn img(path: &Path) -> Option<String> {
    let b = std::fs::read(path).ok()?;
    Some(format!(
        "<img alt=\"{}\" src=\"data:image/png;base64,{}\">",
        esc(&path.file_name()?.to_string_lossy()),
        base64::engine::general_purpose::STANDARD.encode(b)
    ))
}

pub(crate) fn num(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map(f).unwrap_or_else(|| "–".into())
}

/// One band line: label, x, median, p10, p90.
type Band = (String, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

/// A panel's bands as the plot takes them.
fn band_series(lines: &[Band]) -> Vec<BandSeries<'_>> {
    lines
        .iter()
        .map(|(label, x, med, lo, hi)| BandSeries {
            label,
            x,
            median: med,
            lo,
            hi,
        })
        .collect()
}

/// A metric's value for a figure: the summary's SI unit scaled to the figure's.
fn scale(key: &str) -> (f64, &'static str) {
    match key {
        "peak_force_n" => (1e-3, "force (kN)"),
        "max_displacement_m" => (1e6, "displacement (µm)"),
        "l10h_h" => (1.0, "L10h (h)"),
        "max_load_ratio_c0" => (1.0, "ratio"),
        "max_d_val" => (1.0, "D_val"),
        _ => (1.0, "utilisation"),
    }
}

/// The figures against drop speed: per parameter set (and starting velocity, when the
/// grid lists several) the median over each point's runs, markers at the points, the
/// p10–p90 band filled; log axes where a metric spans decades.
fn campaign_plot(c: &Campaign, s: &CampaignSummary, path: &Path) -> Result<(), String> {
    let mut lines: Vec<(String, Option<[f64; 2]>)> = Vec::new();
    for p in &s.points {
        let key = (p.set.clone(), p.initial_velocity_m_s);
        if !lines.contains(&key) {
            lines.push(key);
        }
    }
    let several_v0 = lines.iter().any(|l| l.1.is_some());
    let data: Vec<Vec<Band>> = METRICS
        .iter()
        .map(|m| {
            let (k, _) = scale(m.key);
            lines
                .iter()
                .map(|(set, v0)| {
                    let mut pts: Vec<(f64, &Distribution)> = s
                        .points
                        .iter()
                        .filter(|p| &p.set == set && p.initial_velocity_m_s == *v0)
                        .filter_map(|p| Some((p.speed_rpm, p.metric(m.key)?)))
                        .collect();
                    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                    let label = match v0 {
                        Some(v) if several_v0 => {
                            format!("{set}, v0 {:.3} m/s", v[0].hypot(v[1]))
                        }
                        _ => set.clone(),
                    };
                    (
                        label,
                        pts.iter().map(|p| p.0).collect(),
                        pts.iter().map(|p| p.1.median * k).collect(),
                        pts.iter().map(|p| p.1.p10 * k).collect(),
                        pts.iter().map(|p| p.1.p90 * k).collect(),
                    )
                })
                .collect()
        })
        .collect();
    let panels: Vec<BandPanel> = METRICS
        .iter()
        .zip(&data)
        .map(|(m, lines)| BandPanel {
            title: m.title,
            y_label: scale(m.key).1,
            y_scale: YScale::Auto,
            series: band_series(lines),
        })
        .collect();
    let n = s.points.iter().map(|p| p.ok).max().unwrap_or(0);
    band_panels(
        path,
        &format!(
            "campaign {}: median and p10–p90 over up to {n} runs per point",
            c.file.campaign.name
        ),
        "drop speed (rpm)",
        &panels,
    )?;
    Ok(())
}

/// Median of the finite values (`stats::median`).
fn median(v: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    crate::stats::median(&v).ok()
}

/// The figures against a swept value (001_… Figs. 10–12: maximum displacement, maximum
/// force and L10h related to the reference set, against the elastomer stiffness per
/// material), at the highest drop speed of the swept runs; each point the median over
/// the runs with that value (starting velocities, seeds, repeats) with its p10–p90
/// band, log y where a metric spans decades. The reference is the distribution of the
/// runs without a sweep at that speed, drawn as a level band.
fn sweep_plot(s: &CampaignSummary, label: &str, path: &Path) -> Result<bool, String> {
    let swept: Vec<&Outcome> = s
        .runs
        .iter()
        .filter(|r| r.ok && r.family.is_some())
        .collect();
    let Some(rpm) = swept.iter().map(|r| r.speed_rpm).reduce(f64::max) else {
        return Ok(false);
    };
    let at = |r: &&Outcome| (r.speed_rpm - rpm).abs() < 0.5;
    let reference: Vec<&Outcome> = s
        .runs
        .iter()
        .filter(|r| r.ok && r.family.is_none() && (r.speed_rpm - rpm).abs() < 0.5)
        .collect();
    let ref_l10h = median(reference.iter().filter_map(|r| r.l10h_h));
    let mut families: Vec<String> = swept.iter().filter_map(|r| r.family.clone()).collect();
    families.dedup();
    families.sort();
    families.dedup();
    type Getter = Box<dyn Fn(&Outcome) -> Option<f64>>;
    let figures: Vec<(&str, &str, Getter)> = vec![
        (
            "maximum displacement",
            "displacement (µm)",
            Box::new(|r| r.max_displacement_m.map(|x| x * 1e6)),
        ),
        (
            "maximum contact force",
            "force (kN)",
            Box::new(|r| r.peak_force_n.map(|x| x * 1e-3)),
        ),
        (
            "L10h related to the reference set",
            "L10h / L10h,ref",
            Box::new(move |r| Some(r.l10h_h? / ref_l10h?)),
        ),
    ];
    // Per figure and family: at each swept value the distribution over its runs.
    let dist = |v: Vec<f64>| Distribution::of(&v).ok();
    let mut data: Vec<Vec<Band>> = Vec::new();
    for (_, _, g) in &figures {
        let mut per: Vec<Band> = Vec::new();
        let mut xmin = f64::INFINITY;
        let mut xmax = f64::NEG_INFINITY;
        for fam in &families {
            let mut vals: Vec<f64> = swept
                .iter()
                .filter(|r| at(r) && r.family.as_ref() == Some(fam))
                .filter_map(|r| r.sweep_value)
                .collect();
            vals.sort_by(f64::total_cmp);
            vals.dedup();
            let mut band: Band = (fam.clone(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for &val in &vals {
                let d = dist(
                    swept
                        .iter()
                        .filter(|r| {
                            at(r) && r.family.as_ref() == Some(fam) && r.sweep_value == Some(val)
                        })
                        .filter_map(|r| g(r))
                        .filter(|x| x.is_finite())
                        .collect(),
                );
                if let Some(d) = d {
                    band.1.push(val.log10());
                    band.2.push(d.median);
                    band.3.push(d.p10);
                    band.4.push(d.p90);
                }
            }
            xmin = band.1.iter().copied().fold(xmin, f64::min);
            xmax = band.1.iter().copied().fold(xmax, f64::max);
            per.push(band);
        }
        let r = dist(
            reference
                .iter()
                .filter_map(|r| g(r))
                .filter(|x| x.is_finite())
                .collect(),
        );
        if let (Some(d), true) = (r, xmin.is_finite()) {
            per.push((
                "reference".into(),
                vec![xmin, xmax],
                vec![d.median; 2],
                vec![d.p10; 2],
                vec![d.p90; 2],
            ));
        }
        data.push(per);
    }
    let panels: Vec<BandPanel> = figures
        .iter()
        .zip(&data)
        .map(|((title, y_label, _), lines)| BandPanel {
            title,
            y_label,
            y_scale: YScale::Auto,
            series: band_series(lines),
        })
        .collect();
    band_panels(
        path,
        &format!(
            "against the swept value at {rpm:.0} rpm: median and p10–p90 over each value's runs"
        ),
        &format!("log10 {label}"),
        &panels,
    )?;
    Ok(true)
}

/// Write `out/report.html` (and `out/campaign.png`); returns the report's path.
pub fn write(c: &Campaign, s: &CampaignSummary, out: &Path) -> Result<PathBuf, String> {
    write_with_runs(c, s, out, &|id| out.join("runs").join(id))
}

/// [`write`] for runs whose folders are elsewhere (a merge: in the shards' folders);
/// `run_dir` gives a run's folder from its id.
pub fn write_with_runs(
    c: &Campaign,
    s: &CampaignSummary,
    out: &Path,
    run_dir: &dyn Fn(&str) -> PathBuf,
) -> Result<PathBuf, String> {
    let png = out.join("campaign.png");
    campaign_plot(c, s, &png)?;
    let label = c
        .file
        .sets
        .iter()
        .find_map(|x| x.sweep_label.clone())
        .unwrap_or_else(|| "swept value".into());
    let sweep_png = out.join("sweep.png");
    let sweep = if sweep_plot(s, &label, &sweep_png)? {
        format!(
            "<h2>Against {}</h2>\n{}\n",
            esc(&label),
            img(&sweep_png).unwrap_or_default()
        )
    } else {
        String::new()
    };
    let f = &c.file.campaign;
    let done: Vec<&Outcome> = s.runs.iter().filter(|r| r.ok).collect();
    let stat = VerdictShare::of(done.iter().map(|r| r.static_verdict));
    let displ = VerdictShare::of(done.iter().map(|r| r.displacement_verdict));
    let share = |v: &VerdictShare| {
        format!(
            "{} pass, {} fail, {} not checked",
            v.pass, v.fail, v.not_checked
        )
    };
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>campaign {name}</title>\n\
<style>body{{font-family:sans-serif;margin:2em;max-width:1250px}}table{{border-collapse:collapse}}\
td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}th{{background:#eee}}\
td.l{{text-align:left}}.fail{{color:#b00;font-weight:bold}}img{{max-width:100%}}</style></head><body>\n\
<h1>Campaign {name}</h1>\n<p>{desc}</p>\n<p>{n} runs in {np} points, {failed} failed to run; rig <code>{rig}</code>, \
recorded at {rate} Hz.</p>\n<h2>Verdicts</h2>\n<ul><li>static load ({stat}): {sc}</li>\n<li>displacement ({displ}): {dc}</li></ul>\n\
<h2>Against drop speed</h2>\n{img}\n{sweep}{points}{ranking}<h2>Runs</h2>\n<table>\n\
<tr><th>run</th><th>set</th><th>speed (rpm)</th><th>variation</th><th>F_max (N)</th><th>F/C0</th><th>D_val</th><th>max. displacement (µm)</th><th>utilisation</th><th>L10h (h)</th><th>static load</th><th>displacement</th></tr>\n",
        name = esc(&f.name),
        desc = esc(&f.description),
        n = s.runs.len(),
        failed = s.failed,
        np = s.points.len(),
        stat = share(&stat),
        displ = share(&displ),
        sc = esc(STATIC_CHECK),
        dc = esc(DISPLACEMENT_CHECK),
        points = points_table(&s.points),
        ranking = ranking_table(s),
        rig = esc(&f.rig.display().to_string()),
        rate = f.record_rate_hz,
        img = img(&png).unwrap_or_default(),
        sweep = sweep,
    );
    for r in &s.runs {
        let verdict = match &r.error {
            Some(e) => format!(
                "<td class=\"l\" colspan=\"2\"><span class=\"fail\">not run: {}</span></td>",
                esc(e)
            ),
            None => format!(
                "<td class=\"l\">{}</td><td class=\"l\">{}</td>",
                verdict_cell(r.static_verdict),
                verdict_cell(r.displacement_verdict)
            ),
        };
        let variation = match r.variation {
            None => "nominal".into(),
            Some(v) => format!(
                "+{:.0}°, v0 {:+.0}°, {:+.1} rpm",
                v.unbalance_phase_deg, v.v0_rotation_deg, v.speed_offset_rpm
            ),
        };
        let link = if r.repeat == 0 {
            format!("<a href=\"#{id}\">{id}</a>", id = esc(&r.id))
        } else {
            esc(&r.id)
        };
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{link}</td><td class=\"l\">{set}</td><td>{rpm:.0}</td><td class=\"l\">{variation}</td><td>{f}</td><td>{c0}</td><td>{d}</td><td>{x}</td><td>{u}</td><td>{l}</td>{verdict}</tr>",
            set = esc(&r.set),
            rpm = r.speed_rpm,
            f = num(r.peak_force_n, |x| format!("{x:.0}")),
            c0 = num(r.max_load_ratio_c0, |x| format!("{x:.3}")),
            d = num(r.max_d_val, |x| format!("{x:.1}")),
            x = num(r.max_displacement_m, |x| format!("{:.1}", x * 1e6)),
            u = num(r.utilisation, |x| format!("{x:.3e}")),
            l = num(r.l10h_h, |x| format!("{x:.3e}")),
        );
    }
    h.push_str("</table>\n<h2>Drops</h2>\n<p>The nominal drop (repeat 0) of each point; the repeats' plots are in <code>runs/&lt;id&gt;/plots/</code>.</p>\n");
    for r in s.runs.iter().filter(|r| r.repeat == 0) {
        let _ = writeln!(h, "<h3 id=\"{id}\">{id}</h3>", id = esc(&r.id));
        let dir = run_dir(&r.id).join("plots");
        for name in [
            "orbit.png",
            "contact.png",
            "units.png",
            "displacement-speed.png",
            "controller.png",
        ] {
            if let Some(i) = img(&dir.join(name)) {
                h.push_str(&i);
                h.push('\n');
            }
        }
    }
    // After loading, the page notes how many of its images decoded (a browser check,
    // tools/tests/report_browser.rs, reads it; nothing is fetched).
    h.push_str(
        "<script>addEventListener('load',()=>{const i=[...document.images];\
document.body.dataset.images=i.length;\
document.body.dataset.imagesDecoded=i.filter(x=>x.complete&&x.naturalWidth>0).length;});</script>\n",
    );
    h.push_str("</body></html>\n");
    let p = out.join("report.html");
    crate::output::write_atomic(&p, h.as_bytes()).map_err(|e| e.to_string())?;
    Ok(p)
}

fn verdict_cell(v: Verdict) -> String {
    match v {
        Verdict::Pass => "pass".into(),
        Verdict::Fail => "<span class=\"fail\">FAIL</span>".into(),
        Verdict::NotChecked => "not checked".into(),
    }
}

/// `median [p10–p90] max` of a distribution in the table's unit.
fn dist_cell(d: Option<&Distribution>, k: f64, f: impl Fn(f64) -> String) -> String {
    match d {
        None => "–".into(),
        Some(d) => format!(
            "{} [{}–{}] {}",
            f(d.median * k),
            f(d.p10 * k),
            f(d.p90 * k),
            f(d.max * k)
        ),
    }
}

fn share_cell(v: &VerdictShare) -> String {
    match v.pass_share {
        None => "not checked".into(),
        Some(x) => format!("{:.0} % of {}", 100.0 * x, v.pass + v.fail),
    }
}

/// Every point: N and, per metric, median [p10–p90] max; the checks' pass shares.
fn points_table(points: &[PointSummary]) -> String {
    let mut h = String::from(
        "<h2>Points</h2>\n<p>Per point (set × drop speed × starting velocity) over its finished runs: median [p10–p90] max.</p>\n<table>\n\
<tr><th>point</th><th>N</th><th>F_max (kN)</th><th>F/C0</th><th>D_val</th><th>utilisation</th><th>L10h (h)</th><th>max. displacement (µm)</th><th>static load pass</th><th>displacement pass</th></tr>\n",
    );
    let e3 = |x: f64| format!("{x:.2e}");
    for p in points {
        let _ = writeln!(
            h,
            "<tr class=\"point\"><td class=\"l\">{}</td><td>{}/{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&p.point),
            p.ok,
            p.runs,
            dist_cell(p.peak_force_n.as_ref(), 1e-3, |x| format!("{x:.1}")),
            dist_cell(p.max_load_ratio_c0.as_ref(), 1.0, |x| format!("{x:.3}")),
            dist_cell(p.max_d_val.as_ref(), 1.0, |x| format!("{x:.1}")),
            dist_cell(p.utilisation.as_ref(), 1.0, e3),
            dist_cell(p.l10h_h.as_ref(), 1.0, e3),
            dist_cell(p.max_displacement_m.as_ref(), 1e6, |x| format!("{x:.0}")),
            share_cell(&p.static_load),
            share_cell(&p.displacement),
        );
    }
    h.push_str("</table>\n");
    h
}

/// The ranking of the sets against the reference, per metric.
fn ranking_table(s: &CampaignSummary) -> String {
    let Some(r) = &s.ranking else {
        return String::new();
    };
    let mut h = format!(
        "<h2>Sets against the reference</h2>\n<p>Reference set <b>{}</b>. Test: {}. Rank 1: the lowest pooled median.</p>\n<table>\n\
<tr><th>metric</th><th>rank</th><th>set</th><th>pooled median</th><th>N set / ref.</th><th>median ratio [95 % CI]</th><th>Mann–Whitney p</th><th>points with p &lt; 0.05</th></tr>\n",
        esc(&r.reference),
        esc(&r.test)
    );
    for m in &r.metrics {
        for x in &m.sets {
            let (n, ratio, p) = match &x.pooled {
                None if x.set == r.reference => ("–".into(), "reference".into(), "–".into()),
                None => ("–".into(), "no common speed or value".into(), "–".into()),
                Some(c) => (
                    format!("{} / {}", c.n_set, c.n_reference),
                    c.median_ratio
                        .map(|i| format!("{:.3} [{:.3}–{:.3}]", i.estimate, i.lo, i.hi))
                        .unwrap_or_else(|| esc(c.note.as_deref().unwrap_or("–"))),
                    format!(
                        "{:.3} ({})",
                        c.mann_whitney.p_value,
                        match c.mann_whitney.method {
                            MwMethod::Exact => "exact",
                            MwMethod::Normal => "normal",
                        }
                    ),
                ),
            };
            let sig = x
                .per_point
                .iter()
                .filter(|c| c.mann_whitney.p_value < 0.05)
                .count();
            let _ = writeln!(
                h,
                "<tr class=\"rank\"><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(&m.metric),
                x.rank,
                esc(&x.set),
                num(x.pooled_median, |v| format!("{v:.4e}")),
                n,
                ratio,
                p,
                if x.set == r.reference {
                    "–".into()
                } else {
                    format!("{sig} of {}", x.per_point.len())
                }
            );
        }
    }
    h.push_str("</table>\n");
    h
}
