//! The supervisor: the machine's operating state, what the operator may do in it, and
//! what the amplifiers, drive and brake are told.
//!
//! ```text
//!  Landed ─Arm, Levitate─▶ Levitating ─ramp done, rotor settled─▶ Levitated ─Spin─▶ Spinning
//!    ▲                    (setpoint: rest → centre)                   │                │
//!    │                                                                └─Drop, DropAt, alarm─┤
//!    │                                                                                   ▼
//!  Landed ◀─|Ω| < threshold─ CoastDown ◀─drive-enable delay (003_…: 1.0 s)─ Dropped
//!                            (brake or coast)                 (amplifiers off per pattern)
//!  EStop from anywhere: amplifiers and drive off, brake on. Reset (rotor at rest) → Landed.
//! ```
//!
//! Why a drop keeps the drive for a while: on the expander of 003_… the drive-enable
//! (alarm) signal of the magnetic bearing controller is delayed by 1.0 s to avoid
//! nuisance trips; the rotor spins on in its backup bearings under drive until then,
//! and only after the delay is the drive removed and the brake applied. The braked
//! coast-down of 002_… uses a constant torque chosen to bring the rotor to rest from
//! the drop speed in a given time (6420 rpm in 19 s): `Brake { seconds_to_rest }`
//! turns that time into `T = I_p |Ω| / t` at the moment the brake engages.
//!
//! Why drop patterns are masks: 002_… section II.B drops all axes, one axis at both
//! AMBs, one axis at one AMB and one whole AMB; each is exactly a set of amplifiers
//! switched off while the others keep controlling. [`DropPattern::disabled_axes`] is
//! that set.
//!
//! Why lift-off is judged at its end: a rotor resting on its backup bearing stays there
//! until the current overcomes gravity and the magnets' negative stiffness, so it lags
//! the ramp by tens of µm at first. The position error is therefore not an alarm during
//! the ramp; after it the rotor must come within half the alarm limit of the centre
//! within `lift_off_timeout_s`, else the position alarm is raised.
//!
//! Alarms (position error beyond the limit, a sensor fault flag, the watchdog) latch
//! until `Reset` while landed or in e-stop, and while levitated they take the
//! configured safe action: drop all axes (then coast down as configured) or e-stop.

use crate::layout::{radial_axis_index, AxisLayout, AxisMask, BearingAxis, AXIAL_AXIS, MAX_AXES};
use serde::Deserialize;

/// The operating state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum State {
    /// Rotor at rest on its backup bearings, amplifiers off.
    #[default]
    Landed,
    /// Lift-off: the setpoint ramps from the resting position to the centre.
    Levitating,
    /// At the centre, drive off.
    Levitated,
    /// At the centre, drive on with a speed setpoint.
    Spinning,
    /// Amplifiers of the drop pattern off; the drive-enable delay runs.
    Dropped,
    /// Drive off, braked or free coast-down to rest.
    CoastDown,
    /// Everything off, brake on, until `Reset`.
    EStop,
}

/// Which amplifiers a drop switches off (002_… section II.B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DropPattern {
    /// Every configured axis, radial and axial: a full delevitation.
    #[default]
    AllAxes,
    /// One bearing axis at every radial AMB (002_…: only x or only y active).
    OneAxisBothAmbs { axis: BearingAxis },
    /// Both axes of one radial AMB.
    OneAmb { amb: usize },
    /// One axis of one radial AMB.
    OneAxisOneAmb { amb: usize, axis: BearingAxis },
}

impl DropPattern {
    /// The axes this pattern switches off on `layout`.
    pub fn disabled_axes(self, layout: AxisLayout) -> Result<AxisMask, RefusalReason> {
        let check = |amb: usize| {
            if amb < layout.radial_ambs {
                Ok(())
            } else {
                Err(RefusalReason::NoSuchAmb {
                    amb,
                    count: layout.radial_ambs,
                })
            }
        };
        Ok(match self {
            DropPattern::AllAxes => layout.all(),
            DropPattern::OneAxisBothAmbs { axis } => (0..layout.radial_ambs)
                .map(|a| AxisMask::axis(radial_axis_index(a, axis)))
                .fold(AxisMask::NONE, AxisMask::union),
            DropPattern::OneAmb { amb } => {
                check(amb)?;
                BearingAxis::BOTH
                    .iter()
                    .map(|&k| AxisMask::axis(radial_axis_index(amb, k)))
                    .fold(AxisMask::NONE, AxisMask::union)
            }
            DropPattern::OneAxisOneAmb { amb, axis } => {
                check(amb)?;
                AxisMask::axis(radial_axis_index(amb, axis))
            }
        })
    }
}

