//! PID position controller of one AMB axis: position error in m → control current in A.
//!
//! `i_c = Kp (b r − y) + Ki ∫(r − y) dt + Kd s/(τ s + 1) (c r − y)`, limited to
//! `±i_max`. The amplifier adds `i_c` to (and subtracts it from) the bias current of the
//! opposing coils, so `i_max` may not exceed the bias of an electromagnet-biased bearing:
//! otherwise one coil current would have to go negative.
//!
//! - **Discretisation.** Integral (trapezoid) and derivative filter are both Tustin at
//!   the loop rate, like the filter sections, so the whole axis is one consistent
//!   bilinear image of its continuous design. The derivative filter time constant must
//!   be at least T/2: below that the Tustin pole `(2τ − T)/(2τ + T)` is negative and the
//!   derivative rings at the Nyquist frequency.
//! - **Setpoint weighting.** `b` and `c` weight the setpoint in the proportional and
//!   derivative paths (the integral always sees the full error, so there is no steady
//!   error). The default `c = 0` differentiates the measurement only: a setpoint step
//!   (or the corner of the lift-off ramp) then gives no derivative kick.
//! - **Anti-windup.** The integrator must not charge up while the output sits at the
//!   limit (a drop at full speed, a rotor lifted against a stop), or the axis overshoots
//!   for as long as it takes to discharge it. `Clamping` (conditional integration, the
//!   default) freezes the integral whenever the unlimited output is beyond the limit and
//!   the new increment would push it further; the integral itself is also kept within
//!   `±i_max`. `BackCalculation` feeds the excess `u_sat − u` back into the integral
//!   with time constant `T_t` (typ. `√(T_i T_d)`), which unwinds smoothly instead of
//!   stopping dead.
//! - **Bumpless start.** The first sample after a reset is taken as the history
//!   (no derivative or trapezoid jump from an assumed zero past).
//! - **Bad input.** A non-finite error leaves the state untouched and repeats the last
//!   output, so one corrupt sample cannot poison the integrator.

use serde::Deserialize;

/// How the integrator is kept from winding up at the current limit.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, serde::Serialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum AntiWindup {
    /// Conditional integration: no integration into the limit.
    #[default]
    Clamping,
    /// Back-calculation with tracking time constant `tracking_time_s` (≥ one period).
    BackCalculation { tracking_time_s: f64 },
}

/// Gains and limits of one PID, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Proportional gain, A/m.
    pub kp_a_per_m: f64,
    /// Integral gain, A/(m·s).
    pub ki_a_per_m_s: f64,
    /// Derivative gain, A·s/m.
    pub kd_a_s_per_m: f64,
    /// Time constant τ of the first-order derivative filter, s.
    pub derivative_filter_s: f64,
    /// Setpoint weight `b` of the proportional path.
    pub setpoint_weight_p: f64,
    /// Setpoint weight `c` of the derivative path.
    pub setpoint_weight_d: f64,
    /// Output limit `i_max`: the control current stays within ±i_max, A.
    pub max_current_a: f64,
    pub anti_windup: AntiWindup,
}

/// Why gains were rejected. The configuration layer adds the key path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PidError {
    #[error("{what} must be finite and ≥ 0 (got {value})")]
    Negative { what: &'static str, value: f64 },
    #[error("{what} must be finite and > 0 (got {value})")]
    NotPositive { what: &'static str, value: f64 },
    #[error("{what} = {value} s is shorter than {min} s; {why}")]
    TooShort {
        what: &'static str,
        value: f64,
        min: f64,
        why: &'static str,
    },
}

/// One PID with its state.
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    g: PidGains,
    /// Half the integral gain times the period, for the trapezoid.
    ki_half_t: f64,
    /// Derivative filter: pole `(2τ − T)/(2τ + T)` and input gain `2 Kd/(2τ + T)`.
    d_pole: f64,
    d_gain: f64,
    /// `T / T_t` of back-calculation (0 for clamping).
    back_gain: f64,
    integral_a: f64,
    derivative_a: f64,
    prev_error_m: f64,
    prev_derivative_input_m: f64,
    primed: bool,
    output_a: f64,
    saturated: bool,
}

