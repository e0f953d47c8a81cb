//! The plant side of the cycle: where sensor electronics and amplifiers sit.
//!
//! Per cycle it sends the sample of the plant's present output (the backup bearings'
//! truth first, when asked for, then the sensor sample, the amplifier status every
//! n-th cycle), takes the command that answers it, and steps the plant one period with
//! that command held. It knows frames, not transports: a link hands it what arrived
//! and carries away what it sends ([`super::in_process`] on one thread, or
//! `rig_link::plant_node` over a bus).
//!
//! Like real amplifiers it switches the AMB axes and the drive off when no command has
//! arrived for `amp_timeout_s` (simulated time): a dead controller drops the rotor.
//! Fresh commands switch them back on.

use super::wire::{self, Digest};
use super::wiring::Wiring;
use amb_controller::runtime::monotonic_ns;
use plant_model::integrator::StepError;
use plant_model::{Plant, PlantInput};
use rig_io::codec::{layout_of, Decoder, Encoder, Frames, RxStats, Shape};
use rig_io::message::Message;
use rig_io::Frame;

/// How the plant side is set up.
#[derive(Debug, Clone)]
pub struct PlantSideConfig {
    pub shape: Shape,
    pub loop_rate_hz: f64,
    /// Commands missing this long (simulated) switch the amplifiers off.
    pub amp_timeout_s: f64,
    /// Send AmpStatus every this many cycles.
    pub amp_status_every: u32,
    /// Send the backup bearings' truth (`PlantTruth`) with every sample, for the
    /// controller's drop recorder.
    pub truth: bool,
    /// The rig's own frame layout (see [`rig_io::foreign::mapping`]).
    pub mapping: Option<std::sync::Arc<rig_io::foreign::mapping::Mapping>>,
}

/// A bad plant-side setting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantSideError {
    #[error("the amplifier command timeout must be positive (got {0} s)")]
    AmpTimeout(f64),
    #[error("amp_status_every must be at least 1")]
    AmpStatusEvery,
}

/// Which command a received frame must carry to be applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accept {
    /// Exactly the answer to this cycle's sample (lockstep).
    ThisCycle,
    /// The newest command, whichever sample it answers (real time: an amplifier
    /// applies what arrives; a late answer is still the freshest one).
    Newest,
}

/// A command that was applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Applied {
    /// The controller ends the run with it.
    pub run_end: bool,
    /// It answers this cycle's sample.
    pub this_cycle: bool,
}

/// What the plant side did (`amb plant --json`, a campaign run's `plant.json`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PlantSummary {
    pub rig: String,
    pub bus: String,
    pub clock: String,
    pub cycles: u64,
    pub simulated_s: f64,
    pub wall_s: f64,
    /// Wall time spent integrating the plant, s.
    pub physics_s: f64,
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
    /// Simulated time the amplifiers spent switched off by the command timeout, s.
    #[serde(default)]
    pub tripped_s: f64,
    /// Lockstep: cycles whose whole wait (`--lockstep-wait`) ran out with nothing from
    /// the controller. A dead controller costs one; the cycles after it wait at most
    /// [`SILENT_WAIT_S`] each until the trip, then the bus is only polled.
    #[serde(default)]
    pub lockstep_timeouts: u64,
    /// Lockstep: bus polls (receives that do not wait) while the amplifiers were off
    /// and the controller silent: one per `tripped_poll_interval_s` of simulated time.
    #[serde(default)]
    pub tripped_polls: u64,
    /// Lockstep: simulated time between those polls, s.
    #[serde(default)]
    pub tripped_poll_interval_s: f64,
}

/// Lockstep: how long (wall) a cycle waits for its command once the controller has
/// been silent for a whole `--lockstep-wait`, s. A live controller answers in
/// microseconds; a dead one costs this per cycle until the amplifiers trip.
pub const SILENT_WAIT_S: f64 = 1e-3;

