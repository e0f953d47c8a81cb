//! Finite-element shaft: Timoshenko beam elements with 4 DOF per node.
//!
//! The two bending planes use the same shape functions. Per plane the DOFs of node `j`
//! are `(u_j, ψ_j)`: translation and the slope `du/dz`. In the y–z plane the slope
//! coordinate is `β = dv/dz = −θ_x`, so both planes share one mass, stiffness and
//! gyroscopic matrix and the equations of motion read
//!
//! ```text
//! M qx'' + Ω G qy' + K qx = fx
//! M qy'' − Ω G qx' + K qy = fy
//! ```
//!
//! Element matrices after Friswell, Penny, Garvey and Lees, *Dynamics of Rotating
//! Machines* (2010), section 5.4 (Timoshenko beam with shear parameter Φ =
//! 12EI/(κGAL²), rotary inertia and the gyroscopic matrix equal to twice the
//! rotary-inertia matrix); shear coefficient κ of a hollow circle after Hutchinson (2001).
//! The papers model their rotors the same way (000_… section 4: Timoshenko elements,
//! 4 DOF per node).

use crate::config::{RigConfig, RotorConfig};
use nalgebra::DMatrix;

/// Assembled per-plane matrices of the free-free shaft with disks and point masses.
#[derive(Debug, Clone)]
pub struct RotorFe {
    /// Axial position of each node, m (node 0 at z = 0).
    pub node_z: Vec<f64>,
    /// Per-plane mass matrix, size 2·nodes.
    pub m: DMatrix<f64>,
    /// Per-plane stiffness matrix.
    pub k: DMatrix<f64>,
    /// Per-plane gyroscopic matrix (multiplied by Ω).
    pub g: DMatrix<f64>,
    pub props: RotorProperties,
}

/// Rigid-body properties of the rotor, computed from the same discretisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorProperties {
    pub mass_kg: f64,
    /// Polar moment of inertia about the spin axis.
    pub ip_kg_m2: f64,
    /// Transverse moment of inertia about the centre of gravity.
    pub it_kg_m2: f64,
    /// Axial position of the centre of gravity from node 0.
    pub cg_m: f64,
    pub length_m: f64,
}

/// Shear coefficient of a hollow circular section (Hutchinson 2001, as tabulated in
/// Friswell et al. 2010, eq. 5.94).
pub fn shear_coefficient(nu: f64, inner_d: f64, outer_d: f64) -> f64 {
    let m = inner_d / outer_d;
    let m2 = m * m;
    let a = (1.0 + m2) * (1.0 + m2);
    6.0 * (1.0 + nu) * a / ((7.0 + 6.0 * nu) * a + (20.0 + 12.0 * nu) * m2)
}

/// Element matrices of one Timoshenko element in one plane, DOFs (u1, ψ1, u2, ψ2).
/// `rho_a` and `rho_i` are mass and diametral inertia per length (they may include
/// non-structural added mass); `ei`, `kga` are the structural section's stiffnesses.
#[allow(clippy::type_complexity)]
pub fn element_matrices(
    l: f64,
    ei: f64,
    kga: f64,
    rho_a: f64,
    rho_i: f64,
) -> ([[f64; 4]; 4], [[f64; 4]; 4], [[f64; 4]; 4]) {
    let phi = 12.0 * ei / (kga * l * l);
    let l2 = l * l;
    let kf = ei / ((1.0 + phi) * l * l2);
    let k = [
        [12.0, 6.0 * l, -12.0, 6.0 * l],
        [6.0 * l, (4.0 + phi) * l2, -6.0 * l, (2.0 - phi) * l2],
        [-12.0, -6.0 * l, 12.0, -6.0 * l],
        [6.0 * l, (2.0 - phi) * l2, -6.0 * l, (4.0 + phi) * l2],
    ]
    .map(|row| row.map(|x| x * kf));

    let p2 = phi * phi;
    let mt = rho_a * l / (840.0 * (1.0 + phi) * (1.0 + phi));
    let m11 = 312.0 + 588.0 * phi + 280.0 * p2;
    let m12 = (44.0 + 77.0 * phi + 35.0 * p2) * l;
    let m13 = 108.0 + 252.0 * phi + 140.0 * p2;
    let m14 = -(26.0 + 63.0 * phi + 35.0 * p2) * l;
    let m22 = (8.0 + 14.0 * phi + 7.0 * p2) * l2;
    let m24 = -(6.0 + 14.0 * phi + 7.0 * p2) * l2;
    let mtr = [
        [m11, m12, m13, m14],
        [m12, m22, -m14, m24],
        [m13, -m14, m11, -m12],
        [m14, m24, -m12, m22],
    ];
    let mr = rho_i / (30.0 * (1.0 + phi) * (1.0 + phi) * l);
    let r12 = (3.0 - 15.0 * phi) * l;
    let r22 = (4.0 + 5.0 * phi + 10.0 * p2) * l2;
    let r24 = (-1.0 - 5.0 * phi + 5.0 * p2) * l2;
    let mrot = [
        [36.0, r12, -36.0, r12],
        [r12, r22, -r12, r24],
        [-36.0, -r12, 36.0, -r12],
        [r12, r24, -r12, r22],
    ];
    let mut m = [[0.0; 4]; 4];
    let mut g = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            m[i][j] = mt * mtr[i][j] + mr * mrot[i][j];
            // Polar inertia per length is 2ρI for a circular section.
            g[i][j] = 2.0 * mr * mrot[i][j];
        }
    }
    (m, k, g)
}

