//! Rotor dynamics of `plant-model` against analytic physics.
//!
//! - free-free Timoshenko beam: FE frequencies vs the exact Timoshenko frequency
//!   equation (solved numerically here);
//! - slender beam: FE frequencies vs the Euler–Bernoulli free-free solution;
//! - rigid rotor on isotropic springs: gyroscopic splitting of the conical mode and
//!   the whirl direction of the split pair;
//! - rigid-body properties (mass, Ip, It, CG) vs hand formulas.

use plant_model::analysis::{modes, Supports, Whirl};
use plant_model::modal::free_free_modes;
use plant_model::rotor::{shear_coefficient, RotorFe};
use plant_model::RigConfig;
use std::f64::consts::PI;

const RHO: f64 = 7850.0;
const E: f64 = 2.1e11;
const NU: f64 = 0.3;

/// A complete rig config around the given `[rotor]` body (everything after the
/// `[rotor]` header) and optional extra top-level tables.
fn rig(rotor_body: &str, extra: &str) -> RigConfig {
    let text = format!(
        r#"
[rig]
name = "rotor-dynamics-test"
orientation = "horizontal"
top_speed_rpm = 30000.0

[rotor]
{rotor_body}

[[backup_bearings]]
name = "nde"
node = 0
kind = "bushing"
radial_clearance_m = 2.5e-4
sleeve_radius_m = 0.02
friction_coefficient = 0.1
[backup_bearings.stiffness.mount]
stiffness_n_m = 1.0e8

{extra}
"#
    );
    RigConfig::from_toml_str(&text, "<test>").unwrap_or_else(|e| panic!("config: {e}"))
}

fn steel() -> String {
    format!(
        r#"[rotor.materials.steel]
density_kg_m3 = {RHO:e}
youngs_modulus_pa = {E:e}
poisson_ratio = {NU}
"#
    )
}

/// A uniform solid steel shaft with `elements` equal elements.
fn uniform_shaft(model: &str, length: f64, diameter: f64, elements: usize) -> String {
    format!(
        r#"model = "{model}"
{steel}
[[rotor.sections]]
length_m = {length:e}
outer_diameter_m = {diameter:e}
elements = {elements}
material = "steel"
"#,
        steel = steel()
    )
}

fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Section properties of the analytic beam (per unit length).
#[derive(Clone, Copy)]
struct Beam {
    ei: f64,
    kga: f64,
    rho_a: f64,
    rho_i: f64,
    length: f64,
}

impl Beam {
    fn solid_steel(length: f64, d: f64) -> Beam {
        let area = PI / 4.0 * d * d;
        let i = PI / 64.0 * d.powi(4);
        let g = E / (2.0 * (1.0 + NU));
        Beam {
            ei: E * i,
            kga: shear_coefficient(NU, 0.0, d) * g * area,
            rho_a: RHO * area,
            rho_i: RHO * i,
            length,
        }
    }

    /// Euler–Bernoulli free-free frequency, Hz, for a root βL of cos βL cosh βL = 1.
    fn euler_bernoulli_hz(&self, beta_l: f64) -> f64 {
        beta_l * beta_l / (2.0 * PI * self.length * self.length) * (self.ei / self.rho_a).sqrt()
    }

