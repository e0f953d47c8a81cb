//! The bus commands of `amb`: `plant`, `controller`, `operator` and `bus
//! dump|play|load|check|dbc|bench`.

use crate::cosim::setup::{recorder_config, RecordSettings};
use crate::cosim::Scenario;
use crate::rig_link::controller_node::{ControllerNode, ControllerOptions};
use crate::rig_link::exit::CommandError;
use crate::rig_link::operator::{parse_script, Operator};
use crate::rig_link::plant_node::{PlantClock, PlantNode, PlantOptions};
use crate::rig_link::{bus_tools, signals};
use clap::{Args, Subcommand, ValueEnum};
use plant_model::RigConfig;
use rig_io::codec::Shape;
use rig_io::faults::{FaultConfig, FaultyBus};
use rig_io::link_check;
use rig_io::load::{self, BusProfile};
use rig_io::recorder::mcap_out::{RecordCompression, RecordEncoding, RecordInfo};
use rig_io::recorder::run::RecorderConfig;
use rig_io::transport::{self, AnyBus};
use std::path::{Path, PathBuf};

/// Node numbers on the bus (the shm transport tags frames with them).
pub const PLANT_NODE: u8 = 1;
pub const CONTROLLER_NODE: u8 = 2;
pub const DEFAULT_OPERATOR_NODE: u8 = 16;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ShapeArg {
    Fd,
    Classic,
}

