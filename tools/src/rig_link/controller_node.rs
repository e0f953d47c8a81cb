//! `amb controller`: the controller's loop on a bus, paced by the sensor samples (as an
//! AMB controller triggered by its ADCs' conversion-complete): each sample is stepped
//! and answered at once with one command frame.
//!
//! Around the step: operator commands from the configured operator node are applied
//! and acknowledged (accepted, or refused with the supervisor's reason; other nodes get
//! "not the operator node"), the scenario's steps fire exactly as in the in-process
//! closed loop (the same [`Script`]), alarms go out in the cycle they are raised, and a
//! status heartbeat at the status rate. Before the first sample the heartbeat runs on
//! the wall clock so that the rig knows the controller is there.
//!
//! The loop allocates nothing per cycle: messages are fixed-size, frames live in a
//! heapless vector, the scenario's note buffers are reused.

use super::signals;
pub use crate::cosim::controller_side::ControllerSummary;
use crate::cosim::controller_side::{ControllerSide, ControllerSideConfig, Received};
use crate::cosim::Scenario;
use amb_controller::{ControllerConfig, State};
use rig_io::codec::Shape;
use rig_io::recorder::mcap_out::RecordInfo;
use rig_io::recorder::run::RecorderConfig;
use rig_io::{Bus, Frame};
use std::time::{Duration, Instant};

/// Options of `amb controller`.
#[derive(Debug, Clone)]
pub struct ControllerOptions {
    pub shape: Shape,
    /// The only node whose operator commands are obeyed.
    pub operator_node: u8,
    pub status_rate_hz: f64,
    /// Exit when no sample arrives for this long once the rig has started (wall).
    pub rig_silent_s: f64,
    /// Exit when the first sample does not come within this long (wall).
    pub wait_rig_s: f64,
    /// The drop recorder, when asked for.
    pub record: Option<(RecorderConfig, RecordInfo)>,
    /// The recorder waits for its writer instead of dropping samples (the rig is in
    /// lockstep, so waiting costs only wall time).
    pub lossless_record: bool,
    /// When the bus counts as faulty (the rig's `[bus.faults]`).
    pub bus_faults: rig_io::bus_health::BusFaultPolicy,
    /// The rig's own frame layout (`[bus] mapping`).
    pub mapping: Option<std::sync::Arc<rig_io::foreign::mapping::Mapping>>,
    /// The rig model live changes (`TuneRequest`) are judged by, on a worker thread
    /// off the cycle; none: every request is refused ("no rig model").
    pub tuner: Option<crate::tuning::Tuner>,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        ControllerOptions {
            shape: Shape::Fd,
            operator_node: 16,
            status_rate_hz: 200.0,
            rig_silent_s: 5.0,
            wait_rig_s: 60.0,
            record: None,
            lossless_record: false,
            bus_faults: Default::default(),
            mapping: None,
            tuner: None,
        }
    }
}

/// The controller end of the bus: the controller side of the cycle
/// ([`ControllerSide`]) paced by the samples that arrive.
pub struct ControllerNode<B: Bus> {
    bus: B,
    side: ControllerSide,
    opts: ControllerOptions,
    wall: Instant,
    last_sample: Instant,
    last_beat: Instant,
    started: bool,
}

impl<B: Bus> ControllerNode<B> {
    pub fn new(
        bus: B,
        ctrl: &ControllerConfig,
        scenario: Option<&Scenario>,
        opts: ControllerOptions,
    ) -> Result<ControllerNode<B>, String> {
        let side = ControllerSide::new(
            ctrl,
            scenario,
            ControllerSideConfig {
                shape: opts.shape,
                operator_node: opts.operator_node,
                status_rate_hz: opts.status_rate_hz,
                record: opts.record.clone(),
                lossless_record: opts.lossless_record,
                mapping: opts.mapping.clone(),
                tuner: opts.tuner.clone(),
                tune_in_worker: true,
            },
        )
        .map_err(|e| e.to_string())?;
        Ok(ControllerNode {
            bus,
            side,
            opts,
            wall: Instant::now(),
            last_sample: Instant::now(),
            last_beat: Instant::now() - Duration::from_secs(1),
            started: false,
        })
    }

    /// Handle what arrives within one receive (at most 50 ms): `Some(reason)` when the
    /// run is over. Exposed so that a test can watch single cycles.
    pub fn poll(&mut self) -> Result<Option<String>, String> {
        if signals::stop_requested() {
            return Ok(Some("terminated by a signal".into()));
        }
        let wait = if self.started {
            Duration::from_millis(50)
        } else {
            Duration::from_millis(10)
        };
        let f = self.bus.recv(Some(wait)).map_err(|e| e.to_string())?;
        // The bus's error state (SocketCAN): a fault raises the bus alarm.
        if let Some(h) = self.bus.health() {
            self.side
                .note_bus_health(h, &self.opts.bus_faults, self.wall.elapsed());
        }
        let Some(f) = f else {
            // A verdict while no sample comes (the rig not started, or paused) is
            // installed and answered between steps, which is a cycle boundary too.
            let bus = &mut self.bus;
            self.side
                .poll_tuning(&mut |g: &Frame| bus.send(g))
                .map_err(|e| e.to_string())?;
            if !self.started {
                if self.last_beat.elapsed() >= Duration::from_millis(10) {
                    let bus = &mut self.bus;
                    self.side
                        .heartbeat(&mut |g: &Frame| bus.send(g))
                        .map_err(|e| e.to_string())?;
                    self.last_beat = Instant::now();
                }
                if self.wall.elapsed().as_secs_f64() > self.opts.wait_rig_s {
                    return Ok(Some(format!(
                        "no rig sample within {} s",
                        self.opts.wait_rig_s
                    )));
                }
            } else if self.last_sample.elapsed().as_secs_f64() > self.opts.rig_silent_s {
                return Ok(Some(format!(
                    "the rig fell silent for {} s",
                    self.opts.rig_silent_s
                )));
            }
            return Ok(None);
        };
        let bus = &mut self.bus;
        let r = self
            .side
            .receive(&f, &mut |g: &Frame| bus.send(g))
            .map_err(|e| e.to_string())?;
        match r {
            Received::Nothing => Ok(None),
            Received::RigStopped => Ok(Some("the rig stopped".into())),
            Received::Cycle(end) => {
                self.started = true;
                self.last_sample = Instant::now();
                Ok(end.map(|_| "scenario ended".to_string()))
            }
        }
    }

    /// Run until the rig stops, the scenario ends, the rig falls silent or a signal.
    pub fn run(mut self) -> Result<ControllerSummary, String> {
        self.wall = Instant::now();
        let end = loop {
            if let Some(e) = self.poll()? {
                break e;
            }
        };
        // A final heartbeat with the end state.
        let bus = &mut self.bus;
        self.side
            .heartbeat(&mut |g: &Frame| bus.send(g))
            .map_err(|e| e.to_string())?;
        let wall = self.wall.elapsed().as_secs_f64();
        Ok(self.side.finish(self.bus.name(), wall, end))
    }

    /// Control cycles so far.
    pub fn cycles(&self) -> u64 {
        self.side.counts().cycles
    }

    pub fn state(&self) -> State {
        self.side.state()
    }

    /// The controller side of the cycle (a measurement drives its excitation).
    pub fn side_mut(&mut self) -> &mut ControllerSide {
        &mut self.side
    }

    /// The controller side (its controller, the running configuration, its lines).
    pub fn side(&self) -> &ControllerSide {
        &self.side
    }
}