    /// Angular cut-off frequency of the Timoshenko beam, sqrt(κGA/ρI) (∞ without
    /// rotary inertia).
    fn cutoff_rad_s(&self) -> f64 {
        if self.rho_i > 0.0 {
            (self.kga / self.rho_i).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// Free-free Timoshenko frequency determinant at ω (below the cut-off).
    ///
    /// With w = W e^{sz} the characteristic equation
    /// (EI s² − κGA + ρIω²)(κGA s² + ρAω²) + (κGA s)² = 0 is quadratic in x = s²:
    /// EI κGA x² + (EI ρA + ρI κGA) ω² x + ρAω²(ρIω² − κGA) = 0, with one root λ1² > 0
    /// and one −λ2² < 0 below the cut-off. In the basis
    /// w = C1 cosh λ1z + C2 sinh λ1z + C3 cos λ2z + C4 sin λ2z,
    /// ψ = r1 (C1 sinh + C2 cosh) + r2 (C3 sin − C4 cos) with
    /// r1 = (κGA λ1² + ρAω²)/(κGA λ1), r2 = (ρAω² − κGA λ2²)/(κGA λ2).
    /// Rows: bending moment ψ' and shear w' − ψ at z = 0 and z = L.
    fn determinant(&self, omega: f64) -> f64 {
        let Beam {
            ei,
            kga,
            rho_a,
            rho_i,
            length: l,
        } = *self;
        let w2 = omega * omega;
        let a = ei * kga;
        let b = (ei * rho_a + rho_i * kga) * w2;
        let c = rho_a * w2 * (rho_i * w2 - kga);
        let disc = (b * b - 4.0 * a * c).sqrt();
        let x_pos = (-b + disc) / (2.0 * a);
        // The other root via Vieta avoids cancellation: x_pos x_neg = c / a.
        let x_neg = c / (a * x_pos);
        assert!(
            x_pos > 0.0 && x_neg < 0.0,
            "ω = {omega} is not below the cut-off"
        );
        let l1 = x_pos.sqrt();
        let l2 = (-x_neg).sqrt();
        let r1 = (kga * l1 * l1 + rho_a * w2) / (kga * l1);
        let r2 = (rho_a * w2 - kga * l2 * l2) / (kga * l2);
        // w' − ψ per basis function: (λ1 − r1) = −ρAω²/(κGA λ1), (λ2 + r2) = ρAω²/(κGA λ2).
        let s1 = -rho_a * w2 / (kga * l1);
        let s2 = rho_a * w2 / (kga * l2);
        let (ch, sh) = ((l1 * l).cosh(), (l1 * l).sinh());
        let (co, si) = ((l2 * l).cos(), (l2 * l).sin());
        let m = [
            // ψ'(0)
            [r1 * l1, 0.0, r2 * l2, 0.0],
            // w'(0) − ψ(0)
            [0.0, s1, 0.0, s2],
            // ψ'(L)
            [r1 * l1 * ch, r1 * l1 * sh, r2 * l2 * co, r2 * l2 * si],
            // w'(L) − ψ(L)
            [s1 * sh, s1 * ch, -s2 * si, s2 * co],
        ];
        det4(m)
    }

    /// The first `n` non-zero free-free Timoshenko frequencies, Hz, by scanning the
    /// determinant for sign changes and bisecting each bracket.
    fn timoshenko_free_free_hz(&self, n: usize) -> Vec<f64> {
        // Roots are spaced by roughly the first EB frequency; scan much finer.
        let step = 2.0 * PI * self.euler_bernoulli_hz(4.730041) / 200.0;
        let top = 0.999 * self.cutoff_rad_s();
        let mut roots = Vec::new();
        let mut w_lo = 0.05 * step;
        let mut d_lo = self.determinant(w_lo);
        while roots.len() < n {
            let w_hi = w_lo + step;
            assert!(
                w_hi < top,
                "ran into the cut-off before {n} roots were found"
            );
            let d_hi = self.determinant(w_hi);
            if d_lo.signum() != d_hi.signum() {
                let (mut a, mut b, mut da) = (w_lo, w_hi, d_lo);
                for _ in 0..200 {
                    let mid = 0.5 * (a + b);
                    let dm = self.determinant(mid);
                    if dm.signum() == da.signum() {
                        a = mid;
                        da = dm;
                    } else {
                        b = mid;
                    }
                    if b - a <= 1e-14 * b {
                        break;
                    }
                }
                let root = 0.5 * (a + b);
                // A genuine root: the determinant vanishes there (a pole would blow up).
                let d_root = self.determinant(root).abs();
                assert!(
                    d_root <= 1e-6 * d_lo.abs().max(d_hi.abs()),
                    "spurious sign change at {root} rad/s: |det| = {d_root:e}"
                );
                roots.push(root / (2.0 * PI));
            }
            w_lo = w_hi;
            d_lo = d_hi;
        }
        roots
    }
}

/// Determinant of a 4×4 matrix by Gaussian elimination with partial pivoting.
fn det4(mut m: [[f64; 4]; 4]) -> f64 {
    let mut det = 1.0;
    for col in 0..4 {
        let p = (col..4)
            .max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))
            .unwrap();
        if m[p][col] == 0.0 {
            return 0.0;
        }
        if p != col {
            m.swap(p, col);
            det = -det;
        }
        det *= m[col][col];
        let pivot_row = m[col];
        for row in m.iter_mut().skip(col + 1) {
            let f = row[col] / pivot_row[col];
            for (x, p) in row.iter_mut().zip(pivot_row).skip(col) {
                *x -= f * p;
            }
        }
    }
    det
}

const BETA_L: [f64; 3] = [4.730041, 7.853205, 10.995608];

