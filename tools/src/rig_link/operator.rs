//! An operator node on the bus: sends operator-command frames, waits for the
//! controller's acknowledgement and watches its status heartbeat. `amb operator
//! --exec "…"` runs a script of such commands from a third process; the console
//! (and campaigns) drive the rig the same way.
//!
//! Script: commands separated by `;` or new lines —
//! `arm`, `levitate`, `spin <rpm>`, `drop all|x|y|amb <n>|amb <n> x|amb <n> y`,
//! `brake [<seconds to rest>]`, `coast`, `estop`, `reset`, `status`,
//! `wait <state>` (`landed`, `levitating`, `levitated`, `spinning`, `dropped`,
//! `coast-down`, `e-stop`; `stopped` = landed after a coast-down), `wait speed <rpm>`
//! (|speed| within 1 % or 10 rpm; `wait speed` alone: the last `spin` setpoint, else
//! the controller's), each `wait` optionally followed by `within <s>`
//! (default 120 s, wall), `wait ready` (the controller is receiving sensor samples:
//! its heartbeat's cycle count runs; a levitate before that is refused because the
//! speed is unknown), and `sleep <s>`. Live changes (issue 18): `gain <axis> <name>
//! <value>` (kp, ki, kd, derivative_filter_s, setpoint_weight_p, setpoint_weight_d; SI
//! as in `[controller]`) and `filter <axis> <section> <name> <value>` (frequency_hz,
//! damping, width_hz, depth_db, zero_hz, pole_hz) go out as a `TuneRequest` and wait
//! (up to 30 s) for the controller's verdict, printed in words; `gains save <file>`
//! writes the controller's set as this node knows it (the rig's `[controller]` given
//! with `--rig`, and every change the controller accepted from this node) as a
//! `[controller]` TOML.
//!
//! The node drains what the bus holds, then sleeps for a millisecond: it never spins
//! on the bus (it shares the machine with the loop). A [`Hooks`] tap sees every
//! message it decodes (the console's model) and may cancel a running wait.

use amb_controller::{BearingAxis, DropPattern, OperatorCommand, State};
use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::convert;
use rig_io::message::{BusHealthMsg, Message, OperatorAckMsg, StatusMsg, TuneAnswerMsg};
use rig_io::Bus;
use std::time::{Duration, Instant};

use amb_units::RAD_S_PER_RPM as RPM;

/// One line of an operator script, parsed.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Command(OperatorCommand),
    Status,
    WaitState {
        state: State,
        stopped: bool,
        within_s: f64,
    },
    /// `rpm: None`: the last spin setpoint (this node's, else the controller's).
    WaitSpeed {
        rpm: Option<f64>,
        within_s: f64,
    },
    WaitReady {
        within_s: f64,
    },
    Sleep(f64),
    /// A live gain or filter change.
    Tune(amb_controller::tuning::Change),
    /// `gains save <file>`.
    GainsSave(std::path::PathBuf),
}

fn parse_state(s: &str) -> Option<(State, bool)> {
    Some(match s {
        "landed" => (State::Landed, false),
        "stopped" => (State::Landed, true),
        "levitating" => (State::Levitating, false),
        "levitated" => (State::Levitated, false),
        "spinning" => (State::Spinning, false),
        "dropped" => (State::Dropped, false),
        "coast-down" | "coastdown" => (State::CoastDown, false),
        "e-stop" | "estop" => (State::EStop, false),
        _ => return None,
    })
}

/// The display name of a state (`landed`, `coast-down`…): the protocol's one name.
fn state_text(s: State) -> &'static str {
    convert::state_display(s)
}

/// The state name of a heartbeat's state code.
fn code_text(code: u8) -> &'static str {
    convert::state_name(code)
}

