//! `amb plant`: the co-simulated rig as a process on the bus. It receives amplifier and
//! drive commands, integrates the plant and sends sensor samples and amplifier status,
//! exactly where sensor electronics and amplifiers would sit.
//!
//! Clocking:
//! - **lockstep**: send sample k, wait for the command answering k, apply it, step one
//!   period. As fast as both sides go, deterministic, and bit-identical to the
//!   in-process closed loop (`amb sim --closed-loop`) for the same rig, scenario and
//!   seed: the frame digests match. A command that does not come within
//!   `lockstep_wait_s` counts as missed and the plant steps on with the held command.
//! - **real time**: the wall clock paces the plant at the loop rate; each period it
//!   applies the newest command that arrived, steps, and sends the next sample.
//!
//! Like real amplifiers, the plant switches the AMB axes and the drive off when no
//! command has arrived for `amp_timeout_s` (simulated time): a dead controller drops
//! the rotor. Fresh commands switch them back on.
//!
//! A dead controller in lockstep: the first cycle without an answer waits the whole
//! `lockstep_wait_s`; from then on, until a frame of the controller's is heard again,
//! each cycle waits at most [`SILENT_WAIT_S`], and once the amplifiers have tripped the
//! plant steps on at integration speed and only polls the bus (no wait) once per
//! `tripped_poll_s` of simulated time. A controller that comes back is heard at the
//! next poll and the plant waits for its answers again.

/// Frames drained at most per poll.
const DRAIN_MAX: usize = 4096;

use super::signals;
pub use crate::cosim::plant_side::PlantSummary;
use crate::cosim::plant_side::{Accept, PlantSide, PlantSideConfig, SILENT_WAIT_S};
use crate::cosim::setup::{apply_overrides, build_plant};
use crate::cosim::{Scenario, Wiring};
use crate::mcap_log::{BearingInfo, FileLog, RunInfo};
use amb_controller::runtime::PeriodicTimer;
use amb_controller::ControllerConfig;
use plant_model::RigConfig;
use rig_io::codec::{Decoder, Shape};
use rig_io::message::Message;
use rig_io::{Bus, Frame};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How the plant is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantClock {
    Lockstep,
    Realtime,
}

/// Options of `amb plant`.
#[derive(Debug, Clone)]
pub struct PlantOptions {
    pub clock: PlantClock,
    pub shape: Shape,
    /// Simulated time to run (at most; the controller may end the run first).
    pub duration_s: f64,
    /// Commands missing this long (simulated) switch the amplifiers off.
    pub amp_timeout_s: f64,
    /// Lockstep: how long to wait for a cycle's command (wall).
    pub lockstep_wait_s: f64,
    /// Lockstep, once the amplifiers have tripped and the controller is silent: look
    /// at the bus once per this much simulated time, s (and do not wait).
    pub tripped_poll_s: f64,
    /// How long to wait for the controller's first heartbeat (wall).
    pub wait_controller_s: f64,
    /// Send AmpStatus every this many cycles.
    pub amp_status_every: u32,
    /// MCAP of the plant's channels, and its sample rate.
    pub out: Option<PathBuf>,
    pub log_rate_hz: f64,
    /// Send the backup bearings' truth (`PlantTruth`) with every sample, for the
    /// controller's drop recorder.
    pub truth: bool,
    /// The rig's own frame layout (`[bus] mapping`).
    pub mapping: Option<std::sync::Arc<rig_io::foreign::mapping::Mapping>>,
}

impl Default for PlantOptions {
    fn default() -> Self {
        PlantOptions {
            clock: PlantClock::Lockstep,
            shape: Shape::Fd,
            duration_s: f64::INFINITY,
            amp_timeout_s: 0.005,
            lockstep_wait_s: 1.0,
            tripped_poll_s: 1e-3,
            wait_controller_s: 30.0,
            amp_status_every: 5,
            out: None,
            log_rate_hz: 2000.0,
            truth: true,
            mapping: None,
        }
    }
}

/// The plant end of the bus: the plant side of the cycle ([`PlantSide`]) driven by a
/// bus in lockstep or real time.
pub struct PlantNode<B: Bus> {
    bus: B,
    side: PlantSide,
    /// The controller's heartbeat, before the run starts.
    hello: Decoder,
    opts: PlantOptions,
    rig: String,
    log: Option<(FileLog, u32)>,
    latency: amb_controller::runtime::Histogram,
    /// What the scenario changed and what the rig lacks (no drive speed loop, no
    /// brake), for the user.
    notes: Vec<String>,
}

