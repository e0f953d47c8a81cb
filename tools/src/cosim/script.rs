//! The scenario's steps as a runner that lives next to a controller: after each cycle
//! it checks the next step's trigger; before the next controller step it sends what
//! fired. The in-process closed loop and the `amb controller` process use the same
//! runner, so both fire every step in the same cycle.

use super::scenario::{Action, OnRefusal, Scenario, StepConfig};
use amb_controller::tuning::Change;
use amb_controller::{Command, Controller};

use amb_units::RAD_S_PER_RPM as RPM;

/// Something the scenario did in a cycle (for the events channel and the summary).
#[derive(Debug, Clone, PartialEq)]
pub struct Note {
    pub t_s: f64,
    /// `scenario-step` (accepted), `scenario-refused`, `scenario-end`.
    pub kind: &'static str,
    pub text: String,
}

/// One fired scenario step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    pub index: usize,
    pub what: String,
    pub t_s: f64,
    /// `None` if accepted, else the refusal.
    pub refused: Option<String>,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// The requested time was reached.
    Until,
    /// A scenario step `end` fired.
    ScenarioEnd,
    /// `scenario.duration_s` reached.
    Duration,
    /// A command was refused and `on_refusal = "stop"`.
    Refused,
}

impl RunEnd {
    pub fn describe(self) -> &'static str {
        match self {
            RunEnd::Until => "requested time reached",
            RunEnd::ScenarioEnd => "scenario step `end`",
            RunEnd::Duration => "scenario duration reached",
            RunEnd::Refused => "a command was refused (on_refusal = \"stop\")",
        }
    }
}

/// The scenario's steps and how far they have got.
#[derive(Debug, Clone)]
pub struct Script {
    steps: Vec<StepConfig>,
    next: usize,
    /// When the next step's conditions first held.
    since_s: Option<f64>,
    on_refusal: OnRefusal,
    dt: f64,
    /// Steps that fired in the last cycle, for the next controller step.
    pending: Vec<(usize, Action)>,
}

impl Script {
    pub fn new(sc: &Scenario, loop_rate_hz: f64) -> Script {
        Script {
            steps: sc.steps.clone(),
            next: 0,
            since_s: None,
            on_refusal: sc.scenario.on_refusal,
            dt: 1.0 / loop_rate_hz,
            pending: Vec::with_capacity(4),
        }
    }

    /// Steps not fired yet.
    pub fn unfired(&self) -> usize {
        self.steps.len() - self.next
    }

    /// After a cycle: check the next step's trigger against the command and the
    /// measured speed of the sample it answered; queue the step when it fires.
    pub fn advance(&mut self, cmd: &Command, measured_speed_rad_s: f64) {
        let Some(step) = self.steps.get(self.next) else {
            return;
        };
        let t = cmd.time_s;
        let w = measured_speed_rad_s.abs();
        let at = &step.at;
        let holds = at.time_s.is_none_or(|ts| t + 0.5 * self.dt >= ts)
            && at.state.is_none_or(|s| s.state() == cmd.state)
            && at.speed_above_rpm.is_none_or(|v| w >= v * RPM)
            && at.speed_below_rpm.is_none_or(|v| w <= v * RPM);
        if holds && self.since_s.is_none() {
            self.since_s = Some(t);
        }
        if let Some(since) = self.since_s {
            if t + 0.5 * self.dt >= since + at.after_s {
                let i = self.next;
                self.pending.push((i, step.action()));
                self.next += 1;
                self.since_s = None;
            }
        }
    }

    /// Before a controller step at time `t`: send the queued commands; a live change
    /// goes to `tune` (which judges and installs it, `Some(reason)` when refused).
    /// Records what happened in `notes` and `steps`; returns how the run ends, if it
    /// does.
    pub fn apply(
        &mut self,
        controller: &mut Controller,
        t: f64,
        notes: &mut Vec<Note>,
        steps: &mut Vec<StepRecord>,
        tune: &mut dyn FnMut(&mut Controller, &Change) -> Option<String>,
    ) -> Option<RunEnd> {
        let mut end = None;
        for k in 0..self.pending.len() {
            let (i, action) = self.pending[k];
            let what = self.steps[i].describe();
            match action {
                Action::End => {
                    steps.push(StepRecord {
                        index: i,
                        what: what.clone(),
                        t_s: t,
                        refused: None,
                    });
                    notes.push(Note {
                        t_s: t,
                        kind: "scenario-end",
                        text: format!("step {i}: end"),
                    });
                    end = Some(RunEnd::ScenarioEnd);
                }
                Action::Command(_) | Action::Tune(_) => {
                    let refused = match action {
                        Action::Command(c) => controller.command(c).err().map(|e| e.to_string()),
                        Action::Tune(ch) => tune(controller, &ch),
                        Action::End => None,
                    };
                    notes.push(Note {
                        t_s: t,
                        kind: if refused.is_some() {
                            "scenario-refused"
                        } else {
                            "scenario-step"
                        },
                        text: match &refused {
                            Some(e) => format!("step {i}: {what}: {e}"),
                            None => format!("step {i}: {what}"),
                        },
                    });
                    if refused.is_some() && self.on_refusal == OnRefusal::Stop {
                        end = Some(RunEnd::Refused);
                    }
                    steps.push(StepRecord {
                        index: i,
                        what,
                        t_s: t,
                        refused,
                    });
                }
            }
        }
        self.pending.clear();
        end
    }
}
