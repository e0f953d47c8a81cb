//! The lockstep loop: one plant step of 1/loop_rate_hz per controller step, through the
//! controller runtime's own [`Lockstep`] clock and [`runtime::run`].
//!
//! Per cycle k (the runtime's order: clock → step → sink):
//!
//! 1. **clock** (`Lockstep` source): the plant advances one period with the input of
//!    cycle k − 1 held (zero-order hold, as an amplifier holds its command) and its
//!    output becomes sample k (cycle 0 is the initial state, t = 0);
//! 2. **step**: the scenario commands decided at cycle k − 1 go to the supervisor
//!    (accepted or refused), then `Controller::step(sample k)`;
//! 3. **sink**: the command becomes the plant input for the next period; the monitor,
//!    the scenario triggers and the caller's observer (the MCAP recorder) see the plant
//!    output of cycle k with the command that answers it.
//!
//! So a command reaches the amplifiers one period after the sample it answers was
//! taken, plus the sensors' own delay (`delay_samples`, one on every shipped rig).
//! Everything is a function of the configuration, the scenario and the seed: no clocks
//! enter the numbers (the loop statistics are wall time and go only to the summary).
//!
//! Why a `RefCell` between the three: the runtime takes the clock, the step and the
//! sink as three separate `&mut`, but on this side of the loop the clock and the sink
//! both belong to the plant (one produces its output, the other sets its input). The
//! borrows never overlap: each of the three borrows the shared side only for its own
//! call.

use super::scenario::Scenario;
use super::script::Script;
use super::summary::{Monitor, ScenarioSummary};
use super::wiring::{Wiring, WiringError};
use crate::rig_link::wire::{self, Link};
use amb_controller::runtime::{self, Histogram, Lockstep, Step, Tick};
use amb_controller::supervisor::Event;
use amb_controller::{
    Command, ConfigError as CtrlConfigError, Controller, ControllerConfig, OperatorCommand,
    Refusal, SensorSample,
};
use plant_model::integrator::StepError;
use plant_model::{InitialCondition, Plant, PlantInput, PlantOutput, RigConfig};
use rig_io::codec::Shape;
use std::cell::RefCell;
use std::time::Instant;

const RPM: f64 = std::f64::consts::PI / 30.0;

/// What sees every cycle: the plant output, the command that answers it, the scenario
/// notes of the cycle. An error ends the run (and is returned).
pub type Observer<'a> = dyn FnMut(&PlantOutput, &Command, &[Note]) -> Result<(), String> + 'a;

/// Something the scenario did in a cycle (for the events channel and the summary).
#[derive(Debug, Clone, PartialEq)]
pub struct Note {
    pub t_s: f64,
    /// `scenario-step` (accepted), `scenario-refused`, `scenario-end`.
    pub kind: &'static str,
    pub text: String,
}

