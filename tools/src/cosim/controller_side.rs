//! The controller side of the cycle: what an AMB controller board does with each
//! sample, whatever carried it.
//!
//! Per sensor sample: the scenario's queued steps go to the supervisor, then
//! `Controller::step`; its events are counted (drops, alarms, missed samples), the
//! record sample goes to the drop recorder, and the command answers at once (with an
//! alarm frame in the cycle an alarm is raised, and the status heartbeat at the status
//! rate). Around it: operator commands from the configured operator node are applied
//! and acknowledged (accepted, or refused with the supervisor's reason; other nodes get
//! "not the operator node"), the latest truth and amplifier feedback are kept for the
//! record.
//!
//! It knows frames, not transports ([`super::in_process`] on one thread, or
//! `rig_link::controller_node` over a bus), and `amb replay --controller` drives
//! [`ControllerSide::step`] directly from a record's inputs. Per cycle it allocates
//! nothing: messages are fixed-size, frames live in a heapless vector, the scenario's
//! note buffers are reused.

use super::scenario::Scenario;
use super::script::{Note, RunEnd, Script, StepRecord};
use super::wire::{cycle_time_s, CycleExtender};
use crate::tuning::{Accepted, TuneRefusal, TuneWorker, Tuner};
use amb_controller::runtime::{monotonic_ns, Histogram};
use amb_controller::supervisor::Event;
use amb_controller::tuning::{AxisSet, Change, ChangeError};
use amb_controller::{
    Command, ConfigError, Controller, ControllerConfig, OperatorCommand, Refusal, SensorSample,
    State,
};
use rig_io::bus_health::{BusFault, BusFaultPolicy, BusHealth, ChannelsHealth};
use rig_io::codec::{Decoder, Encoder, Frames, RxStats, Shape};
use rig_io::convert::{self, OperatorRequest};
use rig_io::message::{
    AlarmMsg, Message, OperatorCmdMsg, SensorMsg, TuneAnswerMsg, TuneRequestMsg,
};
use rig_io::recorder::mcap_out::RecordInfo;
use rig_io::recorder::run::{Recorder, RecorderConfig, RecorderSummary};
use rig_io::recorder::sample::{
    BearingTruth, RecordSample, EV_ALARM, EV_DROP, TRUTH_BEARINGS, VALID_AXIAL, VALID_SPEED,
};
use rig_io::recorder::sample::{TuneEvent, MAX_SAMPLE_TUNES};
use rig_io::Frame;
use std::sync::atomic::Ordering;

/// How the controller side is set up.
#[derive(Debug, Clone)]
pub struct ControllerSideConfig {
    pub shape: Shape,
    /// The only node whose operator commands are obeyed.
    pub operator_node: u8,
    pub status_rate_hz: f64,
    /// The drop recorder, when asked for.
    pub record: Option<(RecorderConfig, RecordInfo)>,
    /// Wait for the recorder's writer instead of dropping a sample when its ring is
    /// full: for runs paced by the simulation, not by a clock (in-process, lockstep).
    pub lossless_record: bool,
    /// The rig's own frame layout (see [`rig_io::foreign::mapping`]).
    pub mapping: Option<std::sync::Arc<rig_io::foreign::mapping::Mapping>>,
    /// The rig model live changes are judged by (none: every change is refused).
    pub tuner: Option<Tuner>,
    /// Judge bus requests on a worker thread (the bus node), not in the cycle.
    pub tune_in_worker: bool,
}

impl Default for ControllerSideConfig {
    fn default() -> Self {
        ControllerSideConfig {
            shape: Shape::Fd,
            operator_node: 16,
            status_rate_hz: 200.0,
            record: None,
            lossless_record: false,
            mapping: None,
            tuner: None,
            tune_in_worker: false,
        }
    }
}