impl<B: Bus> PlantNode<B> {
    /// Build the plant as the scenario starts it (its initial condition, seed and drive
    /// overrides; the steps are the controller's business).
    pub fn new(
        bus: B,
        rig: &RigConfig,
        ctrl: &ControllerConfig,
        scenario: &Scenario,
        rig_path: &str,
        rig_text: &str,
        opts: PlantOptions,
    ) -> Result<PlantNode<B>, String> {
        let wiring = Wiring::new(rig, ctrl).map_err(|e| format!("{rig_path}: {e}"))?;
        let (cfg, notes) = apply_overrides(rig, scenario);
        let (plant, seed) = build_plant(&cfg, scenario).map_err(|e| e.to_string())?;
        let log = match &opts.out {
            Some(p) => {
                let dec = crate::cosim::wire::log_decimation(ctrl.loop_rate_hz, opts.log_rate_hz)?;
                let mut extra = BTreeMap::new();
                extra.insert("kind".into(), "plant-process".into());
                extra.insert("scenario".into(), scenario.scenario.name.clone());
                extra.insert("seed".into(), format!("{seed}"));
                extra.insert("loop_rate_hz".into(), format!("{}", ctrl.loop_rate_hz));
                extra.insert("sample_rate_hz".into(), format!("{}", opts.log_rate_hz));
                extra.insert("bus".into(), bus.name().to_string());
                let run = RunInfo {
                    rig: &rig.rig.name,
                    config_path: rig_path,
                    config_text: rig_text,
                    bearings: plant
                        .bearings()
                        .iter()
                        .map(BearingInfo::from_plant)
                        .collect(),
                    sensor_names: rig.sensors.iter().map(|s| s.name.clone()).collect(),
                    extra,
                };
                Some((FileLog::create(p, &run)?, dec))
            }
            None => None,
        };
        let side = PlantSide::new(
            plant,
            wiring,
            PlantSideConfig {
                shape: opts.shape,
                loop_rate_hz: ctrl.loop_rate_hz,
                amp_timeout_s: opts.amp_timeout_s,
                amp_status_every: opts.amp_status_every,
                truth: opts.truth,
                mapping: opts.mapping.clone(),
            },
        )
        .map_err(|e| match e {
            crate::cosim::plant_side::PlantSideError::AmpTimeout(_) => {
                "--amp-timeout must be positive".to_string()
            }
            e => e.to_string(),
        })?;
        Ok(PlantNode {
            hello: Decoder::new(opts.shape),
            bus,
            side,
            opts,
            rig: rig.rig.name.clone(),
            log,
            latency: amb_controller::runtime::Histogram::new(),
            notes,
        })
    }