#[derive(Debug, thiserror::Error)]
pub enum ClosedLoopError {
    #[error("{0}")]
    NoController(String),
    #[error("{file}: {0}", file = .1)]
    Controller(CtrlConfigError, String),
    #[error("{file}: plant and controller disagree: {0}", file = .1)]
    Wiring(WiringError, String),
    #[error("{0}")]
    Scenario(String),
    #[error("closed loop refused: {0}")]
    Unstable(String),
    #[error("cannot build the plant: {0}")]
    Build(#[from] plant_model::plant::BuildError),
    #[error("plant step at t = {1:.6} s: {0}")]
    Step(StepError, f64),
    #[error("output: {0}")]
    Sink(String),
}

/// Parse the rig file's `[controller]` section with amb-controller's schema; errors
/// name the key path (`controller.ambs[0].x.kp_a_per_m`).
pub fn controller_config(rig: &RigConfig, file: &str) -> Result<ControllerConfig, ClosedLoopError> {
    let Some(v) = rig.controller.clone() else {
        return Err(ClosedLoopError::NoController(format!(
            "{file}: the rig has no [controller] section (needed for --closed-loop)"
        )));
    };
    #[derive(serde::Deserialize)]
    struct Wrap {
        controller: ControllerConfig,
    }
    let mut t = toml::Table::new();
    t.insert("controller".into(), v);
    serde_path_to_error::deserialize::<_, Wrap>(toml::Value::Table(t))
        .map(|w| w.controller)
        .map_err(|e| {
            let key = e.path().to_string();
            ClosedLoopError::Controller(
                CtrlConfigError {
                    key,
                    message: e.into_inner().to_string(),
                },
                file.to_string(),
            )
        })
}

/// The load-time stability check of the coupled, linearised closed loop
/// ([`crate::stability`]: eigenvalues of the plant linearised at the centre with the
/// controller, discretised at the loop rate) at each of `speeds_rad_s`. `Ok`: one line
/// per speed (verdict and least-damped mode); `Err`: the full report of the first
/// unstable speed, which refuses the run.
pub fn check_stability(
    rig: &RigConfig,
    ctrl: &ControllerConfig,
    speeds_rad_s: &[f64],
) -> Result<String, String> {
    let mut lines = Vec::new();
    for &w in speeds_rad_s {
        match crate::stability::check(rig, ctrl, w) {
            Ok(rep) => {
                let least = rep.min_damping().map_or(String::new(), |m| {
                    format!(
                        ", least damped zeta {:.3} at {:.1} Hz ({})",
                        m.damping_ratio, m.natural_frequency_hz, m.part
                    )
                });
                lines.push(format!(
                    "stable at {:.0} rpm (largest |z| {:.6}{least})",
                    w / RPM,
                    rep.max_abs_z
                ));
            }
            Err(e) => return Err(format!("at {:.0} rpm: {e}", w / RPM)),
        }
    }
    Ok(lines.join("; "))
}

/// The rig as this scenario runs it: its drive overrides applied. Returns the notes.
pub fn apply_overrides(rig: &RigConfig, sc: &Scenario) -> (RigConfig, Vec<String>) {
    let mut cfg = rig.clone();
    let mut notes = Vec::new();
    if let Some(c) = sc.drive.speed_controller {
        notes.push(format!(
            "drive speed loop from the scenario: kp {} N m s, ki {} N m, torque limit {} N m{}",
            c.kp_n_m_s,
            c.ki_n_m,
            c.torque_limit_n_m,
            if rig.drive.speed_controller.is_some() {
                " (replaces the rig's)"
            } else {
                " (the rig file has none)"
            }
        ));
        cfg.drive.speed_controller = Some(c.to_rig());
    }
    if let Some(b) = sc.drive.brake {
        notes.push(format!("brake from the scenario: {b:?}"));
        cfg.drive.brake = Some(b.to_rig());
    }
    if cfg.drive.speed_controller.is_none() {
        notes.push("the rig has no drive speed loop: `spin` changes nothing".into());
    }
    if cfg.drive.brake.is_none() {
        notes.push("the rig has no brake: coast-down by drag and friction only".into());
    }
    (cfg, notes)
}

/// The plant as a scenario starts it: built from `cfg` (the rig with the scenario's
/// overrides, see [`apply_overrides`]), seeded, the rotor placed. Returns it and the seed.
pub fn build_plant(cfg: &RigConfig, scenario: &Scenario) -> Result<(Plant, u64), ClosedLoopError> {
    let mut plant = Plant::new(cfg)?;
    let seed = scenario.scenario.seed.unwrap_or(cfg.rig.seed);
    plant.set_seed(seed);
    let c_min = plant
        .bearings()
        .iter()
        .map(|b| b.clearance_m)
        .fold(f64::INFINITY, f64::min);
    let p = scenario.initial.position_m;
    if p[0].hypot(p[1]) > c_min {
        return Err(ClosedLoopError::Scenario(format!(
            "initial.position_m is {:.3e} m from the centre, outside the smallest backup clearance {c_min:.3e} m",
            p[0].hypot(p[1])
        )));
    }
    plant.set_initial(InitialCondition {
        speed_rad_s: scenario.initial.speed_rpm * RPM,
        position_m: p,
        velocity_m_s: scenario.initial.velocity_m_s,
    });
    Ok((plant, seed))
}

/// How [`ClosedLoop::run_until`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// The requested time was reached.
    Until,
    /// A scenario step `end` fired.
    ScenarioEnd,
    /// `scenario.duration_s` reached.
    Duration,
    /// A command was refused and `on_refusal = "stop"`.
    Refused,
}

impl RunEnd {
    pub fn describe(self) -> &'static str {
        match self {
            RunEnd::Until => "requested time reached",
            RunEnd::ScenarioEnd => "scenario step `end`",
            RunEnd::Duration => "scenario duration reached",
            RunEnd::Refused => "a command was refused (on_refusal = \"stop\")",
        }
    }
}

