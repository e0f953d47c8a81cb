//! The controller as one fixed-rate step: sensor sample in, command out.
//!
//! Each `step` runs, in this order: the watchdog on the sample's cycle counter, the
//! channel validity check, the sensor → bearing transform, the supervisor (state,
//! setpoints, enable mask, drive and brake), then the axis controllers of the enabled
//! axes. Disabled axes are held in reset, so an axis that comes back (next lift-off)
//! starts without stale integrator or filter state.
//!
//! Why no I/O, clocks or allocation here: the same code runs against the co-simulated
//! plant and against a real rig at 10 kHz; everything is sized at construction
//! (heapless events, fixed arrays of at most five axes) and time is the sample's.

use crate::axis::AxisController;
use crate::config::{build, ConfigError, ControllerConfig};
use crate::excitation::{Excitation, ExcitationError, ExcitationSpec};
use crate::layout::{AxisLayout, AxisMask, AXIAL_AXIS, MAX_AXES, MAX_SENSOR_PLANES};
use crate::pid::{Pid, PidError, PidGains};
use crate::supervisor::{
    AlarmFlags, Event, EventLog, OperatorCommand, Refusal, State, Supervisor, SupervisorInput,
};
use crate::transform::SensorToBearing;
use crate::tuning::AxisSet;
use crate::watchdog::Watchdog;

/// One sensor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSample {
    /// Sequence counter of the sensor frames (the watchdog's input).
    pub cycle: u32,
    /// Rig (scenario) time of the sample, s.
    pub time_s: f64,
    /// Displacement per radial sensor plane in its sensor axes, m.
    pub radial_m: [[f64; 2]; MAX_SENSOR_PLANES],
    /// Axial displacement, m.
    pub axial_m: f64,
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Per channel: the sensor electronics report a good reading.
    pub radial_valid: [[bool; 2]; MAX_SENSOR_PLANES],
    pub axial_valid: bool,
    pub speed_valid: bool,
}

impl SensorSample {
    /// All channels valid, rotor centred and at rest.
    pub fn new(cycle: u32, time_s: f64) -> SensorSample {
        SensorSample {
            cycle,
            time_s,
            radial_m: [[0.0; 2]; MAX_SENSOR_PLANES],
            axial_m: 0.0,
            speed_rad_s: 0.0,
            radial_valid: [[true; 2]; MAX_SENSOR_PLANES],
            axial_valid: true,
            speed_valid: true,
        }
    }
}

/// What the controller tells the amplifiers, the drive and the brake this cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Cycle counter of the sample this command answers.
    pub cycle: u32,
    pub time_s: f64,
    /// Control current per control axis (see [`crate::layout`]), A; 0 where disabled.
    pub current_a: [f64; MAX_AXES],
    /// Amplifier enable, bit per control axis.
    pub enable_mask: AxisMask,
    pub drive_enabled: bool,
    pub speed_setpoint_rad_s: f64,
    pub brake_engaged: bool,
    /// Requested brake torque (opposing the rotation), N·m.
    pub brake_torque_n_m: f64,
    pub state: State,
    pub armed: bool,
    /// Latched alarms.
    pub alarms: AlarmFlags,
    /// What happened this cycle (and the accepted commands since the last one).
    pub events: EventLog,
    /// Measured position per control axis in bearing axes, m (for logging).
    pub position_m: [f64; MAX_AXES],
    /// Position setpoint per control axis, m.
    pub setpoint_m: [f64; MAX_AXES],
    /// Axes whose current was limited this cycle.
    pub saturated: AxisMask,
    /// The excitation added this cycle at the summing point behind the controller (ISO
    /// 14839-3), A, and its axis: `current_a[axis]` is the controller's output plus it.
    pub excitation: Option<(usize, f64)>,
}