impl Pid {
    pub fn new(g: PidGains, sample_rate_hz: f64) -> Result<Pid, PidError> {
        let non_negative = |what, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(PidError::Negative { what, value })
            }
        };
        let positive = |what, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(PidError::NotPositive { what, value })
            }
        };
        positive("sample rate", sample_rate_hz)?;
        non_negative("kp_a_per_m", g.kp_a_per_m)?;
        non_negative("ki_a_per_m_s", g.ki_a_per_m_s)?;
        non_negative("kd_a_s_per_m", g.kd_a_s_per_m)?;
        non_negative("setpoint_weight_p", g.setpoint_weight_p)?;
        non_negative("setpoint_weight_d", g.setpoint_weight_d)?;
        positive("max_current_a", g.max_current_a)?;
        let t = 1.0 / sample_rate_hz;
        non_negative("derivative_filter_s", g.derivative_filter_s)?;
        if g.kd_a_s_per_m > 0.0 && g.derivative_filter_s < 0.5 * t {
            return Err(PidError::TooShort {
                what: "derivative_filter_s",
                value: g.derivative_filter_s,
                min: 0.5 * t,
                why: "below half the loop period the Tustin derivative filter rings at Nyquist",
            });
        }
        let back_gain = match g.anti_windup {
            AntiWindup::Clamping => 0.0,
            AntiWindup::BackCalculation { tracking_time_s } => {
                positive("anti_windup.tracking_time_s", tracking_time_s)?;
                if tracking_time_s < t {
                    return Err(PidError::TooShort {
                        what: "anti_windup.tracking_time_s",
                        value: tracking_time_s,
                        min: t,
                        why: "a tracking time below one period over-corrects the integral",
                    });
                }
                t / tracking_time_s
            }
        };
        let tau = g.derivative_filter_s;
        Ok(Pid {
            g,
            ki_half_t: 0.5 * g.ki_a_per_m_s * t,
            d_pole: (2.0 * tau - t) / (2.0 * tau + t),
            d_gain: 2.0 * g.kd_a_s_per_m / (2.0 * tau + t),
            back_gain,
            integral_a: 0.0,
            derivative_a: 0.0,
            prev_error_m: 0.0,
            prev_derivative_input_m: 0.0,
            primed: false,
            output_a: 0.0,
            saturated: false,
        })
    }

    /// New gains for a running PID (a live gain change, issue 18): the coefficients
    /// are those of [`Pid::new`] with `g`, the state (integral, derivative, previous
    /// error) is kept, so the output moves only by what the new gains make of the
    /// present error. Refused, with the state untouched, when `g` is invalid.
    pub fn retune(&mut self, g: PidGains, sample_rate_hz: f64) -> Result<(), PidError> {
        let fresh = Pid::new(g, sample_rate_hz)?;
        self.g = fresh.g;
        self.ki_half_t = fresh.ki_half_t;
        self.d_pole = fresh.d_pole;
        self.d_gain = fresh.d_gain;
        self.back_gain = fresh.back_gain;
        Ok(())
    }

    pub fn gains(&self) -> &PidGains {
        &self.g
    }

    /// One loop period: setpoint and measured position in m → control current in A.
    pub fn update(&mut self, setpoint_m: f64, position_m: f64) -> f64 {
        let error = setpoint_m - position_m;
        let d_input = self.g.setpoint_weight_d * setpoint_m - position_m;
        let p_input = self.g.setpoint_weight_p * setpoint_m - position_m;
        if !(error.is_finite() && d_input.is_finite() && p_input.is_finite()) {
            return self.output_a;
        }
        if !self.primed {
            self.prev_error_m = error;
            self.prev_derivative_input_m = d_input;
            self.primed = true;
        }
        let limit = self.g.max_current_a;
        self.derivative_a = self.d_pole * self.derivative_a
            + self.d_gain * (d_input - self.prev_derivative_input_m);
        let p = self.g.kp_a_per_m * p_input;
        let increment = self.ki_half_t * (error + self.prev_error_m);
        let candidate = self.integral_a + increment;
        let unlimited = p + candidate + self.derivative_a;
        let output = match self.g.anti_windup {
            AntiWindup::Clamping => {
                let winding = (unlimited > limit && increment > 0.0)
                    || (unlimited < -limit && increment < 0.0);
                if !winding {
                    self.integral_a = candidate.clamp(-limit, limit);
                }
                let u = p + self.integral_a + self.derivative_a;
                self.saturated = u.abs() > limit;
                u.clamp(-limit, limit)
            }
            AntiWindup::BackCalculation { .. } => {
                let output = unlimited.clamp(-limit, limit);
                self.saturated = unlimited.abs() > limit;
                self.integral_a = candidate + self.back_gain * (output - unlimited);
                output
            }
        };
        self.prev_error_m = error;
        self.prev_derivative_input_m = d_input;
        self.output_a = output;
        output
    }

    /// Forget the past: zero integral and derivative, next sample primes the history.
    pub fn reset(&mut self) {
        self.integral_a = 0.0;
        self.derivative_a = 0.0;
        self.prev_error_m = 0.0;
        self.prev_derivative_input_m = 0.0;
        self.primed = false;
        self.output_a = 0.0;
        self.saturated = false;
    }

    /// The unlimited output exceeded ±i_max in the last update.
    pub fn is_saturated(&self) -> bool {
        self.saturated
    }

    /// The integral part, A.
    pub fn integral_a(&self) -> f64 {
        self.integral_a
    }
}