/// A scenario drop condition, checked every cycle while levitated or spinning.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DropAt {
    /// `{ time_s = … }`: sample time reached.
    TimeS(f64),
    /// `{ speed_rad_s = … }`: |speed| reached (while spinning up to it).
    SpeedRadS(f64),
}

/// A scripted drop: when and which axes.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    pub drop_at: DropAt,
    #[serde(default)]
    pub pattern: DropPattern,
}

/// What an alarm does while the rotor is levitated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlarmAction {
    /// Drop all axes, then the configured coast-down (as 003_…'s alarm shutdown).
    #[default]
    DropAll,
    /// Everything off and brake on at once.
    EStop,
}

/// How the rotor comes to rest after the drive-enable delay.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, serde::Serialize)]
#[serde(tag = "mode", rename_all = "kebab-case", deny_unknown_fields)]
pub enum CoastDownPlan {
    /// Drive off, no brake: aerodynamic drag and backup-bearing friction only.
    #[default]
    Coast,
    /// Brake: constant torque `I_p |Ω| / seconds_to_rest` from the speed at engagement
    /// (002_…), or the full `brake_torque_max_n_m` without a time.
    Brake {
        #[serde(default)]
        seconds_to_rest: Option<f64>,
    },
}

/// Latched alarms, one bit each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct AlarmFlags(pub u8);

