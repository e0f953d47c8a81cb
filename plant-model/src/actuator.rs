//! Radial AMB actuators: the nonlinear magnetic force of two differential axes and the
//! coil/amplifier dynamics that feed it.
//!
//! **Force.** Each axis (at the AMB's `axis_angle_deg`, the second one 90° further) has
//! two opposing magnets. With x the rotor displacement along the axis relative to the
//! stator and a₊, a₋ the currents of the + and − magnet,
//!
//! F = min(k a₊²/(g0 − x)², F_sat) − min(k a₋²/(g0 + x)², F_sat),
//!
//! i.e. with differential driving (a± = i0 ± i) the textbook
//! F = k[(i0 + i)²/(g0 − x)² − (i0 − i)²/(g0 + x)²]. The cap is flux saturation: a
//! magnet's force is B² A cos α/(2 μ0), so capping each magnet's force at
//! `max_magnet_force_n` is capping its gap flux density at B_sat (the usual
//! simplification of the B–H knee). Linearised at the centre with no control current:
//! ki = 4 k i0/g0², ks = 4 k i0²/g0³ (see [`AmbActuator::ki_n_a`], [`AmbActuator::ks_n_m`],
//! and [`AmbActuator::linearise`] at any operating point).
//!
//! **Bias.** `em-bias`: the amplifier drives both coils of an axis, i₊ = i0 + i and
//! i₋ = i0 − i (each ≥ 0: unipolar half-bridges), so both are coil-current states and
//! a disabled amplifier lets both decay, the force vanishing with them. `pm-bias`: the
//! bias flux comes from permanent magnets (i0 is its current equivalent and stays); the
//! amplifier drives only the control current i, one state per axis. Disabled, the force
//! is the passive k i0²[1/(g0 − x)² − 1/(g0 + x)²], so the passive negative stiffness
//! 4 k i0²/g0³ emerges from the model (validated against the configured value, 1 %).
//!
//! **Amplifier.** Per coil-current state, a first-order current loop with a slew limit:
//! i' = clamp((i_target − i) · 2π f_bw, −V/L, V/L). The target is the command
//! (em-bias: i0 ± clamp(i_cmd, ±i_max), floored at 0; pm-bias: clamp(i_cmd, ±i_max)).
//! A disabled axis gets the target 0 with the same dynamics: with its gates off a bridge
//! commutates the coil current into the freewheel diodes, the coil sees −V_dc and the
//! current ramps down at V/L until it is zero (the diodes block it from reversing); the
//! bandwidth term rounds off the last part of that ramp. The back-EMF of rotor motion
//! and the coil resistance (a few % of V at full current) are neglected. The measured
//! coil currents are the states themselves (an ideal current sensor).

use crate::config::{ActuatorKind, AmbConfig};

/// Smallest gap used in the force law, as a fraction of g0: never reached while the
/// backup bearings (clearance < air gap) hold the rotor, it only keeps the law finite.
const MIN_GAP_FRACTION: f64 = 1e-3;

/// The compiled actuator of one radial AMB (immutable during a run).
#[derive(Debug, Clone, PartialEq)]
pub struct AmbActuator {
    pub name: String,
    pub kind: ActuatorKind,
    /// Force constant k of one magnet, N m²/A².
    pub k: f64,
    /// Bias current (PM bias: its current equivalent), A.
    pub i0: f64,
    /// Nominal air gap g0, m.
    pub g0: f64,
    /// Saturation cap on each magnet's force, N.
    pub f_sat: f64,
    /// Largest |control current|, A.
    pub i_max: f64,
    /// Current-loop bandwidth 2π f_bw, rad/s.
    pub bandwidth_rad_s: f64,
    /// Slew limit V/L, A/s.
    pub slew_a_s: f64,
    /// Angle of the first axis from the plant x axis, rad.
    pub axis_angle_rad: f64,
    sin: f64,
    cos: f64,
}

/// The linearised force of one axis at an operating point: δF = ki δi + ks δx.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearisation {
    /// Current gain ∂F/∂i, N/A.
    pub ki_n_a: f64,
    /// Negative stiffness ∂F/∂x (a positive number: the force grows towards the stator), N/m.
    pub ks_n_m: f64,
}

impl AmbActuator {
    /// The actuator of an AMB, if it has `[ambs.actuator]` (the config is validated).
    pub fn from_config(a: &AmbConfig) -> Option<AmbActuator> {
        let c = a.actuator.as_ref()?;
        let angle = a.axis_angle_deg.to_radians();
        let (sin, cos) = angle.sin_cos();
        Some(AmbActuator {
            name: a.name.clone(),
            kind: c.kind,
            k: c.force_constant(a),
            i0: c.bias_current_a,
            g0: a.air_gap_m,
            f_sat: c.max_magnet_force_n,
            i_max: c.max_control_current_a,
            bandwidth_rad_s: 2.0 * std::f64::consts::PI * c.bandwidth_hz,
            slew_a_s: c.max_voltage_v / c.inductance_h,
            axis_angle_rad: angle,
            sin,
            cos,
        })
    }

