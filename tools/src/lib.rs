//! # amb-tools
//!
//! The `amb` command and the library behind it. This is the only crate that wires the
//! plant (plant-model) to anything else; the controller never depends on the plant.
//!
//! - [`drop_sim`]: open-loop drop runs (`amb sim`, `amb bench`);
//! - [`closed_loop`]: controller and plant in lockstep (`amb sim --closed-loop`);
//! - [`mcap_log`]: MCAP output of the plant's channels;
//! - [`cli`]: command-line front end of `amb` (argument parsing and dispatch), one
//!   module per command: [`cmd_sim`], [`cmd_modes`], [`cmd_bench`], [`cmd_analyze`], ….

pub mod campaign;
pub mod cli;
pub mod closed_loop;
pub mod cmd_analyze;
pub mod cmd_bench;
pub mod cmd_bus;
pub mod cmd_campaign;
pub mod cmd_cluster;
pub mod cmd_logbook;
pub mod cmd_modes;
pub mod cmd_replay;
pub mod cmd_sensitivity;
pub mod cmd_sim;
pub mod cmd_validate;
pub mod console;
pub mod cosim;
pub mod drop_sim;
pub mod logbook;
pub mod mcap_log;
pub mod output;
#[cfg(feature = "plots")]
pub mod plot;
pub mod replay_controller;
pub mod replay_severity;
pub mod rig_link;
pub mod sensitivity;
pub mod severity;
pub mod stability;
pub mod stats;
pub mod tuning;
pub mod validation;