impl AlarmFlags {
    pub const NONE: AlarmFlags = AlarmFlags(0);
    /// Position error (from the setpoint) beyond the alarm limit.
    pub const POSITION: AlarmFlags = AlarmFlags(1);
    /// A sensor channel flagged invalid or not finite.
    pub const SENSOR_FAULT: AlarmFlags = AlarmFlags(2);
    /// More than N consecutive sensor samples missed.
    pub const WATCHDOG: AlarmFlags = AlarmFlags(4);
    /// The bus the controller talks to is faulty: bus-off, or error-passive for longer
    /// than the rig allows (the link reports it: [`crate::Controller::set_bus_fault`]).
    pub const BUS: AlarmFlags = AlarmFlags(8);
    const ALL: [(AlarmFlags, &'static str); 4] = [
        (AlarmFlags::POSITION, "position"),
        (AlarmFlags::SENSOR_FAULT, "sensor fault"),
        (AlarmFlags::WATCHDOG, "watchdog"),
        (AlarmFlags::BUS, "bus fault"),
    ];

    pub fn contains(self, other: AlarmFlags) -> bool {
        self.0 & other.0 == other.0 && other.0 != 0
    }

    pub fn union(self, other: AlarmFlags) -> AlarmFlags {
        AlarmFlags(self.0 | other.0)
    }

    pub fn without(self, other: AlarmFlags) -> AlarmFlags {
        AlarmFlags(self.0 & !other.0)
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

impl core::fmt::Display for AlarmFlags {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        let mut first = true;
        for (flag, name) in AlarmFlags::ALL {
            if self.contains(flag) {
                if !first {
                    f.write_str(", ")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        Ok(())
    }
}

/// Supervisor limits, `[controller.supervisor]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorConfig {
    /// Speed of the lift-off setpoint ramp per axis, m/s. Chosen so that the current
    /// the ramp demands stays inside the amplifier limit (the supervisor reports a
    /// `LiftOffSaturation` event if it does not).
    pub lift_off_rate_m_s: f64,
    /// Time after the end of the ramp for the rotor to come within half the position
    /// alarm limit of the centre; then the position alarm is raised, s.
    #[serde(default = "default_lift_off_timeout_s")]
    pub lift_off_timeout_s: f64,
    /// Levitate is refused above this |speed| (the rotor may be coasting in its backup
    /// bearings), rad/s.
    pub max_lift_off_speed_rad_s: f64,
    /// Largest accepted |speed setpoint|, rad/s.
    pub max_speed_rad_s: f64,
    /// CoastDown ends, and Reset from e-stop is accepted, below this |speed|, rad/s.
    pub landed_speed_rad_s: f64,
    /// Delay from the drop to drive off and brake on, s (003_…: 1.0 s).
    #[serde(default = "default_drive_enable_delay_s")]
    pub drive_enable_delay_s: f64,
    /// Radial position error (magnitude at each AMB plane, from the setpoint) that
    /// raises the position alarm, m.
    pub position_alarm_limit_m: f64,
    /// Axial position error for the alarm, m (default: the radial limit).
    #[serde(default)]
    pub axial_position_alarm_limit_m: Option<f64>,
    #[serde(default)]
    pub alarm_action: AlarmAction,
    /// Coast-down after a drop until an operator `Brake`/`Coast` says otherwise.
    #[serde(default)]
    pub coast_down: CoastDownPlan,
    /// Full brake torque (e-stop, `Brake` without a time; limit of a timed brake), N·m.
    #[serde(default)]
    pub brake_torque_max_n_m: f64,
    /// Rotor polar moment of inertia, kg·m²: turns a time to rest into a brake torque.
    #[serde(default)]
    pub polar_inertia_kg_m2: Option<f64>,
}

fn default_drive_enable_delay_s() -> f64 {
    1.0
}

fn default_lift_off_timeout_s() -> f64 {
    1.0
}

/// A supervisor parameter out of range; `key` is relative to `[controller]`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{key}: {problem} (got {value})")]
pub struct ParameterError {
    pub key: &'static str,
    pub problem: &'static str,
    pub value: f64,
}

/// An operator command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OperatorCommand {
    /// Permit lift-off (landed, no alarm latched).
    Arm,
    /// Lift off: ramp to the centre.
    Levitate,
    /// Drive to a speed (levitated or spinning).
    Spin { speed_rad_s: f64 },
    /// Switch amplifiers off per pattern.
    Drop { pattern: DropPattern },
    /// Brake in the coast-down (now, if already coasting down).
    Brake { seconds_to_rest: Option<f64> },
    /// Free coast-down (now, if already coasting down).
    Coast,
    /// Everything off, brake on. Never refused.
    EStop,
    /// Leave e-stop (rotor nearly at rest), or clear latched alarms when landed.
    Reset,
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RefusalReason {
    #[error("not armed: send Arm while landed first")]
    NotArmed,
    #[error("already armed")]
    AlreadyArmed,
    #[error("not landed: arm only with the rotor at rest on its backup bearings")]
    NotLanded,
    #[error("not levitated: lift the rotor off first")]
    NotLevitated,
    #[error("lift-off in progress: wait until the rotor is levitated")]
    LiftOffInProgress,
    #[error("already levitated")]
    AlreadyLevitated,
    #[error("already dropped: wait until the coast-down has ended")]
    AlreadyDropped,
    #[error("speed {speed_rad_s} rad/s too high to lift off (at most {max_rad_s} rad/s)")]
    SpeedTooHighForLiftOff { speed_rad_s: f64, max_rad_s: f64 },
    #[error("speed setpoint {requested_rad_s} rad/s outside ±{max_rad_s} rad/s")]
    SpeedOutOfRange {
        requested_rad_s: f64,
        max_rad_s: f64,
    },
    #[error("rotor still turning at {speed_rad_s} rad/s (at rest below {threshold_rad_s} rad/s)")]
    StillTurning {
        speed_rad_s: f64,
        threshold_rad_s: f64,
    },
    #[error("alarm latched ({alarms}): Reset while landed to clear it")]
    AlarmLatched { alarms: AlarmFlags },
    #[error("e-stop active: Reset first")]
    EStopActive,
    #[error("reset only in e-stop or landed")]
    NotStopped,
    #[error("no radial AMB {amb}: the controller has {count}")]
    NoSuchAmb { amb: usize, count: usize },
    #[error("invalid argument: {what}")]
    InvalidArgument { what: &'static str },
    #[error("a time to rest needs supervisor.polar_inertia_kg_m2")]
    NoPolarInertia,
    #[error("no sensor sample yet: the speed is unknown")]
    NoSensorData,
}

/// A refused command: what, in which state, why.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{command:?} refused in {state:?}: {reason}")]
pub struct Refusal {
    pub command: OperatorCommand,
    pub state: State,
    pub reason: RefusalReason,
}

/// What started a drop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DropCause {
    Operator,
    ScenarioTime,
    ScenarioSpeed,
    Alarm(AlarmFlags),
}

/// Something that happened in a cycle (reported once, in that cycle's command).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    StateChanged {
        from: State,
        to: State,
    },
    DropTriggered {
        pattern: DropPattern,
        cause: DropCause,
    },
    AlarmRaised {
        alarm: AlarmFlags,
    },
    /// Drive enable removed after the drop delay.
    DriveDisabled,
    /// Brake engaged (or its torque changed); `limited` if a timed brake asked for
    /// more than `brake_torque_max_n_m`.
    BrakeApplied {
        torque_n_m: f64,
        limited: bool,
    },
    BrakeReleased,
    /// Sensor samples missed (see the watchdog).
    SamplesMissed {
        count: u32,
    },
    /// An axis hit its current limit during lift-off: the ramp rate is too high.
    LiftOffSaturation {
        axis: usize,
    },
    /// An operator command arrived since the last step (accepted or refused): the
    /// controller's inputs besides the samples, so that a log of samples and these
    /// events replays the controller exactly (`amb replay --controller`).
    CommandReceived {
        command: OperatorCommand,
        accepted: bool,
    },
}

/// Most events one cycle reports; more are counted in [`EventLog::lost`].
pub const MAX_EVENTS: usize = 16;

/// The events of one cycle, without allocation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EventLog {
    pub events: heapless::Vec<Event, MAX_EVENTS>,
    /// Events that did not fit.
    pub lost: u32,
}

impl EventLog {
    pub fn push(&mut self, e: Event) {
        if self.events.push(e).is_err() {
            self.lost = self.lost.saturating_add(1);
        }
    }