    /// Coil-current states per axis: the + and − coils (em-bias) or the control coil (pm-bias).
    #[inline]
    pub fn states_per_axis(&self) -> usize {
        match self.kind {
            ActuatorKind::EmBias => 2,
            ActuatorKind::PmBias => 1,
        }
    }

    /// Plant-frame vector → its components along the two actuator axes.
    #[inline]
    pub fn to_axes(&self, r: [f64; 2]) -> [f64; 2] {
        [
            self.cos * r[0] + self.sin * r[1],
            -self.sin * r[0] + self.cos * r[1],
        ]
    }

    /// Components along the two actuator axes → plant-frame vector.
    #[inline]
    pub fn from_axes(&self, f: [f64; 2]) -> [f64; 2] {
        [
            self.cos * f[0] - self.sin * f[1],
            self.sin * f[0] + self.cos * f[1],
        ]
    }

    /// Force of one magnet with current `a` across the gap `gap`, capped at saturation.
    #[inline]
    pub fn magnet_force_n(&self, a: f64, gap: f64) -> f64 {
        let g = gap.max(MIN_GAP_FRACTION * self.g0);
        (self.k * a * a / (g * g)).min(self.f_sat)
    }

    /// Net force of one axis at displacement x with magnet currents a₊, a₋, N.
    #[inline]
    pub fn axis_force_n(&self, x: f64, a_plus: f64, a_minus: f64) -> f64 {
        self.magnet_force_n(a_plus, self.g0 - x) - self.magnet_force_n(a_minus, self.g0 + x)
    }

    /// The force of an enabled axis in steady state at control current i (magnet
    /// currents i0 ± i): F = k[(i0 + i)²/(g0 − x)² − (i0 − i)²/(g0 + x)²], saturated.
    #[inline]
    pub fn force_n(&self, x: f64, i: f64) -> f64 {
        self.axis_force_n(x, self.i0 + i, self.i0 - i)
    }

    /// The passive force of an axis with no coil current: pm-bias k i0²[…], em-bias 0.
    #[inline]
    pub fn passive_force_n(&self, x: f64) -> f64 {
        match self.kind {
            ActuatorKind::PmBias => self.force_n(x, 0.0),
            ActuatorKind::EmBias => 0.0,
        }
    }

    /// Magnet currents (a₊, a₋) from the coil-current states of one axis.
    #[inline]
    pub fn magnet_currents(&self, coils: &[f64]) -> (f64, f64) {
        match self.kind {
            ActuatorKind::EmBias => (coils[0], coils[1]),
            ActuatorKind::PmBias => (self.i0 + coils[0], self.i0 - coils[0]),
        }
    }

    /// Control current of one axis from its coil states: (i₊ − i₋)/2 or the control coil's.
    #[inline]
    pub fn control_current_a(&self, coils: &[f64]) -> f64 {
        match self.kind {
            ActuatorKind::EmBias => 0.5 * (coils[0] - coils[1]),
            ActuatorKind::PmBias => coils[0],
        }
    }

    /// Target of each coil-current state of one axis (only the first
    /// [`states_per_axis`](Self::states_per_axis) entries are meaningful).
    #[inline]
    pub fn coil_targets(&self, enabled: bool, i_cmd: f64) -> [f64; 2] {
        if !enabled {
            return [0.0; 2];
        }
        let i = if i_cmd.is_finite() {
            i_cmd.clamp(-self.i_max, self.i_max)
        } else {
            0.0
        };
        match self.kind {
            ActuatorKind::EmBias => [(self.i0 + i).max(0.0), (self.i0 - i).max(0.0)],
            ActuatorKind::PmBias => [i, 0.0],
        }
    }

    /// di/dt of one coil-current state: first order towards the target, slew-limited.
    #[inline]
    pub fn coil_rate_a_s(&self, target: f64, i: f64) -> f64 {
        ((target - i) * self.bandwidth_rad_s).clamp(-self.slew_a_s, self.slew_a_s)
    }

    /// Nominal current gain at the centre with no control current, ki = 4 k i0/g0², N/A.
    pub fn ki_n_a(&self) -> f64 {
        4.0 * self.k * self.i0 / (self.g0 * self.g0)
    }

    /// Nominal negative stiffness at the centre with no control current,
    /// ks = 4 k i0²/g0³, N/m (for pm-bias also the passive stiffness that stays after a drop).
    pub fn ks_n_m(&self) -> f64 {
        4.0 * self.k * self.i0 * self.i0 / self.g0.powi(3)
    }