/// A command as a script writes it: `spin 20000 rpm`, `drop amb 1 x`, `brake 10 s`.
pub fn command_text(c: &OperatorCommand) -> String {
    let axis = |a: &BearingAxis| match a {
        BearingAxis::X => "x",
        BearingAxis::Y => "y",
    };
    match c {
        OperatorCommand::Arm => "arm".into(),
        OperatorCommand::Levitate => "levitate".into(),
        OperatorCommand::Spin { speed_rad_s } => format!("spin {:.0} rpm", speed_rad_s / RPM),
        OperatorCommand::Drop { pattern } => match pattern {
            DropPattern::AllAxes => "drop all".into(),
            DropPattern::OneAxisBothAmbs { axis: a } => format!("drop {}", axis(a)),
            DropPattern::OneAmb { amb } => format!("drop amb {amb}"),
            DropPattern::OneAxisOneAmb { amb, axis: a } => format!("drop amb {amb} {}", axis(a)),
        },
        OperatorCommand::Brake {
            seconds_to_rest: Some(s),
        } => format!("brake {s} s"),
        OperatorCommand::Brake {
            seconds_to_rest: None,
        } => "brake".into(),
        OperatorCommand::Coast => "coast".into(),
        OperatorCommand::EStop => "estop".into(),
        OperatorCommand::Reset => "reset".into(),
    }
}

/// The largest magnitude the operator command frame's value carries (its 32-bit
/// signal), in its own unit (rad/s for a speed, s for a time).
fn wire_value_max() -> f64 {
    rig_io::layout::OPERATOR_COMMAND
        .signal("Value")
        .map(|s| s.range().1)
        .unwrap_or(0.0)
}

/// A speed the operator command can carry, rpm → rad/s; refused with the wire's range
/// in rpm before it is encoded (a larger one would saturate on the wire).
fn wire_speed(rpm: f64, cmd: &str) -> Result<f64, String> {
    let max_rpm = wire_value_max() / RPM;
    if rpm.abs() > max_rpm {
        return Err(format!(
            "`{cmd}`: {rpm} rpm is outside what an operator command carries (±{max_rpm:.0} rpm)"
        ));
    }
    Ok(rpm * RPM)
}

fn num(tok: Option<&&str>, what: &str, cmd: &str) -> Result<f64, String> {
    let t = tok.ok_or_else(|| format!("`{cmd}`: {what} missing"))?;
    let v: f64 = t
        .parse()
        .map_err(|_| format!("`{cmd}`: {what} `{t}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{cmd}`: {what} must be finite"));
    }
    Ok(v)
}

/// The script's commands (for the error that names an unknown one).
const KNOWN: [&str; 15] = [
    "arm", "levitate", "spin", "drop", "brake", "coast", "estop", "e-stop", "reset", "status",
    "wait", "sleep", "gain", "filter", "gains",
];

