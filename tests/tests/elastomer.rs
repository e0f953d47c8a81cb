//! Elastomer damper rings (001_… sections 3–4): the Prony model in the time domain
//! against its closed form, the Prony fit against known parameters, the shipped
//! FKM/VMQ/EPDM material files against the behaviour 001_… describes for Fig. 2 and 3,
//! eq. 10, and material-file errors.
//!
//! Run with `--release` (the time-domain sweep takes ~10⁷ RK4 steps a material).

use plant_model::config::workspace_config;
use plant_model::elastomer::{fit_prony, ring_geometry_factor, tau_grid, Material, PronySeries};
use std::f64::consts::PI;

const MATERIALS: [&str; 3] = ["fkm", "vmq", "epdm"];

fn load(name: &str) -> Material {
    let path = workspace_config(&format!("materials/{name}.toml"));
    Material::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn w(f: f64) -> f64 {
    2.0 * PI * f
}

/// Drive x = X sin(ωt) through the internal-state model (RK4 on `state_rates`, step
/// ≤ τ_min/4 and ≤ T/200, a whole number of steps per period), start from rest, wait
/// 14 τ_max (and at least 3 periods) for the transient, then least-squares fit
/// F = a sin ωt + b cos ωt + c over 4 whole periods. Returns (E′, E″) = (a, b)/(g X).
fn simulated_modulus(p: &PronySeries, g: f64, f: f64) -> (f64, f64) {
    let amp = 1e-5;
    let omega = w(f);
    let period = 1.0 / f;
    let tau_min = p
        .terms
        .iter()
        .map(|t| t.tau_s)
        .fold(f64::INFINITY, f64::min);
    let tau_max = p.terms.iter().map(|t| t.tau_s).fold(0.0, f64::max);
    let per_period = ((period / (tau_min / 4.0)).ceil() as usize).max(200);
    let dt = period / per_period as f64;
    let settle = ((14.0 * tau_max / period).ceil() as usize).max(3);
    let n = p.state_count();
    let (mut s, mut tmp) = (vec![0.0; n], vec![0.0; n]);
    let (mut k1, mut k2, mut k3, mut k4) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let x = |t: f64| amp * (omega * t).sin();
    // Normal equations of the 3-parameter sine fit.
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for i in 0..(settle + 4) * per_period {
        let t = i as f64 * dt;
        p.state_rates(x(t), &s, &mut k1);
        for j in 0..n {
            tmp[j] = s[j] + 0.5 * dt * k1[j];
        }
        p.state_rates(x(t + 0.5 * dt), &tmp, &mut k2);
        for j in 0..n {
            tmp[j] = s[j] + 0.5 * dt * k2[j];
        }
        p.state_rates(x(t + 0.5 * dt), &tmp, &mut k3);
        for j in 0..n {
            tmp[j] = s[j] + dt * k3[j];
        }
        p.state_rates(x(t + dt), &tmp, &mut k4);
        for j in 0..n {
            s[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
        if i >= settle * per_period {
            let t1 = t + dt;
            let force = p.force(g, x(t1), &s);
            let (sn, cs) = (omega * t1).sin_cos();
            let basis = [sn, cs, 1.0];
            for r in 0..3 {
                for c in 0..3 {
                    ata[r][c] += basis[r] * basis[c];
                }
                atb[r] += basis[r] * force;
            }
        }
    }
    let sol = solve3(ata, atb);
    (sol[0] / (g * amp), sol[1] / (g * amp))
}

/// Cramer's rule for the 3×3 normal equations.
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    let mut x = [0.0; 3];
    for (c, xc) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][c] = b[r];
        }
        *xc = det(m) / d;
    }
    x
}