/// A controller side that cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ControllerSideError {
    #[error("controller: {0}")]
    Config(#[from] ConfigError),
    #[error("the status rate must be in (0, loop rate], got {0} Hz")]
    StatusRate(f64),
    #[error("recorder: {0}")]
    Recorder(String),
}

/// What a received frame did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    Nothing,
    /// A control cycle ran; `Some` when the scenario ended the run with it.
    Cycle(Option<RunEnd>),
    /// The rig said it has stopped.
    RigStopped,
}

/// What the controller side did (`amb controller --json`, a campaign run's
/// `controller.json`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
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
    /// A rig's own layout: sensor values out of range or too fast (passed as invalid).
    #[serde(default)]
    pub rx_implausible: u64,
    pub end: String,
    /// Step compute time (ns): p50, p99, max.
    pub compute_ns: [u64; 3],
    /// What the drop recorder wrote.
    pub recorder: Option<RecorderSummary>,
    /// The bus's error state and what this node's socket lost (SocketCAN only).
    #[serde(default)]
    pub bus_health: Option<BusHealth>,
    /// Times the bus became faulty for the controller (bus-off, error-passive too long).
    #[serde(default)]
    pub bus_faults: u32,
}

/// Counters of the controller side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ControllerCounts {
    pub cycles: u64,
    pub last_cycle: u64,
    pub operator_commands: u64,
    pub operator_refused: u64,
    pub foreign_operator_commands: u64,
    pub samples_missed: u64,
}

/// The controller end of the cycle. All its state is here.
pub struct ControllerSide {
    controller: Controller,
    script: Option<Script>,
    enc: Encoder,
    dec: Decoder,
    frames: Frames,
    operator_node: u8,
    cycles: CycleExtender,
    loop_rate_hz: f64,
    status_every: u64,
    drop_counter: u8,
    notes: Vec<Note>,
    steps: Vec<StepRecord>,
    /// Everything the scenario did, as lines (`<t> s <kind>: <text>`).
    lines: Vec<String>,
    counts: ControllerCounts,
    compute: Histogram,
    speed: f64,
    sample: SensorSample,
    recorder: Option<Recorder>,
    lossless_record: bool,
    /// Latest plant truth per backup bearing and the (low 16 bits of the) cycle it
    /// belongs to.
    truth: [(Option<u32>, BearingTruth); TRUTH_BEARINGS],
    /// Last amplifier feedback: measured currents and enable mask.
    measured_a: [f64; 5],
    ended: Option<RunEnd>,
    /// An end asked for from outside ([`ControllerSide::end_run`]), for the next cycle.
    end_requested: Option<RunEnd>,
    /// An excitation started since the last step, for that step's record sample.
    excitation_started: Option<amb_controller::excitation::ExcitationSpec>,
    /// The bus as the link last reported it (per channel), the fault it showed, and how
    /// many times it became faulty.
    bus_health: Option<ChannelsHealth>,
    bus_fault: Option<BusFault>,
    bus_faults: u32,
    /// The configuration now running (the start's, with every accepted change).
    config: ControllerConfig,
    tuner: Option<Tuner>,
    worker: Option<TuneWorker>,
    /// The bus request being judged: its node and sequence, the change.
    tune_request: Option<(u8, u8, Change)>,
    tune_seq: u64,
    /// This cycle's tuning verdicts, for the record sample.
    tune_log: ([Option<TuneEvent>; MAX_SAMPLE_TUNES], u8),
}

