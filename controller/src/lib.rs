//! amb-controller: the AMB control loop and its supervisor. The control core has no
//! I/O, clocks or allocation after construction; [`runtime`] runs it at a fixed rate.
//!
//! | module | idea |
//! |---|---|
//! | [`filters`] | Tustin second-order sections: low-pass, notch, lead-lag, general biquad |
//! | [`pid`] | PID with filtered derivative, anti-windup, setpoint weights, current limit |
//! | [`axis`] | one axis: PID → up to 4 sections → current limit |
//! | [`transform`] | sensor axes/planes → bearing axes/actuator planes (rigid rotor) |
//! | [`layout`] | numbering of the control axes and the amplifier-enable mask |
//! | [`supervisor`] | operating states, operator commands and refusals, drop patterns, alarms |
//! | [`watchdog`] | missed and late sensor samples |
//! | [`config`] | the `[controller]` section of a rig file and its validation |
//! | [`controller`] | `Controller::step`: sample in, command out |
//! | [`tuning`] | a live change (`gain 2 kp 1.2e4`, `filter 2 0 frequency_hz 900`): parsed, applied to a configuration, one axis's whole new set for the next cycle boundary |
//! | [`runtime`] | the fixed-rate loop around it: absolute-deadline timer or lockstep clock, SCHED_FIFO/affinity/mlockall set-up, wake-lateness histograms (the only module that touches the OS) |
//!
//! The controller never sees the plant's types: it talks to a rig (real or
//! co-simulated) only through [`SensorSample`] and [`Command`].

pub mod axis;
pub mod config;
pub mod controller;
pub mod excitation;
pub mod filters;
pub mod layout;
pub mod linear;
pub mod pid;
pub mod runtime;
pub mod supervisor;
pub mod transform;
pub mod tuning;
pub mod watchdog;

pub use config::{AxisConfig, ConfigError, ControllerConfig, RadialAmbConfig, SensorPlaneConfig};
pub use controller::{Command, Controller, SensorSample};
pub use layout::{AxisMask, BearingAxis};
pub use supervisor::{
    AlarmFlags, CoastDownPlan, DropAt, DropPattern, Event, OperatorCommand, Refusal, RefusalReason,
    State,
};