/// The plant side of the loop (shared by the clock and the sink).
#[derive(Debug, Clone)]
struct Side {
    plant: Plant,
    input: PlantInput,
    wiring: Wiring,
    dt: f64,
    cycle: u32,
    started: bool,
    script: Script,
    /// The codec between plant and controller (what a bus would carry).
    link: Link,
    /// Measured speed of the last sample, as the controller received it.
    sample_speed_rad_s: f64,
    notes: Vec<Note>,
    monitor: Monitor,
    end: Option<RunEnd>,
    duration_s: f64,
    until_s: f64,
    error: Option<(StepError, f64)>,
    sink_error: Option<String>,
}

/// Plant, wiring and controller in one process, in lockstep.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    side: Side,
    controller: Controller,
    compute: Histogram,
    cycles: u64,
    wall_s: f64,
    rig_name: String,
    scenario_name: String,
    seed: u64,
    notes: Vec<String>,
    stability: String,
    bearing_names: Vec<String>,
    bearing_clearance_m: Vec<f64>,
    amb_names: Vec<String>,
}

impl ClosedLoop {
    /// Check the wiring and the stability, build plant and controller, place the rotor.
    /// `rig` is the rig as loaded; the scenario's drive overrides are applied here.
    pub fn new(
        rig: &RigConfig,
        ctrl: &ControllerConfig,
        scenario: &Scenario,
        file: &str,
    ) -> Result<ClosedLoop, ClosedLoopError> {
        if scenario.scenario.rig != rig.rig.name {
            return Err(ClosedLoopError::Scenario(format!(
                "scenario `{}` is written for rig `{}`, not `{}`",
                scenario.scenario.name, scenario.scenario.rig, rig.rig.name
            )));
        }
        let wiring =
            Wiring::new(rig, ctrl).map_err(|e| ClosedLoopError::Wiring(e, file.to_string()))?;
        let controller =
            Controller::new(ctrl).map_err(|e| ClosedLoopError::Controller(e, file.to_string()))?;
        let (cfg, notes) = apply_overrides(rig, scenario);
        // At rest and at the highest speed the scenario spins to.
        let top = scenario
            .steps
            .iter()
            .filter_map(|s| s.speed_rpm)
            .fold(scenario.initial.speed_rpm, |a, b| a.max(b.abs()));
        let mut speeds = vec![0.0];
        if top > 0.0 {
            speeds.push(top * RPM);
        }
        let stability = check_stability(&cfg, ctrl, &speeds).map_err(ClosedLoopError::Unstable)?;
        let (plant, seed) = build_plant(&cfg, scenario)?;
        let input = plant.idle_input();
        let bearing_names = plant.bearings().iter().map(|b| b.name.clone()).collect();
        let bearing_clearance_m = plant.bearings().iter().map(|b| b.clearance_m).collect();
        // The pedestals start (and, without contact, stay) at their static sag.
        let g = match cfg.rig.orientation {
            plant_model::config::Orientation::Horizontal => cfg.rig.gravity_m_s2,
            plant_model::config::Orientation::Vertical => 0.0,
        };
        let pedestal_static_m = cfg
            .backup_bearings
            .iter()
            .map(|b| {
                b.pedestal
                    .as_ref()
                    .map_or([0.0; 2], |p| [0.0, -p.mass_kg * g / p.stiffness_y_n_m])
            })
            .collect();
        let monitor = Monitor::new(
            controller.layout().all(),
            pedestal_static_m,
            plant.amb_count(),
        );
        let side = Side {
            plant,
            input,
            wiring,
            dt: 1.0 / ctrl.loop_rate_hz,
            cycle: 0,
            started: false,
            script: Script::new(scenario, ctrl.loop_rate_hz),
            link: Link::new(Shape::Fd, ctrl.loop_rate_hz),
            sample_speed_rad_s: 0.0,
            notes: Vec::new(),
            monitor,
            end: None,
            duration_s: scenario.scenario.duration_s,
            until_s: 0.0,
            error: None,
            sink_error: None,
        };
        Ok(ClosedLoop {
            side,
            controller,
            compute: Histogram::new(),
            cycles: 0,
            wall_s: 0.0,
            rig_name: rig.rig.name.clone(),
            scenario_name: scenario.scenario.name.clone(),
            seed,
            notes,
            stability,
            bearing_names,
            bearing_clearance_m,
            amb_names: rig.ambs.iter().map(|a| a.name.clone()).collect(),
        })
    }