/// FE free-free frequencies of a uniform solid steel shaft: (rigid, bending) in Hz.
fn fe_free_free(length: f64, d: f64, elements: usize) -> (Vec<f64>, Vec<f64>) {
    let cfg = rig(&uniform_shaft("flexible", length, d, elements), "");
    let fe = RotorFe::from_rotor(&cfg.rotor);
    assert_eq!(fe.nodes(), elements + 1);
    let (f, _shapes) = free_free_modes(&fe).expect("free-free modes");
    assert_eq!(f.len(), 2 * (elements + 1));
    (f[..2].to_vec(), f[2..].to_vec())
}

#[test]
fn analytic_timoshenko_solver_reduces_to_euler_bernoulli() {
    // Self-check of the analytic solver used below: with negligible shear flexibility
    // and rotary inertia the Timoshenko roots must be the Euler–Bernoulli βL values.
    let mut beam = Beam::solid_steel(0.5, 0.1);
    beam.kga = 1e10 * beam.ei / (beam.length * beam.length);
    beam.rho_i = 1e-13 * beam.rho_a * beam.length * beam.length;
    let roots = beam.timoshenko_free_free_hz(3);
    for (k, (&f, bl)) in roots.iter().zip(BETA_L).enumerate() {
        let eb = beam.euler_bernoulli_hz(bl);
        let err = rel_err(f, eb);
        println!(
            "solver EB limit mode {}: {f:.6} Hz vs {eb:.6} Hz, rel err {err:.2e}",
            k + 1
        );
        // βL is given to 7 digits; the residual shear/rotary terms are ~1e-7.
        assert!(err < 2e-6, "mode {}: {f} Hz vs EB {eb} Hz", k + 1);
    }
}

#[test]
fn free_free_timoshenko_thick_beam_matches_analytic() {
    let (length, d, elements) = (0.5, 0.1, 50);
    let beam = Beam::solid_steel(length, d);
    let analytic = beam.timoshenko_free_free_hz(3);
    let (rigid, bending) = fe_free_free(length, d, elements);

    for &f in &rigid {
        assert!(
            f < 1e-3 * bending[0],
            "rigid-body frequency {f} Hz is not ≈ 0"
        );
    }
    for (k, &fa) in analytic.iter().enumerate() {
        let fe = bending[k];
        let eb = beam.euler_bernoulli_hz(BETA_L[k]);
        let err = rel_err(fe, fa);
        println!(
            "thick beam mode {}: FE {fe:.4} Hz, Timoshenko {fa:.4} Hz (rel err {err:.2e}), \
             EB {eb:.4} Hz (Timoshenko/EB = {:.4})",
            k + 1,
            fa / eb
        );
        assert!(
            err < 5e-3,
            "mode {}: FE {fe} Hz vs Timoshenko {fa} Hz",
            k + 1
        );
        // The beam is thick enough that shear and rotary inertia matter far beyond the
        // tolerance, so this test does distinguish Timoshenko from Euler–Bernoulli.
        assert!(
            fa < 0.97 * eb,
            "mode {}: shear effect too small to test",
            k + 1
        );
    }
}

#[test]
fn thick_beam_fe_converges_to_analytic_timoshenko() {
    // The element has a constant shear strain, so with shear flexibility the frequency
    // error is O(h²): halving h divides it by 4, and the Richardson extrapolation
    // (4 f(h/2) − f(h))/3 removes it. The extrapolated FE must hit the exact solution
    // far below the 0.5 % tolerance (a wrong Φ, κGA or ρI term would leave an O(1) bias).
    let (length, d) = (0.5, 0.1);
    let analytic = Beam::solid_steel(length, d).timoshenko_free_free_hz(3);
    let (_, coarse) = fe_free_free(length, d, 50);
    let (_, fine) = fe_free_free(length, d, 100);
    for (k, &fa) in analytic.iter().enumerate() {
        let (e1, e2) = (coarse[k] - fa, fine[k] - fa);
        let rich = (4.0 * fine[k] - coarse[k]) / 3.0;
        let err = rel_err(rich, fa);
        println!(
            "thick beam mode {}: error 50 el {:.3e}, 100 el {:.3e} (ratio {:.3}), \
             Richardson {rich:.5} Hz vs {fa:.5} Hz, rel err {err:.2e}",
            k + 1,
            e1 / fa,
            e2 / fa,
            e1 / e2
        );
        // Rayleigh–Ritz: the FE frequencies lie above the exact ones.
        assert!(
            e1 > 0.0 && e2 > 0.0,
            "mode {}: FE below the exact value",
            k + 1
        );
        assert!((3.8..4.2).contains(&(e1 / e2)), "mode {}: not O(h²)", k + 1);
        assert!(
            err < 1e-6,
            "mode {}: extrapolated FE {rich} Hz vs {fa} Hz",
            k + 1
        );
    }
}

