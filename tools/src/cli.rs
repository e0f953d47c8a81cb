//! Command-line front end: parses arguments and hands each command to its module
//! (`cmd_sim`, `cmd_modes`, `cmd_analyze`, `cmd_bench`, …).
//! Every failure is a one-line message naming what is wrong, with the exit codes of
//! `rig_link::exit`: 1 for a run that failed or was refused at run time, 2 for bad input.

use crate::cmd_bench::cmd_bench;
use crate::cmd_modes::cmd_modes;
use crate::cmd_sim::{cmd_sim, cmd_sim_closed_loop};
use clap::{Parser, Subcommand};
use plant_model::RigConfig;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "amb",
    version,
    about = "amb-hil: AMB controller, co-simulated rig and backup-bearing drop tests"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Open-loop drop: AMB forces off from t = 0, rotor released at a position and
    /// velocity in the bearing planes; writes an MCAP file and prints a summary. With
    /// --closed-loop --scenario: the rig's [controller] levitates, spins and drops the
    /// rotor as the scenario commands (controller and plant in lockstep, one process).
    Sim {
        /// Rig file, e.g. configs/rigs/expander.toml.
        rig: PathBuf,
        /// Drop speed (default: the rig's top speed), rpm. Open loop only.
        #[arg(long)]
        speed: Option<f64>,
        /// Start position and velocity relative to the bearing centres: X,Y,VX,VY in
        /// m and m/s (default 0,0,0,0; 000_… used 50 % of the gap and v0 = 0.01 m/s
        /// in backward-whirl direction). Open loop only.
        #[arg(long, value_name = "X,Y,VX,VY", allow_hyphen_values = true)]
        from: Option<String>,
        /// Simulated time, s (default 1). Open loop only: a closed-loop run lasts as
        /// its scenario says.
        #[arg(long)]
        duration: Option<f64>,
        /// Output file (MCAP). Written to a temporary next to it and renamed into
        /// place when the run is complete; an existing file is kept unless --overwrite.
        #[arg(long, default_value = "drop.mcap")]
        out: PathBuf,
        /// Replace an existing --out file (only once the new record is complete).
        #[arg(long)]
        overwrite: bool,
        /// The largest record the run may write, MB (10⁶ bytes); the estimate is also
        /// checked against the free disk before the run starts.
        #[arg(long, default_value_t = 2000, value_name = "MB")]
        max_output_mb: u64,
        /// Output sample rate, Hz (at least 1750, the 003_… logging rate; default
        /// 5000). Closed loop: overrides the scenario's log_rate_hz and must divide
        /// the loop rate.
        #[arg(long)]
        rate: Option<f64>,
        /// Free coast: do not engage the rig's configured brake. Open loop only.
        #[arg(long)]
        coast: bool,
        /// Seconds after the drop during which the drive keeps the speed (003_…: 1.0 s).
        /// Open loop only (default 0).
        #[arg(long)]
        drive_hold: Option<f64>,
        /// Run the rig's [controller] against the plant in lockstep (needs --scenario).
        #[arg(long, requires = "scenario")]
        closed_loop: bool,
        /// Scenario file (configs/scenarios/*.toml): the operator commands of a
        /// closed-loop run.
        #[arg(long, requires = "closed_loop", value_name = "FILE")]
        scenario: Option<PathBuf>,
    },
    /// Natural frequencies, damping ratios and whirl directions of the rotor.
    Modes {
        /// Rig file, e.g. configs/rigs/expander.toml.
        rig: PathBuf,
        /// Spin speed for the gyroscopic terms, rpm.
        #[arg(long, default_value_t = 0.0)]
        speed: f64,
        /// The rotor alone, without backup bearings, pedestals or magnetic stiffness.
        #[arg(long)]
        free_free: bool,
        /// Machine-readable output (documented in docs/modes-json.md).
        #[arg(long)]
        json: bool,
        /// Print at most this many modes.
        #[arg(long, default_value_t = 20)]
        max: usize,
    },
    /// Severity of a recorded or simulated drop from its MCAP file: peak loads against
    /// C0, L10/L10h and lifetime utilisation, D_val, displacement, motion phases, whirl,
    /// synchronisation (docs/analyze-json.md).
    Analyze {
        /// Drop file (`amb sim` output or a recorder file).
        file: PathBuf,
        /// A reference drop: L10h ratios against it (001_… Fig. 12).
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        /// Allowed peak load as a multiple of C0 (001_… section 5.4: 1.1–1.6 for
        /// contacts of about 2 ms; 1.0 keeps below the static rating, the paper's goal).
        #[arg(long, default_value_t = crate::severity::DEFAULT_DYNAMIC_FACTOR)]
        dynamic_factor: f64,
        /// A unit counts as synchronised when its surface speed is within this fraction
        /// of the rotor's.
        #[arg(long, default_value_t = 0.05)]
        sync_tolerance: f64,
    },
    /// The co-simulated rig as a process on a bus: receives amplifier and drive
    /// commands, integrates the plant, sends sensor samples (lockstep or real time).
    Plant(crate::cmd_bus::PlantArgs),
    /// The controller's loop on a bus, paced by the rig's samples; obeys operator
    /// commands from its operator node and fires a scenario's steps.
    Controller(crate::cmd_bus::ControllerArgs),
    /// Operator commands over the bus from a script (`--exec "levitate; wait levitated"`).
    Operator(crate::cmd_bus::OperatorArgs),
    /// The operator console: a terminal UI on the bus (state, speed, orbits, currents,
    /// alarms, drop counter; arm, levitate, spin, drop, brake, coast, estop, reset), or
    /// a script without the UI (`--exec`).
    Console(crate::console::ConsoleArgs),
    /// A virtual drop-test campaign: every run of the grid as plant and controller
    /// processes on a bus with the recorder on, analysed; summary CSV and JSON.
    Campaign(crate::cmd_campaign::CampaignArgs),
    /// Run the paper campaigns and check each paper's published statements against
    /// them: DIR/validation.md (docs/validation.md discusses it).
    Validate(crate::cmd_validate::ValidateArgs),
    /// A drop record (`amb controller --record`): its trigger metadata and channels;
    /// `--recover` rewrites a record whose writer was killed.
    Replay {
        /// Drop record (drop-NNNNNN.mcap of `amb controller --record`).
        file: PathBuf,
        /// Salvage every intact chunk and message of a damaged or cut-off record into
        /// a whole file (default FILE.recovered.mcap) and say what was lost; an
        /// existing OUT is kept unless --overwrite.
        #[arg(long, value_name = "OUT", num_args = 0..=1)]
        recover: Option<Option<PathBuf>>,
        /// With --recover: replace an existing OUT (once the new file is whole).
        #[arg(long)]
        overwrite: bool,
        /// Print the record's summary as JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Play the recorded sensor samples onto this bus (vcan0, shm:NAME) as sensor
        /// frames, paced by their recorded time.
        #[arg(long, value_name = "BUS")]
        to_bus: Option<String>,
        /// With --to-bus: a factor of the recorded pace (1 = as recorded) or `max`.
        #[arg(long, default_value = "1")]
        rate: String,
        /// Feed the recorded inputs through this build's controller for RIG and diff
        /// its commands against the recorded ones (exit status 1 when they differ).
        #[arg(long, value_name = "RIG")]
        controller: Option<PathBuf>,
        /// Folder for the plots (default: next to FILE, `<FILE stem>-plots`).
        #[arg(long, value_name = "DIR")]
        plots: Option<PathBuf>,
        /// Do not write plots.
        #[arg(long)]
        no_plots: bool,
    },
    /// Each radial axis's sensitivity function per ISO 14839-3, measured with the
    /// controller's excitation in the co-simulated loop, against the linear prediction.
    Sensitivity(crate::cmd_sensitivity::SensitivityArgs),
    /// The bearing logbook: what every drop took from each backup bearing (SQLite):
    /// install a bearing set, add drops, show the history and advice, report trends.
    Logbook(crate::cmd_logbook::LogbookArgs),
    /// Bus utilities: candump logs, playback, bus load, interface check, the DBC file.
    #[command(subcommand)]
    Bus(crate::cmd_bus::BusCmd),
    /// Real-time factor of the reference drops (expander 10 s from 30 000 rpm, 9 t
    /// motor 19 s braked from 6420 rpm, flywheel rig 10 s from 20 000 rpm), one core,
    /// plant only (no file output).
    Bench {
        /// Folder holding the rig files.
        #[arg(long, default_value = "configs/rigs")]
        rigs: PathBuf,
        /// Only the expander (quick check).
        #[arg(long)]
        quick: bool,
    },
}

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    // A run-time failure (exit 1) ends here; input errors go on as text (exit 2).
    macro_rules! run_time {
        ($e:expr) => {
            match $e {
                Err(e @ crate::rig_link::exit::CommandError::Failed(_)) => {
                    eprintln!("amb: {e}");
                    return ExitCode::from(e.code());
                }
                r => r.map_err(|e| e.to_string()),
            }
        };
    }
    let r = match cli.cmd {
        Cmd::Sim {
            rig,
            speed,
            from,
            duration,
            out,
            overwrite,
            max_output_mb,
            rate,
            coast,
            drive_hold,
            closed_loop,
            scenario,
        } => {
            let out = crate::cmd_sim::SimOutput {
                path: out,
                overwrite,
                max_bytes: max_output_mb.saturating_mul(1_000_000),
            };
            if closed_loop {
                let open_only = [
                    ("--speed", speed.is_some()),
                    ("--from", from.is_some()),
                    ("--duration", duration.is_some()),
                    ("--coast", coast),
                    ("--drive-hold", drive_hold.is_some()),
                ];
                match open_only.iter().find(|(_, given)| *given) {
                    Some((flag, _)) => Err(format!(
                        "{flag} is for open-loop drops; a closed-loop run takes speeds, times and the coast-down from its scenario"
                    )),
                    None => run_time!(cmd_sim_closed_loop(
                        &rig,
                        scenario.as_deref().unwrap_or(Path::new("")),
                        &out,
                        rate,
                    )),
                }
            } else {
                run_time!(cmd_sim(
                    &rig,
                    speed,
                    from.as_deref(),
                    duration.unwrap_or(1.0),
                    &out,
                    rate.unwrap_or(5_000.0),
                    !coast,
                    drive_hold.unwrap_or(0.0),
                ))
            }
        }
        Cmd::Modes {
            rig,
            speed,
            free_free,
            json,
            max,
        } => cmd_modes(&rig, speed, free_free, json, max),
        Cmd::Analyze {
            file,
            reference,
            json,
            dynamic_factor,
            sync_tolerance,
        } => crate::cmd_analyze::cmd_analyze(
            &file,
            reference.as_deref(),
            json,
            dynamic_factor,
            sync_tolerance,
        ),
        Cmd::Bench { rigs, quick } => cmd_bench(&rigs, quick),
        Cmd::Campaign(a) => run_time!(crate::cmd_campaign::cmd_campaign(&a)),
        Cmd::Validate(a) => crate::cmd_validate::cmd_validate(&a),
        Cmd::Replay {
            file,
            recover,
            overwrite,
            json,
            to_bus,
            rate,
            controller,
            plots,
            no_plots,
        } => match controller {
            Some(rig) => crate::cmd_replay::cmd_replay_controller(&file, &rig, json),
            None => crate::cmd_replay::cmd_replay(
                &file,
                recover,
                overwrite,
                json,
                to_bus.as_deref(),
                &rate,
                (!no_plots)
                    .then(|| plots.unwrap_or_else(|| crate::cmd_replay::default_plot_dir(&file))),
            ),
        },
        Cmd::Sensitivity(a) => {
            crate::cmd_sensitivity::cmd_sensitivity(&a).map_err(|e| e.to_string())
        }
        Cmd::Logbook(a) => crate::cmd_logbook::cmd_logbook(&a).map_err(|e| e.to_string()),
        Cmd::Plant(a) => crate::cmd_bus::cmd_plant(&a),
        // Exit 1 when it refuses the bus (its start check), 2 for bad input.
        Cmd::Controller(a) => run_time!(crate::cmd_bus::cmd_controller(&a)),
        Cmd::Operator(a) => crate::cmd_bus::cmd_operator(&a),
        // Its own exit codes: 1 for a refusal or a timeout, 2 for bad input.
        Cmd::Console(a) => return crate::console::cmd_console(&a),
        Cmd::Bus(crate::cmd_bus::BusCmd::Check(a)) => run_time!(crate::cmd_bus::cmd_bus_check(&a)),
        Cmd::Bus(c) => crate::cmd_bus::cmd_bus(&c),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("amb: {msg}");
            ExitCode::from(2)
        }
    }
}

/// A rig file, parsed and validated, and its text (for the output's metadata).
pub(crate) fn load(rig: &Path) -> Result<(RigConfig, String), String> {
    let cfg = RigConfig::load(rig).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(rig).map_err(|e| format!("{}: {e}", rig.display()))?;
    Ok((cfg, text))
}