    pub fn plant(&self) -> &Plant {
        &self.side.plant
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The last command (the one the plant holds over the next period).
    pub fn last_command(&self) -> &Command {
        self.controller.last_command()
    }

    /// Digest of every sensor and command frame so far (see [`crate::rig_link::wire::Digest`]).
    pub fn link_digest(&self) -> crate::rig_link::wire::Digest {
        self.side.link.digest
    }

    pub fn monitor(&self) -> &Monitor {
        &self.side.monitor
    }

    pub fn time_s(&self) -> f64 {
        self.side.plant.time_s()
    }

    /// The plant input now held (the last command, mapped).
    pub fn plant_input(&self) -> &PlantInput {
        &self.side.input
    }

    /// Send an operator command now (before the next controller step), bypassing the
    /// scenario; for tests and interactive use.
    pub fn command(&mut self, c: OperatorCommand) -> Result<(), Refusal> {
        self.controller.command(c)
    }

    /// How the last `run_until` ended, if by the scenario.
    pub fn ended(&self) -> Option<RunEnd> {
        self.side.end
    }

    /// Run cycles until the plant time reaches `until_s`, the scenario ends or its
    /// duration is reached. `observe` sees every cycle's plant output, the command that
    /// answers it and the scenario notes of that cycle.
    pub fn run_until(
        &mut self,
        until_s: f64,
        observe: &mut Observer<'_>,
    ) -> Result<RunEnd, ClosedLoopError> {
        let ClosedLoop {
            side, controller, ..
        } = self;
        side.until_s = until_s;
        if side.end.is_some() {
            return Ok(side.end.unwrap_or(RunEnd::ScenarioEnd));
        }
        let shared = RefCell::new(side);
        let source = || -> Option<SensorSample> {
            let mut g = shared.borrow_mut();
            let s = &mut **g;
            let t = s.plant.time_s();
            if s.started {
                let eps = 0.5 * s.dt;
                if t + eps >= s.duration_s {
                    s.end = Some(RunEnd::Duration);
                    return None;
                }
                if t + eps >= s.until_s {
                    return None;
                }
                if let Err(e) = s.plant.step(s.dt, &s.input) {
                    s.error = Some((e, t));
                    return None;
                }
            }
            s.started = true;
            let mut sample = SensorSample::new(0, 0.0);
            let msg = wire::sensor_msg(&s.wiring, s.plant.output(), s.cycle);
            s.link.sample(&msg, &mut sample);
            s.sample_speed_rad_s = sample.speed_rad_s;
            s.cycle = s.cycle.wrapping_add(1);
            Some(sample)
        };
        let mut clock = Lockstep::new(source);
        let mut step = ScenarioStep {
            controller,
            shared: &shared,
        };
        let mut sink = |_tick: &Tick, cmd: &Command| {
            let mut g = shared.borrow_mut();
            let s = &mut **g;
            if let Some(m) = s.link.command(cmd, s.end.is_some()) {
                wire::apply_command(&s.wiring, &m, &mut s.input);
            }
            s.monitor.observe(s.plant.output(), cmd);
            if s.monitor.reset_peaks {
                s.monitor.reset_peaks = false;
                s.plant.reset_peaks();
            }
            if s.end.is_none() {
                s.script.advance(cmd, s.sample_speed_rad_s);
            }
            if s.sink_error.is_none() {
                if let Err(e) = observe(s.plant.output(), cmd, &s.notes) {
                    s.sink_error = Some(e);
                    s.end = Some(RunEnd::ScenarioEnd);
                }
            }
            s.notes.clear();
        };
        let wall = Instant::now();
        let stats = runtime::run(&mut clock, &mut step, &mut sink, |_| {
            shared.borrow().end.is_some()
        });
        let side = shared.into_inner();
        self.wall_s += wall.elapsed().as_secs_f64();
        self.cycles += stats.cycles;
        self.compute.merge(&stats.compute);
        if let Some((e, t)) = side.error.take() {
            return Err(ClosedLoopError::Step(e, t));
        }
        if let Some(e) = side.sink_error.take() {
            return Err(ClosedLoopError::Sink(e));
        }
        Ok(side.end.unwrap_or(RunEnd::Until))
    }

    /// The run so far.
    pub fn summary(&self, end: &str) -> ScenarioSummary {
        let m = &self.side.monitor;
        let q = |x: f64| self.compute.percentile(x).unwrap_or(0);
        ScenarioSummary {
            rig: self.rig_name.clone(),
            scenario: self.scenario_name.clone(),
            seed: self.seed,
            loop_rate_hz: self.controller.loop_rate_hz(),
            simulated_s: self.side.plant.time_s(),
            wall_s: self.wall_s,
            cycles: self.cycles,
            bearing_names: self.bearing_names.clone(),
            bearing_clearance_m: self.bearing_clearance_m.clone(),
            amb_names: self.amb_names.clone(),
            steps: m.steps.clone(),
            lift_offs: m.lift_offs.clone(),
            holds: m.holds.clone(),
            drops: m.drops.clone(),
            final_state: self.controller.state(),
            final_speed_rad_s: self.side.plant.output().speed_rad_s,
            alarms: self.controller.last_command().alarms,
            unfired_steps: self.side.script.unfired(),
            end: end.to_string(),
            integrator: self.side.plant.integrator_stats(),
            compute_ns: [q(50.0), q(99.0), self.compute.max().unwrap_or(0)],
            notes: self.notes.clone(),
            stability: self.stability.clone(),
        }
    }
}

/// The runtime's step: the queued scenario commands, then the controller.
struct ScenarioStep<'a, 'b> {
    controller: &'a mut Controller,
    shared: &'a RefCell<&'b mut Side>,
}

impl Step for ScenarioStep<'_, '_> {
    type Output = Command;