#[test]
fn free_free_slender_beam_matches_euler_bernoulli() {
    let (length, d, elements) = (1.0, 0.01, 50);
    let beam = Beam::solid_steel(length, d);
    let (rigid, bending) = fe_free_free(length, d, elements);
    for &f in &rigid {
        assert!(
            f < 1e-3 * bending[0],
            "rigid-body frequency {f} Hz is not ≈ 0"
        );
    }
    for (k, bl) in BETA_L.iter().enumerate() {
        let eb = beam.euler_bernoulli_hz(*bl);
        let err = rel_err(bending[k], eb);
        println!(
            "slender beam mode {}: FE {:.5} Hz, EB {eb:.5} Hz, rel err {err:.2e}",
            k + 1,
            bending[k]
        );
        assert!(
            err < 5e-3,
            "mode {}: FE {} Hz vs EB {eb} Hz",
            k + 1,
            bending[k]
        );
    }
    // The remaining difference is physics (shear and rotary inertia, ~(βr)²), not
    // discretisation: against the exact Timoshenko solution the FE is far closer.
    let timo = beam.timoshenko_free_free_hz(3);
    for (k, &ft) in timo.iter().enumerate() {
        let err = rel_err(bending[k], ft);
        println!(
            "slender beam mode {}: FE vs Timoshenko {ft:.5} Hz, rel err {err:.2e}",
            k + 1
        );
        assert!(
            err < 5e-5,
            "mode {}: FE {} Hz vs Timoshenko {ft} Hz",
            k + 1,
            bending[k]
        );
    }
}

#[test]
fn rigid_rotor_gyroscopic_splitting() {
    let (length, d, elements) = (0.6, 0.05, 6);
    let k_spring = 1.0e6;
    let rotor = format!(
        r#"{shaft}
[[rotor.disks]]
name = "flywheel"
node = {mid}
mass_kg = 20.0
ip_kg_m2 = 0.8
it_kg_m2 = 0.4
"#,
        shaft = uniform_shaft("rigid", length, d, elements),
        mid = elements / 2
    );
    let springs = format!(
        r#"
[[passive_stiffness]]
name = "left"
node = 0
stiffness_n_m = {k_spring:e}

[[passive_stiffness]]
name = "right"
node = {elements}
stiffness_n_m = {k_spring:e}
"#
    );
    let cfg = rig(&rotor, &springs);
    let z_springs = [0.0, length];

    for speed in [0.0, 300.0, 2000.0] {
        let rep = modes(&cfg, speed, Supports::PassiveOnly).expect("modes");
        let (m, ip, it, cg) = (rep.mass_kg, rep.ip_kg_m2, rep.it_kg_m2, rep.cg_m);
        assert!(
            (cg - length / 2.0).abs() < 1e-12,
            "symmetric rotor: CG {cg} m"
        );
        assert_eq!(
            rep.retained_modes_per_plane, 2,
            "rigid model keeps 2 modes per plane"
        );
        assert_eq!(rep.modes.len(), 4);
        assert_eq!(
            rep.rigid_body_eigenvalues, 0,
            "the springs suspend every rigid mode"
        );

        let k_theta: f64 = z_springs.iter().map(|z| k_spring * (z - cg).powi(2)).sum();
        let w_cyl = (2.0 * k_spring / m).sqrt();
        let h = ip * speed;
        let root = (h * h + 4.0 * it * k_theta).sqrt();
        let w_fwd = (h + root) / (2.0 * it);
        let w_bwd = (-h + root) / (2.0 * it);
        let to_hz = |w: f64| w / (2.0 * PI);

        let mut expected = [w_cyl, w_cyl, w_bwd, w_fwd].map(to_hz);
        expected.sort_by(f64::total_cmp);
        let got: Vec<f64> = rep.modes.iter().map(|md| md.frequency_hz).collect();
        println!(
            "Ω = {speed} rad/s: modes {got:?} Hz, expected {expected:?} Hz (m {m:.4} kg, \
             Ip {ip:.5}, It {it:.5} kg m²)"
        );
        for (g, e) in got.iter().zip(&expected) {
            let err = rel_err(*g, *e);
            println!("  {g:.5} Hz vs {e:.5} Hz: rel err {err:.2e}");
            assert!(err < 5e-3, "Ω = {speed}: {g} Hz vs {e} Hz (all: {got:?})");
        }
        for md in &rep.modes {
            assert!(
                md.damping_ratio.abs() < 1e-6,
                "undamped rig: ζ = {}",
                md.damping_ratio
            );
        }

        if speed == 0.0 {
            assert!(rep.modes.iter().all(|md| md.whirl == Whirl::None));
            continue;
        }
        // The conical pair must be well separated from the cylindrical mode to be
        // identified by frequency.
        assert!(rel_err(w_bwd, w_cyl) > 0.05 && rel_err(w_fwd, w_cyl) > 0.05);
        let find = |w: f64| {
            rep.modes
                .iter()
                .find(|md| rel_err(md.frequency_hz, to_hz(w)) < 5e-3)
                .unwrap_or_else(|| panic!("no mode at {} Hz", to_hz(w)))
        };
        let (fwd, bwd) = (find(w_fwd), find(w_bwd));
        assert!(fwd.frequency_hz > bwd.frequency_hz);
        assert_eq!(fwd.whirl, Whirl::Forward, "higher conical mode {fwd:?}");
        assert_eq!(bwd.whirl, Whirl::Backward, "lower conical mode {bwd:?}");
        assert!(
            fwd.whirl_ratio > 0.99,
            "circular forward whirl: {}",
            fwd.whirl_ratio
        );
        assert!(
            bwd.whirl_ratio < -0.99,
            "circular backward whirl: {}",
            bwd.whirl_ratio
        );
    }
}