#[test]
fn time_domain_prony_element_reproduces_its_closed_form() {
    // A ring of 001_…'s stiffest geometry (bearing width 8 mm, height 0.5 mm).
    let g = ring_geometry_factor(0.0285, 8e-3, 0.5e-3);
    for name in MATERIALS {
        let p = load(name).prony();
        for f in [1.0, 10.0, 100.0, 1e3, 1e4] {
            let (e1, e2) = simulated_modulus(&p, g, f);
            let (c1, c2) = (p.storage_modulus(w(f)), p.loss_modulus(w(f)));
            let err_mag = e1.hypot(e2) / c1.hypot(c2) - 1.0;
            let err_tan = (e2 / e1) / (c2 / c1) - 1.0;
            println!(
                "{name} {f:>7} Hz: |E*| sim {:.4e} closed {:.4e} ({:+.2e}), tan δ sim {:.4} closed {:.4} ({:+.2e})",
                e1.hypot(e2),
                c1.hypot(c2),
                err_mag,
                e2 / e1,
                c2 / c1,
                err_tan
            );
            assert!(err_mag.abs() < 0.01, "{name} {f} Hz: |E*| off by {err_mag}");
            assert!(
                err_tan.abs() < 0.01,
                "{name} {f} Hz: tan δ off by {err_tan}"
            );
        }
    }
}

#[test]
fn held_step_force_relaxes_like_eq5() {
    // 001_… eq. 5 in the time domain: a held deflection relaxes as E(t).
    let p = load("fkm").prony();
    let g = ring_geometry_factor(0.0285, 8e-3, 0.5e-3);
    let x = 2e-5;
    let mut s = vec![0.0; p.state_count()];
    assert!((p.force(g, x, &s) / (p.instantaneous_stiffness(g) * x) - 1.0).abs() < 1e-12);
    let mut t = 0.0;
    for _ in 0..60 {
        let dt = 1e-6 * 1.3f64.powi((t * 1e6) as i32 % 7);
        p.advance_exact(x, dt, &mut s);
        t += dt;
        let e = p.force(g, x, &s) / (g * x);
        assert!((e / p.relaxation(t) - 1.0).abs() < 1e-10, "t = {t}");
    }
    p.advance_exact(x, 100.0, &mut s);
    assert!((p.force(g, x, &s) / (g * p.e_inf_pa * x) - 1.0).abs() < 1e-12);
}

#[test]
fn fit_recovers_known_parameters() {
    // A known, FKM-like series on the shipped grid; E′ and η sampled 4 per decade over
    // 1 Hz–10 kHz only (the grid reaches half a decade beyond on both sides).
    let taus = tau_grid(0.3, 3e4, 2);
    let e_k: Vec<f64> = (0..taus.len())
        .map(|k| 5e5 * 2.2f64.powi(k as i32) * (1.0 + 0.3 * (k as f64).sin()))
        .collect();
    let truth = PronySeries::from_slices(6.5e6, &e_k, &taus);
    let freqs: Vec<f64> = (0..17).map(|i| 10f64.powf(i as f64 / 4.0)).collect();
    let e1: Vec<f64> = freqs.iter().map(|&f| truth.storage_modulus(w(f))).collect();
    let eta: Vec<f64> = freqs.iter().map(|&f| truth.loss_factor(w(f))).collect();
    let fit = fit_prony(&freqs, &e1, &eta, &taus).unwrap();
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    let mut worst = rel(fit.e_inf_pa, truth.e_inf_pa);
    assert!(worst < 0.01, "E∞ {} vs {}", fit.e_inf_pa, truth.e_inf_pa);
    for (k, (a, b)) in fit.terms.iter().zip(&truth.terms).enumerate() {
        assert_eq!(a.tau_s, b.tau_s);
        assert!(
            rel(a.e_pa, b.e_pa) < 0.01,
            "E_{k}: {} vs {}",
            a.e_pa,
            b.e_pa
        );
        worst = worst.max(rel(a.e_pa, b.e_pa));
    }
    println!("largest relative parameter error {worst:.2e}");
}

/// E′ rise, loss-factor peak (position, height, interior?) over 1 Hz–10 kHz.
struct Sweep {
    e1_1hz: f64,
    rise: f64,
    peak_hz: f64,
    peak: f64,
    interior_peak: bool,
    eta_ends: (f64, f64),
    monotone: bool,
}

