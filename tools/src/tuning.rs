//! The judgement of a live change (issue 18): a new set is accepted only when the
//! linearised closed loop ([`crate::stability::check`]) is stable at rest and at the
//! present speed, and the predicted sensitivity of every radial axis
//! ([`crate::sensitivity::predict`]) stays in ISO 14839-3 zone C or better (zone D,
//! a peak |S| of 5 = 14 dB or more, is refused) at both speeds.
//!
//! Why both speeds: gyroscopics move the rotor's modes with the speed, so a set that
//! is stable spinning may not be at rest, where the rotor lands and lifts off again.
//! Why not in the control cycle: the check builds and decomposes the closed loop (it
//! allocates, 0.1–1 s); [`TuneWorker`] runs it on its own thread for the bus node,
//! which applies the verdict at a later cycle boundary. The in-process closed loop
//! (lockstep, scenario steps) judges synchronously ([`Tuner::judge`]) so that a run
//! stays deterministic.

use crate::sensitivity::estimate::Zone;
use crate::sensitivity::predict::predict;
use crate::stability::{check, StabilityError};
use amb_controller::tuning::{AxisSet, Change, ChangeError};
use amb_controller::ControllerConfig;
use plant_model::RigConfig;
use std::sync::mpsc;
use std::sync::Arc;

/// The band and grid over which the predicted sensitivity is judged (the `amb
/// sensitivity` default band).
pub const BAND_HZ: (f64, f64) = (5.0, 2000.0);
pub const BAND_POINTS: usize = 200;

