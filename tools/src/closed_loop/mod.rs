//! Closed loop without a bus: the controller (amb-controller) and the co-simulated
//! plant (plant-model) in one process, in lockstep (`amb sim --closed-loop`).
//!
//! | module | idea |
//! |---|---|
//! | [`scenario`] | the scenario TOML (`configs/scenarios/*.toml`): a timed list of operator commands, the start, drive overrides |
//! | [`wiring`] | plant output → `SensorSample`, `Command` → `PlantInput`, and the load-time check that the rig's sensors and AMBs are the controller's planes and axes |
//! | [`script`] | the scenario's steps next to a controller: triggers after each cycle, commands before the next step (shared with `amb controller`) |
//! | [`run`] | the lockstep loop on the controller runtime's `Lockstep` clock and `run()`, the scenario triggers, the stability hook |
//! | [`record`] | the MCAP file of a run: plant and controller channels, events, rig and scenario attached |
//! | [`summary`] | what a run did: steps, lift-offs, holds at speed, drops (axes disabled, drive-off and brake times, landing) |
//!
//! The controller still sees only `SensorSample` and `Command`: the wiring is the
//! in-process stand-in for the bus, and it is the only place that knows both sides.

pub mod record;
pub mod run;
pub mod scenario;
pub mod script;
pub mod summary;
pub mod wiring;

pub use record::{RecordInfo, Recorder};
pub use run::{
    apply_overrides, build_plant, check_stability, controller_config, event_text, log_decimation,
    run_scenario, ClosedLoop, ClosedLoopError, Note, Observer, RunEnd,
};
pub use scenario::Scenario;
pub use summary::ScenarioSummary;
pub use wiring::Wiring;
