//! `amb sim --closed-loop`: the rig's controller against the plant, both sides of the
//! co-simulation cycle on one thread ([`crate::cosim::InProcess`]), with the monitor
//! that gathers the run's summary and an observer (the MCAP file) on every cycle.
//!
//! Per cycle k (the in-process link's order): the plant sends sample k (cycle 0 is the
//! initial state, t = 0); the scenario commands decided at cycle k − 1 go to the
//! supervisor (accepted or refused), then `Controller::step`; the command goes back
//! through the codec and is applied; the monitor, the scenario triggers and the
//! observer see the plant output of cycle k with the command that answers it; the
//! plant advances one period with that command held (zero-order hold).
//!
//! So a command reaches the amplifiers one period after the sample it answers was
//! taken, plus the sensors' own delay (`delay_samples`, one on every shipped rig).
//! Everything is a function of the configuration, the scenario and the seed: no clocks
//! enter the numbers (the loop statistics are wall time and go only to the summary).

use super::summary::{Monitor, ScenarioSummary};
use crate::cosim::controller_side::{ControllerSide, ControllerSideConfig, ControllerSideError};
use crate::cosim::in_process::{InProcess, InProcessError};
use crate::cosim::plant_side::{PlantSide, PlantSideConfig, PlantSideError};
use crate::cosim::setup::{self, SetupError};
use crate::cosim::wire::Digest;
use crate::cosim::wiring::Wiring;
pub use crate::cosim::{Note, RunEnd, Scenario};
use amb_controller::supervisor::Event;
use amb_controller::{Command, Controller, ControllerConfig, OperatorCommand, Refusal};
use plant_model::{Plant, PlantInput, PlantOutput, RigConfig};
use rig_io::load::BusProfile;
use rig_io::recorder::mcap_out::RecordInfo;
use rig_io::recorder::run::RecorderConfig;
use std::time::Instant;

use amb_units::RAD_S_PER_RPM as RPM;

/// What sees every cycle: the plant output, the command that answers it, the scenario
/// notes of the cycle. An error ends the run (and is returned).
pub type Observer<'a> = dyn FnMut(&PlantOutput, &Command, &[Note]) -> Result<(), String> + 'a;