impl From<ShapeArg> for Shape {
    fn from(s: ShapeArg) -> Shape {
        match s {
            ShapeArg::Fd => Shape::Fd,
            ShapeArg::Classic => Shape::Classic,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum ClockArg {
    Lockstep,
    Realtime,
}

#[derive(Args, Debug)]
pub struct BusArgs {
    /// The bus: a SocketCAN interface (`vcan0`), two (`vcan0+vcan1`: rig frames on the
    /// first, controller frames on the second), or shared memory (`shm:NAME`).
    #[arg(long, default_value = "shm:amb")]
    pub bus: String,
    /// Frame shape: one CAN FD frame per message, or classic 8-byte frames. Default:
    /// the rig's [bus] shape (CAN FD).
    #[arg(long, value_enum)]
    pub shape: Option<ShapeArg>,
    /// Faults on this node's receive path: a TOML file with seed, loss,
    /// burst_probability, burst_frames, burst_at_frame, duplicate, corrupt, delay_s,
    /// jitter_s.
    #[arg(long, value_name = "FILE")]
    pub faults: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct PlantArgs {
    /// Rig file (configs/rigs/*.toml): the plant, its drive and brake, its bus profile.
    pub rig: PathBuf,
    #[command(flatten)]
    pub bus: BusArgs,
    /// Scenario whose start (initial position and speed, seed, drive overrides) and
    /// duration the plant takes; its steps are the controller's.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// How the plant is paced: `lockstep` waits for the controller's answer to every
    /// sample (deterministic, as fast as both go; bit-identical to `amb sim
    /// --closed-loop`), `realtime` steps at the loop rate by the wall clock and applies
    /// the newest command that came.
    #[arg(long, value_enum, default_value = "lockstep")]
    pub clock: ClockArg,
    /// Simulated time at most, s (default: the scenario's duration, else until the
    /// controller ends the run or a signal).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Amplifiers switch off after this long without commands (simulated), s.
    #[arg(long, default_value_t = 0.005)]
    pub amp_timeout: f64,
    /// Lockstep: wait this long (wall) for each cycle's command before counting it
    /// missed, s.
    #[arg(long, default_value_t = 1.0)]
    pub lockstep_wait: f64,
    /// Wait this long (wall) for the controller's first heartbeat, s.
    #[arg(long, default_value_t = 30.0)]
    pub wait_controller: f64,
    /// MCAP of the plant's channels (truth: positions, contact forces, speeds).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Sample rate of --out, Hz (divides the loop rate).
    #[arg(long, default_value_t = 2000.0)]
    pub rate: f64,
    /// Do not send the backup bearings' truth frames (`PlantTruth`, co-simulation
    /// only) that the controller's drop recorder logs.
    #[arg(long)]
    pub no_truth: bool,
    /// Print the summary as JSON (cycles, missed commands, amplifier trips, digest,
    /// final state of the rotor).
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ControllerArgs {
    /// Rig file (configs/rigs/*.toml) with its [controller] section.
    pub rig: PathBuf,
    #[command(flatten)]
    pub bus: BusArgs,
    /// Scenario whose steps the controller fires (as `amb sim --closed-loop` does).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// The only node whose operator commands are obeyed.
    #[arg(long, default_value_t = DEFAULT_OPERATOR_NODE)]
    pub operator_node: u8,
    /// Exit when the rig falls silent this long (wall), s.
    #[arg(long, default_value_t = 5.0)]
    pub rig_silent: f64,
    /// Exit when no rig sample comes within this long (wall), s.
    #[arg(long, default_value_t = 60.0)]
    pub wait_rig: f64,
    /// Print the summary as JSON (cycles, final state, alarms, operator commands).
    #[arg(long)]
    pub json: bool,
    /// Do not check the SocketCAN interfaces at start (`amb bus check`: exists, up,
    /// MTU, bit rates against [bus], bus state, load). For an interface iproute2
    /// cannot describe (no `ip` on the machine, a driver outside SocketCAN's netlink
    /// interface) or a bus deliberately run against a different profile; the
    /// controller then finds out about a bus that cannot carry the loop only from
    /// missed samples.
    #[arg(long)]
    pub no_bus_check: bool,
    /// Drop recorder: write a record (drop-NNNNNN.mcap) per trigger (drop, alarm,
    /// delevitation) into this folder; the drop counter survives restarts.
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// Record sample rate, Hz: at least 1750 (the 003_… logger) and a divisor of the
    /// loop rate, so that records are uniformly sampled (2000 Hz from a 10 kHz loop).
    #[arg(long, default_value_t = 2000.0)]
    pub record_rate: f64,
    /// Time before the trigger, s (003_…: 1.28).
    #[arg(long, default_value_t = 1.28)]
    pub pretrigger: f64,
    /// Total record length, s (003_…: 6).
    #[arg(long, default_value_t = 6.0)]
    pub record_length: f64,
    /// Keep recording until the rotor has landed and stopped (at most 600 s).
    #[arg(long)]
    pub until_stopped: bool,
    /// Start a record with the first sample (no pretrigger): for runs that begin with
    /// the rotor already released at speed (000_… section 7; `amb campaign` with
    /// `start = "released"`).
    #[arg(long)]
    pub record_from_start: bool,
    /// Encoding of the records' messages: `protobuf` (compact and fast; Foxglove and
    /// Python `mcap-protobuf-support` decode it from the schema in the file) or `json`.
    #[arg(long, default_value = "protobuf", value_name = "protobuf|json")]
    pub record_encoding: String,
    /// Chunk compression of the records: `none` (the writer's CPU stays lowest), `lz4`
    /// (about 2.6× smaller, ~2.5× the writer's CPU) or `zstd` (smallest, slowest).
    #[arg(long, default_value = "none", value_name = "none|lz4|zstd")]
    pub record_compression: String,
    /// Records kept in the folder (the oldest are removed).
    #[arg(long, default_value_t = 100)]
    pub keep: usize,
    /// The recorder waits for its writer instead of dropping a sample when it falls
    /// behind: for a rig in lockstep (campaigns), where waiting costs only wall time.
    /// Never with real hardware: the loop must not wait.
    #[arg(long)]
    pub record_lossless: bool,
    /// Add each record to this bearing logbook as soon as it is complete (amb logbook;
    /// the bearing sets must be installed). Needs --record.
    #[arg(long, value_name = "FILE", requires = "record")]
    pub logbook: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct OperatorArgs {
    #[command(flatten)]
    pub bus: BusArgs,
    /// Script: `levitate; wait levitated; spin 20000; wait speed 20000; drop all; wait
    /// stopped`. Exit code 0 when every step succeeded, 1 when a command was refused, a
    /// wait timed out or no answer came, 2 on a bad script (the error names the word).
    #[arg(long)]
    pub exec: String,
    /// This node's number (the controller obeys only its configured operator node).
    #[arg(long, default_value_t = DEFAULT_OPERATOR_NODE)]
    pub node: u8,
    /// The rig file the controller runs: its `[controller]` is what `gains save`
    /// writes, with every change the controller accepted from this node.
    #[arg(long, value_name = "FILE")]
    pub rig: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum BusCmd {
    /// Log every frame on a bus to a candump -L file (`-` = stdout).
    Dump {
        #[command(flatten)]
        bus: BusArgs,
        /// The candump -L log to write (`-`: standard output).
        #[arg(long, default_value = "-", value_name = "FILE")]
        out: PathBuf,
        /// Stop after this long (wall), s.
        #[arg(long)]
        duration: Option<f64>,
        /// Stop after this many frames.
        #[arg(long)]
        count: Option<u64>,
        /// Interface name written in the log (default: the bus name).
        #[arg(long)]
        interface: Option<String>,
        /// Replace an existing --out log.
        #[arg(long)]
        overwrite: bool,
    },
    /// Play a candump -L file onto a bus, paced by its timestamps.
    Play {
        /// A candump -L log (`amb bus dump`, can-utils' candump -L).
        file: PathBuf,
        #[command(flatten)]
        bus: BusArgs,
        /// Pace: a factor of the logged time (1 = as logged) or `max`.
        #[arg(long, default_value = "1")]
        rate: String,
    },
    /// Bus load of the rig's real bus ([bus] in the rig file) at its loop rate.
    Load {
        /// Rig file (configs/rigs/*.toml) with its [bus] profile and [controller].
        rig: PathBuf,
    },
    /// Check SocketCAN interfaces against the rig's [bus] profile and its load:
    /// exists, up, classic or FD MTU, bit rate and data bit rate, berr-reporting,
    /// restart-ms, txqueuelen, bus state and error counters (from `ip -details
    /// -statistics -json link`). Exit 0 when the controller would start, 1 when it
    /// would refuse the bus (an error finding), 2 on bad input.
    Check(CheckArgs),
    /// Print the DBC file of the protocol (configs/can/amb-hil.dbc).
    Dbc,
    /// Lockstep cycles per second of the bus itself (sample → command round trips
    /// through the codec, no plant), against a child `amb bus echo`.
    Bench {
        #[command(flatten)]
        bus: BusArgs,
        /// Round trips to time.
        #[arg(long, default_value_t = 100_000)]
        cycles: u64,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The controller side of `amb bus bench` (answers every sample).
    #[command(hide = true)]
    Echo {
        #[command(flatten)]
        bus: BusArgs,
        /// Samples to answer before it exits.
        #[arg(long)]
        cycles: u64,
    },
}

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// The SocketCAN interface (`can0`), or two (`can0+can1`: rig frames on the
    /// first, controller frames on the second).
    #[arg(long)]
    pub bus: String,
    /// Rig file (configs/rigs/*.toml) whose [bus] profile and loop rate the bus must
    /// carry (default: the default two-channel CAN FD profile at 1/8 Mbit/s and a
    /// 10 kHz loop).
    pub rig: Option<PathBuf>,
    /// Frame shape the nodes will use (default: the rig's [bus] shape).
    #[arg(long, value_enum)]
    pub shape: Option<ShapeArg>,
    /// Print the interfaces, loads and findings as JSON.
    #[arg(long)]
    pub json: bool,
}

fn load_rig(rig: &Path) -> Result<(RigConfig, String, String), String> {
    let cfg = RigConfig::load(rig).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(rig).map_err(|e| format!("{}: {e}", rig.display()))?;
    Ok((cfg, text, rig.display().to_string()))
}

/// The rig's `[bus]` profile (the default two-channel CAN FD bus when absent).
pub fn bus_profile(rig: &RigConfig, file: &str) -> Result<BusProfile, String> {
    let Some(v) = rig.bus.clone() else {
        return Ok(BusProfile::default());
    };
    let mut t = toml::Table::new();
    t.insert("bus".into(), v);
    #[derive(serde::Deserialize)]
    struct Wrap {
        bus: BusProfile,
    }
    serde_path_to_error::deserialize::<_, Wrap>(toml::Value::Table(t))
        .map(|w| w.bus)
        .map_err(|e| {
            let key = e.path().to_string();
            format!("{file}: {key}: {}", e.into_inner())
        })
}

/// The rig's own frame layout (`[bus] mapping`), resolved against its DBC.
fn rig_mapping(
    profile: &BusProfile,
    rig: &Path,
    loop_rate_hz: f64,
    file: &str,
) -> Result<RigMapping, String> {
    crate::cosim::setup::load_mapping(profile, rig, loop_rate_hz)
        .map_err(|e| format!("{file}: bus.mapping: {e}"))
}

/// The rig's own layout, resolved once.
type RigMapping = Option<std::sync::Arc<rig_io::foreign::mapping::Mapping>>;

/// Refuse a rig whose real bus (with the frame shape asked for, and the rig's own
/// layout if it has one) cannot carry its loop.
fn check_load(
    rig: &RigConfig,
    rig_path: &Path,
    file: &str,
    loop_rate_hz: f64,
    shape: Option<ShapeArg>,
) -> Result<(BusProfile, RigMapping), String> {
    let mut p = bus_profile(rig, file)?;
    if let Some(s) = shape {
        p.shape = s.into();
    }
    let mapping = rig_mapping(&p, rig_path, loop_rate_hz, file)?;
    load::load_mapped(&p, loop_rate_hz, mapping.as_deref())
        .map_err(|e| format!("{file}: [bus]: {e}"))?;
    Ok((p, mapping))
}

fn load_faults(path: &Path) -> Result<FaultConfig, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let de = toml::Deserializer::parse(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let cfg: FaultConfig = serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        format!("{}: {key}: {}", path.display(), e.into_inner())
    })?;
    cfg.validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(cfg)
}

/// A bus opened by name, with faults on its receive path when asked.
pub enum NodeBus {
    Plain(AnyBus),
    Faulty(Box<FaultyBus<AnyBus>>),
}

impl rig_io::Bus for NodeBus {
    fn send(&mut self, f: &rig_io::Frame) -> Result<(), rig_io::BusError> {
        match self {
            NodeBus::Plain(b) => b.send(f),
            NodeBus::Faulty(b) => b.send(f),
        }
    }
    fn recv(
        &mut self,
        t: Option<std::time::Duration>,
    ) -> Result<Option<rig_io::Frame>, rig_io::BusError> {
        match self {
            NodeBus::Plain(b) => b.recv(t),
            NodeBus::Faulty(b) => b.recv(t),
        }
    }
    fn name(&self) -> &str {
        match self {
            NodeBus::Plain(b) => b.name(),
            NodeBus::Faulty(b) => b.name(),
        }
    }
    fn transport_loss(&self) -> Option<rig_io::bus::TransportLoss> {
        match self {
            NodeBus::Plain(b) => b.transport_loss(),
            NodeBus::Faulty(b) => b.transport_loss(),
        }
    }
    fn health(&self) -> Option<rig_io::bus_health::ChannelsHealth> {
        match self {
            NodeBus::Plain(b) => b.health(),
            NodeBus::Faulty(b) => b.health(),
        }
    }
}

fn open(b: &BusArgs, node: u8) -> Result<NodeBus, String> {
    open_buffered(b, node, rig_io::transport::shm::BUFFER)
}

/// [`open`] with a receive buffer of `buffer` frames where the transport has one.
fn open_buffered(b: &BusArgs, node: u8, buffer: usize) -> Result<NodeBus, String> {
    let bus = transport::BusSpec::parse(&b.bus)
        .and_then(|s| s.open_buffered(node, buffer))
        .map_err(|e| e.to_string())?;
    Ok(match &b.faults {
        Some(p) => NodeBus::Faulty(Box::new(FaultyBus::new(bus, load_faults(p)?)?)),
        None => NodeBus::Plain(bus),
    })
}

fn shape(b: &BusArgs, p: &BusProfile) -> Shape {
    b.shape.map(Shape::from).unwrap_or(p.shape)
}

fn scenario_or_default(path: Option<&Path>, rig: &RigConfig) -> Result<Scenario, String> {
    match path {
        Some(p) => {
            let sc = Scenario::load(p).map_err(|e| e.to_string())?;
            if sc.scenario.rig != rig.rig.name {
                return Err(format!(
                    "{}: scenario `{}` is written for rig `{}`, not `{}`",
                    p.display(),
                    sc.scenario.name,
                    sc.scenario.rig,
                    rig.rig.name
                ));
            }
            Ok(sc)
        }
        None => Scenario::from_toml_str(
            &format!(
                "[scenario]\nname = \"bus\"\nrig = \"{}\"\nduration_s = 86400.0\non_refusal = \"continue\"\n",
                rig.rig.name
            ),
            "(no scenario)",
        )
        .map_err(|e| e.to_string()),
    }
}

fn print_json<T: serde::Serialize>(v: &T) -> Result<(), String> {
    println!(
        "{}",
        serde_json::to_string_pretty(v).map_err(|e| e.to_string())?
    );
    Ok(())
}

pub fn cmd_plant(a: &PlantArgs) -> Result<(), String> {
    signals::install();
    let (rig, text, file) = load_rig(&a.rig)?;
    let ctrl = crate::cosim::setup::controller_config(&rig, &file).map_err(|e| e.to_string())?;
    let (profile, mapping) = check_load(&rig, &a.rig, &file, ctrl.loop_rate_hz, a.bus.shape)?;
    let sc = scenario_or_default(a.scenario.as_deref(), &rig)?;
    let opts = PlantOptions {
        clock: match a.clock {
            ClockArg::Lockstep => PlantClock::Lockstep,
            ClockArg::Realtime => PlantClock::Realtime,
        },
        shape: shape(&a.bus, &profile),
        duration_s: a.duration.unwrap_or(sc.scenario.duration_s),
        amp_timeout_s: a.amp_timeout,
        lockstep_wait_s: a.lockstep_wait,
        tripped_poll_s: PlantOptions::default().tripped_poll_s,
        wait_controller_s: a.wait_controller,
        amp_status_every: profile.amp_status_every,
        out: a.out.clone(),
        log_rate_hz: a.rate,
        truth: !a.no_truth,
        mapping,
    };
    if opts.duration_s.is_nan() || opts.duration_s <= 0.0 {
        return Err("--duration must be positive".into());
    }
    let bus = open(&a.bus, PLANT_NODE)?;
    let node = PlantNode::new(bus, &rig, &ctrl, &sc, &file, &text, opts)?;
    for n in node.notes() {
        eprintln!("amb plant: {n}");
    }
    let s = node.run()?;
    if a.json {
        print_json(&s)?;
    } else {
        println!(
            "plant {} on {}: {} cycles, {:.3} s simulated in {:.2} s wall ({:.1}x real time), {} commands missed, amplifier trips at {:?} s; {}; frame digest {}",
            s.rig,
            s.bus,
            s.cycles,
            s.simulated_s,
            s.wall_s,
            s.simulated_s / s.wall_s.max(1e-9),
            s.missed_commands,
            s.amp_trips_s,
            s.end,
            s.digest
        );
    }
    Ok(())
}

/// Check a SocketCAN bus (`vcan0`, `can0+can1`) against `profile` at `loop_rate_hz`;
/// `None` for a bus that is not SocketCAN (shared memory has no interface). A bad bus
/// name or profile, or an interface iproute2 cannot describe, is bad input.
pub fn bus_check(
    bus: &str,
    profile: &BusProfile,
    loop_rate_hz: f64,
) -> Result<Option<link_check::CheckReport>, String> {
    let spec = transport::BusSpec::parse(bus).map_err(|e| e.to_string())?;
    match spec {
        transport::BusSpec::Can(ifs) => link_check::check_bus(&ifs, profile, loop_rate_hz)
            .map(Some)
            .map_err(|e| format!("bus check of {bus}: {e}")),
        transport::BusSpec::Shm(_) => Ok(None),
    }
}

/// `amb bus check`: exit 1 when the controller would refuse the bus.
pub fn cmd_bus_check(a: &CheckArgs) -> Result<(), CommandError> {
    if a.bus.starts_with("shm:") {
        return Err(CommandError::Input(format!(
            "--bus {}: `amb bus check` checks SocketCAN interfaces (can0, vcan0+vcan1); shared memory has no interface to check",
            a.bus
        )));
    }
    let (profile, loop_rate_hz) = match &a.rig {
        Some(r) => {
            let (rig, _, file) = load_rig(r)?;
            let ctrl =
                crate::cosim::setup::controller_config(&rig, &file).map_err(|e| e.to_string())?;
            let mut p = bus_profile(&rig, &file)?;
            if let Some(s) = a.shape {
                p.shape = s.into();
            }
            (p, ctrl.loop_rate_hz)
        }
        None => {
            let mut p = BusProfile::default();
            if let Some(s) = a.shape {
                p.shape = s.into();
            }
            (p, amb_controller::config::default_loop_rate_hz())
        }
    };
    let Some(r) = bus_check(&a.bus, &profile, loop_rate_hz)? else {
        return Err(CommandError::Input(format!(
            "--bus {}: not a SocketCAN bus",
            a.bus
        )));
    };
    if a.json {
        print_json(&r)?;
    } else {
        print!("{}", r.text());
    }
    match r.refusal() {
        Some(why) => Err(CommandError::Failed(format!(
            "bus check: the controller refuses {}: {why}",
            a.bus
        ))),
        None => Ok(()),
    }
}

pub fn cmd_controller(a: &ControllerArgs) -> Result<(), CommandError> {
    signals::install();
    let (rig, _text, file) = load_rig(&a.rig)?;
    let ctrl = crate::cosim::setup::controller_config(&rig, &file).map_err(|e| e.to_string())?;
    let (profile, mapping) = check_load(&rig, &a.rig, &file, ctrl.loop_rate_hz, a.bus.shape)?;
    if !a.no_bus_check {
        // The interfaces must carry the loop before the controller opens them.
        if let Some(r) = bus_check(&a.bus.bus, &profile, ctrl.loop_rate_hz)? {
            for w in r.warnings() {
                eprintln!(
                    "amb controller: bus check: warning {}: {}",
                    w.interface, w.message
                );
            }
            if let Some(why) = r.refusal() {
                return Err(CommandError::Failed(format!(
                    "the controller refuses the bus {}: {why} (amb bus check --bus {} {} for the whole report; --no-bus-check skips the check)",
                    a.bus.bus,
                    a.bus.bus,
                    a.rig.display()
                )));
            }
        }
    }
    let sc = match &a.scenario {
        Some(p) => Some(scenario_or_default(Some(p), &rig)?),
        None => None,
    };
    let mut follower = None;
    let opts = ControllerOptions {
        shape: shape(&a.bus, &profile),
        operator_node: a.operator_node,
        status_rate_hz: profile.status_rate_hz.min(ctrl.loop_rate_hz),
        rig_silent_s: a.rig_silent,
        wait_rig_s: a.wait_rig,
        record: match &a.record {
            Some(dir) => {
                let (mut cfg, info) = recorder_setup(a, dir, &rig, &ctrl)?;
                if let Some(db) = &a.logbook {
                    let (tx, f) = crate::logbook::Follower::start(db, "amb controller")
                        .map_err(|e| format!("--logbook: {e}"))?;
                    cfg.notify = Some(tx);
                    follower = Some(f);
                }
                Some((cfg, info))
            }
            None => None,
        },
        lossless_record: a.record_lossless,
        bus_faults: profile.faults,
        mapping,
        // Live changes judged on this rig's model, off the cycle.
        tuner: Some(crate::tuning::Tuner::new(std::sync::Arc::new(rig.clone()))),
    };
    let bus = open(&a.bus, CONTROLLER_NODE)?;
    let node = ControllerNode::new(bus, &ctrl, sc.as_ref(), opts)?;
    let s = node.run();
    // The recorder has closed its last record and dropped its sender: the logbook
    // adds what it was told, also when the run failed.
    if let Some(f) = follower {
        f.finish();
    }
    let s = s?;
    if a.json {
        print_json(&s)?;
    } else {
        println!(
            "controller on {}: {} cycles in {:.2} s wall, final state {}, alarms {}, {} operator commands ({} refused), {} samples missed; {}",
            s.bus,
            s.cycles,
            s.wall_s,
            s.final_state,
            s.alarms,
            s.operator_commands,
            s.operator_refused,
            s.samples_missed,
            s.end
        );
        for l in &s.steps {
            println!("  {l}");
        }
    }
    Ok(())
}

fn recorder_setup(
    a: &ControllerArgs,
    dir: &Path,
    rig: &RigConfig,
    ctrl: &amb_controller::ControllerConfig,
) -> Result<(RecorderConfig, RecordInfo), String> {
    let rig_text =
        std::fs::read_to_string(&a.rig).map_err(|e| format!("{}: {e}", a.rig.display()))?;
    let settings = RecordSettings {
        dir: dir.to_path_buf(),
        rate_hz: a.record_rate,
        pretrigger_s: a.pretrigger,
        length_s: a.record_length,
        until_stopped: a.until_stopped,
        from_start: a.record_from_start,
        encoding: RecordEncoding::parse(&a.record_encoding)
            .map_err(|e| format!("--record-encoding: {e}"))?,
        compression: RecordCompression::parse(&a.record_compression)
            .map_err(|e| format!("--record-compression: {e}"))?,
        keep: a.keep,
    };
    recorder_config(&settings, rig, rig_text, ctrl.loop_rate_hz)
        .map_err(|e| format!("--record: {e}"))
}

pub fn cmd_operator(a: &OperatorArgs) -> Result<(), String> {
    signals::install();
    let steps = parse_script(&a.exec)?;
    let bus = open(&a.bus, a.node)?;
    let shape = a.bus.shape.map(Shape::from).unwrap_or_default();
    let mut op = Operator::new(bus, shape, a.node);
    if let Some(p) = &a.rig {
        let (rig, _text, file) = load_rig(p).map_err(|e| e.to_string())?;
        let ctrl =
            crate::cosim::setup::controller_config(&rig, &file).map_err(|e| e.to_string())?;
        op.set_config(ctrl);
    }
    let r = op.run(&steps, &mut std::io::stdout());
    // Close the bus (its shared memory) before the process ends.
    drop(op);
    if let Err(e) = r {
        // Refused or failed at run time: exit 1, like the console (a bad script
        // returned above, exit 2).
        use std::io::Write;
        let _ = std::io::stdout().flush();
        eprintln!("amb: {e}");
        std::process::exit(crate::rig_link::exit::FAILED as i32);
    }
    Ok(())
}

pub fn cmd_bus(c: &BusCmd) -> Result<(), String> {
    signals::install();
    match c {
        BusCmd::Dump {
            bus,
            out,
            duration,
            count,
            interface,
            overwrite,
        } => {
            // A log streams to its file (a killed dump leaves every line written so
            // far); an existing file is kept unless --overwrite.
            if out != Path::new("-") && out.exists() && !*overwrite {
                return Err(crate::output::OutputError::Exists {
                    path: out.clone(),
                    what: "exists".into(),
                    flag: "--out",
                }
                .to_string());
            }
            let mut b = open_buffered(bus, 0x7F, rig_io::transport::shm::MAX_BUFFER)?;
            let name = interface
                .clone()
                .unwrap_or_else(|| bus.bus.replace(':', "-"));
            eprintln!("amb bus dump: listening on {}", rig_io::Bus::name(&b));
            let st = if out == Path::new("-") {
                let mut w = std::io::BufWriter::with_capacity(1 << 20, std::io::stdout().lock());
                bus_tools::dump(&mut b, &name, &mut w, *duration, *count)
                    .map_err(|e| e.to_string())?
            } else {
                let f = std::fs::File::create(out)
                    .map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
                let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
                bus_tools::dump(&mut b, &name, &mut w, *duration, *count)
                    .map_err(|e| e.to_string())?
            };
            eprintln!("{}", st.summary());
            if let Some(w) = st.warning() {
                eprintln!("amb bus dump: warning: {w}");
            }
            Ok(())
        }
        BusCmd::Play { file, bus, rate } => {
            let rate = match rate.as_str() {
                "max" => None,
                r => Some(
                    r.parse::<f64>()
                        .map_err(|_| format!("--rate `{r}`: a factor (1 = as logged) or `max`"))?,
                ),
            };
            let text =
                std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
            let mut b = open(bus, 0x7E)?;
            let n = bus_tools::play(&mut b, &text, rate)
                .map_err(|e| format!("{}: {e}", file.display()))?;
            eprintln!("{n} frames sent");
            Ok(())
        }
        BusCmd::Load { rig } => {
            let (cfg, _, file) = load_rig(rig)?;
            let ctrl =
                crate::cosim::setup::controller_config(&cfg, &file).map_err(|e| e.to_string())?;
            let p = bus_profile(&cfg, &file)?;
            let mapping = rig_mapping(&p, rig, ctrl.loop_rate_hz, &file)?;
            match load::load_mapped(&p, ctrl.loop_rate_hz, mapping.as_deref()) {
                Ok(r) => {
                    print!("{}", r.table());
                    Ok(())
                }
                Err(e) => Err(format!("{file}: [bus]: {e}")),
            }
        }
        // The command line routes it to `cmd_bus_check` itself (exit 1 on a refusal).
        BusCmd::Check(a) => cmd_bus_check(a).map_err(|e| e.to_string()),
        BusCmd::Dbc => {
            print!("{}", rig_io::dbc::generate());
            Ok(())
        }
        BusCmd::Echo { bus, cycles } => {
            crate::rig_link::bench::echo(open(bus, CONTROLLER_NODE)?, *cycles)
        }
        BusCmd::Bench { bus, cycles, json } => {
            let exe = std::env::current_exe().map_err(|e| format!("own executable: {e}"))?;
            let mut child = std::process::Command::new(exe)
                .args([
                    "bus",
                    "echo",
                    "--bus",
                    &bus.bus,
                    "--cycles",
                    &cycles.to_string(),
                ])
                .spawn()
                .map_err(|e| format!("cannot start the echo process: {e}"))?;
            let r = crate::rig_link::bench::run(open(bus, PLANT_NODE)?, *cycles);
            let _ = child.wait();
            let r = r?;
            if *json {
                print_json(&r)?;
            } else {
                println!(
                    "{}: {} lockstep cycles in {:.3} s = {:.0} cycles/s; round trip p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; {} timed out",
                    r.bus,
                    r.cycles,
                    r.wall_s,
                    r.cycles_per_s,
                    r.round_trip_ns[0] as f64 / 1e3,
                    r.round_trip_ns[1] as f64 / 1e3,
                    r.round_trip_ns[2] as f64 / 1e3,
                    r.timed_out
                );
            }
            Ok(())
        }
    }
}
