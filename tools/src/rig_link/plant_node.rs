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

use super::signals;
use super::wire::{self, Digest};
use crate::closed_loop::{apply_overrides, build_plant, Scenario, Wiring};
use crate::mcap_log::{BearingInfo, FileLog, RunInfo};
use amb_controller::runtime::PeriodicTimer;
use amb_controller::ControllerConfig;
use plant_model::RigConfig;
use rig_io::codec::{Decoder, Encoder, Frames, RxStats, Shape};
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
}

impl Default for PlantOptions {
    fn default() -> Self {
        PlantOptions {
            clock: PlantClock::Lockstep,
            shape: Shape::Fd,
            duration_s: f64::INFINITY,
            amp_timeout_s: 0.005,
            lockstep_wait_s: 1.0,
            wait_controller_s: 30.0,
            amp_status_every: 5,
            out: None,
            log_rate_hz: 2000.0,
            truth: true,
        }
    }
}

/// What the plant process did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PlantSummary {
    pub rig: String,
    pub bus: String,
    pub clock: String,
    pub cycles: u64,
    pub simulated_s: f64,
    pub wall_s: f64,
    /// Cycles whose command did not arrive in time.
    pub missed_commands: u64,
    /// Times (simulated) at which the command timeout switched the amplifiers off.
    pub amp_trips_s: Vec<f64>,
    pub rx_accepted: u64,
    pub rx_crc_errors: u64,
    pub rx_lost: u64,
    pub rx_repeated: u64,
    pub rx_other_refused: u64,
    /// FNV-1a digest of all sensor and command frames (hex).
    pub digest: String,
    pub end: String,
    pub final_speed_rad_s: f64,
    /// Rotor position at each backup bearing at the end, m.
    pub final_bearing_xy_m: Vec<[f64; 2]>,
    pub peak_contact_force_n: Vec<f64>,
    /// Real time: sample → command latency (sent → answer received), ns: p50, p99, max.
    pub latency_ns: Option<[u64; 3]>,
}