#[derive(Debug, thiserror::Error)]
pub enum ClosedLoopError {
    #[error("{0}")]
    Setup(#[from] SetupError),
    #[error("{0}")]
    Controller(#[from] ControllerSideError),
    #[error("{0}")]
    PlantSide(#[from] PlantSideError),
    #[error("closed loop refused: {0}")]
    Unstable(String),
    #[error("plant step at t = {1:.6} s: {0}")]
    Step(plant_model::integrator::StepError, f64),
    #[error("output: {0}")]
    Sink(String),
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

/// The speeds a scenario's stability check covers: at rest and at the highest speed it
/// spins to, rad/s.
pub fn scenario_speeds_rad_s(scenario: &Scenario) -> Vec<f64> {
    let top = scenario
        .steps
        .iter()
        .filter_map(|s| s.speed_rpm)
        .fold(scenario.initial.speed_rpm, |a, b| a.max(b.abs()));
    let mut speeds = vec![0.0];
    if top > 0.0 {
        speeds.push(top * RPM);
    }
    speeds
}

/// How the in-process link is set up.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// The frames as this bus would carry them (shape, status and amplifier rates).
    pub bus: BusProfile,
    /// The rig's own frame layout for samples, commands and amplifier status.
    pub mapping: Option<std::sync::Arc<rig_io::foreign::mapping::Mapping>>,
    /// Send the backup bearings' truth with every sample (for the drop recorder).
    pub truth: bool,
    /// The amplifiers' command timeout, s (never reached in-process: every command
    /// arrives).
    pub amp_timeout_s: f64,
    /// The controller side's drop recorder.
    pub record: Option<(RecorderConfig, RecordInfo)>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            bus: BusProfile::default(),
            mapping: None,
            truth: false,
            amp_timeout_s: 0.005,
            record: None,
        }
    }
}

/// Plant, wiring and controller in one process, in lockstep.
#[derive(Clone)]
pub struct ClosedLoop {
    link: InProcess,
    monitor: Monitor,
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

impl std::fmt::Debug for ClosedLoop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClosedLoop")
            .field("rig", &self.rig_name)
            .field("scenario", &self.scenario_name)
            .field("seed", &self.seed)
            .field("time_s", &self.time_s())
            .field("state", &self.link.controller.state())
            .finish()
    }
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
        ClosedLoop::with_link(rig, ctrl, scenario, file, LinkConfig::default())
    }

    /// As [`ClosedLoop::new`], with the link set up as a bus of this profile would
    /// carry it, the plant's truth on or off and the drop recorder.
    pub fn with_link(
        rig: &RigConfig,
        ctrl: &ControllerConfig,
        scenario: &Scenario,
        file: &str,
        link: LinkConfig,
    ) -> Result<ClosedLoop, ClosedLoopError> {
        setup::check_scenario_rig(rig, scenario)?;
        let wiring = Wiring::new(rig, ctrl).map_err(|e| SetupError::Wiring(e, file.to_string()))?;
        // Refuse a bad controller before the (slower) stability check.
        Controller::new(ctrl).map_err(|e| SetupError::Controller(e, file.to_string()))?;
        let (cfg, notes) = setup::apply_overrides(rig, scenario);
        let stability = check_stability(&cfg, ctrl, &scenario_speeds_rad_s(scenario))
            .map_err(ClosedLoopError::Unstable)?;
        let (plant, seed) = setup::build_plant(&cfg, scenario)?;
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
        let amb_count = plant.amb_count();
        let plant_side = PlantSide::new(
            plant,
            wiring,
            PlantSideConfig {
                shape: link.bus.shape,
                loop_rate_hz: ctrl.loop_rate_hz,
                amp_timeout_s: link.amp_timeout_s,
                amp_status_every: link.bus.amp_status_every,
                truth: link.truth,
                mapping: link.mapping.clone(),
            },
        )?;
        let controller = ControllerSide::new(
            ctrl,
            Some(scenario),
            ControllerSideConfig {
                shape: link.bus.shape,
                status_rate_hz: link.bus.status_rate_hz.min(ctrl.loop_rate_hz),
                record: link.record,
                // Paced by the simulation: the recorder's writer is waited for.
                lossless_record: true,
                mapping: link.mapping.clone(),
                // Live changes judged synchronously on the rig as run (deterministic).
                tuner: Some(crate::tuning::Tuner::new(std::sync::Arc::new(cfg.clone()))),
                ..ControllerSideConfig::default()
            },
        )?;
        let monitor = Monitor::new(
            controller.controller().layout().all(),
            pedestal_static_m,
            amb_count,
        );
        Ok(ClosedLoop {
            link: InProcess::new(plant_side, controller, scenario.scenario.duration_s),
            monitor,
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
        self.link.plant.plant()
    }

    pub fn controller(&self) -> &Controller {
        self.link.controller.controller()
    }

    /// Both sides (the campaign reads their summaries).
    pub fn sides(&mut self) -> (&mut PlantSide, &mut ControllerSide) {
        (&mut self.link.plant, &mut self.link.controller)
    }

    /// The last command (the one the plant holds over the next period).
    pub fn last_command(&self) -> &Command {
        self.link.controller.last_command()
    }

    /// Digest of every sensor and command frame so far (see [`Digest`]).
    pub fn link_digest(&self) -> Digest {
        self.link.plant.digest()
    }

    /// The scenario steps fired so far.
    pub fn steps(&self) -> &[crate::cosim::StepRecord] {
        self.link.controller.steps()
    }

    pub fn monitor(&self) -> &Monitor {
        &self.monitor
    }

    pub fn time_s(&self) -> f64 {
        self.plant().time_s()
    }

    /// The plant input now held (the last command, mapped).
    pub fn plant_input(&self) -> &PlantInput {
        self.link.plant.input()
    }

    /// Send an operator command now (before the next controller step), bypassing the
    /// scenario; for tests and interactive use.
    pub fn command(&mut self, c: OperatorCommand) -> Result<(), Refusal> {
        self.link.controller.command(c)
    }

    /// How the run ended, if it has.
    pub fn ended(&self) -> Option<RunEnd> {
        self.link.ended()
    }

    /// Run cycles until the plant time reaches `until_s`, the scenario ends or its
    /// duration is reached. `observe` sees every cycle's plant output, the command that
    /// answers it and the scenario notes of that cycle.
    pub fn run_until(
        &mut self,
        until_s: f64,
        observe: &mut Observer<'_>,
    ) -> Result<RunEnd, ClosedLoopError> {
        let monitor = &mut self.monitor;
        let mut cycles = 0u64;
        let mut sink = |p: &mut PlantSide, c: &ControllerSide| -> Result<(), String> {
            cycles += 1;
            let cmd = c.last_command();
            monitor.observe(p.plant().output(), cmd);
            if monitor.reset_peaks {
                monitor.reset_peaks = false;
                p.plant_mut().reset_peaks();
            }
            observe(p.plant().output(), cmd, c.notes())
        };
        let wall = Instant::now();
        let r = self.link.run_until(until_s, &mut sink);
        self.wall_s += wall.elapsed().as_secs_f64();
        self.cycles += cycles;
        match r {
            Ok(e) => Ok(e),
            Err(InProcessError::Step { source, t_s }) => Err(ClosedLoopError::Step(source, t_s)),
            Err(InProcessError::Observer(e)) => Err(ClosedLoopError::Sink(e)),
        }
    }

    /// The run so far.
    pub fn summary(&self, end: &str) -> ScenarioSummary {
        let m = &self.monitor;
        let c = &self.link.controller;
        let plant = self.plant();
        ScenarioSummary {
            rig: self.rig_name.clone(),
            scenario: self.scenario_name.clone(),
            seed: self.seed,
            loop_rate_hz: c.controller().loop_rate_hz(),
            simulated_s: plant.time_s(),
            wall_s: self.wall_s,
            cycles: self.cycles,
            bearing_names: self.bearing_names.clone(),
            bearing_clearance_m: self.bearing_clearance_m.clone(),
            amb_names: self.amb_names.clone(),
            steps: c.steps().to_vec(),
            lift_offs: m.lift_offs.clone(),
            holds: m.holds.clone(),
            drops: m.drops.clone(),
            final_state: c.state(),
            final_speed_rad_s: plant.output().speed_rad_s,
            alarms: c.last_command().alarms,
            unfired_steps: c.unfired_steps(),
            end: end.to_string(),
            integrator: plant.integrator_stats(),
            compute_ns: c.compute_ns(),
            notes: self.notes.clone(),
            stability: self.stability.clone(),
        }
    }

    /// The setup notes (drive overrides) and the stability verdict.
    pub fn setup_notes(&self) -> (&[String], &str) {
        (&self.notes, &self.stability)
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
    use crate::cosim::scenario::pattern_name;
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
