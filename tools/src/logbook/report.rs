//! `amb logbook report --out F.html`: one self-contained HTML file (PNG plots embedded
//! as data URLs) per logbook, with each bearing set's summary and advice, its trend
//! plots against drop number — severity (load ratio to C0 and per-drop L10 use with
//! its Miner sum), synchronisation time, whirl frequency, D_val and V_val, and the
//! friction and race-decay indicators — its flagged condition changes and its table
//! of drops.

use crate::campaign::report::{esc, img};
use crate::plot::{x_panels, Panel, PlotError, Series};
use amb_logbook::DropRow;
use amb_logbook::SetSummary;
use std::fmt::Write;
use std::path::Path;

fn num(v: Option<f64>, digits: usize) -> String {
    crate::campaign::report::num(v, |x| format!("{x:.digits$}"))
}

/// (drop numbers, values) of the rows that have `f`, NaN where they do not (a gap).
fn column(rows: &[DropRow], f: impl Fn(&DropRow) -> Option<f64>) -> (Vec<f64>, Vec<f64>) {
    rows.iter()
        .map(|r| (r.drop_number as f64, f(r).unwrap_or(f64::NAN)))
        .unzip()
}

/// The trend plot of one set as an `<img>` element (drawn into `tmp`, read back).
fn trend_img(s: &SetSummary, rows: &[DropRow], tmp: &Path) -> Result<String, PlotError> {
    let (n, ratio) = column(rows, |r| r.entry.load_ratio_c0);
    let (_, usage) = column(rows, |r| r.entry.utilisation);
    let mut sum = 0.0;
    let miner: Vec<f64> = rows
        .iter()
        .map(|r| {
            sum += r.entry.utilisation.unwrap_or(0.0);
            sum
        })
        .collect();
    let limit = vec![s.set.spec.dynamic_factor; n.len()];
    let (_, sync) = column(rows, |r| r.entry.sync_time_s.map(|t| t * 1e3));
    let (_, whirl) = column(rows, |r| r.entry.whirl_frequency_hz);
    let (_, dval) = column(rows, |r| Some(r.entry.d_val));
    let (_, vval) = column(rows, |r| Some(r.entry.v_val));
    let (_, mu) = column(rows, |r| r.entry.friction_coefficient);
    let (_, decay) = column(rows, |r| r.entry.race_decay_rate_1_s);
    let panels = [
        Panel {
            title: "peak load per bearing / C0",
            y_label: "load ratio (-)",
            series: vec![
                Series {
                    label: "drop",
                    t_s: &n,
                    v: &ratio,
                },
                Series {
                    label: "dynamic limit",
                    t_s: &n,
                    v: &limit,
                },
            ],
        },
        Panel {
            title: "L10 use: per drop and cumulative (Miner sum)",
            y_label: "utilisation (-)",
            series: vec![
                Series {
                    label: "per drop",
                    t_s: &n,
                    v: &usage,
                },
                Series {
                    label: "cumulative",
                    t_s: &n,
                    v: &miner,
                },
            ],
        },
        Panel {
            title: "synchronisation time",
            y_label: "t_sync (ms)",
            series: vec![Series {
                label: "sync",
                t_s: &n,
                v: &sync,
            }],
        },
        Panel {
            title: "whirl frequency (longest whirl phase)",
            y_label: "frequency (Hz)",
            series: vec![Series {
                label: "whirl",
                t_s: &n,
                v: &whirl,
            }],
        },
        Panel {
            title: "D_val",
            y_label: "D_val (-)",
            series: vec![Series {
                label: "D_val",
                t_s: &n,
                v: &dval,
            }],
        },
        Panel {
            title: "V_val",
            y_label: "V_val (1/s)",
            series: vec![Series {
                label: "V_val",
                t_s: &n,
                v: &vval,
            }],
        },
        Panel {
            title: "friction coefficient identified in the slip phase",
            y_label: "mu (-)",
            series: vec![Series {
                label: "mu",
                t_s: &n,
                v: &mu,
            }],
        },
        Panel {
            title: "race-speed decay rate after synchronisation",
            y_label: "decay (1/s)",
            series: vec![Series {
                label: "decay",
                t_s: &n,
                v: &decay,
            }],
        },
    ];
    let title = format!(
        "{} / {} / serial {}",
        s.set.spec.rig, s.set.spec.bearing, s.set.spec.serial
    );
    x_panels(
        tmp,
        &title,
        "drop number on this bearing set",
        &panels,
        None,
    )?;
    img(tmp).ok_or_else(|| PlotError {
        path: tmp.to_path_buf(),
        what: "cannot read the plot back".into(),
    })
}