/// A clone steps exactly as the original does, but records nothing: the recorder (a
/// writer thread and its files) stays with the original.
impl Clone for ControllerSide {
    fn clone(&self) -> Self {
        ControllerSide {
            controller: self.controller.clone(),
            script: self.script.clone(),
            enc: self.enc.clone(),
            dec: self.dec.clone(),
            frames: self.frames.clone(),
            operator_node: self.operator_node,
            cycles: self.cycles,
            loop_rate_hz: self.loop_rate_hz,
            status_every: self.status_every,
            drop_counter: self.drop_counter,
            notes: self.notes.clone(),
            steps: self.steps.clone(),
            lines: self.lines.clone(),
            counts: self.counts,
            compute: self.compute.clone(),
            speed: self.speed,
            sample: self.sample,
            recorder: None,
            lossless_record: self.lossless_record,
            truth: self.truth,
            measured_a: self.measured_a,
            ended: self.ended,
            end_requested: self.end_requested,
            excitation_started: self.excitation_started,
            bus_health: self.bus_health,
            bus_fault: self.bus_fault,
            bus_faults: self.bus_faults,
            config: self.config.clone(),
            tuner: self.tuner.clone(),
            worker: None,
            tune_request: None,
            tune_seq: self.tune_seq,
            tune_log: self.tune_log,
        }
    }
}

impl ControllerSide {
    pub fn new(
        ctrl: &ControllerConfig,
        scenario: Option<&Scenario>,
        cfg: ControllerSideConfig,
    ) -> Result<ControllerSide, ControllerSideError> {
        let controller = Controller::new(ctrl)?;
        if !(cfg.status_rate_hz > 0.0 && cfg.status_rate_hz <= ctrl.loop_rate_hz) {
            return Err(ControllerSideError::StatusRate(cfg.status_rate_hz));
        }
        let status_every = (ctrl.loop_rate_hz / cfg.status_rate_hz).round().max(1.0) as u64;
        let recorder = match cfg.record {
            Some((rc, info)) => {
                Some(Recorder::start(rc, info).map_err(ControllerSideError::Recorder)?)
            }
            None => None,
        };
        Ok(ControllerSide {
            controller,
            script: scenario.map(|s| Script::new(s, ctrl.loop_rate_hz)),
            enc: Encoder::new(cfg.shape).with_mapping(cfg.mapping.clone()),
            dec: Decoder::new(cfg.shape).with_mapping(cfg.mapping.clone()),
            frames: Frames::new(),
            operator_node: cfg.operator_node,
            cycles: CycleExtender::default(),
            loop_rate_hz: ctrl.loop_rate_hz,
            status_every,
            drop_counter: 0,
            notes: Vec::with_capacity(8),
            steps: Vec::with_capacity(64),
            lines: Vec::with_capacity(64),
            counts: ControllerCounts::default(),
            compute: Histogram::new(),
            speed: 0.0,
            sample: SensorSample::new(0, 0.0),
            recorder,
            lossless_record: cfg.lossless_record,
            truth: [(None, BearingTruth::default()); TRUTH_BEARINGS],
            measured_a: [0.0; 5],
            ended: None,
            end_requested: None,
            excitation_started: None,
            bus_health: None,
            bus_fault: None,
            bus_faults: 0,
            config: ctrl.clone(),
            worker: match (&cfg.tuner, cfg.tune_in_worker) {
                (Some(t), true) => Some(TuneWorker::start(t.clone())),
                _ => None,
            },
            tuner: cfg.tuner,
            tune_request: None,
            tune_seq: 0,
            tune_log: ([None; MAX_SAMPLE_TUNES], 0),
        })
    }

    /// The configuration now running: the one it started with and every accepted live
    /// change (`gains save`).
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// Judge a live change now (synchronously: the in-process loop, scenario steps) and,
    /// if accepted, hand its set to the controller for the next step's boundary. The
    /// verdict goes into the next record sample either way.
    pub fn tune(&mut self, change: &Change) -> Result<(), TuneRefusal> {
        tune_with(
            self.tuner.as_ref(),
            &mut self.config,
            &mut self.tune_log,
            &mut self.controller,
            change,
            self.speed,
        )
    }