/// Why a live change was refused.
#[derive(Debug, thiserror::Error)]
pub enum TuneRefusal {
    /// The change does not fit the configuration (no such axis or section, a value
    /// the design refuses).
    #[error(transparent)]
    Change(#[from] ChangeError),
    /// The closed loop with the new set has a mode with |z| ≥ 1.
    #[error("unstable at {rpm:.0} rpm: {mode} (|z| = {abs_z:.6}, {part})", rpm = amb_units::rad_s_to_rpm(*.speed_rad_s))]
    Unstable {
        speed_rad_s: f64,
        /// The first unstable mode, described ("real, divergent, grows ×2 in 3.1 ms").
        mode: String,
        abs_z: f64,
        /// Its dominant part.
        part: String,
    },
    /// A radial axis's predicted peak |S| is in zone D.
    #[error("axis {axis}: predicted sensitivity peak {peak_db:.2} dB at {peak_hz:.1} Hz at {rpm:.0} rpm is zone D (at most zone C, below 14 dB, is accepted)", rpm = amb_units::rad_s_to_rpm(*.speed_rad_s))]
    ZoneD {
        axis: usize,
        peak_db: f64,
        peak_hz: f64,
        speed_rad_s: f64,
    },
    /// The check itself could not run (the rig and the new set do not fit).
    #[error("the linear check did not run: {0}")]
    Check(#[source] StabilityError),
    /// The controller refused the set (it does not fit the running axis).
    #[error(transparent)]
    Controller(#[from] amb_controller::controller::GainRefusal),
    /// A bus controller without a rig model to judge by.
    #[error("this controller has no rig model to judge a change by")]
    NoModel,
}

pub use rig_io::convert::{
    tune_result_name, TUNE_ACCEPTED, TUNE_BAD_CHANGE, TUNE_BUSY, TUNE_CHECK_FAILED, TUNE_MALFORMED,
    TUNE_NOT_OPERATOR, TUNE_NO_MODEL, TUNE_UNSTABLE, TUNE_ZONE_D,
};

impl TuneRefusal {
    /// Its reason code on the wire.
    pub fn code(&self) -> u8 {
        match self {
            TuneRefusal::Change(_) | TuneRefusal::Controller(_) => TUNE_BAD_CHANGE,
            TuneRefusal::Unstable { .. } => TUNE_UNSTABLE,
            TuneRefusal::ZoneD { .. } => TUNE_ZONE_D,
            TuneRefusal::Check(_) => TUNE_CHECK_FAILED,
            TuneRefusal::NoModel => TUNE_NO_MODEL,
        }
    }
}

/// An accepted change: the whole new configuration and the set of its axis.
#[derive(Debug, Clone)]
pub struct Accepted {
    pub change: Change,
    pub config: ControllerConfig,
    pub set: AxisSet,
    /// Per radial axis (at the present speed): the predicted peak dB and its zone.
    pub zones: Vec<(usize, f64, Zone)>,
}

/// Judge `change` of `current` on `rig` at `speed_rad_s` (and at rest).
pub fn judge(
    rig: &RigConfig,
    current: &ControllerConfig,
    change: &Change,
    speed_rad_s: f64,
) -> Result<Accepted, TuneRefusal> {
    let config = change.apply(current)?;
    let set = AxisSet::of(&config, change.axis)?;
    let speeds: &[f64] = if speed_rad_s.abs() > 0.0 {
        &[0.0, speed_rad_s]
    } else {
        &[0.0]
    };
    let mut zones = Vec::new();
    for &w in speeds {
        match check(rig, &config, w) {
            Ok(_) => {}
            Err(StabilityError::Unstable(r)) => {
                let m = r.unstable().next();
                return Err(TuneRefusal::Unstable {
                    speed_rad_s: w,
                    mode: m.map_or_else(|| "unstable".to_string(), |m| m.describe()),
                    abs_z: r.max_abs_z,
                    part: m.map_or_else(String::new, |m| m.part.to_string()),
                });
            }
            Err(e) => return Err(TuneRefusal::Check(e)),
        }
        let pred =
            predict(rig, &config, w, None, BAND_HZ, BAND_POINTS).map_err(TuneRefusal::Check)?;
        zones.clear();
        for p in &pred {
            if p.zone == Zone::D {
                return Err(TuneRefusal::ZoneD {
                    axis: p.axis,
                    peak_db: p.peak_db,
                    peak_hz: p.peak_hz,
                    speed_rad_s: w,
                });
            }
            zones.push((p.axis, p.peak_db, p.zone));
        }
    }
    Ok(Accepted {
        change: *change,
        config,
        set,
        zones,
    })
}

/// The rig model a controller judges its changes by.
#[derive(Debug, Clone)]
pub struct Tuner {
    pub rig: Arc<RigConfig>,
}

impl Tuner {
    pub fn new(rig: Arc<RigConfig>) -> Tuner {
        Tuner { rig }
    }

    /// [`judge`] on this rig, synchronously.
    pub fn judge(
        &self,
        current: &ControllerConfig,
        change: &Change,
        speed_rad_s: f64,
    ) -> Result<Accepted, TuneRefusal> {
        judge(&self.rig, current, change, speed_rad_s)
    }
}

/// One request to the worker: an id the answer carries back, the change, the
/// configuration it applies to and the present speed.
struct Job {
    id: u64,
    change: Change,
    current: ControllerConfig,
    speed_rad_s: f64,
}

/// The worker's answer to request `id`.
pub struct Verdict {
    pub id: u64,
    pub change: Change,
    pub result: Result<Accepted, TuneRefusal>,
}

/// A thread that judges changes off the control loop: [`TuneWorker::submit`] hands a
/// request over (one at a time), [`TuneWorker::poll`] takes the verdict when it is
/// there, without blocking or allocating when there is none.
pub struct TuneWorker {
    tx: Option<mpsc::Sender<Job>>,
    /// In a `Mutex` only to make the worker `Sync` (a closed loop is shared by
    /// reference between test threads): it is only reached through `&mut self` with
    /// `Mutex::get_mut`, which borrows and never locks.
    rx: std::sync::Mutex<mpsc::Receiver<Verdict>>,
    busy: bool,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TuneWorker {
    pub fn start(tuner: Tuner) -> TuneWorker {
        let (tx, jobs) = mpsc::channel::<Job>();
        let (done, rx) = mpsc::channel::<Verdict>();
        let thread = std::thread::Builder::new()
            .name("amb-tune".into())
            .spawn(move || {
                for j in jobs {
                    let result = tuner.judge(&j.current, &j.change, j.speed_rad_s);
                    if done
                        .send(Verdict {
                            id: j.id,
                            change: j.change,
                            result,
                        })
                        .is_err()
                    {
                        break;
                    }
                }
            })
            .ok();
        TuneWorker {
            tx: Some(tx),
            rx: std::sync::Mutex::new(rx),
            busy: false,
            thread,
        }
    }

    /// A change is being judged.
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Hand a change over; false when another one is being judged (or the worker is
    /// gone).
    pub fn submit(
        &mut self,
        id: u64,
        change: Change,
        current: &ControllerConfig,
        speed_rad_s: f64,
    ) -> bool {
        if self.busy || self.thread.is_none() {
            return false;
        }
        let Some(tx) = &self.tx else {
            return false;
        };
        let job = Job {
            id,
            change,
            current: current.clone(),
            speed_rad_s,
        };
        self.busy = tx.send(job).is_ok();
        self.busy
    }

    /// The verdict, when it has come.
    pub fn poll(&mut self) -> Option<Verdict> {
        let rx = self.rx.get_mut().unwrap_or_else(|e| e.into_inner());
        let v = rx.try_recv().ok()?;
        self.busy = false;
        Some(v)
    }

    /// Wait for the verdict (tests).
    pub fn wait(&mut self, timeout: std::time::Duration) -> Option<Verdict> {
        let rx = self.rx.get_mut().unwrap_or_else(|e| e.into_inner());
        let v = rx.recv_timeout(timeout).ok()?;
        self.busy = false;
        Some(v)
    }
}

impl Drop for TuneWorker {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Why `gains save` did not write its file, or a saved file did not load.
#[derive(Debug, thiserror::Error)]
pub enum GainsFileError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write the configuration as TOML: {0}")]
    Toml(#[from] toml::ser::Error),
    #[error("{path}: {message}")]
    Load { path: String, message: String },
}

/// The running set as a `[controller]` TOML (what `gains save` writes): every key of
/// the configuration, SI, each f64 as the shortest decimal that reads back to it.
pub fn gains_toml(cfg: &ControllerConfig) -> Result<String, GainsFileError> {
    #[derive(serde::Serialize)]
    struct File<'a> {
        controller: &'a ControllerConfig,
    }
    let body = toml::to_string(&File { controller: cfg })?;
    Ok(format!(
        "# The controller's set as running (amb operator/console `gains save`): a [controller]\n# section for a rig file, SI units as in the rig schema.\n{body}"
    ))
}

/// `gains save FILE`.
pub fn save_gains(cfg: &ControllerConfig, path: &std::path::Path) -> Result<(), GainsFileError> {
    let text = gains_toml(cfg)?;
    std::fs::write(path, text).map_err(|source| GainsFileError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// A saved `[controller]` file read back through the rig loader's own `[controller]`
/// reader ([`crate::cosim::setup::controller_config`]).
pub fn load_gains(path: &std::path::Path) -> Result<ControllerConfig, GainsFileError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| GainsFileError::Io {
        path: p.clone(),
        source,
    })?;
    let v: toml::Table = toml::from_str(&text).map_err(|e| GainsFileError::Load {
        path: p.clone(),
        message: e.to_string(),
    })?;
    let controller = v
        .get("controller")
        .cloned()
        .ok_or_else(|| GainsFileError::Load {
            path: p.clone(),
            message: "no [controller] section".into(),
        })?;
    crate::cosim::setup::controller_section(controller, &p).map_err(|e| GainsFileError::Load {
        path: p,
        message: e.to_string(),
    })
}