/// The plant end of the bus.
pub struct PlantNode<B: Bus> {
    bus: B,
    plant: plant_model::Plant,
    input: plant_model::PlantInput,
    wiring: Wiring,
    enc: Encoder,
    dec: Decoder,
    frames: Frames,
    digest: Digest,
    opts: PlantOptions,
    dt: f64,
    cycle: u32,
    since_command_s: f64,
    tripped: bool,
    /// Cycle of the last command applied.
    last_applied: Option<u32>,
    summary: PlantSummary,
    log: Option<(FileLog, u32)>,
    latency: amb_controller::runtime::Histogram,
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
        let (cfg, _notes) = apply_overrides(rig, scenario);
        let (plant, seed) = build_plant(&cfg, scenario).map_err(|e| e.to_string())?;
        if opts.amp_timeout_s.is_nan() || opts.amp_timeout_s <= 0.0 {
            return Err("--amp-timeout must be positive".into());
        }
        if opts.amp_status_every == 0 {
            return Err("amp_status_every must be at least 1".into());
        }
        let dt = 1.0 / ctrl.loop_rate_hz;
        let log = match &opts.out {
            Some(p) => {
                let dec = crate::closed_loop::log_decimation(ctrl.loop_rate_hz, opts.log_rate_hz)?;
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
        let input = plant.idle_input();
        let summary = PlantSummary {
            rig: rig.rig.name.clone(),
            bus: bus.name().to_string(),
            clock: format!("{:?}", opts.clock).to_lowercase(),
            cycles: 0,
            simulated_s: 0.0,
            wall_s: 0.0,
            missed_commands: 0,
            amp_trips_s: Vec::new(),
            rx_accepted: 0,
            rx_crc_errors: 0,
            rx_lost: 0,
            rx_repeated: 0,
            rx_other_refused: 0,
            digest: String::new(),
            end: String::new(),
            final_speed_rad_s: 0.0,
            final_bearing_xy_m: Vec::new(),
            peak_contact_force_n: Vec::new(),
            latency_ns: None,
        };
        Ok(PlantNode {
            enc: Encoder::new(opts.shape),
            dec: Decoder::new(opts.shape),
            bus,
            plant,
            input,
            wiring,
            frames: Frames::new(),
            digest: Digest::default(),
            opts,
            dt,
            cycle: 0,
            since_command_s: 0.0,
            tripped: false,
            last_applied: None,
            summary,
            log,
            latency: amb_controller::runtime::Histogram::new(),
        })
    }

    pub fn plant(&self) -> &plant_model::Plant {
        &self.plant
    }

    fn send(&mut self, m: &Message, digest: bool) -> Result<(), String> {
        self.enc.encode(m, &mut self.frames);
        for f in self.frames.iter() {
            if digest {
                self.digest.frame(f);
            }
            self.bus.send(f).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn send_sample(&mut self) -> Result<(), String> {
        let out = self.plant.output();
        let m = wire::sensor_msg(&self.wiring, out, self.cycle);
        let amp = self
            .cycle
            .is_multiple_of(self.opts.amp_status_every)
            .then(|| wire::amp_status_msg(out, self.cycle, self.tripped));
        let truth = self.opts.truth.then(|| wire::truth_msgs(out, self.cycle));
        // Truth first: the controller records it with the sample it belongs to, which
        // it handles the moment it arrives.
        for t in truth.iter().flatten().flatten() {
            self.send(&Message::Truth(*t), false)?;
        }
        self.send(&Message::Sensor(m), true)?;
        if let Some(a) = amp {
            self.send(&Message::AmpStatus(a), false)?;
        }
        Ok(())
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
                if let Ok(Some(Message::Status(_))) = self.dec.decode(&f) {
                    return Ok(());
                }
            }
        }
    }

    /// Handle one received frame; returns `Some(run_end)` when it was this cycle's
    /// command (applied).
    fn handle(&mut self, f: &Frame, received: Instant, sent: Instant) -> Option<bool> {
        let r = self.dec.decode(f);
        let is_command = rig_io::codec::layout_of(f.id)
            .is_some_and(|l| l.fd_id == rig_io::layout::COMMAND.fd_id);
        if is_command && r.is_ok() {
            self.digest.frame(f);
        }
        match r {
            Ok(Some(Message::Command(m))) => {
                // Lockstep: exactly this cycle's answer. Real time: the newest command,
                // whichever sample it answers (an amplifier applies what arrives; a late
                // answer is still the freshest one).
                let fresh = match self.opts.clock {
                    PlantClock::Lockstep => m.cycle == self.cycle,
                    PlantClock::Realtime => {
                        let behind = self.cycle.wrapping_sub(m.cycle);
                        behind < 1 << 30
                            && self
                                .last_applied
                                .is_none_or(|l| m.cycle.wrapping_sub(l).wrapping_sub(1) < 1 << 30)
                    }
                };
                if !fresh {
                    return None;
                }
                self.last_applied = Some(m.cycle);
                wire::apply_command(&self.wiring, &m, &mut self.input);
                self.tripped = false;
                self.since_command_s = 0.0;
                if m.cycle == self.cycle {
                    let ns = received.saturating_duration_since(sent).as_nanos() as u64;
                    self.latency.record(ns);
                }
                Some(m.run_end)
            }
            _ => None,
        }
    }

    fn account_missed(&mut self) {
        self.summary.missed_commands += 1;
        self.since_command_s += self.dt;
        if !self.tripped && self.since_command_s >= self.opts.amp_timeout_s - 1e-12 {
            wire::commands_lost(&mut self.input);
            self.tripped = true;
            self.summary.amp_trips_s.push(self.plant.time_s());
        }
    }

    fn log_cycle(&mut self) -> Result<(), String> {
        if let Some((log, dec)) = &mut self.log {
            if self.cycle.is_multiple_of(*dec) {
                log.write(self.plant.output())?;
            }
        }
        Ok(())
    }

    /// Run to the end: duration reached, the controller's last command, or a signal.
    pub fn run(mut self) -> Result<PlantSummary, String> {
        self.wait_for_controller()?;
        let wall = Instant::now();
        let mut timer = PeriodicTimer::at_rate_hz(1.0 / self.dt);
        let mut started = false;
        let end;
        loop {
            if signals::stop_requested() {
                end = "terminated by a signal".to_string();
                break;
            }
            if started {
                let t = self.plant.time_s();
                if t + 0.5 * self.dt >= self.opts.duration_s {
                    end = "duration reached".into();
                    break;
                }
                if self.opts.clock == PlantClock::Realtime {
                    timer.wait();
                }
                self.plant
                    .step(self.dt, &self.input)
                    .map_err(|e| format!("plant step at t = {t:.6} s: {e}"))?;
                self.cycle = self.cycle.wrapping_add(1);
            }
            started = true;
            self.log_cycle()?;
            let sent = Instant::now();
            self.send_sample()?;
            let mut got = None;
            match self.opts.clock {
                PlantClock::Lockstep => {
                    let deadline = sent + Duration::from_secs_f64(self.opts.lockstep_wait_s);
                    loop {
                        let now = Instant::now();
                        // After the amplifiers tripped the controller is presumed gone:
                        // look, but do not wait.
                        let wait = if self.tripped {
                            Some(Duration::ZERO)
                        } else {
                            Some(deadline.saturating_duration_since(now))
                        };
                        match self.bus.recv(wait).map_err(|e| e.to_string())? {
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
                None => self.account_missed(),
            }
        }
        // Tell the controller the rig has stopped.
        let out = self.plant.output();
        let mut a = wire::amp_status_msg(out, self.cycle, self.tripped);
        a.rig_stopped = true;
        for _ in 0..3 {
            self.send(&Message::AmpStatus(a), false)?;
        }
        if let Some((log, _)) = self.log.take() {
            log.finish()?;
        }
        let st: RxStats = self.dec.stats;
        let out = self.plant.output();
        let mut s = self.summary;
        s.cycles = self.cycle as u64 + 1;
        s.simulated_s = self.plant.time_s();
        s.wall_s = wall.elapsed().as_secs_f64();
        s.rx_accepted = st.accepted;
        s.rx_crc_errors = st.crc_errors;
        s.rx_lost = st.lost;
        s.rx_repeated = st.repeated;
        s.rx_other_refused = st.unknown_id + st.bad_length + st.wrong_shape + st.incomplete;
        s.digest = format!("{:016x}", self.digest.0);
        s.end = end;
        s.final_speed_rad_s = out.speed_rad_s;
        s.final_bearing_xy_m = out.bearings.iter().map(|b| [b.x_m, b.y_m]).collect();
        s.peak_contact_force_n = out.bearings.iter().map(|b| b.peak_normal_force_n).collect();
        if self.opts.clock == PlantClock::Realtime {
            let q = |p: f64| self.latency.percentile(p).unwrap_or(0);
            s.latency_ns = Some([q(50.0), q(99.0), self.latency.max().unwrap_or(0)]);
        }
        Ok(s)
    }
}