    /// A recorded, accepted change applied again without judging (`amb replay
    /// --controller`): the same configuration change and the same set as the
    /// recording controller got, at the next step's boundary.
    pub fn apply_recorded(&mut self, change: &Change) -> Result<(), TuneRefusal> {
        let config = change.apply(&self.config)?;
        let set = AxisSet::of(&config, change.axis)?;
        install(
            &mut self.config,
            &mut self.tune_log,
            &mut self.controller,
            Accepted {
                change: *change,
                config,
                set,
                zones: Vec::new(),
            },
        )
    }

    /// The link's report of its bus (`now`: since the bus was opened), one
    /// [`BusHealth`] or one per channel: judged by the rig's `policy` on the channels
    /// merged, a fault raises the controller's bus alarm from the next step on (its
    /// alarm action drops the rotor), and its end is reported; levitation waits for the
    /// operator's reset. A line is written only when the fault starts or ends. From now
    /// on the heartbeat carries the health (`ControllerBusHealth`) and every record
    /// sample its channels (`/bus/health`).
    pub fn note_bus_health(
        &mut self,
        channels: impl Into<ChannelsHealth>,
        policy: &BusFaultPolicy,
        now: std::time::Duration,
    ) {
        let channels = channels.into();
        let h = channels.merged();
        let fault = policy.judge(&h, now);
        let t = self.sample.time_s;
        match (self.bus_fault.is_some(), fault) {
            (false, Some(f)) => {
                self.bus_faults += 1;
                self.lines.push(format!(
                    "{t:.4} s bus: {f} (TX errors {}, RX errors {}): bus alarm",
                    h.tx_errors, h.rx_errors
                ));
            }
            (true, None) => self.lines.push(format!(
                "{t:.4} s bus: back, {} (the bus alarm stays latched until reset)",
                h.state.name()
            )),
            _ => {}
        }
        self.bus_fault = fault;
        self.bus_health = Some(channels);
        self.controller.set_bus_fault(fault.is_some());
    }

    /// The bus as the link last reported it (its channels merged).
    pub fn bus_health(&self) -> Option<BusHealth> {
        self.bus_health.map(|c| c.merged())
    }