impl Default for Command {
    fn default() -> Self {
        Command {
            cycle: 0,
            time_s: 0.0,
            current_a: [0.0; MAX_AXES],
            enable_mask: AxisMask::NONE,
            drive_enabled: false,
            speed_setpoint_rad_s: 0.0,
            brake_engaged: false,
            brake_torque_n_m: 0.0,
            state: State::Landed,
            armed: false,
            alarms: AlarmFlags::NONE,
            events: EventLog::default(),
            position_m: [0.0; MAX_AXES],
            setpoint_m: [0.0; MAX_AXES],
            saturated: AxisMask::NONE,
            excitation: None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Controller {
    loop_rate_hz: f64,
    layout: AxisLayout,
    planes: usize,
    transform: SensorToBearing,
    axes: [Option<AxisController>; MAX_AXES],
    supervisor: Supervisor,
    watchdog: Watchdog,
    /// The link reports a bus fault (bus-off, error-passive too long).
    bus_fault: bool,
    /// A sensitivity measurement's excitation, while it runs.
    excitation: Option<Excitation>,
    /// Live changes waiting for the next cycle boundary, one slot per axis (double
    /// buffer): changes of two axes before one step both take effect with it.
    pending_set: [Option<AxisSet>; MAX_AXES],
    out: Command,
}

/// Why a live gain change was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GainRefusal {
    #[error("axis {0} is not a controlled axis")]
    NoAxis(usize),
    #[error("axis {axis}: {source}")]
    Invalid { axis: usize, source: PidError },
    #[error("axis {axis} has {have} filter section(s), the new set {got}: a live change keeps the sections")]
    Sections {
        axis: usize,
        have: usize,
        got: usize,
    },
}

/// Largest excitation, as a share of the axis's current limit.
pub const MAX_EXCITATION_SHARE: f64 = 0.25;

/// Why an excitation was not started.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ExcitationRefusal {
    #[error("the rotor is {0:?}: an excitation runs only levitated or spinning")]
    NotLevitated(State),
    #[error("axis {0} is not a controlled axis")]
    NoAxis(usize),
    #[error("another excitation is running")]
    Busy,
    #[error(transparent)]
    Bad(#[from] ExcitationError),
}

impl Controller {
    /// Validate the configuration and build every stage; allocation ends here.
    pub fn new(config: &ControllerConfig) -> Result<Controller, ConfigError> {
        let built = build(config)?;
        let supervisor = Supervisor::new(
            config.supervisor,
            config.scenario,
            built.layout,
            config.loop_rate_hz,
        )
        .map_err(|e| ConfigError {
            key: format!("controller.{}", e.key),
            message: if e.value.is_nan() {
                e.problem.to_string()
            } else {
                format!("{} (got {})", e.problem, e.value)
            },
        })?;
        Ok(Controller {
            loop_rate_hz: config.loop_rate_hz,
            layout: built.layout,
            planes: config.sensor_planes.len(),
            transform: built.transform,
            axes: built.axes,
            supervisor,
            watchdog: Watchdog::new(config.watchdog.max_consecutive_missed),
            bus_fault: false,
            excitation: None,
            pending_set: Default::default(),
            out: Command::default(),
        })
    }

    /// Whether the bus is faulty now (the link's judgement of its error state: bus-off,
    /// or error-passive for longer than the rig allows). While it is, every step raises
    /// [`AlarmFlags::BUS`]: the alarm action runs once (drop with the coast-down, or
    /// e-stop), the alarm stays latched after the bus has come back, and the rotor
    /// levitates again only after the operator's `reset` (refused to arm while the
    /// fault is still there, since the next step latches it again).
    pub fn set_bus_fault(&mut self, fault: bool) {
        self.bus_fault = fault;
    }

    /// Start a sensitivity measurement's excitation on one axis: refused unless the
    /// rotor is levitated or spinning, and above [`MAX_EXCITATION_SHARE`] of the axis's
    /// current limit. It stops by itself at its end, and at once when the rotor leaves
    /// levitation (a drop, an alarm) or the axis is disabled.
    pub fn start_excitation(&mut self, spec: ExcitationSpec) -> Result<(), ExcitationRefusal> {
        let state = self.supervisor.state();
        if !matches!(state, State::Levitated | State::Spinning) {
            return Err(ExcitationRefusal::NotLevitated(state));
        }
        if self.excitation.is_some() {
            return Err(ExcitationRefusal::Busy);
        }
        let Some(Some(ax)) = self.axes.get(spec.axis) else {
            return Err(ExcitationRefusal::NoAxis(spec.axis));
        };
        let max = MAX_EXCITATION_SHARE * ax.pid().gains().max_current_a;
        self.excitation = Some(Excitation::new(spec, self.loop_rate_hz, max)?);
        Ok(())
    }

    /// Live gains for one axis's PID: checked now (as the configuration would be),
    /// applied at the start of the next [`Controller::step`], so a cycle never runs
    /// with half a change; a second request before then replaces the first. The PID's
    /// state is kept (see [`crate::pid::Pid::retune`]). Whether the new set is stable
    /// is the caller's check (the tools' linear closed loop), not the controller's.
    pub fn request_gains(&mut self, axis: usize, gains: PidGains) -> Result<(), GainRefusal> {
        let Some(Some(ax)) = self.axes.get(axis) else {
            return Err(GainRefusal::NoAxis(axis));
        };
        let set = AxisSet {
            gains,
            sections: heapless::Vec::from_slice(ax.sections()).unwrap_or_default(),
        };
        self.request_axis_set(axis, set)
    }

    /// A whole new set for one axis (its PID's gains and every filter section's
    /// coefficients, see [`crate::tuning`]): checked now, applied at the start of the
    /// next [`Controller::step`] (a second request for the same axis before then
    /// replaces the first; requests for other axes wait beside it).
    /// The PID's and the sections' states are kept, so the output moves only by what
    /// the new coefficients change. The set keeps the axis's number of sections.
    pub fn request_axis_set(&mut self, axis: usize, set: AxisSet) -> Result<(), GainRefusal> {
        let Some(Some(ax)) = self.axes.get(axis) else {
            return Err(GainRefusal::NoAxis(axis));
        };
        if set.sections.len() != ax.sections().len() {
            return Err(GainRefusal::Sections {
                axis,
                have: ax.sections().len(),
                got: set.sections.len(),
            });
        }
        Pid::new(set.gains, self.loop_rate_hz)
            .map_err(|source| GainRefusal::Invalid { axis, source })?;
        self.pending_set[axis] = Some(set);
        Ok(())
    }

    /// The gains of one axis's PID now in use.
    pub fn gains(&self, axis: usize) -> Option<PidGains> {
        self.axes.get(axis)?.as_ref().map(|a| *a.pid().gains())
    }

    /// Stop the excitation (nothing when none runs).
    pub fn stop_excitation(&mut self) {
        self.excitation = None;
    }

    /// The running excitation.
    pub fn excitation(&self) -> Option<&Excitation> {
        self.excitation.as_ref()
    }

    /// An operator command, applied at once; its events come with the next step.
    pub fn command(&mut self, command: OperatorCommand) -> Result<(), Refusal> {
        self.supervisor.command(command)
    }

    /// One loop period.
    pub fn step(&mut self, input: &SensorSample) -> &Command {
        // The cycle boundary: a requested gain change takes effect here, whole.
        for (slot, axis) in self.pending_set.iter_mut().zip(self.axes.iter_mut()) {
            if let (Some(set), Some(ax)) = (slot.take(), axis.as_mut()) {
                // Checked when requested: the same set at the same rate passes again.
                let _ = ax.retune_set(&set, self.loop_rate_hz);
            }
        }
        let out = &mut self.out;
        out.events.clear();

        let wd = self.watchdog.observe(input.cycle);
        if wd.missed > 0 {
            out.events.push(Event::SamplesMissed { count: wd.missed });
        }
        let mut alarms = AlarmFlags::NONE;
        if wd.alarm {
            alarms = alarms.union(AlarmFlags::WATCHDOG);
        }
        if self.bus_fault {
            alarms = alarms.union(AlarmFlags::BUS);
        }
        if !channels_good(input, self.planes, self.layout.axial) {
            alarms = alarms.union(AlarmFlags::SENSOR_FAULT);
        }

        let radial = self.transform.apply(&input.radial_m);
        let mut position_m = [0.0; MAX_AXES];
        for a in 0..self.layout.radial_ambs {
            position_m[2 * a] = radial[a][0];
            position_m[2 * a + 1] = radial[a][1];
        }
        if self.layout.axial {
            position_m[AXIAL_AXIS] = input.axial_m;
        }

        let sup = self.supervisor.update(
            &SupervisorInput {
                time_s: input.time_s,
                speed_rad_s: if input.speed_valid {
                    input.speed_rad_s
                } else {
                    f64::NAN
                },
                position_m,
                alarms,
            },
            &mut out.events,
        );

        let mut saturated = AxisMask::NONE;
        for (i, axis) in self.axes.iter_mut().enumerate() {
            out.current_a[i] = match axis {
                Some(ax) if sup.enable_mask.contains(i) => {
                    let i_a = ax.step(sup.setpoint_m[i], position_m[i]);
                    if ax.is_saturated() {
                        saturated = saturated.union(AxisMask::axis(i));
                        self.supervisor.note_saturation(i, &mut out.events);
                    }
                    i_a
                }
                Some(ax) => {
                    ax.reset();
                    0.0
                }
                None => 0.0,
            };
        }

        // The summing point behind the controller (ISO 14839-3): the excitation adds to
        // the axis's output, within the axis's current limit.
        out.excitation = None;
        if let Some(exc) = &mut self.excitation {
            let axis = exc.spec().axis;
            let levitated = matches!(sup.state, State::Levitated | State::Spinning)
                && sup.enable_mask.contains(axis);
            match (levitated, exc.next_value()) {
                (true, Some(e)) => {
                    let limit = self.axes[axis]
                        .as_ref()
                        .map_or(0.0, |a| a.pid().gains().max_current_a);
                    out.current_a[axis] = (out.current_a[axis] + e).clamp(-limit, limit);
                    out.excitation = Some((axis, e));
                }
                _ => self.excitation = None,
            }
        }

        out.cycle = input.cycle;
        out.time_s = input.time_s;
        out.enable_mask = sup.enable_mask;
        out.drive_enabled = sup.drive_enabled;
        out.speed_setpoint_rad_s = sup.speed_setpoint_rad_s;
        out.brake_engaged = sup.brake_engaged;
        out.brake_torque_n_m = sup.brake_torque_n_m;
        out.state = sup.state;
        out.armed = sup.armed;
        out.alarms = sup.alarms;
        out.position_m = position_m;
        out.setpoint_m = sup.setpoint_m;
        out.saturated = saturated;
        &self.out
    }

    /// The last command (as returned by the last `step`).
    pub fn last_command(&self) -> &Command {
        &self.out
    }

    pub fn state(&self) -> State {
        self.supervisor.state()
    }

    pub fn layout(&self) -> AxisLayout {
        self.layout
    }

    pub fn loop_rate_hz(&self) -> f64 {
        self.loop_rate_hz
    }

    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    pub fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    pub fn transform(&self) -> &SensorToBearing {
        &self.transform
    }

    /// The controller of control axis `index`, if configured.
    pub fn axis(&self, index: usize) -> Option<&AxisController> {
        self.axes.get(index).and_then(Option::as_ref)
    }
}

/// Every configured channel flagged valid and finite.
fn channels_good(s: &SensorSample, planes: usize, axial: bool) -> bool {
    let radial =
        (0..planes).all(|p| (0..2).all(|k| s.radial_valid[p][k] && s.radial_m[p][k].is_finite()));
    let axial = !axial || (s.axial_valid && s.axial_m.is_finite());
    radial && axial && s.speed_valid && s.speed_rad_s.is_finite()
}