fn sweep(p: &PronySeries) -> Sweep {
    let n = 400;
    let fs: Vec<f64> = (0..=n)
        .map(|i| 10f64.powf(4.0 * i as f64 / n as f64))
        .collect();
    let eta: Vec<f64> = fs.iter().map(|&f| p.loss_factor(w(f))).collect();
    let (im, peak) = eta
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |a, (i, &v)| if v > a.1 { (i, v) } else { a });
    let ends = (eta[0], eta[n]);
    Sweep {
        e1_1hz: p.storage_modulus(w(1.0)),
        rise: p.storage_modulus(w(1e4)) / p.storage_modulus(w(1.0)),
        peak_hz: fs[im],
        peak,
        interior_peak: im > 0 && im < n && peak > 1.1 * ends.0.max(ends.1),
        eta_ends: ends,
        monotone: eta.windows(2).all(|v| v[1] >= v[0] - 1e-4),
    }
}

#[test]
fn shipped_materials_behave_as_001_fig2_and_fig3() {
    let [fkm, vmq, epdm] = MATERIALS.map(|m| sweep(&load(m).prony()));
    for (name, s) in MATERIALS.iter().zip([&fkm, &vmq, &epdm]) {
        println!(
            "{name}: E'(1 Hz) {:.3e} Pa, rise 1 Hz→10 kHz ×{:.1}, η max {:.3} at {:.0} Hz (interior {}), η(1 Hz) {:.3}, η(10 kHz) {:.3}",
            s.e1_1hz, s.rise, s.peak, s.peak_hz, s.interior_peak, s.eta_ends.0, s.eta_ends.1
        );
    }
    // Fig. 2: similar at low frequency (< 100 % apart); FKM rises by more than two
    // decades, VMQ by less than one.
    let lo = [fkm.e1_1hz, vmq.e1_1hz, epdm.e1_1hz];
    let spread =
        lo.iter().cloned().fold(0.0, f64::max) / lo.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread < 2.0, "low-frequency E′ spread ×{spread}");
    assert!(fkm.rise > 100.0, "FKM rises ×{}", fkm.rise);
    assert!(vmq.rise < 10.0, "VMQ rises ×{}", vmq.rise);
    // Fig. 3: FKM and EPDM have a peak, FKM's lower in frequency and higher.
    assert!(
        fkm.interior_peak,
        "FKM has no loss-factor peak in 1 Hz–10 kHz"
    );
    assert!(
        epdm.interior_peak,
        "EPDM has no loss-factor peak in 1 Hz–10 kHz"
    );
    assert!(
        fkm.peak_hz < epdm.peak_hz,
        "FKM peak {} Hz vs EPDM {} Hz",
        fkm.peak_hz,
        epdm.peak_hz
    );
    assert!(
        fkm.peak > epdm.peak,
        "FKM peak {} vs EPDM {}",
        fkm.peak,
        epdm.peak
    );
    // Section 6: FKM has the highest loss factor, VMQ no peak ("nearly no change").
    assert!(fkm.peak > vmq.peak);
    assert!(
        vmq.monotone && !vmq.interior_peak,
        "VMQ loss factor has a peak"
    );
    assert!(
        vmq.eta_ends.0 > 0.05 && vmq.peak < 0.3,
        "VMQ loss factor {:?} not low",
        vmq.eta_ends
    );
}

#[test]
fn shipped_prony_reproduces_its_master_curve() {
    for name in MATERIALS {
        let m = load(name);
        let mc = m
            .master_curve
            .as_ref()
            .expect("shipped files carry their master curve");
        let (de, deta) =
            m.prony()
                .deviation_from(&mc.frequency_hz, &mc.storage_modulus_pa, &mc.loss_factor);
        println!("{name}: [prony] vs [master_curve]: max |ΔE′/E′| {de:.4}, max |Δη| {deta:.4}");
        assert!(de < 0.15, "{name}: E′ off by {de}");
        assert!(deta < 0.05, "{name}: η off by {deta}");
    }
}