    pub fn clear(&mut self) {
        self.events.clear();
        self.lost = 0;
    }

    fn drain_into(&mut self, other: &mut EventLog) {
        for e in self.events.iter() {
            other.push(*e);
        }
        other.lost = other.lost.saturating_add(self.lost);
        self.clear();
    }
}

/// What the supervisor sees each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorInput {
    pub time_s: f64,
    pub speed_rad_s: f64,
    /// Position per control axis in bearing axes, m.
    pub position_m: [f64; MAX_AXES],
    /// Alarms detected outside the supervisor this cycle (sensor fault, watchdog).
    pub alarms: AlarmFlags,
}

/// What the supervisor decides each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SupervisorOutput {
    pub state: State,
    pub armed: bool,
    /// Position setpoint per control axis, m.
    pub setpoint_m: [f64; MAX_AXES],
    pub enable_mask: AxisMask,
    pub drive_enabled: bool,
    pub speed_setpoint_rad_s: f64,
    pub brake_engaged: bool,
    pub brake_torque_n_m: f64,
    /// Latched alarms.
    pub alarms: AlarmFlags,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Supervisor {
    cfg: SupervisorConfig,
    scenario: Option<ScenarioConfig>,
    layout: AxisLayout,
    delay_cycles: u32,
    lift_step_m: f64,
    axial_limit_m: f64,
    state: State,
    armed: bool,
    alarms: AlarmFlags,
    plan: CoastDownPlan,
    disabled: AxisMask,
    dropped_cycles: u32,
    setpoint_m: [f64; MAX_AXES],
    lift_started: bool,
    settle_cycles: u32,
    settle_timeout_cycles: u32,
    lift_saturation_reported: AxisMask,
    spin_setpoint_rad_s: f64,
    drive_held: bool,
    brake_engaged: bool,
    brake_torque_n_m: f64,
    scenario_done: bool,
    last_speed_rad_s: Option<f64>,
    pending: EventLog,
}