    /// What the scenario changed in the rig and what the rig lacks (a drive speed loop,
    /// a brake): printed by `amb plant`.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    pub fn plant(&self) -> &plant_model::Plant {
        self.side.plant()
    }

    /// Wait for the controller's first frame (its heartbeat says its ports exist).
    fn wait_for_controller(&mut self) -> Result<(), String> {
        let deadline = Instant::now() + Duration::from_secs_f64(self.opts.wait_controller_s);
        loop {
            if signals::stop_requested() {
                return Err("terminated while waiting for the controller".into());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(format!(
                    "no controller on {} within {} s (start `amb controller … --bus {}`)",
                    self.bus.name(),
                    self.opts.wait_controller_s,
                    self.bus.name()
                ));
            }
            let left = (deadline - now).min(Duration::from_millis(100));
            if let Some(f) = self.bus.recv(Some(left)).map_err(|e| e.to_string())? {
                if let Ok(Some(Message::Status(_))) = self.hello.decode(&f) {
                    return Ok(());
                }
            }
        }
    }

    /// Handle one received frame; returns `Some(run_end)` when it was a command that
    /// was applied.
    fn handle(&mut self, f: &Frame, received: Instant, sent: Instant) -> Option<bool> {
        let accept = match self.opts.clock {
            PlantClock::Lockstep => Accept::ThisCycle,
            PlantClock::Realtime => Accept::Newest,
        };
        let a = self.side.receive(f, accept)?;
        if a.this_cycle {
            let ns = received.saturating_duration_since(sent).as_nanos() as u64;
            self.latency.record(ns);
        }
        Some(a.run_end)
    }

    fn log_cycle(&mut self) -> Result<(), String> {
        if let Some((log, dec)) = &mut self.log {
            if self.side.cycle().is_multiple_of(*dec) {
                log.write(self.side.plant().output())?;
            } else {
                log.note(self.side.plant().output());
            }
        }
        Ok(())
    }

    /// Run to the end: duration reached, the controller's last command, or a signal.
    pub fn run(mut self) -> Result<PlantSummary, String> {
        self.wait_for_controller()?;
        let wall = Instant::now();
        let dt = self.side.period_s();
        let mut timer = PeriodicTimer::at_rate_hz(1.0 / dt);
        let mut started = false;
        // Lockstep: nothing from the controller for a whole wait (presumed gone).
        let mut silent = false;
        let poll_every = ((self.opts.tripped_poll_s / dt).round() as u64).max(1);
        let mut since_poll = 0u64;
        let mut tripped_polls = 0u64;
        let mut lockstep_timeouts = 0u64;
        let end;
        loop {
            if signals::stop_requested() {
                end = "terminated by a signal".to_string();
                break;
            }
            if started {
                let t = self.side.plant().time_s();
                if t + 0.5 * dt >= self.opts.duration_s {
                    end = "duration reached".into();
                    break;
                }
                if self.opts.clock == PlantClock::Realtime {
                    timer.wait();
                }
                self.side
                    .step()
                    .map_err(|e| format!("plant step at t = {t:.6} s: {e}"))?;
            }
            started = true;
            self.log_cycle()?;
            let sent = Instant::now();
            let bus = &mut self.bus;
            self.side
                .sample_frames(&mut |f: &Frame| bus.send(f))
                .map_err(|e| e.to_string())?;
            let mut got = None;
            match self.opts.clock {
                PlantClock::Lockstep => {
                    if silent && self.side.tripped() {
                        // The controller is presumed gone and the rotor is down: step on
                        // at integration speed and look at the bus once per poll
                        // interval (a controller that comes back is heard there).
                        since_poll += 1;
                        if since_poll >= poll_every {
                            since_poll = 0;
                            tripped_polls += 1;
                            for _ in 0..DRAIN_MAX {
                                let Some(f) = self.bus.recv(None).map_err(|e| e.to_string())?
                                else {
                                    break;
                                };
                                if let Some(e) = self.handle(&f, Instant::now(), sent) {
                                    got = Some(e);
                                    break;
                                }
                            }
                        }
                    } else {
                        // A whole wait for a live controller; once it has been silent
                        // for a whole wait, a short one until it is heard again.
                        let wait_s = if silent {
                            SILENT_WAIT_S.min(self.opts.lockstep_wait_s)
                        } else {
                            self.opts.lockstep_wait_s
                        };
                        let deadline = sent + Duration::from_secs_f64(wait_s);
                        loop {
                            let wait = deadline.saturating_duration_since(Instant::now());
                            match self.bus.recv(Some(wait)).map_err(|e| e.to_string())? {
                                Some(f) => {
                                    if let Some(e) = self.handle(&f, Instant::now(), sent) {
                                        got = Some(e);
                                        break;
                                    }
                                }
                                None => break,
                            }
                        }
                    }
                    if self.side.take_heard() {
                        silent = false;
                    } else if got.is_none() && !silent {
                        lockstep_timeouts += 1;
                        silent = true;
                        since_poll = 0;
                    }
                }
                PlantClock::Realtime => {
                    // Until the next deadline, and at least a quarter period after the
                    // sample even when this cycle started late (the controller answers
                    // in microseconds; a plant that is behind the clock must not miss
                    // every answer while it catches up).
                    let sent_ns = amb_controller::runtime::monotonic_ns();
                    let end_ns = timer
                        .next_deadline()
                        .at_ns
                        .max(sent_ns + timer.period_ns() / 4);
                    loop {
                        let now_ns = amb_controller::runtime::monotonic_ns();
                        if now_ns >= end_ns
                            || (got.is_some() && now_ns >= timer.next_deadline().at_ns)
                        {
                            break;
                        }
                        let wait = Duration::from_nanos(end_ns - now_ns);
                        match self.bus.recv(Some(wait)).map_err(|e| e.to_string())? {
                            Some(f) => {
                                if let Some(e) = self.handle(&f, Instant::now(), sent) {
                                    got = Some(e);
                                }
                            }
                            None => break,
                        }
                    }
                }
            }
            match got {
                Some(true) => {
                    end = "the controller ended the run".into();
                    break;
                }
                Some(false) => {}
                None => self.side.missed(),
            }
        }
        // Tell the controller the rig has stopped.
        let bus = &mut self.bus;
        self.side
            .stopped_frames(&mut |f: &Frame| bus.send(f))
            .map_err(|e| e.to_string())?;
        if let Some((log, _)) = self.log.take() {
            log.finish()?;
        }
        let clock = format!("{:?}", self.opts.clock).to_lowercase();
        let mut s = self.side.summary(
            &self.rig,
            self.bus.name(),
            &clock,
            wall.elapsed().as_secs_f64(),
            end,
        );
        if self.opts.clock == PlantClock::Lockstep {
            s.lockstep_timeouts = lockstep_timeouts;
            s.tripped_polls = tripped_polls;
            s.tripped_poll_interval_s = poll_every as f64 * dt;
        }
        if self.opts.clock == PlantClock::Realtime {
            let q = |p: f64| self.latency.percentile(p).unwrap_or(0);
            s.latency_ns = Some([q(50.0), q(99.0), self.latency.max().unwrap_or(0)]);
        }
        Ok(s)
    }
}