    fn step(&mut self, _tick: &Tick, sample: &SensorSample) -> &Command {
        {
            let mut g = self.shared.borrow_mut();
            let s = &mut **g;
            let end = s.script.apply(
                self.controller,
                sample.time_s,
                &mut s.notes,
                &mut s.monitor.steps,
            );
            if end.is_some() {
                s.end = end;
            }
        }
        self.controller.step(sample)
    }
}

/// Load-to-summary: build the loop and run the scenario to its end. `observe` sees
/// every cycle (the MCAP recorder decimates by `cmd.cycle`).
pub fn run_scenario(
    rig: &RigConfig,
    ctrl: &ControllerConfig,
    scenario: &Scenario,
    file: &str,
    observe: &mut Observer<'_>,
) -> Result<ScenarioSummary, ClosedLoopError> {
    let mut cl = ClosedLoop::new(rig, ctrl, scenario, file)?;
    let end = cl.run_until(f64::INFINITY, observe)?;
    Ok(cl.summary(end.describe()))
}

/// The events channel's kind and text of a supervisor event.
pub fn event_text(e: &Event) -> (&'static str, String) {
    use super::scenario::pattern_name;
    match *e {
        Event::StateChanged { from, to } => ("state", format!("{from:?} -> {to:?}")),
        Event::DropTriggered { pattern, cause } => {
            ("drop", format!("{} ({cause:?})", pattern_name(pattern)))
        }
        Event::AlarmRaised { alarm } => ("alarm", format!("{alarm}")),
        Event::DriveDisabled => ("drive-disabled", "drive enable removed".into()),
        Event::BrakeApplied {
            torque_n_m,
            limited,
        } => (
            "brake-applied",
            format!(
                "{torque_n_m:.3} N m{}",
                if limited { " (limited)" } else { "" }
            ),
        ),
        Event::BrakeReleased => ("brake-released", String::new()),
        Event::SamplesMissed { count } => ("samples-missed", format!("{count}")),
        Event::LiftOffSaturation { axis } => ("lift-off-saturation", format!("axis {axis}")),
        Event::CommandReceived { command, accepted } => (
            "command",
            format!("{command:?}{}", if accepted { "" } else { " (refused)" }),
        ),
    }
}

/// The decimation of the periodic MCAP channels: loop rate / log rate, an integer.
pub fn log_decimation(loop_rate_hz: f64, log_rate_hz: f64) -> Result<u32, String> {
    let r = loop_rate_hz / log_rate_hz;
    let n = r.round();
    if !(n >= 1.0 && (r - n).abs() < 1e-9 * n && n < u32::MAX as f64) {
        return Err(format!(
            "log rate {log_rate_hz} Hz must divide the loop rate {loop_rate_hz} Hz (5000, 2500, 2000, … at 10 kHz)"
        ));
    }
    Ok(n as u32)
}
