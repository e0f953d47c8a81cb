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
use super::wire::{cycle_time_s, CycleExtender};
use crate::closed_loop::script::Script;
use crate::closed_loop::summary::StepRecord;
use crate::closed_loop::{Note, Scenario};
use amb_controller::supervisor::Event;
use amb_controller::{Controller, ControllerConfig, SensorSample, State};
use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::convert::{self, OperatorRequest};
use rig_io::message::{AlarmMsg, Message, OperatorCmdMsg};
use rig_io::recorder::mcap_out::RecordInfo;
use rig_io::recorder::run::{Recorder, RecorderConfig, RecorderSummary};
use rig_io::recorder::sample::{
    BearingTruth, RecordSample, EV_ALARM, EV_DROP, TRUTH_BEARINGS, VALID_AXIAL, VALID_SPEED,
};
use rig_io::Bus;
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
        }
    }
}

/// What the controller process did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ControllerSummary {
    pub bus: String,
    pub cycles: u64,
    pub last_cycle: u64,
    pub wall_s: f64,
    pub final_state: String,
    pub alarms: String,
    pub steps: Vec<String>,
    pub operator_commands: u64,
    pub operator_refused: u64,
    pub foreign_operator_commands: u64,
    pub samples_missed: u64,
    pub rx_accepted: u64,
    pub rx_crc_errors: u64,
    pub rx_lost: u64,
    pub rx_repeated: u64,
    pub end: String,
    /// Step compute time (ns): p50, p99, max.
    pub compute_ns: [u64; 3],
    /// What the drop recorder wrote.
    pub recorder: Option<RecorderSummary>,
}

pub struct ControllerNode<B: Bus> {
    bus: B,
    controller: Controller,
    script: Option<Script>,
    enc: Encoder,
    dec: Decoder,
    frames: Frames,
    opts: ControllerOptions,
    cycles: CycleExtender,
    loop_rate_hz: f64,
    status_every: u64,
    drop_counter: u8,
    notes: Vec<Note>,
    steps: Vec<StepRecord>,
    summary: ControllerSummary,
    compute: amb_controller::runtime::Histogram,
    wall: Instant,
    last_sample: Instant,
    last_beat: Instant,
    started: bool,
    speed: f64,
    sample: SensorSample,
    recorder: Option<Recorder>,
    /// Latest plant truth per backup bearing and the cycle it belongs to.
    truth: [(Option<u32>, BearingTruth); TRUTH_BEARINGS],
    /// Last amplifier feedback: measured currents and enable mask.
    measured_a: [f64; 5],
    amp_enabled: u8,
}

impl<B: Bus> ControllerNode<B> {
    pub fn new(
        bus: B,
        ctrl: &ControllerConfig,
        scenario: Option<&Scenario>,
        opts: ControllerOptions,
    ) -> Result<ControllerNode<B>, String> {
        let controller = Controller::new(ctrl).map_err(|e| e.to_string())?;
        if !(opts.status_rate_hz > 0.0 && opts.status_rate_hz <= ctrl.loop_rate_hz) {
            return Err("the status rate must be in (0, loop rate]".into());
        }
        let status_every = (ctrl.loop_rate_hz / opts.status_rate_hz).round().max(1.0) as u64;
        let summary = ControllerSummary {
            bus: bus.name().to_string(),
            cycles: 0,
            last_cycle: 0,
            wall_s: 0.0,
            final_state: String::new(),
            alarms: String::new(),
            steps: Vec::new(),
            operator_commands: 0,
            operator_refused: 0,
            foreign_operator_commands: 0,
            samples_missed: 0,
            rx_accepted: 0,
            rx_crc_errors: 0,
            rx_lost: 0,
            rx_repeated: 0,
            end: String::new(),
            compute_ns: [0; 3],
            recorder: None,
        };
        let recorder = match opts.record.clone() {
            Some((cfg, info)) => Some(Recorder::start(cfg, info)?),
            None => None,
        };
        Ok(ControllerNode {
            bus,
            controller,
            script: scenario.map(|s| Script::new(s, ctrl.loop_rate_hz)),
            enc: Encoder::new(opts.shape),
            dec: Decoder::new(opts.shape),
            frames: Frames::new(),
            opts,
            cycles: CycleExtender::default(),
            loop_rate_hz: ctrl.loop_rate_hz,
            status_every,
            drop_counter: 0,
            notes: Vec::with_capacity(8),
            steps: Vec::with_capacity(64),
            summary,
            compute: amb_controller::runtime::Histogram::new(),
            wall: Instant::now(),
            last_sample: Instant::now(),
            last_beat: Instant::now() - Duration::from_secs(1),
            started: false,
            speed: 0.0,
            sample: SensorSample::new(0, 0.0),
            recorder,
            truth: [(None, BearingTruth::default()); TRUTH_BEARINGS],
            measured_a: [0.0; 5],
            amp_enabled: 0,
        })
    }