impl RotorFe {
    /// Assemble the shaft of a validated rig config.
    pub fn from_config(cfg: &RigConfig) -> RotorFe {
        Self::from_rotor(&cfg.rotor)
    }

    pub fn from_rotor(r: &RotorConfig) -> RotorFe {
        let n_el: usize = r.sections.iter().map(|s| s.elements).sum();
        let nodes = n_el + 1;
        let ndof = 2 * nodes;
        let mut m = DMatrix::zeros(ndof, ndof);
        let mut k = DMatrix::zeros(ndof, ndof);
        let mut g = DMatrix::zeros(ndof, ndof);
        let mut node_z = Vec::with_capacity(nodes);
        node_z.push(0.0);
        // Rigid-body integrals: mass, first and second moments, polar inertia.
        let (mut mass, mut s1, mut s2, mut ip, mut id_sum) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut z = 0.0;
        let mut e_idx = 0;
        let pi = std::f64::consts::PI;
        for s in &r.sections {
            // Validation guarantees that the material exists; fall back defensively.
            let Some(mat) = r.materials.get(&s.material) else {
                continue;
            };
            let (d_o, d_i) = (s.outer_diameter_m, s.inner_diameter_m);
            let area = pi / 4.0 * (d_o * d_o - d_i * d_i);
            let i_area = pi / 64.0 * (d_o.powi(4) - d_i.powi(4));
            let ei = mat.youngs_modulus_pa * i_area;
            let shear_mod = mat.youngs_modulus_pa / (2.0 * (1.0 + mat.poisson_ratio));
            let kga = shear_coefficient(mat.poisson_ratio, d_i, d_o) * shear_mod * area;
            let mut rho_a = mat.density_kg_m3 * area;
            let mut rho_i = mat.density_kg_m3 * i_area;
            if let (Some(d_add), Some(name)) =
                (s.added_mass_outer_diameter_m, &s.added_mass_material)
            {
                if let Some(am) = r.materials.get(name) {
                    rho_a += am.density_kg_m3 * pi / 4.0 * (d_add * d_add - d_o * d_o);
                    rho_i += am.density_kg_m3 * pi / 64.0 * (d_add.powi(4) - d_o.powi(4));
                }
            }
            let l = s.length_m / s.elements as f64;
            let (me, ke, ge) = element_matrices(l, ei, kga, rho_a, rho_i);
            for _ in 0..s.elements {
                let base = 2 * e_idx;
                for a in 0..4 {
                    for b in 0..4 {
                        m[(base + a, base + b)] += me[a][b];
                        k[(base + a, base + b)] += ke[a][b];
                        g[(base + a, base + b)] += ge[a][b];
                    }
                }
                let zc = z + 0.5 * l;
                let me_l = rho_a * l;
                mass += me_l;
                s1 += me_l * zc;
                s2 += me_l * (zc * zc + l * l / 12.0);
                id_sum += rho_i * l;
                ip += 2.0 * rho_i * l;
                z += l;
                node_z.push(z);
                e_idx += 1;
            }
        }
        for d in &r.disks {
            if d.node >= nodes {
                continue;
            }
            let (iu, ipsi) = (2 * d.node, 2 * d.node + 1);
            m[(iu, iu)] += d.mass_kg;
            m[(ipsi, ipsi)] += d.it_kg_m2;
            g[(ipsi, ipsi)] += d.ip_kg_m2;
            let zd = node_z[d.node];
            mass += d.mass_kg;
            s1 += d.mass_kg * zd;
            s2 += d.mass_kg * zd * zd;
            id_sum += d.it_kg_m2;
            ip += d.ip_kg_m2;
        }
        for p in &r.point_masses {
            if p.node >= nodes {
                continue;
            }
            let iu = 2 * p.node;
            m[(iu, iu)] += p.mass_kg;
            let zp = node_z[p.node];
            mass += p.mass_kg;
            s1 += p.mass_kg * zp;
            s2 += p.mass_kg * zp * zp;
        }
        let cg = if mass > 0.0 { s1 / mass } else { 0.0 };
        let it = id_sum + s2 - mass * cg * cg;
        RotorFe {
            node_z,
            m,
            k,
            g,
            props: RotorProperties {
                mass_kg: mass,
                ip_kg_m2: ip,
                it_kg_m2: it,
                cg_m: cg,
                length_m: z,
            },
        }
    }

    pub fn nodes(&self) -> usize {
        self.node_z.len()
    }
}
