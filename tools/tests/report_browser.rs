//! The campaign report renders in a real browser: headless Chromium loads the
//! quickstart campaign's `report.html` from disk (no network) and every embedded plot
//! decodes (the page counts its decoded images on `load`); a report with one corrupted
//! plot counts one fewer, so the check can fail. scripts/test-all.sh installs chromium.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn browser() -> PathBuf {
    for b in ["chromium", "chromium-browser", "google-chrome"] {
        if let Ok(o) = Command::new("sh")
            .args(["-c", &format!("command -v {b}")])
            .output()
        {
            let p = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if o.status.success() && !p.is_empty() {
                return PathBuf::from(p);
            }
        }
    }
    panic!("no chromium found: scripts/test-all.sh installs the `chromium` package");
}

/// (images, decoded images) as the loaded page counts them.
fn decoded(html: &Path) -> (usize, usize) {
    let profile = html.with_extension("profile");
    let o = Command::new(browser())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--virtual-time-budget=20000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", html.display()))
        .output()
        .expect("run chromium");
    let dom = String::from_utf8_lossy(&o.stdout);
    let body = dom
        .find("<body")
        .map(|i| &dom[i..dom[i..].find('>').map_or(dom.len(), |j| i + j)])
        .unwrap_or_else(|| {
            panic!(
                "no <body> in the DOM: {}",
                String::from_utf8_lossy(&o.stderr)
            )
        });
    let attr = |name: &str| -> usize {
        let k = format!("{name}=\"");
        let i = body
            .find(&k)
            .unwrap_or_else(|| panic!("no {name} in {body}"))
            + k.len();
        body[i..].split('"').next().unwrap().parse().unwrap()
    };
    (attr("data-images"), attr("data-images-decoded"))
}

#[test]
fn the_campaign_report_renders_in_headless_chromium() {
    let out = std::env::temp_dir().join(format!("amb-report-browser-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(env!("CARGO_BIN_EXE_amb"))
        .current_dir(root())
        .args([
            "campaign",
            "configs/campaigns/quickstart.toml",
            "--jobs",
            "2",
            "--json",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = out.join("report.html").canonicalize().unwrap();
    // The campaign figure and 4 plots for each of the 4 drops.
    assert_eq!(decoded(&html), (17, 17));

    // The same page with one plot's PNG data broken: the browser cannot decode it.
    let text = std::fs::read_to_string(&html).unwrap();
    let key = "data:image/png;base64,iVBORw0KGgo";
    assert!(text.contains(key));
    let broken = out.join("broken.html");
    std::fs::write(
        &broken,
        text.replacen(key, "data:image/png;base64,AAAAAAAAAAAA", 1),
    )
    .unwrap();
    assert_eq!(decoded(&broken), (17, 16));
    let _ = std::fs::remove_dir_all(&out);
}