    fn send(&mut self, m: &Message) -> Result<(), String> {
        self.enc.encode(m, &mut self.frames);
        for f in self.frames.iter() {
            self.bus.send(f).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn send_status(&mut self, speed_rad_s: f64) -> Result<(), String> {
        let c = self.controller.last_command();
        let mut m = convert::status_msg(c, speed_rad_s, self.drop_counter);
        m.recorder_fault = self.recorder.as_ref().is_some_and(|r| {
            let st = r.status();
            st.overflows.load(std::sync::atomic::Ordering::Relaxed) > 0
                || st.write_errors.load(std::sync::atomic::Ordering::Relaxed) > 0
        });
        self.send(&Message::Status(m))
    }

    fn operator(&mut self, m: &OperatorCmdMsg, speed_rad_s: f64) -> Result<(), String> {
        self.summary.operator_commands += 1;
        let state = self.controller.state();
        let mut ack = convert::ack_msg(m, Ok(()), state);
        if m.source_node != self.opts.operator_node {
            self.summary.foreign_operator_commands += 1;
            ack.result = convert::RESULT_NOT_OPERATOR;
        } else {
            match convert::operator_request(m) {
                Err(_) => ack.result = convert::RESULT_MALFORMED,
                Ok(OperatorRequest::Status) => self.send_status(speed_rad_s)?,
                Ok(OperatorRequest::Command(c)) => {
                    let r = self.controller.command(c);
                    if r.is_err() {
                        self.summary.operator_refused += 1;
                    }
                    ack = convert::ack_msg(m, r.as_ref().map(|_| ()), self.controller.state());
                }
            }
        }
        self.send(&Message::OperatorAck(ack))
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
        let Some(f) = f else {
            if !self.started {
                if self.last_beat.elapsed() >= Duration::from_millis(10) {
                    self.send_status(0.0)?;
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
        let msg = match self.dec.decode(&f) {
            Ok(Some(m)) => m,
            _ => return Ok(None),
        };
        match msg {
            Message::OperatorCommand(m) => self.operator(&m, self.speed)?,
            Message::AmpStatus(a) if a.rig_stopped => return Ok(Some("the rig stopped".into())),
            Message::AmpStatus(a) => {
                self.measured_a = a.measured_a;
                self.amp_enabled = a.amp_enabled;
            }
            Message::Sensor(m) => return self.cycle(&m),
            Message::Truth(t) => {
                if let Some(slot) = self.truth.get_mut(t.bearing as usize) {
                    *slot = (Some(t.cycle), BearingTruth::from(&t));
                }
            }
            _ => {}
        }
        Ok(None)
    }

    /// One control cycle for sample `m`.
    fn cycle(&mut self, m: &rig_io::message::SensorMsg) -> Result<Option<String>, String> {
        self.started = true;
        self.last_sample = Instant::now();
        let c = self.cycles.extend(m.cycle);
        convert::sample_from_msg(m, cycle_time_s(c, self.loop_rate_hz), &mut self.sample);
        self.speed = self.sample.speed_rad_s;
        let mut run_end = false;
        if let Some(script) = &mut self.script {
            if script
                .apply(
                    &mut self.controller,
                    self.sample.time_s,
                    &mut self.notes,
                    &mut self.steps,
                )
                .is_some()
            {
                run_end = true;
            }
        }
        let t0 = amb_controller::runtime::monotonic_ns();
        let cmd = self.controller.step(&self.sample);
        self.compute
            .record(amb_controller::runtime::monotonic_ns().saturating_sub(t0));
        let mut cm = convert::command_msg(cmd);
        cm.run_end = run_end;
        let mut raised = 0u8;
        let mut events = 0u8;
        for e in cmd.events.events.iter() {
            match *e {
                Event::AlarmRaised { alarm } => {
                    raised |= alarm.0;
                    events |= EV_ALARM;
                }
                Event::DropTriggered { .. } => {
                    events |= EV_DROP;
                    self.drop_counter = self.drop_counter.wrapping_add(1)
                }
                Event::SamplesMissed { count } => self.summary.samples_missed += count as u64,
                _ => {}
            }
        }
        if let Some(r) = &mut self.recorder {
            let mut valid = 0u8;
            for j in 0..self.sample.radial_valid.len().min(2) {
                for k in 0..2 {
                    if self.sample.radial_valid[j][k] {
                        valid |= 1 << (2 * j + k);
                    }
                }
            }
            if self.sample.axial_valid {
                valid |= VALID_AXIAL;
            }
            if self.sample.speed_valid {
                valid |= VALID_SPEED;
            }
            // The truth of this sample's cycle (the plant sends it just before).
            let n_truth = self
                .truth
                .iter()
                .take_while(|(tc, _)| *tc == Some(m.cycle))
                .count();
            let mut rs = RecordSample {
                cycle: c,
                time_s: self.sample.time_s,
                sensor_m: self.sample.radial_m,
                axial_m: self.sample.axial_m,
                valid,
                truth: (n_truth > 0).then(|| [self.truth[0].1, self.truth[1].1]),
                truth_bearings: n_truth as u8,
                position_m: cmd.position_m,
                current_cmd_a: cmd.current_a,
                current_meas_a: self.measured_a,
                speed_rad_s: self.speed,
                enable_mask: cmd.enable_mask.0,
                amp_enabled: m.amp_enabled,
                state: convert::state_code(cmd.state),
                alarms: cmd.alarms.0,
                armed: cmd.armed,
                events,
                alarm_raised: raised,
                ..RecordSample::default()
            };
            for e in cmd.events.events.iter() {
                if let Event::CommandReceived { command, accepted } = *e {
                    rs.add_command(command, accepted);
                }
            }
            r.push(&rs);
        }
        let alarm = AlarmMsg {
            raised,
            latched: cmd.alarms.0,
            cycle: cmd.cycle,
            state: convert::state_code(cmd.state),
        };
        if let Some(script) = &mut self.script {
            script.advance(self.controller.last_command(), self.speed);
        }
        self.send(&Message::Command(cm))?;
        if raised != 0 {
            self.send(&Message::Alarm(alarm))?;
        }
        self.summary.cycles += 1;
        self.summary.last_cycle = c;
        if c.is_multiple_of(self.status_every) {
            self.send_status(self.speed)?;
        }
        for n in self.notes.drain(..) {
            self.summary
                .steps
                .push(format!("{:.4} s {}: {}", n.t_s, n.kind, n.text));
        }
        Ok(run_end.then(|| "scenario ended".to_string()))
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
        self.send_status(self.speed)?;
        let st = self.dec.stats;
        let q = |p: f64| self.compute.percentile(p).unwrap_or(0);
        let mut s = self.summary.clone();
        s.compute_ns = [q(50.0), q(99.0), self.compute.max().unwrap_or(0)];
        s.wall_s = self.wall.elapsed().as_secs_f64();
        s.final_state = format!("{:?}", self.controller.state());
        s.alarms = format!("{}", self.controller.last_command().alarms);
        s.rx_accepted = st.accepted;
        s.rx_crc_errors = st.crc_errors;
        s.rx_lost = st.lost;
        s.rx_repeated = st.repeated;
        s.end = end;
        s.recorder = self.recorder.take().map(Recorder::finish);
        Ok(s)
    }

    /// Control cycles so far.
    pub fn cycles(&self) -> u64 {
        self.summary.cycles
    }

    pub fn state(&self) -> State {
        self.controller.state()
    }
}
