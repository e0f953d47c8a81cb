//! Backup bearings at run time: geometry of the contact, normal force through the
//! static chain with Hunt–Crossley damping, friction, and the inner race's drag.

use crate::config::{BackupBearingConfig, BearingKind, DragConfig};
use crate::contact::{friction_sat, Damping, StaticCurve};

/// Compiled bearing parameters (immutable during a run).
#[derive(Debug, Clone)]
pub struct BackupBearing {
    pub name: String,
    pub node: usize,
    pub kind: BearingKind,
    pub clearance_m: f64,
    pub sleeve_radius_m: f64,
    /// Inner-race contact radius = sleeve radius + clearance.
    pub race_radius_m: f64,
    pub mu: f64,
    pub curve: StaticCurve,
    pub damping: Damping,
    pub race_inertia: Option<f64>,
    pub drag: Option<DragConfig>,
    pub static_load_rating_n: Option<f64>,
    pub dynamic_load_rating_n: Option<f64>,
}

/// What one contact evaluation yields (force on the rotor, plant frame).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactResult {
    pub penetration_m: f64,
    pub penetration_rate_m_s: f64,
    pub normal_force_n: f64,
    pub tangential_force_n: f64,
    pub fx_n: f64,
    pub fy_n: f64,
    /// Torque on the rotor about its spin axis.
    pub rotor_torque_n_m: f64,
    /// Net torque on the race (friction minus drag).
    pub race_torque_n_m: f64,
}

impl BackupBearing {
    pub fn from_config(c: &BackupBearingConfig) -> BackupBearing {
        BackupBearing {
            name: c.name.clone(),
            node: c.node,
            kind: c.kind,
            clearance_m: c.radial_clearance_m,
            sleeve_radius_m: c.sleeve_radius_m,
            race_radius_m: c.sleeve_radius_m + c.radial_clearance_m,
            mu: c.friction_coefficient,
            curve: StaticCurve::from_config(&c.stiffness),
            damping: Damping::from_config(&c.damping),
            race_inertia: c.race.as_ref().map(|r| r.inertia_kg_m2),
            drag: c.race.as_ref().and_then(|r| r.drag.clone()),
            static_load_rating_n: c.static_load_rating_n,
            dynamic_load_rating_n: c.dynamic_load_rating_n,
        }
    }

    /// Evaluate the contact for the rotor's relative position `r` and velocity `v`
    /// (rotor minus pedestal, at the bearing plane), spin speed Ω and race speed ω_r.
    /// `latched` is the impact speed of a contact already in progress.
    #[inline]
    pub fn evaluate(
        &self,
        r: [f64; 2],
        v: [f64; 2],
        omega: f64,
        race_speed: f64,
        latched: Option<f64>,
    ) -> ContactResult {
        let e = (r[0] * r[0] + r[1] * r[1]).sqrt();
        let pen = e - self.clearance_m;
        let mut out = ContactResult {
            penetration_m: pen,
            ..Default::default()
        };
        if pen > 0.0 {
            let (nx, ny) = (r[0] / e, r[1] / e);
            let (tx, ty) = (-ny, nx);
            let ddot = v[0] * nx + v[1] * ny;
            let fs = self.curve.force(pen);
            // 000_… eq. 2 / 001_… eq. 8: F = F_static (1 + 1.5 α δ̇), never pulling.
            let beta = self.damping.beta(latched, ddot);
            let fnorm = fs * (1.0 + beta * ddot).max(0.0);
            // Slip of the rotor surface over the race (or bushing) at the contact point.
            let vt = v[0] * tx + v[1] * ty;
            let slip = match self.kind {
                BearingKind::Rolling => {
                    vt + omega * self.sleeve_radius_m - race_speed * self.race_radius_m
                }
                BearingKind::Bushing => vt + omega * self.sleeve_radius_m,
            };
            // 000_… eq. 3.
            let ft = self.mu * fnorm * friction_sat(slip);
            out.penetration_rate_m_s = ddot;
            out.normal_force_n = fnorm;
            out.tangential_force_n = ft;
            out.fx_n = -fnorm * nx - ft * tx;
            out.fy_n = -fnorm * ny - ft * ty;
            out.rotor_torque_n_m = -ft * self.sleeve_radius_m;
            out.race_torque_n_m = ft * self.race_radius_m;
        }
        if self.kind == BearingKind::Rolling {
            out.race_torque_n_m -= self.drag_torque(race_speed, out.normal_force_n);
        }
        out
    }

    /// 000_… eq. 4: M_drag = M0 + M1 with the Schaeffler catalogue forms (see
    /// [`DragConfig`]); it opposes the race's rotation, smoothed through zero speed.
    #[inline]
    pub fn drag_torque(&self, race_speed: f64, load_n: f64) -> f64 {
        let Some(d) = &self.drag else {
            return 0.0;
        };
        let dm_mm = d.mean_diameter_m * 1e3;
        let n_rpm = race_speed.abs() * 60.0 / (2.0 * std::f64::consts::PI);
        let nu_n = d.viscosity_mm2_s * n_rpm;
        let m0_nmm = if nu_n >= 2000.0 {
            // x^(2/3) as cbrt(x)²: the same value, a fraction of powf's cost.
            d.f0 * nu_n.cbrt().powi(2) * dm_mm.powi(3) * 1e-7
        } else {
            160e-7 * d.f0 * dm_mm.powi(3)
        } * d.bearings as f64;
        let m1_nmm = d.f1 * load_n * dm_mm;
        (m0_nmm + m1_nmm) * 1e-3 * (race_speed / 1.0).tanh()
    }
}