/// Parse a script; the error names the command and what is wrong with it.
pub fn parse_script(text: &str) -> Result<Vec<Step>, String> {
    let mut out = Vec::new();
    for raw in text.split([';', '\n']) {
        let cmd = raw.trim();
        if cmd.is_empty() || cmd.starts_with('#') {
            continue;
        }
        let t: Vec<&str> = cmd.split_whitespace().collect();
        let within = |rest: &[&str]| -> Result<f64, String> {
            match rest {
                [] => Ok(120.0),
                ["within", v] => {
                    let s = num(Some(v), "time", cmd)?;
                    if s <= 0.0 {
                        return Err(format!("`{cmd}`: `within` needs a positive time"));
                    }
                    Ok(s)
                }
                _ => Err(format!(
                    "`{cmd}`: expected `within <seconds>` after the condition"
                )),
            }
        };
        let axis = |s: &str| match s {
            "x" => Ok(BearingAxis::X),
            "y" => Ok(BearingAxis::Y),
            _ => Err(format!("`{cmd}`: axis `{s}` is not x or y")),
        };
        let step = match t[0] {
            "arm" if t.len() == 1 => Step::Command(OperatorCommand::Arm),
            "levitate" if t.len() == 1 => Step::Command(OperatorCommand::Levitate),
            "spin" if t.len() == 2 => Step::Command(OperatorCommand::Spin {
                speed_rad_s: wire_speed(num(t.get(1), "speed (rpm)", cmd)?, cmd)?,
            }),
            "drop" => Step::Command(OperatorCommand::Drop {
                pattern: match &t[1..] {
                    [] | ["all"] => DropPattern::AllAxes,
                    [a @ ("x" | "y")] => DropPattern::OneAxisBothAmbs { axis: axis(a)? },
                    ["amb", n] => DropPattern::OneAmb {
                        amb: num(Some(n), "AMB index", cmd)? as usize,
                    },
                    ["amb", n, a] => DropPattern::OneAxisOneAmb {
                        amb: num(Some(n), "AMB index", cmd)? as usize,
                        axis: axis(a)?,
                    },
                    _ => {
                        return Err(format!(
                            "`{cmd}`: drop takes all, x, y, amb <n> or amb <n> <x|y>"
                        ))
                    }
                },
            }),
            "brake" if t.len() <= 2 => Step::Command(OperatorCommand::Brake {
                seconds_to_rest: match t.get(1) {
                    Some(_) => {
                        let s = num(t.get(1), "seconds to rest", cmd)?;
                        let max = wire_value_max();
                        if s.abs() > max {
                            return Err(format!(
                                "`{cmd}`: {s} s is outside what an operator command carries (±{max:.0} s)"
                            ));
                        }
                        Some(s)
                    }
                    None => None,
                },
            }),
            "coast" if t.len() == 1 => Step::Command(OperatorCommand::Coast),
            "estop" | "e-stop" if t.len() == 1 => Step::Command(OperatorCommand::EStop),
            "reset" if t.len() == 1 => Step::Command(OperatorCommand::Reset),
            "status" if t.len() == 1 => Step::Status,
            "gain" | "filter" => Step::Tune(
                amb_controller::tuning::Change::parse(cmd).map_err(|e| format!("`{cmd}`: {e}"))?,
            ),
            "gains" if t.len() == 3 && t[1] == "save" => Step::GainsSave(t[2].into()),
            "gains" => return Err(format!("`{cmd}`: expected `gains save <file>`")),
            "sleep" if t.len() == 2 => {
                let s = num(t.get(1), "time", cmd)?;
                if !(0.0..=3600.0).contains(&s) {
                    return Err(format!("`{cmd}`: sleep between 0 and 3600 s"));
                }
                Step::Sleep(s)
            }
            "wait" if t.len() >= 2 && t[1] == "speed" => match t.get(2) {
                None | Some(&"within") => Step::WaitSpeed {
                    rpm: None,
                    within_s: within(&t[2..])?,
                },
                Some(_) => Step::WaitSpeed {
                    rpm: Some(num(t.get(2), "speed (rpm)", cmd)?),
                    within_s: within(&t[3..])?,
                },
            },
            "wait" if t.len() >= 2 && t[1] == "ready" => Step::WaitReady {
                within_s: within(&t[2..])?,
            },
            "wait" if t.len() >= 2 => {
                let (state, stopped) = parse_state(t[1]).ok_or_else(|| {
                    format!("`{cmd}`: unknown state `{}` (landed, levitated, spinning, dropped, coast-down, e-stop, stopped, ready, or speed <rpm>)", t[1])
                })?;
                Step::WaitState {
                    state,
                    stopped,
                    within_s: within(&t[2..])?,
                }
            }
            w if KNOWN.contains(&w) => {
                return Err(format!("`{cmd}`: wrong number of arguments for `{w}`"))
            }
            w => {
                return Err(format!(
                    "`{cmd}`: unknown command `{w}` ({})",
                    KNOWN.join(", ")
                ))
            }
        };
        out.push(step);
    }
    Ok(out)
}