impl Supervisor {
    pub fn new(
        cfg: SupervisorConfig,
        scenario: Option<ScenarioConfig>,
        layout: AxisLayout,
        loop_rate_hz: f64,
    ) -> Result<Supervisor, ParameterError> {
        let err = |key, problem, value| {
            Err(ParameterError {
                key,
                problem,
                value,
            })
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let non_neg = |v: f64| v.is_finite() && v >= 0.0;
        if !pos(loop_rate_hz) {
            return err("loop_rate_hz", "must be finite and > 0", loop_rate_hz);
        }
        if !pos(cfg.lift_off_rate_m_s) {
            return err(
                "supervisor.lift_off_rate_m_s",
                "must be finite and > 0",
                cfg.lift_off_rate_m_s,
            );
        }
        if !non_neg(cfg.lift_off_timeout_s) || cfg.lift_off_timeout_s > 3600.0 {
            return err(
                "supervisor.lift_off_timeout_s",
                "must be between 0 and 3600 s",
                cfg.lift_off_timeout_s,
            );
        }
        if !non_neg(cfg.max_lift_off_speed_rad_s) {
            return err(
                "supervisor.max_lift_off_speed_rad_s",
                "must be finite and ≥ 0",
                cfg.max_lift_off_speed_rad_s,
            );
        }
        if !pos(cfg.max_speed_rad_s) {
            return err(
                "supervisor.max_speed_rad_s",
                "must be finite and > 0",
                cfg.max_speed_rad_s,
            );
        }
        if !pos(cfg.landed_speed_rad_s) {
            return err(
                "supervisor.landed_speed_rad_s",
                "must be finite and > 0 (the coast-down ends below it)",
                cfg.landed_speed_rad_s,
            );
        }
        if !non_neg(cfg.drive_enable_delay_s) || cfg.drive_enable_delay_s > 3600.0 {
            return err(
                "supervisor.drive_enable_delay_s",
                "must be between 0 and 3600 s",
                cfg.drive_enable_delay_s,
            );
        }
        if !pos(cfg.position_alarm_limit_m) {
            return err(
                "supervisor.position_alarm_limit_m",
                "must be finite and > 0",
                cfg.position_alarm_limit_m,
            );
        }
        if let Some(l) = cfg.axial_position_alarm_limit_m {
            if !pos(l) {
                return err(
                    "supervisor.axial_position_alarm_limit_m",
                    "must be finite and > 0",
                    l,
                );
            }
        }
        if !non_neg(cfg.brake_torque_max_n_m) {
            return err(
                "supervisor.brake_torque_max_n_m",
                "must be finite and ≥ 0",
                cfg.brake_torque_max_n_m,
            );
        }
        if let Some(j) = cfg.polar_inertia_kg_m2 {
            if !pos(j) {
                return err(
                    "supervisor.polar_inertia_kg_m2",
                    "must be finite and > 0",
                    j,
                );
            }
        }
        if let CoastDownPlan::Brake {
            seconds_to_rest: Some(t),
        } = cfg.coast_down
        {
            if !pos(t) {
                return err(
                    "supervisor.coast_down.seconds_to_rest",
                    "must be finite and > 0",
                    t,
                );
            }
            if cfg.polar_inertia_kg_m2.is_none() {
                return err(
                    "supervisor.polar_inertia_kg_m2",
                    "is needed for coast_down.seconds_to_rest (torque = I_p |Ω| / t)",
                    f64::NAN,
                );
            }
        }
        if let Some(s) = scenario {
            match s.drop_at {
                DropAt::TimeS(t) if !non_neg(t) => {
                    return err("scenario.drop_at.time_s", "must be finite and ≥ 0", t)
                }
                DropAt::SpeedRadS(w) if !pos(w) || w > cfg.max_speed_rad_s => return err(
                    "scenario.drop_at.speed_rad_s",
                    "must be > 0 and at most supervisor.max_speed_rad_s (else it is never reached)",
                    w,
                ),
                _ => {}
            }
            if let Err(RefusalReason::NoSuchAmb { amb, .. }) = s.pattern.disabled_axes(layout) {
                return err(
                    "scenario.pattern.amb",
                    "names a radial AMB that is not configured",
                    amb as f64,
                );
            }
        }
        let dt = 1.0 / loop_rate_hz;
        Ok(Supervisor {
            cfg,
            scenario,
            layout,
            delay_cycles: (cfg.drive_enable_delay_s * loop_rate_hz).round() as u32,
            lift_step_m: cfg.lift_off_rate_m_s * dt,
            axial_limit_m: cfg
                .axial_position_alarm_limit_m
                .unwrap_or(cfg.position_alarm_limit_m),
            state: State::Landed,
            armed: false,
            alarms: AlarmFlags::NONE,
            plan: cfg.coast_down,
            disabled: AxisMask::NONE,
            dropped_cycles: 0,
            setpoint_m: [0.0; MAX_AXES],
            lift_started: false,
            settle_cycles: 0,
            settle_timeout_cycles: (cfg.lift_off_timeout_s * loop_rate_hz).round() as u32,
            lift_saturation_reported: AxisMask::NONE,
            spin_setpoint_rad_s: 0.0,
            drive_held: false,
            brake_engaged: false,
            brake_torque_n_m: 0.0,
            scenario_done: false,
            last_speed_rad_s: None,
            pending: EventLog::default(),
        })
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    pub fn alarms(&self) -> AlarmFlags {
        self.alarms
    }

    pub fn layout(&self) -> AxisLayout {
        self.layout
    }

    /// The coast-down that the next (or current) brake engagement applies.
    pub fn coast_down_plan(&self) -> CoastDownPlan {
        self.plan
    }

    /// Apply an operator command now (its events appear in the next cycle's output).
    pub fn command(&mut self, command: OperatorCommand) -> Result<(), Refusal> {
        let r = self.apply_command(command);
        self.pending.push(Event::CommandReceived {
            command,
            accepted: r.is_ok(),
        });
        r
    }

    fn apply_command(&mut self, command: OperatorCommand) -> Result<(), Refusal> {
        use State::*;
        let state = self.state;
        let refuse = |reason| {
            Err(Refusal {
                command,
                state,
                reason,
            })
        };
        match command {
            OperatorCommand::EStop => {
                self.enter_estop();
                Ok(())
            }
            OperatorCommand::Reset => match state {
                EStop => match self.last_speed_rad_s {
                    None => refuse(RefusalReason::NoSensorData),
                    Some(w) if w.abs() >= self.cfg.landed_speed_rad_s => {
                        refuse(RefusalReason::StillTurning {
                            speed_rad_s: w,
                            threshold_rad_s: self.cfg.landed_speed_rad_s,
                        })
                    }
                    Some(_) => {
                        self.alarms = AlarmFlags::NONE;
                        self.enter_landed();
                        Ok(())
                    }
                },
                Landed => {
                    self.alarms = AlarmFlags::NONE;
                    self.armed = false;
                    Ok(())
                }
                _ => refuse(RefusalReason::NotStopped),
            },
            OperatorCommand::Arm => match state {
                Landed if self.armed => refuse(RefusalReason::AlreadyArmed),
                Landed if !self.alarms.is_empty() => refuse(RefusalReason::AlarmLatched {
                    alarms: self.alarms,
                }),
                Landed => {
                    self.armed = true;
                    self.scenario_done = false;
                    Ok(())
                }
                EStop => refuse(RefusalReason::EStopActive),
                _ => refuse(RefusalReason::NotLanded),
            },
            OperatorCommand::Levitate => match state {
                Landed => {
                    if !self.armed {
                        return refuse(RefusalReason::NotArmed);
                    }
                    if !self.alarms.is_empty() {
                        return refuse(RefusalReason::AlarmLatched {
                            alarms: self.alarms,
                        });
                    }
                    let Some(w) = self.last_speed_rad_s else {
                        return refuse(RefusalReason::NoSensorData);
                    };
                    if w.abs() > self.cfg.max_lift_off_speed_rad_s {
                        return refuse(RefusalReason::SpeedTooHighForLiftOff {
                            speed_rad_s: w,
                            max_rad_s: self.cfg.max_lift_off_speed_rad_s,
                        });
                    }
                    self.lift_started = false;
                    self.settle_cycles = 0;
                    self.lift_saturation_reported = AxisMask::NONE;
                    self.set_state(Levitating);
                    Ok(())
                }
                Levitating | Levitated | Spinning => refuse(RefusalReason::AlreadyLevitated),
                Dropped | CoastDown => refuse(RefusalReason::AlreadyDropped),
                EStop => refuse(RefusalReason::EStopActive),
            },
            OperatorCommand::Spin { speed_rad_s } => match state {
                Levitated | Spinning => {
                    if !speed_rad_s.is_finite() || speed_rad_s.abs() > self.cfg.max_speed_rad_s {
                        return refuse(RefusalReason::SpeedOutOfRange {
                            requested_rad_s: speed_rad_s,
                            max_rad_s: self.cfg.max_speed_rad_s,
                        });
                    }
                    self.spin_setpoint_rad_s = speed_rad_s;
                    self.set_state(Spinning);
                    Ok(())
                }
                Levitating => refuse(RefusalReason::LiftOffInProgress),
                Landed => refuse(RefusalReason::NotLevitated),
                Dropped | CoastDown => refuse(RefusalReason::AlreadyDropped),
                EStop => refuse(RefusalReason::EStopActive),
            },
            OperatorCommand::Drop { pattern } => match state {
                Levitated | Spinning => match pattern.disabled_axes(self.layout) {
                    Ok(_) => {
                        self.enter_dropped(pattern, DropCause::Operator);
                        Ok(())
                    }
                    Err(reason) => refuse(reason),
                },
                Levitating => refuse(RefusalReason::LiftOffInProgress),
                Landed => refuse(RefusalReason::NotLevitated),
                Dropped | CoastDown => refuse(RefusalReason::AlreadyDropped),
                EStop => refuse(RefusalReason::EStopActive),
            },
            OperatorCommand::Brake { seconds_to_rest } => match state {
                Landed => refuse(RefusalReason::NotLevitated),
                EStop => refuse(RefusalReason::EStopActive),
                _ => {
                    if let Some(t) = seconds_to_rest {
                        if !(t.is_finite() && t > 0.0) {
                            return refuse(RefusalReason::InvalidArgument {
                                what: "seconds_to_rest must be finite and > 0",
                            });
                        }
                        if self.cfg.polar_inertia_kg_m2.is_none() {
                            return refuse(RefusalReason::NoPolarInertia);
                        }
                    }
                    self.plan = CoastDownPlan::Brake { seconds_to_rest };
                    if state == CoastDown {
                        self.apply_plan();
                    }
                    Ok(())
                }
            },
            OperatorCommand::Coast => match state {
                Landed => refuse(RefusalReason::NotLevitated),
                EStop => refuse(RefusalReason::EStopActive),
                _ => {
                    self.plan = CoastDownPlan::Coast;
                    if state == CoastDown {
                        self.apply_plan();
                    }
                    Ok(())
                }
            },
        }
    }

    /// An axis reached its current limit; reported once per axis and lift-off.
    pub fn note_saturation(&mut self, axis: usize, log: &mut EventLog) {
        if self.state == State::Levitating && !self.lift_saturation_reported.contains(axis) {
            self.lift_saturation_reported =
                self.lift_saturation_reported.union(AxisMask::axis(axis));
            log.push(Event::LiftOffSaturation { axis });
        }
    }

    /// One cycle; its events (and those of the commands since the last cycle) are
    /// appended to `log`.
    pub fn update(&mut self, input: &SupervisorInput, log: &mut EventLog) -> SupervisorOutput {
        use State::*;
        if input.speed_rad_s.is_finite() {
            self.last_speed_rad_s = Some(input.speed_rad_s);
        }
        let speed = self.last_speed_rad_s.unwrap_or(0.0);

        // Lift-off starts where the rotor rests: zero error, no jump in the current.
        if self.state == Levitating && !self.lift_started {
            for (i, s) in self.setpoint_m.iter_mut().enumerate() {
                let p = input.position_m[i];
                *s = if self.layout.has_axis(i) && p.is_finite() {
                    p
                } else {
                    0.0
                };
            }
            self.lift_started = true;
        }

        // Alarms. During lift-off the rotor lags the ramp on purpose (it stays on its
        // backup bearing until the current overcomes gravity and the negative
        // stiffness), so the position error is judged once the ramp is done.
        let mut now = input.alarms;
        if matches!(self.state, Levitated | Spinning)
            && self.position_error_above(input, self.cfg.position_alarm_limit_m, self.axial_limit_m)
        {
            now = now.union(AlarmFlags::POSITION);
        }
        self.raise(now);

        // Scripted drop.
        if matches!(self.state, Levitated | Spinning) && !self.scenario_done {
            if let Some(s) = self.scenario {
                let cause = match s.drop_at {
                    DropAt::TimeS(t) if input.time_s >= t => Some(DropCause::ScenarioTime),
                    DropAt::SpeedRadS(w) if speed.abs() >= w => Some(DropCause::ScenarioSpeed),
                    _ => None,
                };
                if let Some(cause) = cause {
                    self.scenario_done = true;
                    self.enter_dropped(s.pattern, cause);
                }
            }
        }

        // Progress within the state.
        match self.state {
            Levitating => {
                let step = self.lift_step_m;
                let mut done = true;
                for s in self.setpoint_m.iter_mut() {
                    *s = if s.abs() <= step {
                        0.0
                    } else {
                        *s - step * s.signum()
                    };
                    done &= *s == 0.0;
                }
                if done {
                    // Levitated once the rotor has followed to within half the alarm
                    // limit; a rotor that does not within the timeout raises the
                    // position alarm.
                    let half = 0.5;
                    if !self.position_error_above(
                        input,
                        half * self.cfg.position_alarm_limit_m,
                        half * self.axial_limit_m,
                    ) {
                        self.set_state(Levitated);
                    } else if self.settle_cycles >= self.settle_timeout_cycles {
                        self.raise(AlarmFlags::POSITION);
                    } else {
                        self.settle_cycles += 1;
                    }
                }
            }
            Dropped => {
                if self.dropped_cycles >= self.delay_cycles {
                    self.set_state(CoastDown);
                    self.drive_held = false;
                    self.pending.push(Event::DriveDisabled);
                    self.apply_plan();
                } else {
                    self.dropped_cycles += 1;
                }
            }
            CoastDown => {
                if speed.abs() < self.cfg.landed_speed_rad_s {
                    self.enter_landed();
                }
            }
            Landed | Levitated | Spinning | EStop => {}
        }

        self.pending.drain_into(log);
        self.output()
    }

    fn output(&self) -> SupervisorOutput {
        use State::*;
        let all = self.layout.all();
        let enable_mask = match self.state {
            Landed | EStop => AxisMask::NONE,
            Levitating | Levitated | Spinning => all,
            Dropped | CoastDown => all.without(self.disabled),
        };
        let drive_enabled = self.state == Spinning || (self.state == Dropped && self.drive_held);
        let setpoint_m = if self.state == Levitating {
            self.setpoint_m
        } else {
            [0.0; MAX_AXES]
        };
        SupervisorOutput {
            state: self.state,
            armed: self.armed,
            setpoint_m,
            enable_mask,
            drive_enabled,
            speed_setpoint_rad_s: if drive_enabled {
                self.spin_setpoint_rad_s
            } else {
                0.0
            },
            brake_engaged: self.brake_engaged,
            brake_torque_n_m: self.brake_torque_n_m,
            alarms: self.alarms,
        }
    }

    /// Radial error magnitude at any AMB plane, or the axial error, above its limit.
    fn position_error_above(&self, input: &SupervisorInput, radial_m: f64, axial_m: f64) -> bool {
        let e = |i: usize| input.position_m[i] - self.setpoint_m[i];
        // NaN (a bad channel) counts as beyond: that is the sensor-fault alarm's job,
        // but it must not pass for a settled rotor either.
        let beyond = |err: f64, limit: f64| err.is_nan() || err > limit;
        let radial =
            (0..self.layout.radial_ambs).any(|a| beyond(e(2 * a).hypot(e(2 * a + 1)), radial_m));
        radial || (self.layout.axial && beyond(e(AXIAL_AXIS).abs(), axial_m))
    }

    /// Latch `now`, report the new alarms, take the safe action for the state.
    fn raise(&mut self, now: AlarmFlags) {
        use State::*;
        let new = now.without(self.alarms);
        for (flag, _) in AlarmFlags::ALL {
            if new.contains(flag) {
                self.pending.push(Event::AlarmRaised { alarm: flag });
            }
        }
        self.alarms = self.alarms.union(now);
        if now.is_empty() {
            return;
        }
        match (self.state, self.cfg.alarm_action) {
            (Levitating | Levitated | Spinning | Dropped | CoastDown, AlarmAction::EStop) => {
                self.enter_estop();
            }
            (Levitating | Levitated | Spinning, AlarmAction::DropAll) => {
                self.enter_dropped(DropPattern::AllAxes, DropCause::Alarm(now));
            }
            (Dropped | CoastDown, AlarmAction::DropAll) if self.disabled != self.layout.all() => {
                // A partial drop with a failing sensor or loop: drop the rest too.
                self.disabled = self.layout.all();
                self.pending.push(Event::DropTriggered {
                    pattern: DropPattern::AllAxes,
                    cause: DropCause::Alarm(now),
                });
            }
            _ => {}
        }
    }

    fn set_state(&mut self, to: State) {
        if to != self.state {
            self.pending.push(Event::StateChanged {
                from: self.state,
                to,
            });
            self.state = to;
        }
    }

    fn enter_dropped(&mut self, pattern: DropPattern, cause: DropCause) {
        // Validated by the caller (command) or at construction (scenario); AllAxes
        // always fits.
        self.disabled = pattern
            .disabled_axes(self.layout)
            .unwrap_or(self.layout.all());
        self.drive_held = self.state == State::Spinning;
        self.dropped_cycles = 0;
        self.pending.push(Event::DropTriggered { pattern, cause });
        self.set_state(State::Dropped);
    }

    /// Engage (or release) the brake per the current plan at the current speed.
    fn apply_plan(&mut self) {
        let max = self.cfg.brake_torque_max_n_m;
        match self.plan {
            CoastDownPlan::Coast => {
                if self.brake_engaged {
                    self.pending.push(Event::BrakeReleased);
                }
                self.brake_engaged = false;
                self.brake_torque_n_m = 0.0;
            }
            CoastDownPlan::Brake { seconds_to_rest } => {
                let (torque, limited) = match (seconds_to_rest, self.cfg.polar_inertia_kg_m2) {
                    (Some(t), Some(j)) => {
                        let w = self.last_speed_rad_s.unwrap_or(0.0).abs();
                        let wanted = j * w / t;
                        if max > 0.0 && wanted > max {
                            (max, true)
                        } else {
                            (wanted, false)
                        }
                    }
                    _ => (max, false),
                };
                self.brake_engaged = true;
                self.brake_torque_n_m = torque;
                self.pending.push(Event::BrakeApplied {
                    torque_n_m: torque,
                    limited,
                });
            }
        }
    }

    fn enter_landed(&mut self) {
        self.set_state(State::Landed);
        self.armed = false;
        self.disabled = AxisMask::NONE;
        self.drive_held = false;
        self.spin_setpoint_rad_s = 0.0;
        if self.brake_engaged {
            self.pending.push(Event::BrakeReleased);
        }
        self.brake_engaged = false;
        self.brake_torque_n_m = 0.0;
        self.plan = self.cfg.coast_down;
    }

    fn enter_estop(&mut self) {
        self.set_state(State::EStop);
        self.armed = false;
        self.drive_held = false;
        self.spin_setpoint_rad_s = 0.0;
        if !self.brake_engaged || self.brake_torque_n_m != self.cfg.brake_torque_max_n_m {
            self.pending.push(Event::BrakeApplied {
                torque_n_m: self.cfg.brake_torque_max_n_m,
                limited: false,
            });
        }
        self.brake_engaged = true;
        self.brake_torque_n_m = self.cfg.brake_torque_max_n_m;
    }
}