    /// The controller's bus-fault input without a link's report: `amb replay
    /// --controller` feeds a record's `/bus/health` fault flag back through it.
    pub fn set_bus_fault(&mut self, fault: bool) {
        self.controller.set_bus_fault(fault);
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller itself, for what an operator command does not reach yet (a
    /// sensitivity measurement's excitation).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    pub fn state(&self) -> State {
        self.controller.state()
    }

    pub fn last_command(&self) -> &Command {
        self.controller.last_command()
    }

    /// The measured speed of the last sample, rad/s.
    pub fn speed_rad_s(&self) -> f64 {
        self.speed
    }

    pub fn counts(&self) -> ControllerCounts {
        self.counts
    }

    pub fn rx_stats(&self) -> RxStats {
        self.dec.stats
    }

    /// Step compute time (ns): p50, p99, max.
    pub fn compute_ns(&self) -> [u64; 3] {
        let q = |p: f64| self.compute.percentile(p).unwrap_or(0);
        [q(50.0), q(99.0), self.compute.max().unwrap_or(0)]
    }

    /// The scenario's steps that fired, and those still to fire.
    pub fn steps(&self) -> &[StepRecord] {
        &self.steps
    }

    pub fn unfired_steps(&self) -> usize {
        self.script.as_ref().map_or(0, Script::unfired)
    }

    /// What the scenario did in the last cycle (cleared by the next one).
    pub fn notes(&self) -> &[Note] {
        &self.notes
    }

    /// Everything the scenario did, one line each.
    pub fn lines(&self) -> &[String] {
        &self.lines
    }

    /// How the scenario ended the run, if it did.
    pub fn ended(&self) -> Option<RunEnd> {
        self.ended
    }

    /// End the run as a scenario's `end` step does (the next command tells the rig),
    /// when it has not ended already.
    pub fn end_run(&mut self) {
        if self.ended.is_none() {
            self.end_requested = Some(RunEnd::ScenarioEnd);
        }
    }

    /// Start an excitation at the summing point with the next step
    /// (`Controller::start_excitation`); the record holds its spec at that step, so
    /// that `amb replay --controller` starts the same one there.
    pub fn start_excitation(
        &mut self,
        spec: amb_controller::excitation::ExcitationSpec,
    ) -> Result<(), amb_controller::controller::ExcitationRefusal> {
        self.controller.start_excitation(spec)?;
        self.excitation_started = Some(spec);
        Ok(())
    }

    /// An operator command now (before the next step), bypassing the bus.
    pub fn command(&mut self, c: OperatorCommand) -> Result<(), Refusal> {
        self.controller.command(c)
    }

    fn send<E>(
        enc: &mut Encoder,
        frames: &mut Frames,
        m: &Message,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        enc.encode(m, frames);
        for f in frames.iter() {
            out(f)?;
        }
        Ok(())
    }

    /// The status heartbeat (with the last sample's speed), and the bus health when
    /// the link reports it.
    pub fn heartbeat<E>(&mut self, out: &mut impl FnMut(&Frame) -> Result<(), E>) -> Result<(), E> {
        let c = self.controller.last_command();
        let mut m = convert::status_msg(c, self.speed, self.drop_counter);
        m.recorder_fault = self.recorder.as_ref().is_some_and(|r| {
            let st = r.status();
            st.overflows.load(Ordering::Relaxed) > 0 || st.write_errors.load(Ordering::Relaxed) > 0
        });
        Self::send(&mut self.enc, &mut self.frames, &Message::Status(m), out)?;
        if let Some(h) = &self.bus_health {
            let b = convert::bus_health_msg(h, self.bus_fault.is_some());
            Self::send(&mut self.enc, &mut self.frames, &Message::BusHealth(b), out)?;
        }
        Ok(())
    }

    fn operator<E>(
        &mut self,
        m: &OperatorCmdMsg,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        self.counts.operator_commands += 1;
        let state = self.controller.state();
        let mut ack = convert::ack_msg(m, Ok(()), state);
        if m.source_node != self.operator_node {
            self.counts.foreign_operator_commands += 1;
            ack.result = convert::RESULT_NOT_OPERATOR;
        } else {
            match convert::operator_request(m) {
                Err(_) => ack.result = convert::RESULT_MALFORMED,
                Ok(OperatorRequest::Status) => self.heartbeat(out)?,
                Ok(OperatorRequest::Command(c)) => {
                    let r = self.controller.command(c);
                    if r.is_err() {
                        self.counts.operator_refused += 1;
                    }
                    ack = convert::ack_msg(m, r.as_ref().map(|_| ()), self.controller.state());
                }
            }
        }
        Self::send(
            &mut self.enc,
            &mut self.frames,
            &Message::OperatorAck(ack),
            out,
        )
    }

    /// A live tuning request from the bus: judged on the worker thread when there is
    /// one (the bus node: the verdict is applied at a later cycle boundary and answered
    /// then), else now; other nodes get "not the operator node", a second request
    /// while one is judged "busy".
    fn tune_request<E>(
        &mut self,
        m: &TuneRequestMsg,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        let answer = |result: u8| {
            Message::TuneAnswer(TuneAnswerMsg {
                dest_node: m.source_node,
                sequence: m.sequence,
                result,
                change: m.change,
            })
        };
        if m.source_node != self.operator_node {
            self.counts.foreign_operator_commands += 1;
            let a = answer(crate::tuning::TUNE_NOT_OPERATOR);
            return Self::send(&mut self.enc, &mut self.frames, &a, out);
        }
        let Ok(change) = convert::tune_change(&m.change) else {
            let a = answer(crate::tuning::TUNE_MALFORMED);
            return Self::send(&mut self.enc, &mut self.frames, &a, out);
        };
        let code = match &mut self.worker {
            Some(w) => {
                self.tune_seq += 1;
                if w.submit(self.tune_seq, change, &self.config, self.speed) {
                    self.tune_request = Some((m.source_node, m.sequence, change));
                    return Ok(());
                }
                crate::tuning::TUNE_BUSY
            }
            None => {
                let r = self.tune(&change);
                self.note_tune_line(&change, &r);
                r.err().map_or(crate::tuning::TUNE_ACCEPTED, |e| e.code())
            }
        };
        Self::send(&mut self.enc, &mut self.frames, &answer(code), out)
    }

    /// The worker's verdict, when it has come: an accepted set goes to the controller
    /// for this cycle's boundary (or, while no samples come, for the next step), the
    /// answer to the operator. Nothing is allocated while no verdict is there.
    pub fn poll_tuning<E>(
        &mut self,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<(), E> {
        let Some(v) = self.worker.as_mut().and_then(TuneWorker::poll) else {
            return Ok(());
        };
        let r = match v.result {
            Ok(a) => install(
                &mut self.config,
                &mut self.tune_log,
                &mut self.controller,
                a,
            ),
            Err(e) => {
                note_tune(&mut self.tune_log, &v.change, false, e.code());
                Err(e)
            }
        };
        self.note_tune_line(&v.change, &r);
        let Some((node, seq, _)) = self.tune_request.take() else {
            return Ok(());
        };
        let a = Message::TuneAnswer(TuneAnswerMsg {
            dest_node: node,
            sequence: seq,
            result: r.err().map_or(crate::tuning::TUNE_ACCEPTED, |e| e.code()),
            change: convert::tune_change_msg(&v.change),
        });
        Self::send(&mut self.enc, &mut self.frames, &a, out)
    }

    fn note_tune_line(&mut self, change: &Change, r: &Result<(), TuneRefusal>) {
        let t = self.sample.time_s;
        self.lines.push(match r {
            Ok(()) => format!("{t:.4} s tuning: {change}: accepted"),
            Err(e) => format!("{t:.4} s tuning: {change}: refused: {e}"),
        });
    }

    /// A frame that arrived; what the controller sends in answer goes to `out`.
    pub fn receive<E>(
        &mut self,
        f: &Frame,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<Received, E> {
        let msg = match self.dec.decode(f) {
            Ok(Some(m)) => m,
            _ => return Ok(Received::Nothing),
        };
        match msg {
            Message::OperatorCommand(m) => self.operator(&m, out)?,
            Message::TuneRequest(m) => self.tune_request(&m, out)?,
            Message::AmpStatus(a) if a.rig_stopped => return Ok(Received::RigStopped),
            Message::AmpStatus(a) => self.measured_a = a.measured_a,
            Message::Sensor(m) => return self.cycle(&m, out).map(Received::Cycle),
            Message::Truth(t) => {
                if let Some(slot) = self.truth.get_mut(t.bearing as usize) {
                    *slot = (Some(t.cycle), BearingTruth::from(&t));
                }
            }
            _ => {}
        }
        Ok(Received::Nothing)
    }

    /// One control cycle for sample `m`, answered on `out`.
    fn cycle<E>(
        &mut self,
        m: &SensorMsg,
        out: &mut impl FnMut(&Frame) -> Result<(), E>,
    ) -> Result<Option<RunEnd>, E> {
        let c = self.cycles.extend(m.cycle);
        convert::sample_from_msg(m, cycle_time_s(c, self.loop_rate_hz), &mut self.sample);
        // The truth of this sample's cycle (the plant sends it just before).
        let n_truth = self
            .truth
            .iter()
            .take_while(|(tc, _)| *tc == Some(m.cycle & 0xFFFF))
            .count();
        let sample = self.sample;
        self.poll_tuning(out)?;
        let (end, raised) = self.step_with(&sample, c, m.amp_enabled, n_truth);
        let cmd = self.controller.last_command();
        let mut cm = convert::command_msg(cmd);
        cm.run_end = end.is_some();
        let alarm = AlarmMsg {
            raised,
            latched: cmd.alarms.0,
            cycle: cmd.cycle,
            state: convert::state_code(cmd.state),
        };
        Self::send(&mut self.enc, &mut self.frames, &Message::Command(cm), out)?;
        if raised != 0 {
            Self::send(&mut self.enc, &mut self.frames, &Message::Alarm(alarm), out)?;
        }
        if c.is_multiple_of(self.status_every) {
            self.heartbeat(out)?;
        }
        Ok(end)
    }

    /// One control step of a decoded sample (no frames): the scenario, the controller,
    /// the events, the recorder. `amb replay --controller` calls this with a record's
    /// inputs.
    pub fn step(&mut self, sample: &SensorSample) -> &Command {
        let _ = self.step_with(sample, sample.cycle as u64, 0, 0);
        self.controller.last_command()
    }

    fn step_with(
        &mut self,
        sample: &SensorSample,
        cycle: u64,
        amp_enabled: u8,
        n_truth: usize,
    ) -> (Option<RunEnd>, u8) {
        self.speed = sample.speed_rad_s;
        self.notes.clear();
        let mut end = self.end_requested.take();
        if let (Some(script), None) = (&mut self.script, end) {
            let (tuner, config, log) = (self.tuner.as_ref(), &mut self.config, &mut self.tune_log);
            let speed = self.speed;
            end = script.apply(
                &mut self.controller,
                sample.time_s,
                &mut self.notes,
                &mut self.steps,
                &mut |ctrl: &mut Controller, ch: &Change| {
                    tune_with(tuner, config, log, ctrl, ch, speed)
                        .err()
                        .map(|e| e.to_string())
                },
            );
        }
        let t0 = monotonic_ns();
        let cmd = self.controller.step(sample);
        self.compute.record(monotonic_ns().saturating_sub(t0));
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
                Event::SamplesMissed { count } => self.counts.samples_missed += count as u64,
                _ => {}
            }
        }
        let excitation_start = self.excitation_started.take();
        if let Some(r) = &mut self.recorder {
            let mut valid = 0u8;
            for j in 0..sample.radial_valid.len().min(2) {
                for k in 0..2 {
                    if sample.radial_valid[j][k] {
                        valid |= 1 << (2 * j + k);
                    }
                }
            }
            if sample.axial_valid {
                valid |= VALID_AXIAL;
            }
            if sample.speed_valid {
                valid |= VALID_SPEED;
            }
            let mut rs = RecordSample {
                cycle,
                time_s: sample.time_s,
                sensor_m: sample.radial_m,
                axial_m: sample.axial_m,
                valid,
                truth: (n_truth > 0).then(|| [self.truth[0].1, self.truth[1].1]),
                truth_bearings: n_truth as u8,
                position_m: cmd.position_m,
                current_cmd_a: cmd.current_a,
                current_meas_a: self.measured_a,
                speed_rad_s: self.speed,
                enable_mask: cmd.enable_mask.0,
                amp_enabled,
                state: convert::state_code(cmd.state),
                alarms: cmd.alarms.0,
                armed: cmd.armed,
                events,
                alarm_raised: raised,
                bus: self.bus_health,
                bus_fault: self.bus_fault.is_some(),
                excitation_start,
                excitation: cmd.excitation.map(|(a, x)| (a as u8, x)),
                ..RecordSample::default()
            };
            for e in cmd.events.events.iter() {
                if let Event::CommandReceived { command, accepted } = *e {
                    rs.add_command(command, accepted);
                }
            }
            rs.tunes = self.tune_log.0;
            rs.tunes_lost = self.tune_log.1;
            if self.lossless_record {
                r.push_waiting(&rs);
            } else {
                r.push(&rs);
            }
        }
        self.tune_log = ([None; MAX_SAMPLE_TUNES], 0);
        if let Some(script) = &mut self.script {
            script.advance(self.controller.last_command(), self.speed);
        }
        self.counts.cycles += 1;
        self.counts.last_cycle = cycle;
        for n in &self.notes {
            self.lines
                .push(format!("{:.4} s {}: {}", n.t_s, n.kind, n.text));
        }
        if end.is_some() {
            self.ended = end;
        }
        (end, raised)
    }

    /// The summary of the run, the recorder stopped (its files closed).
    pub fn finish(&mut self, bus: &str, wall_s: f64, end: String) -> ControllerSummary {
        let st = self.dec.stats;
        let c = self.counts;
        ControllerSummary {
            bus: bus.to_string(),
            cycles: c.cycles,
            last_cycle: c.last_cycle,
            wall_s,
            final_state: format!("{:?}", self.controller.state()),
            alarms: format!("{}", self.controller.last_command().alarms),
            steps: self.lines.clone(),
            operator_commands: c.operator_commands,
            operator_refused: c.operator_refused,
            foreign_operator_commands: c.foreign_operator_commands,
            samples_missed: c.samples_missed,
            rx_accepted: st.accepted,
            rx_crc_errors: st.crc_errors,
            rx_lost: st.lost,
            rx_implausible: st.implausible,
            rx_repeated: st.repeated,
            end,
            compute_ns: self.compute_ns(),
            recorder: self.finish_recorder(),
            bus_health: self.bus_health(),
            bus_faults: self.bus_faults,
        }
    }

    /// Stop the recorder (its files closed): what it wrote.
    pub fn finish_recorder(&mut self) -> Option<RecorderSummary> {
        self.recorder.take().map(Recorder::finish)
    }
}

/// Judge `change` of `config` on `tuner`'s rig at `speed_rad_s` and install it.
fn tune_with(
    tuner: Option<&Tuner>,
    config: &mut ControllerConfig,
    log: &mut ([Option<TuneEvent>; MAX_SAMPLE_TUNES], u8),
    ctrl: &mut Controller,
    change: &Change,
    speed_rad_s: f64,
) -> Result<(), TuneRefusal> {
    let verdict = match tuner {
        Some(t) => t.judge(config, change, speed_rad_s),
        None => Err(TuneRefusal::NoModel),
    };
    match verdict {
        Ok(a) => install(config, log, ctrl, a),
        Err(e) => {
            note_tune(log, change, false, e.code());
            Err(e)
        }
    }
}

/// An accepted change: its set to the controller (next boundary), its configuration
/// kept, the event logged for the record.
fn install(
    config: &mut ControllerConfig,
    log: &mut ([Option<TuneEvent>; MAX_SAMPLE_TUNES], u8),
    ctrl: &mut Controller,
    a: Accepted,
) -> Result<(), TuneRefusal> {
    let axis = a.change.axis;
    if let Err(e) = ctrl.request_axis_set(axis, a.set) {
        note_tune(log, &a.change, false, crate::tuning::TUNE_BAD_CHANGE);
        return Err(TuneRefusal::Controller(e));
    }
    *config = a.config;
    note_tune(log, &a.change, true, crate::tuning::TUNE_ACCEPTED);
    Ok(())
}

fn note_tune(
    log: &mut ([Option<TuneEvent>; MAX_SAMPLE_TUNES], u8),
    change: &Change,
    accepted: bool,
    code: u8,
) {
    let e = TuneEvent {
        change: *change,
        accepted,
        code,
    };
    match log.0.iter_mut().find(|x| x.is_none()) {
        Some(slot) => *slot = Some(e),
        None => log.1 = log.1.saturating_add(1),
    }
}

/// A change that does not fit (the replay of a record against another configuration).
impl From<ChangeError> for ControllerSideError {
    fn from(e: ChangeError) -> Self {
        ControllerSideError::Recorder(e.to_string())
    }
}
