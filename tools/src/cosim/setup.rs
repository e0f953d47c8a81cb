//! A rig file resolved once, and a run's plant as its scenario starts it.
//!
//! [`RigSetup::load`] reads the rig file and returns everything a run needs from it,
//! each section typed and checked: the plant's [`RigConfig`], the `[controller]` in
//! amb-controller's schema, the `[bus]` profile and the [`Wiring`] between the two
//! sides. Every command that runs a rig starts from it, so a file is parsed and its
//! errors are named in one place (the model: ripgrep's `HiArgs`, every input resolved
//! once, then built).

use super::scenario::Scenario;
use super::wiring::{Wiring, WiringError};
use amb_controller::{ConfigError as CtrlConfigError, ControllerConfig};
use plant_model::{InitialCondition, Plant, RigConfig};
use rig_io::foreign::mapping::{Mapping, MappingError};
use rig_io::load::BusProfile;
use rig_io::recorder::mcap_out::{RecordCompression, RecordEncoding, RecordInfo};
use rig_io::recorder::run::RecorderConfig;
use rig_io::recorder::window::WindowConfig;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use amb_units::RAD_S_PER_RPM as RPM;

/// What is wrong with a rig file or a run's start.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error("{0}")]
    Rig(#[from] plant_model::config::ConfigError),
    #[error("{file}: {source}")]
    Read {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}: the rig has no [controller] section (needed for a closed loop)")]
    NoController { file: String },
    #[error("{file}: {0}", file = .1)]
    Controller(CtrlConfigError, String),
    #[error("{file}: {key}: {message}")]
    Bus {
        file: String,
        key: String,
        message: String,
    },
    #[error("{file}: bus.mapping: {0}", file = .1)]
    Mapping(Box<rig_io::foreign::mapping::MappingError>, String),
    #[error("{file}: plant and controller disagree: {0}", file = .1)]
    Wiring(WiringError, String),
    #[error("scenario `{scenario}` is written for rig `{wanted}`, not `{rig}`")]
    WrongRig {
        scenario: String,
        wanted: String,
        rig: String,
    },
    #[error("initial.position_m is {distance_m:.3e} m from the centre, outside the smallest backup clearance {clearance_m:.3e} m")]
    OutsideClearance { distance_m: f64, clearance_m: f64 },
    #[error("cannot build the plant: {0}")]
    Build(#[from] plant_model::plant::BuildError),
    #[error("record window: {0}")]
    RecordWindow(String),
}

/// A rig file, resolved: the plant, the controller, the bus and the wiring.
#[derive(Debug, Clone)]
pub struct RigSetup {
    pub path: PathBuf,
    /// The file as read (attached to records).
    pub text: String,
    pub rig: RigConfig,
    pub controller: ControllerConfig,
    pub bus: BusProfile,
    /// The rig's own frame layout (`[bus] mapping`), resolved once.
    pub mapping: Option<Arc<Mapping>>,
    pub wiring: Wiring,
}

impl RigSetup {
    /// Read and check the rig file; a rig without `[controller]` is refused.
    pub fn load(path: &Path) -> Result<RigSetup, SetupError> {
        let rig = RigConfig::load(path)?;
        let text = std::fs::read_to_string(path).map_err(|source| SetupError::Read {
            file: path.display().to_string(),
            source,
        })?;
        RigSetup::from_config(path, text, rig)
    }

    /// From an already loaded rig (its file's text and path for the records).
    pub fn from_config(path: &Path, text: String, rig: RigConfig) -> Result<RigSetup, SetupError> {
        let file = path.display().to_string();
        let controller = controller_config(&rig, &file)?;
        let bus = bus_profile(&rig, &file)?;
        let mapping = load_mapping(&bus, path, controller.loop_rate_hz)
            .map_err(|e| SetupError::Mapping(Box::new(e), file.clone()))?;
        let wiring = Wiring::new(&rig, &controller).map_err(|e| SetupError::Wiring(e, file))?;
        Ok(RigSetup {
            path: path.to_path_buf(),
            text,
            rig,
            controller,
            bus,
            mapping,
            wiring,
        })
    }

    /// The file name as messages name it.
    pub fn file(&self) -> String {
        self.path.display().to_string()
    }
}

/// Deserialise one section of the rig file with its key path in the error.
fn section<T: serde::de::DeserializeOwned>(
    v: toml::Value,
    name: &str,
) -> Result<T, (String, String)> {
    serde_path_to_error::deserialize::<_, T>(v).map_err(|e| {
        let path = e.path().to_string();
        let key = if path == "." || path.is_empty() {
            name.to_string()
        } else {
            format!("{name}.{path}")
        };
        (key, e.into_inner().to_string())
    })
}

/// Parse the rig file's `[controller]` section with amb-controller's schema; errors
/// name the key path (`controller.ambs[0].x.kp_a_per_m`).
pub fn controller_config(rig: &RigConfig, file: &str) -> Result<ControllerConfig, SetupError> {
    let Some(v) = rig.controller.clone() else {
        return Err(SetupError::NoController {
            file: file.to_string(),
        });
    };
    controller_section(v, file)
}

/// A `[controller]` table (a rig file's, or a `gains save` file's) with
/// amb-controller's schema.
pub fn controller_section(v: toml::Value, file: &str) -> Result<ControllerConfig, SetupError> {
    section(v, "controller").map_err(|(key, message)| {
        SetupError::Controller(CtrlConfigError { key, message }, file.to_string())
    })
}

/// The rig's own frame layout named by `[bus] mapping` (relative to the rig file at
/// `rig_path`), resolved for a loop at `loop_rate_hz` on the profile's bus shape.
pub fn load_mapping(
    bus: &BusProfile,
    rig_path: &Path,
    loop_rate_hz: f64,
) -> Result<Option<Arc<Mapping>>, MappingError> {
    let Some(m) = &bus.mapping else {
        return Ok(None);
    };
    let path = rig_path.parent().unwrap_or(Path::new(".")).join(m);
    Mapping::load(&path, bus.shape, loop_rate_hz).map(|m| Some(Arc::new(m)))
}

/// The rig's `[bus]` profile (the default two-channel CAN FD bus when absent).
pub fn bus_profile(rig: &RigConfig, file: &str) -> Result<BusProfile, SetupError> {
    let Some(v) = rig.bus.clone() else {
        return Ok(BusProfile::default());
    };
    section(v, "bus").map_err(|(key, message)| SetupError::Bus {
        file: file.to_string(),
        key,
        message,
    })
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

/// The scenario is written for this rig.
pub fn check_scenario_rig(rig: &RigConfig, sc: &Scenario) -> Result<(), SetupError> {
    if sc.scenario.rig != rig.rig.name {
        return Err(SetupError::WrongRig {
            scenario: sc.scenario.name.clone(),
            wanted: sc.scenario.rig.clone(),
            rig: rig.rig.name.clone(),
        });
    }
    Ok(())
}

/// The plant as a scenario starts it: built from `cfg` (the rig with the scenario's
/// overrides, see [`apply_overrides`]), seeded, the rotor placed. Returns it and the seed.
pub fn build_plant(cfg: &RigConfig, scenario: &Scenario) -> Result<(Plant, u64), SetupError> {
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
        return Err(SetupError::OutsideClearance {
            distance_m: p[0].hypot(p[1]),
            clearance_m: c_min,
        });
    }
    plant.set_initial(InitialCondition {
        speed_rad_s: scenario.initial.speed_rpm * RPM,
        position_m: p,
        velocity_m_s: scenario.initial.velocity_m_s,
    });
    Ok((plant, seed))
}

/// How a run records its drops (`amb controller --record …`, a campaign's runs).
#[derive(Debug, Clone)]
pub struct RecordSettings {
    pub dir: PathBuf,
    pub rate_hz: f64,
    pub pretrigger_s: f64,
    pub length_s: f64,
    /// Keep recording until the rotor has landed and stopped (at most 600 s).
    pub until_stopped: bool,
    /// Start a record with the first sample (a run that begins released).
    pub from_start: bool,
    pub encoding: RecordEncoding,
    pub compression: RecordCompression,
    /// Records kept in `dir`.
    pub keep: usize,
}

/// The drop recorder's configuration for this rig: the window, the delevitation band
/// (half the smallest backup clearance) and what the records carry.
pub fn recorder_config(
    s: &RecordSettings,
    rig: &RigConfig,
    rig_text: String,
    loop_rate_hz: f64,
) -> Result<(RecorderConfig, RecordInfo), SetupError> {
    let window = WindowConfig {
        sample_rate_hz: s.rate_hz,
        pretrigger_s: s.pretrigger_s,
        record_s: s.length_s,
        until_stopped: s.until_stopped,
        max_record_s: 600.0_f64.max(s.length_s),
    };
    window.validate().map_err(SetupError::RecordWindow)?;
    let mut axis_names = Vec::new();
    for amb in &rig.ambs {
        axis_names.push(format!("{}-x", amb.name));
        axis_names.push(format!("{}-y", amb.name));
    }
    // Half the smallest backup clearance from the setpoint: out of the levitation band.
    let c_min = rig
        .backup_bearings
        .iter()
        .map(|b| b.radial_clearance_m)
        .fold(f64::INFINITY, f64::min);
    let delevitation_m = if c_min.is_finite() {
        0.5 * c_min
    } else {
        0.5e-3
    };
    Ok((
        RecorderConfig {
            dir: s.dir.clone(),
            window,
            keep: s.keep,
            delevitation_m,
            stopped_below_rad_s: 10.0 * RPM,
            trigger_at_start: s.from_start,
            notify: None,
        },
        RecordInfo {
            rig: rig.rig.name.clone(),
            rig_text,
            loop_rate_hz,
            sample_rate_hz: s.rate_hz,
            pretrigger_s: s.pretrigger_s,
            record_s: s.length_s,
            axis_names,
            plane_names: rig.sensors.iter().map(|s| s.name.clone()).collect(),
            encoding: s.encoding,
            compression: s.compression,
        },
    ))
}