/// The plant end of the cycle. All its state is here.
#[derive(Debug, Clone)]
pub struct PlantSide {
    plant: Plant,
    input: PlantInput,
    wiring: Wiring,
    enc: Encoder,
    dec: Decoder,
    frames: Frames,
    digest: Digest,
    cfg: PlantSideConfig,
    dt: f64,
    cycle: u32,
    since_command_s: f64,
    tripped: bool,
    /// Simulated time stepped with the amplifiers tripped, s.
    tripped_s: f64,
    /// A frame of the controller's (command, heartbeat, alarm, operator answer) arrived
    /// since [`PlantSide::take_heard`].
    heard: bool,
    /// Cycle of the last command applied.
    last_applied: Option<u32>,
    missed_commands: u64,
    amp_trips_s: Vec<f64>,
    /// Wall time spent in `Plant::step`, ns (the physics share of a run).
    physics_ns: u64,
}

impl PlantSide {
    /// The plant as its run starts it (see [`super::setup::build_plant`]), idle input.
    pub fn new(plant: Plant, wiring: Wiring, cfg: PlantSideConfig) -> Result<Self, PlantSideError> {
        if cfg.amp_timeout_s.is_nan() || cfg.amp_timeout_s <= 0.0 {
            return Err(PlantSideError::AmpTimeout(cfg.amp_timeout_s));
        }
        if cfg.amp_status_every == 0 {
            return Err(PlantSideError::AmpStatusEvery);
        }
        let input = plant.idle_input();
        Ok(PlantSide {
            plant,
            input,
            wiring,
            enc: Encoder::new(cfg.shape).with_mapping(cfg.mapping.clone()),
            dec: Decoder::new(cfg.shape).with_mapping(cfg.mapping.clone()),
            frames: Frames::new(),
            digest: Digest::default(),
            dt: 1.0 / cfg.loop_rate_hz,
            cfg,
            cycle: 0,
            since_command_s: 0.0,
            tripped: false,
            tripped_s: 0.0,
            heard: false,
            last_applied: None,
            missed_commands: 0,
            amp_trips_s: Vec::with_capacity(8),
            physics_ns: 0,
        })
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// The input now held (the last command applied, or what the timeout left).
    pub fn input(&self) -> &PlantInput {
        &self.input
    }

    /// The wire cycle of the present sample.
    pub fn cycle(&self) -> u32 {
        self.cycle
    }

    pub fn period_s(&self) -> f64 {
        self.dt
    }

    /// Digest of every sensor frame sent and every command frame received.
    pub fn digest(&self) -> Digest {
        self.digest
    }

    pub fn rx_stats(&self) -> RxStats {
        self.dec.stats
    }

    pub fn missed_commands(&self) -> u64 {
        self.missed_commands
    }

    /// Times (simulated) at which the command timeout switched the amplifiers off.
    pub fn amp_trips_s(&self) -> &[f64] {
        &self.amp_trips_s
    }

    pub fn tripped(&self) -> bool {
        self.tripped
    }

    /// Simulated time stepped with the amplifiers tripped so far, s.
    pub fn tripped_s(&self) -> f64 {
        self.tripped_s
    }

    /// Whether a frame of the controller's (command, heartbeat, alarm, operator answer)
    /// arrived since the last call; clears it.
    pub fn take_heard(&mut self) -> bool {
        std::mem::take(&mut self.heard)
    }

    /// Wall time spent integrating the plant so far, s.
    pub fn physics_s(&self) -> f64 {
        self.physics_ns as f64 * 1e-9
    }

    /// Encode `m` and hand its frames to `out`; sensor frames also go into the digest.
    fn send<E>(
        &mut self,
        m: &Message,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        self.enc.encode(m, &mut self.frames);
        let digest = matches!(m, Message::Sensor(_));
        for f in self.frames.iter() {
            if digest {
                self.digest.frame(f);
            }
            out(f)?;
        }
        Ok(())
    }

    /// This cycle's frames: the truth (when on; first, because the controller records
    /// it with the sample it belongs to, which it handles the moment it arrives), the
    /// sensor sample, the amplifier status every n-th cycle.
    pub fn sample_frames<E>(
        &mut self,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        let o = self.plant.output();
        let truth = self.cfg.truth.then(|| wire::truth_msgs(o, self.cycle));
        let sensor = wire::sensor_msg(&self.wiring, o, self.cycle);
        let amp = self
            .cycle
            .is_multiple_of(self.cfg.amp_status_every)
            .then(|| wire::amp_status_msg(o, self.cycle, self.tripped));
        for t in truth.iter().flatten().flatten() {
            self.send(&Message::Truth(*t), out)?;
        }
        self.send(&Message::Sensor(sensor), out)?;
        if let Some(a) = amp {
            self.send(&Message::AmpStatus(a), out)?;
        }
        Ok(())
    }

    /// The frames that tell the controller the rig has stopped (sent three times).
    pub fn stopped_frames<E>(
        &mut self,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut a = wire::amp_status_msg(self.plant.output(), self.cycle, self.tripped);
        a.rig_stopped = true;
        for _ in 0..3 {
            self.send(&Message::AmpStatus(a), out)?;
        }
        Ok(())
    }

    /// A frame that arrived: `Some` when it was a command and was applied.
    pub fn receive(&mut self, f: &Frame, accept: Accept) -> Option<Applied> {
        // A rig layout's short counters are read as the cycle nearest this one.
        self.dec.set_cycle_reference(self.cycle);
        let r = self.dec.decode(f);
        let is_command = layout_of(f.id).is_some_and(|l| l.fd_id == rig_io::layout::COMMAND.fd_id)
            || self.dec.is_mapped(f);
        if is_command && r.is_ok() {
            self.digest.frame(f);
        }
        if matches!(
            r,
            Ok(Some(
                Message::Command(_)
                    | Message::Status(_)
                    | Message::Alarm(_)
                    | Message::OperatorAck(_)
            ))
        ) {
            self.heard = true;
        }
        let Ok(Some(Message::Command(m))) = r else {
            return None;
        };
        let fresh = match accept {
            Accept::ThisCycle => m.cycle == self.cycle,
            Accept::Newest => {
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
        Some(Applied {
            run_end: m.run_end,
            this_cycle: m.cycle == self.cycle,
        })
    }

    /// No command answered this cycle: the held one stays, and after `amp_timeout_s`
    /// the amplifiers and the drive switch off.
    pub fn missed(&mut self) {
        self.missed_commands += 1;
        self.since_command_s += self.dt;
        if !self.tripped && self.since_command_s >= self.cfg.amp_timeout_s - 1e-12 {
            wire::commands_lost(&mut self.input);
            self.tripped = true;
            self.amp_trips_s.push(self.plant.time_s());
        }
    }

    /// The summary of the run so far; `link` names the bus and the clock.
    pub fn summary(
        &self,
        rig: &str,
        bus: &str,
        clock: &str,
        wall_s: f64,
        end: String,
    ) -> PlantSummary {
        let st = self.dec.stats;
        let out = self.plant.output();
        PlantSummary {
            rig: rig.to_string(),
            bus: bus.to_string(),
            clock: clock.to_string(),
            cycles: self.cycle as u64 + 1,
            simulated_s: self.plant.time_s(),
            wall_s,
            physics_s: self.physics_s(),
            missed_commands: self.missed_commands,
            amp_trips_s: self.amp_trips_s.clone(),
            rx_accepted: st.accepted,
            rx_crc_errors: st.crc_errors,
            rx_lost: st.lost,
            rx_repeated: st.repeated,
            rx_other_refused: st.unknown_id + st.bad_length + st.wrong_shape + st.incomplete,
            digest: format!("{:016x}", self.digest.0),
            end,
            final_speed_rad_s: out.speed_rad_s,
            final_bearing_xy_m: out.bearings.iter().map(|b| [b.x_m, b.y_m]).collect(),
            peak_contact_force_n: out.bearings.iter().map(|b| b.peak_normal_force_n).collect(),
            latency_ns: None,
            tripped_s: self.tripped_s,
            lockstep_timeouts: 0,
            tripped_polls: 0,
            tripped_poll_interval_s: 0.0,
        }
    }

    /// Step the plant one period with the held input; the next sample's cycle.
    pub fn step(&mut self) -> Result<(), StepError> {
        let t0 = monotonic_ns();
        let r = self.plant.step(self.dt, &self.input);
        self.physics_ns += monotonic_ns().saturating_sub(t0);
        r?;
        if self.tripped {
            self.tripped_s += self.dt;
        }
        self.cycle = self.cycle.wrapping_add(1);
        Ok(())
    }
}