/// The report of `sets` (summary and rows of each) as HTML; `tmp_png` is a scratch
/// path for the plots.
pub fn html(
    logbook: &Path,
    sets: &[(SetSummary, Vec<DropRow>)],
    tmp_png: &Path,
) -> Result<String, PlotError> {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>Bearing logbook {}</title>\
         <style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}\
         td,th{{border:1px solid #bbb;padding:2px 6px;text-align:right}}\
         .advice{{color:#b00;font-weight:bold}}img{{max-width:100%}}</style></head><body>\
         <h1>Bearing logbook</h1><p>{}</p>",
        esc(&logbook.display().to_string()),
        esc(&logbook.display().to_string())
    );
    if sets.is_empty() {
        h.push_str("<p>No bearing set in this logbook yet.</p>");
    }
    for (s, rows) in sets {
        let set = &s.set;
        let _ = write!(
            h,
            "<h2>{} / {} — serial {}</h2><p>installed {}{}; {} drops; cumulative utilisation {:.4} of {} \
             ({} drops without an L10 use); {} above C0, {} above the dynamic limit {} × C0; \
             drops left by count {}, by utilisation {}</p>",
            esc(&set.spec.rig),
            esc(&set.spec.bearing),
            esc(&set.spec.serial),
            esc(&set.spec.installed_utc),
            set.replaced_utc
                .as_ref()
                .map_or(String::new(), |r| format!(", replaced {}", esc(r))),
            s.drops,
            s.utilisation_sum,
            set.spec.utilisation_limit,
            s.drops_without_utilisation,
            s.above_c0,
            s.above_dynamic_limit,
            set.spec.dynamic_factor,
            s.remaining_drops_by_count
                .map_or_else(|| "–".into(), |v| v.to_string()),
            num(s.remaining_drops_by_utilisation, 1)
        );
        for a in &s.advice {
            let _ = write!(h, "<p class=\"advice\">{}</p>", esc(a));
        }
        if s.flags.is_empty() {
            h.push_str("<p>No condition change flagged.</p>");
        } else {
            h.push_str("<h3>Condition changes</h3><ul>");
            for f in &s.flags {
                let _ = write!(
                    h,
                    "<li>drop {} ({}): {} = {:.6} — {}</li>",
                    f.drop_number,
                    esc(&f.record_path),
                    f.change.indicator.name(),
                    f.change.value,
                    esc(&f.statistic)
                );
            }
            h.push_str("</ul>");
        }
        h.push_str(&trend_img(s, rows, tmp_png)?);
        h.push_str(
            "<table><tr><th>drop</th><th>record</th><th>time</th><th>speed (rpm)</th><th>load / C0</th>\
             <th>L10 use</th><th>D_val</th><th>V_val (1/s)</th><th>t_sync (ms)</th><th>mu</th>\
             <th>decay (1/s)</th><th>whirl (Hz)</th><th>verdict</th></tr>",
        );
        for r in rows {
            let e = &r.entry;
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.0}</td><td>{}</td><td>{}</td><td>{:.1}</td>\
                 <td>{:.0}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                r.drop_number,
                esc(&e.record_path),
                esc(&e.record_time_utc),
                e.speed_rpm,
                num(e.load_ratio_c0, 3),
                e.utilisation.map_or_else(|| "–".into(), |u| format!("{u:.3e}")),
                e.d_val,
                e.v_val,
                num(e.sync_time_s.map(|t| t * 1e3), 1),
                num(e.friction_coefficient, 3),
                num(e.race_decay_rate_1_s, 3),
                num(e.whirl_frequency_hz, 1),
                esc(&e.verdict)
            );
        }
        h.push_str("</table>");
    }
    h.push_str("</body></html>\n");
    Ok(h)
}