/// What the controller answered.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub accepted: bool,
    pub text: String,
    pub ack: OperatorAckMsg,
}

/// What a host (the console) hangs on an operator node.
pub struct Hooks {
    /// Sees every message the node decodes.
    pub tap: Box<dyn FnMut(&Message)>,
    /// Asked while waiting or sleeping: `true` ends the wait with [`CANCELLED`].
    pub cancel: Box<dyn Fn() -> bool>,
}

/// The error of a wait that [`Hooks::cancel`] ended.
pub const CANCELLED: &str = "cancelled";

/// Frames handled at most before a wait looks at its clock again.
const DRAIN_MAX: usize = 4096;

/// An operator node.
pub struct Operator<B: Bus> {
    bus: B,
    enc: Encoder,
    dec: Decoder,
    frames: Frames,
    node: u8,
    seq: u8,
    /// The controller's last heartbeat.
    pub status: Option<StatusMsg>,
    /// Alarms seen (raised flags, latched, cycle).
    pub alarms: Vec<rig_io::message::AlarmMsg>,
    /// Seen a coast-down since the last `wait stopped`.
    coasted: bool,
    /// The last accepted `spin` setpoint of this node, rad/s.
    last_spin_rad_s: Option<f64>,
    /// The speed setpoint in the controller's last command frame, rad/s.
    controller_setpoint_rad_s: Option<f64>,
    hooks: Option<Hooks>,
    /// Heartbeats received.
    beats: u64,
    /// The controller's last bus health (SocketCAN links), and how many came.
    pub bus_health: Option<BusHealthMsg>,
    bus_beats: u64,
    /// The controller's `[controller]` as this node knows it: the rig's (`--rig`) with
    /// every change the controller accepted from it (`gains save`).
    config: Option<amb_controller::ControllerConfig>,
    /// The last tuning answer for this node.
    tune_answer: Option<TuneAnswerMsg>,
}

impl<B: Bus> Operator<B> {
    pub fn new(bus: B, shape: Shape, node: u8) -> Operator<B> {
        // A session's sequence numbers start where the process id puts them, so that a
        // new console is unlikely to repeat the previous one's last frame exactly (the
        // controller drops a frame whose counter and payload both repeat).
        let seq = (std::process::id() % 251) as u8;
        Operator {
            bus,
            enc: Encoder::new(shape),
            dec: Decoder::new(shape),
            frames: Frames::new(),
            node,
            seq,
            status: None,
            alarms: Vec::new(),
            coasted: false,
            last_spin_rad_s: None,
            controller_setpoint_rad_s: None,
            hooks: None,
            beats: 0,
            bus_health: None,
            bus_beats: 0,
            config: None,
            tune_answer: None,
        }
    }

    /// Hang a tap and a cancel check on this node.
    pub fn set_hooks(&mut self, hooks: Hooks) {
        self.hooks = Some(hooks);
    }

    /// This node's number.
    pub fn node(&self) -> u8 {
        self.node
    }

    /// The bus' name.
    pub fn bus_name(&self) -> &str {
        self.bus.name()
    }

    fn cancelled(&self) -> bool {
        self.hooks.as_ref().is_some_and(|h| (h.cancel)())
    }

    /// One decoded frame; returns the ack for `seq` if it is one.
    fn handle(&mut self, f: &rig_io::Frame, seq: Option<u8>) -> Option<OperatorAckMsg> {
        let Ok(Some(m)) = self.dec.decode(f) else {
            return None;
        };
        if let Some(h) = &mut self.hooks {
            (h.tap)(&m);
        }
        match m {
            Message::Status(s) => {
                if matches!(
                    convert::state_from_code(s.state),
                    Some(State::CoastDown | State::Dropped)
                ) {
                    self.coasted = true;
                }
                self.status = Some(s);
                self.beats += 1;
            }
            Message::Command(c) => self.controller_setpoint_rad_s = Some(c.speed_setpoint_rad_s),
            Message::BusHealth(b) => {
                self.bus_health = Some(b);
                self.bus_beats += 1;
            }
            Message::Alarm(a) => {
                // Bounded: a long session keeps the latest alarms.
                if self.alarms.len() >= 256 {
                    self.alarms.remove(0);
                }
                self.alarms.push(a)
            }
            Message::OperatorAck(a) if a.dest_node == self.node && Some(a.sequence) == seq => {
                return Some(a);
            }
            Message::TuneAnswer(a) if a.dest_node == self.node => self.tune_answer = Some(a),
            _ => {}
        }
        None
    }