    /// Passive negative stiffness with the amplifier off: ks for pm-bias, 0 for em-bias.
    pub fn passive_stiffness_n_m(&self) -> f64 {
        match self.kind {
            ActuatorKind::PmBias => self.ks_n_m(),
            ActuatorKind::EmBias => 0.0,
        }
    }

    /// Bias force of one magnet at the centre, k i0²/g0², N.
    pub fn bias_force_n(&self) -> f64 {
        self.k * (self.i0 / self.g0).powi(2)
    }

    /// Linearisation of an enabled axis at displacement x and control current i:
    /// ki = 2k[(i0 + i)/(g0 − x)² + (i0 − i)/(g0 + x)²],
    /// ks = 2k[(i0 + i)²/(g0 − x)³ + (i0 − i)²/(g0 + x)³]; a saturated magnet adds nothing.
    pub fn linearise(&self, x: f64, i: f64) -> Linearisation {
        let (ap, am) = (self.i0 + i, self.i0 - i);
        let (gp, gm) = (self.g0 - x, self.g0 + x);
        let sat_p = self.k * ap * ap / (gp * gp) >= self.f_sat;
        let sat_m = self.k * am * am / (gm * gm) >= self.f_sat;
        let (mut ki, mut ks) = (0.0, 0.0);
        if !sat_p {
            ki += 2.0 * self.k * ap / (gp * gp);
            ks += 2.0 * self.k * ap * ap / gp.powi(3);
        }
        if !sat_m {
            ki += 2.0 * self.k * am / (gm * gm);
            ks += 2.0 * self.k * am * am / gm.powi(3);
        }
        Linearisation {
            ki_n_a: ki,
            ks_n_m: ks,
        }
    }

    /// Control current that holds a steady force `f` at the centre (the unsaturated
    /// inverse of the linear law, F = ki i exactly at x = 0), clamped to the amplifier limit.
    pub fn current_for_force_a(&self, f: f64) -> f64 {
        (f / self.ki_n_a()).clamp(-self.i_max, self.i_max)
    }

    /// Co-energy of one magnet (∂/∂gap of it is minus the capped force), J.
    #[inline]
    fn magnet_coenergy(&self, a: f64, gap: f64) -> f64 {
        let ka2 = self.k * a * a;
        // Saturated below the gap at which k a²/g² reaches F_sat.
        let g_sat = (ka2 / self.f_sat).sqrt();
        if gap >= g_sat {
            ka2 / gap
        } else {
            ka2 / g_sat + self.f_sat * (g_sat - gap)
        }
    }

    /// Magnetic potential energy of one axis at displacement x relative to the centre,
    /// for the magnet currents held fixed: −(W'(x) − W'(0)), W' the co-energy, so that
    /// −∂/∂x of it is [`axis_force_n`](Self::axis_force_n).
    pub fn potential_j(&self, x: f64, a_plus: f64, a_minus: f64) -> f64 {
        let w = |x: f64| {
            self.magnet_coenergy(a_plus, self.g0 - x) + self.magnet_coenergy(a_minus, self.g0 + x)
        };
        -(w(x) - w(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ActuatorConfig;

    fn amb(kind: ActuatorKind) -> AmbConfig {
        AmbConfig {
            name: "a".into(),
            node: 0,
            air_gap_m: 0.5e-3,
            passive_negative_stiffness_n_m: 0.0,
            axis_angle_deg: 30.0,
            actuator: Some(ActuatorConfig {
                kind,
                force_constant_n_m2_a2: Some(2.5e-6),
                bias_current_a: 5.0,
                max_magnet_force_n: 1000.0,
                max_control_current_a: 5.0,
                bandwidth_hz: 2000.0,
                inductance_h: 5e-3,
                max_voltage_v: 150.0,
            }),
        }
    }

    #[test]
    fn axes_round_trip_and_potential_is_the_force() {
        let a = AmbActuator::from_config(&amb(ActuatorKind::PmBias)).unwrap();
        let v = a.from_axes(a.to_axes([0.3, -0.7]));
        assert!((v[0] - 0.3).abs() < 1e-15 && (v[1] + 0.7).abs() < 1e-15);
        for x in [-0.45e-3, -1e-4, 0.0, 2e-4, 0.4e-3] {
            let h = 1e-9;
            let (ap, am) = (6.0, 4.0);
            let f = -(a.potential_j(x + h, ap, am) - a.potential_j(x - h, ap, am)) / (2.0 * h);
            let want = a.axis_force_n(x, ap, am);
            assert!(
                (f - want).abs() < 1e-4 * want.abs().max(1.0),
                "{x}: {f} vs {want}"
            );
        }
    }
}