#[test]
fn rotor_rigid_body_properties_match_hand_formulas() {
    let (length, d_o, d_i, elements) = (0.8, 0.06, 0.03, 16);
    // Two disks, placed asymmetrically so the CG is off centre.
    let (node_a, m_a, ip_a, it_a) = (2usize, 12.0, 0.05, 0.03);
    let (node_b, m_b, ip_b, it_b) = (14usize, 3.0, 0.01, 0.006);
    let rotor = format!(
        r#"model = "flexible"
{steel}
[[rotor.sections]]
length_m = {length:e}
outer_diameter_m = {d_o:e}
inner_diameter_m = {d_i:e}
elements = {elements}
material = "steel"

[[rotor.disks]]
name = "a"
node = {node_a}
mass_kg = {m_a:e}
ip_kg_m2 = {ip_a:e}
it_kg_m2 = {it_a:e}

[[rotor.disks]]
name = "b"
node = {node_b}
mass_kg = {m_b:e}
ip_kg_m2 = {ip_b:e}
it_kg_m2 = {it_b:e}
"#,
        steel = steel()
    );
    let cfg = rig(&rotor, "");
    let p = RotorFe::from_rotor(&cfg.rotor).props;

    let h = length / elements as f64;
    let (z_a, z_b) = (node_a as f64 * h, node_b as f64 * h);
    // Hollow cylinder: m = ρπ/4 (Do² − Di²) L, Ip = m (Do² + Di²)/8,
    // It about its own centre = m ((Do² + Di²)/16 + L²/12).
    let m_s = RHO * PI / 4.0 * (d_o * d_o - d_i * d_i) * length;
    let ip_s = m_s * (d_o * d_o + d_i * d_i) / 8.0;
    let it_s = m_s * ((d_o * d_o + d_i * d_i) / 16.0 + length * length / 12.0);
    let mass = m_s + m_a + m_b;
    let cg = (m_s * length / 2.0 + m_a * z_a + m_b * z_b) / mass;
    let ip = ip_s + ip_a + ip_b;
    let it = it_s
        + m_s * (length / 2.0 - cg).powi(2)
        + it_a
        + m_a * (z_a - cg).powi(2)
        + it_b
        + m_b * (z_b - cg).powi(2);

    let checks = [
        ("mass_kg", p.mass_kg, mass),
        ("ip_kg_m2", p.ip_kg_m2, ip),
        ("it_kg_m2", p.it_kg_m2, it),
        ("cg_m", p.cg_m, cg),
        ("length_m", p.length_m, length),
    ];
    for (name, got, want) in checks {
        let err = rel_err(got, want);
        println!("{name}: {got:.12e} vs {want:.12e}, rel err {err:.1e}");
        assert!(err < 1e-9, "{name}: {got} vs hand formula {want}");
    }
    // The disks are off centre, so the parallel-axis terms are exercised.
    assert!((cg - length / 2.0).abs() > 0.01);
}