#[test]
fn shipped_prony_is_the_fit_of_its_master_curve() {
    // Regenerates [prony] from [master_curve]; on a mismatch, paste the printed section.
    for name in MATERIALS {
        let m = load(name);
        let refit = m.fit_master_curve().expect("master curve").unwrap();
        println!("--- {name}.toml\n{}", refit.to_toml());
        let shipped = m.prony();
        let scale = shipped.instantaneous_modulus();
        let close = |a: f64, b: f64| (a - b).abs() <= 2e-5 * b.abs() + 1e-9 * scale;
        assert!(
            close(refit.e_inf_pa, shipped.e_inf_pa),
            "{name}: e_inf_pa {} refits to {}",
            shipped.e_inf_pa,
            refit.e_inf_pa
        );
        for (k, (a, b)) in refit.terms.iter().zip(&shipped.terms).enumerate() {
            assert!(
                close(a.e_pa, b.e_pa),
                "{name}: e_pa[{k}] {} refits to {}",
                b.e_pa,
                a.e_pa
            );
        }
    }
}

#[test]
fn eq10_ring_factor_by_hand() {
    // 001_… section 5.1's stiffest ring: the full width of the 6001 bearing (8 mm),
    // 0.5 mm high, on its 28 mm outer ring (mean diameter 28.5 mm):
    // π · 0.0285 · (8/(6·0.5)) · (5 + 16²) = 62.316 63 m.
    let g = ring_geometry_factor(0.0285, 8e-3, 0.5e-3);
    assert!((g - 62.316_63).abs() < 1e-4, "{g}");
    // With the shipped low-frequency moduli this is a few 1e8 N/m, the order of the
    // 1e9 N/m "static stiffness" 001_… quotes for this geometry.
    for name in MATERIALS {
        let k = g * load(name).prony().storage_modulus(w(1.0));
        println!("{name}: k(1 Hz) = {k:.3e} N/m");
        assert!(k > 1e9 / 4.0 && k < 1e9 * 4.0, "{name}: {k}");
    }
}

fn fkm_text() -> String {
    std::fs::read_to_string(workspace_config("materials/fkm.toml")).unwrap()
}

fn expect_err(from: &str, to: &str, key: &str, msg: &str) {
    let text = fkm_text();
    assert!(text.contains(from), "`{from}` not in fkm.toml");
    match Material::from_toml_str(&text.replacen(from, to, 1), "bad.toml") {
        Ok(_) => panic!("accepted a bad material (expected error at {key})"),
        Err(e) => {
            let s = e.to_string();
            assert!(s.starts_with("bad.toml: "), "{s}");
            assert_eq!(e.key, key, "{s}");
            assert!(s.contains(msg), "message should say `{msg}`: {s}");
        }
    }
}

#[test]
fn bad_material_files_name_the_key() {
    expect_err(
        "poisson_ratio = 0.499",
        "poisson_ratio = 0.5",
        "material.poisson_ratio",
        "[0, 0.5)",
    );
    expect_err(
        "poisson_ratio = 0.499",
        "poisson_ratio = 0.499\ndensity = 1900.0",
        "material.density",
        "unknown field `density`",
    );
    expect_err(
        "tau_s = [5.30516e-1, 1.67764e-1",
        "tau_s = [5.30516e-1, -1.67764e-1",
        "prony.tau_s[1]",
        "positive",
    );
    expect_err(
        "e_pa = [6.33751e5, ",
        "e_pa = [",
        "prony.e_pa",
        "lengths must be equal",
    );
    expect_err(
        "storage_modulus_pa = [8.79e6,",
        "storage_modulus_pa = [-8.79e6,",
        "master_curve.storage_modulus_pa[0]",
        "positive",
    );
    expect_err(
        "loss_factor = [0.51, ",
        "loss_factor = [",
        "master_curve.loss_factor",
        "lengths must be equal",
    );
    expect_err(
        "e_inf_pa = 6.73811e6",
        "e_inf_pa = \"soft\"",
        "prony.e_inf_pa",
        "invalid type",
    );
    let text = fkm_text();
    let cut = &text[..text.find("\n[prony]\n").unwrap()];
    let e = Material::from_toml_str(cut, "bad.toml").unwrap_err();
    assert!(e.message.contains("missing field `prony`"), "{e}");
    let missing = Material::load(&workspace_config("materials/unobtainium.toml")).unwrap_err();
    assert_eq!(missing.key, "(file)");
    for name in MATERIALS {
        assert_eq!(load(name).material.name, name.to_uppercase());
    }
}