    /// Receive for up to `wait`: drain what the bus holds, then sleep for a
    /// millisecond (never spin); returns an ack if one for `seq` came.
    fn pump(&mut self, wait: Duration, seq: Option<u8>) -> Result<Option<OperatorAckMsg>, String> {
        let deadline = Instant::now() + wait;
        loop {
            for _ in 0..DRAIN_MAX {
                let Some(f) = self.bus.recv(None).map_err(|e| e.to_string())? else {
                    break;
                };
                if let Some(a) = self.handle(&f, seq) {
                    return Ok(Some(a));
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            std::thread::sleep((deadline - now).min(Duration::from_millis(1)));
        }
    }

    /// Listen for `wait` (what the tap sees, heartbeats, alarms) without a command.
    pub fn listen(&mut self, wait: Duration) -> Result<(), String> {
        self.pump(wait, None).map(|_| ())
    }

    /// The controller's `[controller]` this node starts from (`gains save`).
    pub fn set_config(&mut self, c: amb_controller::ControllerConfig) {
        self.config = Some(c);
    }

    /// Send a live change and wait (up to `timeout`: the controller judges it with
    /// its linear closed loop, 0.1–1 s) for the verdict.
    pub fn tune(
        &mut self,
        c: &amb_controller::tuning::Change,
        timeout: Duration,
    ) -> Result<(bool, String), String> {
        if self.status.is_none() {
            self.wait_for(timeout, |_, _| true)
                .map_err(|e| format!("{c}: {e}"))?;
        }
        self.seq = self.seq.wrapping_add(1);
        let m = rig_io::message::TuneRequestMsg {
            source_node: self.node,
            sequence: self.seq,
            change: convert::tune_change_msg(c),
        };
        self.tune_answer = None;
        self.enc.encode(&Message::TuneRequest(m), &mut self.frames);
        for f in self.frames.iter() {
            self.bus.send(f).map_err(|e| e.to_string())?;
        }
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if self.cancelled() {
                return Err(CANCELLED.into());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            self.pump(left.min(Duration::from_millis(20)), None)?;
            if let Some(a) = self.tune_answer.filter(|a| a.sequence == self.seq) {
                let accepted = a.result == convert::TUNE_ACCEPTED;
                if accepted {
                    if let Some(cfg) = &self.config {
                        // The controller accepted it on the same configuration, unless
                        // another node changed it: then this node's copy is stale.
                        self.config = c.apply(cfg).ok();
                    }
                }
                return Ok((accepted, convert::tune_result_name(a.result).to_string()));
            }
        }
        Err(format!(
            "{c}: no answer from the controller on {} within {:.1} s",
            self.bus.name(),
            timeout.as_secs_f64()
        ))
    }

    /// Send a command and wait (up to `timeout`) for its acknowledgement.
    pub fn command(&mut self, c: OperatorCommand, timeout: Duration) -> Result<Answer, String> {
        if self.status.is_none() {
            // A frame sent before the controller listens is lost: wait for its heartbeat.
            self.wait_for(timeout, |_, _| true)
                .map_err(|e| format!("{}: {e}", command_text(&c)))?;
        }
        self.seq = self.seq.wrapping_add(1);
        let m = convert::operator_msg(&c, self.node, self.seq);
        self.enc
            .encode(&Message::OperatorCommand(m), &mut self.frames);
        for f in self.frames.iter() {
            self.bus.send(f).map_err(|e| e.to_string())?;
        }
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            let left = deadline.saturating_duration_since(Instant::now());
            if let Some(a) = self.pump(left.min(Duration::from_millis(50)), Some(self.seq))? {
                let accepted = a.result == convert::RESULT_ACCEPTED;
                let text = match a.result {
                    convert::RESULT_ACCEPTED => "accepted".to_string(),
                    convert::RESULT_REFUSED => {
                        format!(
                            "refused: {}",
                            convert::reason_text(a.reason, a.value_a, a.value_b)
                        )
                    }
                    convert::RESULT_NOT_OPERATOR => format!(
                        "refused: node {} is not the controller's operator node",
                        self.node
                    ),
                    _ => "refused: the controller could not read the command".to_string(),
                };
                return Ok(Answer {
                    accepted,
                    text,
                    ack: a,
                });
            }
        }
        Err(format!(
            "{}: no answer from the controller on {} within {:.1} s",
            command_text(&c),
            self.bus.name(),
            timeout.as_secs_f64()
        ))
    }

    /// Wait for a heartbeat that satisfies `ok`.
    pub fn wait_for(
        &mut self,
        within: Duration,
        mut ok: impl FnMut(&StatusMsg, bool) -> bool,
    ) -> Result<StatusMsg, String> {
        let deadline = Instant::now() + within;
        loop {
            if let Some(s) = self.status {
                if ok(&s, self.coasted) {
                    return Ok(s);
                }
            }
            if self.cancelled() {
                return Err(CANCELLED.into());
            }
            if Instant::now() >= deadline {
                return Err(match self.status {
                    Some(s) => format!(
                        "timed out after {:.1} s in state {} at {:.0} rpm",
                        within.as_secs_f64(),
                        code_text(s.state),
                        s.speed_rad_s / RPM
                    ),
                    None => format!(
                        "timed out after {:.1} s: no status from a controller on {}",
                        within.as_secs_f64(),
                        self.bus.name()
                    ),
                });
            }
            self.pump(Duration::from_millis(20), None)?;
        }
    }

    /// A heartbeat sent after this call began (not one from before the last command
    /// took effect).
    pub fn fresh_status(&mut self, within: Duration) -> Result<StatusMsg, String> {
        let n0 = self.beats;
        let deadline = Instant::now() + within;
        loop {
            if let (Some(s), true) = (self.status, self.beats > n0) {
                return Ok(s);
            }
            if Instant::now() >= deadline {
                return Err(format!(
                    "no status from a controller on {} within {:.1} s",
                    self.bus.name(),
                    within.as_secs_f64()
                ));
            }
            self.pump(Duration::from_millis(5), None)?;
        }
    }

    /// Run a parsed script, printing one line per step to `log`. Stops at the first
    /// refusal or timeout (the error says which step).
    pub fn run(&mut self, steps: &[Step], log: &mut dyn std::io::Write) -> Result<(), String> {
        for (i, s) in steps.iter().enumerate() {
            match self.run_step(i, s) {
                Ok(line) => {
                    let _ = writeln!(log, "[{i}] {line}");
                }
                Err(StepError::Refused(l)) => {
                    let _ = writeln!(log, "[{i}] {l}");
                    return Err(format!("step {i}: {l}"));
                }
                Err(StepError::Failed(e)) => return Err(e),
            }
        }
        Ok(())
    }

    /// Run step `i` of a script: the line it reports, or why it failed.
    pub fn run_step(&mut self, i: usize, s: &Step) -> Result<String, StepError> {
        Ok(match s {
            Step::Command(c) => {
                let a = self.command(*c, Duration::from_secs(5))?;
                let l = format!("{}: {}", command_text(c), a.text);
                if !a.accepted {
                    return Err(StepError::Refused(l));
                }
                match c {
                    OperatorCommand::Drop { .. } => self.coasted = true,
                    OperatorCommand::Spin { speed_rad_s } => {
                        self.last_spin_rad_s = Some(*speed_rad_s)
                    }
                    _ => {}
                }
                l
            }
            Step::Status => {
                let b0 = self.bus_beats;
                let st = self.fresh_status(Duration::from_secs(2))?;
                // The bus health follows its heartbeat (on links that report it).
                if self.bus_health.is_some() {
                    let deadline = Instant::now() + Duration::from_millis(100);
                    while self.bus_beats == b0 && Instant::now() < deadline {
                        self.pump(Duration::from_millis(5), None)?;
                    }
                }
                let bus = self
                    .bus_health
                    .map(|b| format!("; bus: {}", convert::bus_health_text(&b, self.bus.name())))
                    .unwrap_or_default();
                format!(
                    "status: {}{}, {:.0} rpm, alarms {}, drops {}{}{bus}",
                    code_text(st.state),
                    if st.armed { " (armed)" } else { "" },
                    st.speed_rad_s / RPM,
                    amb_controller::AlarmFlags(st.alarms),
                    st.drop_counter,
                    if st.recorder_fault {
                        ", RECORDER FAULT (samples lost or not written)"
                    } else {
                        ""
                    }
                )
            }
            Step::WaitState {
                state,
                stopped,
                within_s,
            } => {
                let want = convert::state_code(*state);
                // `stopped`: landed after this script's drop or a coast-down.
                let stopped = *stopped;
                let st = self
                    .wait_for(Duration::from_secs_f64(*within_s), |s, coasted| {
                        s.state == want && (!stopped || coasted)
                    })
                    .map_err(|e| {
                        let what = if stopped {
                            "stopped"
                        } else {
                            state_text(*state)
                        };
                        format!("step {i}: wait {what}: {e}")
                    })?;
                if stopped {
                    self.coasted = false;
                }
                let what = if stopped {
                    "stopped"
                } else {
                    state_text(*state)
                };
                format!("reached {what} at {:.0} rpm", st.speed_rad_s / RPM)
            }
            Step::WaitSpeed { rpm, within_s } => {
                let target = match rpm {
                    Some(r) => r * RPM,
                    None => self
                        .last_spin_rad_s
                        .or(self.controller_setpoint_rad_s)
                        .ok_or_else(|| {
                            format!(
                                "step {i}: wait speed: no speed setpoint known yet (`spin <rpm>` first, or `wait speed <rpm>`)"
                            )
                        })?,
                };
                let tol = (0.01 * target.abs()).max(10.0 * RPM);
                let st = self
                    .wait_for(Duration::from_secs_f64(*within_s), |s, _| {
                        (s.speed_rad_s.abs() - target.abs()).abs() <= tol
                    })
                    .map_err(|e| format!("step {i}: wait speed {:.0}: {e}", target / RPM))?;
                format!("speed {:.0} rpm", st.speed_rad_s / RPM)
            }
            Step::WaitReady { within_s } => {
                let st = self
                    .wait_for(Duration::from_secs_f64(*within_s), |s, _| s.cycle > 0)
                    .map_err(|e| format!("step {i}: wait ready: {e}"))?;
                format!("controller ready at cycle {}", st.cycle)
            }
            Step::Tune(c) => {
                let (accepted, text) = self.tune(c, Duration::from_secs(30))?;
                let l = format!("{c}: {text}");
                if !accepted {
                    return Err(StepError::Refused(l));
                }
                l
            }
            Step::GainsSave(path) => {
                let cfg = self.config.as_ref().ok_or_else(|| {
                    format!("step {i}: gains save: the controller's configuration is not known here (give the rig file with --rig)")
                })?;
                crate::tuning::save_gains(cfg, path)
                    .map_err(|e| format!("step {i}: gains save: {e}"))?;
                format!("gains saved to {}", path.display())
            }
            Step::Sleep(s) => {
                let end = Instant::now() + Duration::from_secs_f64(*s);
                while Instant::now() < end {
                    if self.cancelled() {
                        return Err(StepError::Failed(CANCELLED.into()));
                    }
                    self.pump(Duration::from_millis(20), None)?;
                }
                format!("slept {s} s")
            }
        })
    }
}

/// Why a step did not complete.
#[derive(Debug, Clone, PartialEq)]
pub enum StepError {
    /// The controller refused the command: the line with its reason.
    Refused(String),
    /// A wait timed out or was cancelled, no answer came, or the bus failed.
    Failed(String),
}

impl From<String> for StepError {
    fn from(e: String) -> StepError {
        StepError::Failed(e)
    }
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::Refused(s) | StepError::Failed(s) => f.write_str(s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_changes_and_gains_save_parse_and_bad_ones_name_the_word() {
        use amb_controller::tuning::Change;
        let s =
            parse_script("gain 2 kp 1.2e4; filter 2 0 frequency_hz 900; gains save /tmp/g.toml")
                .unwrap();
        assert_eq!(
            s,
            vec![
                Step::Tune(Change::parse("gain 2 kp 12000").unwrap()),
                Step::Tune(Change::parse("filter 2 0 frequency_hz 900").unwrap()),
                Step::GainsSave("/tmp/g.toml".into()),
            ]
        );
        let e = parse_script("gain 2 kq 1").unwrap_err();
        assert!(e.contains("unknown gain `kq`"), "{e}");
        let e = parse_script("filter 2 0 frequency_hz inf").unwrap_err();
        assert!(e.contains("not finite"), "{e}");
        let e = parse_script("gains load x").unwrap_err();
        assert!(e.contains("gains save <file>"), "{e}");
    }

    #[test]
    fn scripts_parse_and_errors_name_the_command() {
        let s = parse_script("arm; levitate; wait levitated within 5; spin 20000; wait speed 20000; drop amb 1 x; brake 10; wait stopped").unwrap();
        assert_eq!(s.len(), 8);
        assert_eq!(
            s[5],
            Step::Command(OperatorCommand::Drop {
                pattern: DropPattern::OneAxisOneAmb {
                    amb: 1,
                    axis: BearingAxis::X
                }
            })
        );
        assert_eq!(
            parse_script("wait ready within 4").unwrap(),
            vec![Step::WaitReady { within_s: 4.0 }]
        );
        // The script: `wait speed` alone is the last spin setpoint.
        let s = parse_script(
            "levitate; wait levitated; spin 20000; wait speed; drop all; wait stopped",
        )
        .unwrap();
        assert_eq!(
            s[3],
            Step::WaitSpeed {
                rpm: None,
                within_s: 120.0
            }
        );
        assert_eq!(
            parse_script("wait speed; wait speed within 9; wait speed 300 within 2").unwrap(),
            vec![
                Step::WaitSpeed {
                    rpm: None,
                    within_s: 120.0
                },
                Step::WaitSpeed {
                    rpm: None,
                    within_s: 9.0
                },
                Step::WaitSpeed {
                    rpm: Some(300.0),
                    within_s: 2.0
                },
            ]
        );
        for (bad, word) in [
            ("wait ready within 0", "positive"),
            ("spin", "spin"),
            ("spin fast", "fast"),
            ("drop amb 0 z", "axis `z`"),
            ("wait floating", "floating"),
            ("wait landed within -1", "positive"),
            ("fly", "unknown command `fly`"),
            ("levitate now", "wrong number of arguments for `levitate`"),
            ("wait speed fast", "`fast` is not a number"),
        ] {
            let e = parse_script(bad).unwrap_err();
            assert!(e.contains(word), "{bad}: {e}");
        }
    }
}
