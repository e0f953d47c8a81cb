//! One axis controller: the PID followed by up to [`MAX_FILTER_SECTIONS`] filter
//! sections (notches on bending modes, low-pass roll-off, lead-lag phase shaping) and
//! the final current limit.
//!
//! Why the order PID → filters: the sections shape the loop's frequency response, and
//! placing them after the PID filters the derivative's high-frequency gain too. Why the
//! limit again after the filters: a lead or a lightly damped section can overshoot the
//! PID's own limit for a few samples; the amplifier must never see more than `±i_max`.
//! The integrator's anti-windup acts on the PID's limit; the designed sections all have
//! unity DC gain, so in the steady state, where windup happens, both limits coincide.

use crate::filters::Biquad;
use crate::pid::Pid;

/// Most filter sections behind one PID.
pub const MAX_FILTER_SECTIONS: usize = 4;

/// Too many sections for one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{count} filter sections given, at most {max} allowed")]
pub struct TooManySections {
    pub count: usize,
    pub max: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AxisController {
    pid: Pid,
    sections: heapless::Vec<Biquad, MAX_FILTER_SECTIONS>,
    max_current_a: f64,
    saturated: bool,
}

impl AxisController {
    /// The output limit is the PID's `max_current_a`.
    pub fn new(pid: Pid, sections: &[Biquad]) -> Result<AxisController, TooManySections> {
        let sections = heapless::Vec::from_slice(sections).map_err(|_| TooManySections {
            count: sections.len(),
            max: MAX_FILTER_SECTIONS,
        })?;
        Ok(AxisController {
            max_current_a: pid.gains().max_current_a,
            pid,
            sections,
            saturated: false,
        })
    }

    /// One loop period: setpoint and position in m (bearing axis) → control current, A.
    #[inline]
    pub fn step(&mut self, setpoint_m: f64, position_m: f64) -> f64 {
        let mut u = self.pid.update(setpoint_m, position_m);
        for s in self.sections.iter_mut() {
            u = s.step(u);
        }
        let limited = u.clamp(-self.max_current_a, self.max_current_a);
        self.saturated = self.pid.is_saturated() || limited != u;
        limited
    }

    /// Forget the past of the PID and of every section.
    pub fn reset(&mut self) {
        self.pid.reset();
        for s in self.sections.iter_mut() {
            s.reset();
        }
        self.saturated = false;
    }

    /// The PID or the final limit clipped the output in the last step.
    pub fn is_saturated(&self) -> bool {
        self.saturated
    }

    /// New PID gains, state kept (see [`Pid::retune`]); the output limit follows.
    pub fn retune(
        &mut self,
        g: crate::pid::PidGains,
        sample_rate_hz: f64,
    ) -> Result<(), crate::pid::PidError> {
        self.pid.retune(g, sample_rate_hz)?;
        self.max_current_a = g.max_current_a;
        Ok(())
    }

    /// A whole new set (see [`crate::tuning::AxisSet`]): the PID's gains as
    /// [`AxisController::retune`], every section's coefficients replaced with its state
    /// kept. The set must have as many sections as the axis (a live change sets
    /// parameters; adding or removing a section is a configuration change).
    pub fn retune_set(
        &mut self,
        set: &crate::tuning::AxisSet,
        sample_rate_hz: f64,
    ) -> Result<(), crate::pid::PidError> {
        debug_assert_eq!(set.sections.len(), self.sections.len());
        self.retune(set.gains, sample_rate_hz)?;
        for (s, n) in self.sections.iter_mut().zip(set.sections.iter()) {
            s.set_coefficients(n);
        }
        Ok(())
    }

    pub fn pid(&self) -> &Pid {
        &self.pid
    }

    pub fn sections(&self) -> &[Biquad] {
        &self.sections
    }

    pub fn max_current_a(&self) -> f64 {
        self.max_current_a
    }
}
