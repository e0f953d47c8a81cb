//! Operator commands in a record (`/amb/commands`): JSON that a person reads
//! (`{"command":"spin","value":2094.4,…}`) and that `amb replay --controller` turns back
//! into the exact command the controller received; live tuning changes in a record
//! (`/amb/tuning`, [`TuneRecord`]): the change in the operator's words, which read back
//! to the same bits, and its verdict.

use amb_controller::{BearingAxis, DropPattern, OperatorCommand};
use serde::{Deserialize, Serialize};

/// One received command as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandRecord {
    pub t_s: f64,
    pub cycle: u64,
    /// `arm`, `levitate`, `spin`, `drop`, `brake`, `coast`, `estop`, `reset`.
    pub command: String,
    /// Spin: speed, rad/s; brake: seconds to rest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// Drop: `all`, `axis`, `amb`, `amb-axis`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pattern: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amb: Option<u64>,
    /// `x` or `y`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<String>,
    pub accepted: bool,
}

pub const COMMAND_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"command":{"type":"string"},"value":{"type":"number"},"pattern":{"type":"string"},"amb":{"type":"integer"},"axis":{"type":"string"},"accepted":{"type":"boolean"}},"required":["t_s","cycle","command","accepted"]}"#;

/// One live tuning change as recorded (`/amb/tuning`, always JSON): the cycle it took
/// effect in (accepted) or was refused in, the change in the operator's words
/// (`gain 2 kp 12000.0`; its value prints as the shortest decimal that reads back to
/// the same f64), the verdict and its reason code and words.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneRecord {
    pub t_s: f64,
    pub cycle: u64,
    pub change: String,
    pub accepted: bool,
    /// `convert::TUNE_*` (0 accepted).
    pub code: u8,
    pub result: String,
}

pub const TUNE_SCHEMA: &str = r#"{"title":"amb_hil.TuneChange","type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"change":{"type":"string"},"accepted":{"type":"boolean"},"code":{"type":"integer"},"result":{"type":"string"}},"required":["t_s","cycle","change","accepted","code","result"]}"#;

impl TuneRecord {
    pub fn new(t_s: f64, cycle: u64, e: &super::sample::TuneEvent) -> TuneRecord {
        TuneRecord {
            t_s,
            cycle,
            change: e.change.to_string(),
            accepted: e.accepted,
            code: e.code,
            result: crate::convert::tune_result_name(e.code).to_string(),
        }
    }

    /// The change back, exactly; the error names the record's cycle.
    pub fn change(&self) -> Result<amb_controller::tuning::Change, String> {
        amb_controller::tuning::Change::parse(&self.change)
            .map_err(|e| format!("tuning change at cycle {}: {e}", self.cycle))
    }
}

/// The excitation at the summing point (`/amb/excitation`, always JSON), one message
/// per recorded cycle while it runs: the value added (E) and the axis's output after
/// it (V_out, the commanded current), the two signals ISO 14839-3 forms S from; the
/// first also carries the whole spec (`start`), so that `amb replay --controller`
/// starts the same excitation at the same cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExcitationRecord {
    pub t_s: f64,
    pub cycle: u64,
    pub axis: u8,
    /// E this cycle, A (absent on a start whose first value was not recorded).
    pub excitation_a: Option<f64>,
    /// V_out this cycle, A.
    pub output_a: Option<f64>,
    pub start: Option<amb_controller::excitation::ExcitationSpec>,
}

pub const EXCITATION_SCHEMA: &str = r#"{"title":"amb_hil.Excitation","type":"object","properties":{"t_s":{"type":"number"},"cycle":{"type":"integer"},"axis":{"type":"integer"},"excitation_a":{"type":["number","null"]},"output_a":{"type":["number","null"]},"start":{"type":["object","null"]}},"required":["t_s","cycle","axis"]}"#;

fn axis_name(a: BearingAxis) -> String {
    match a {
        BearingAxis::X => "x".into(),
        BearingAxis::Y => "y".into(),
    }
}

impl CommandRecord {
    pub fn new(t_s: f64, cycle: u64, c: OperatorCommand, accepted: bool) -> CommandRecord {
        let mut r = CommandRecord {
            t_s,
            cycle,
            command: String::new(),
            value: None,
            pattern: None,
            amb: None,
            axis: None,
            accepted,
        };
        r.command = match c {
            OperatorCommand::Arm => "arm",
            OperatorCommand::Levitate => "levitate",
            OperatorCommand::Spin { speed_rad_s } => {
                r.value = Some(speed_rad_s);
                "spin"
            }
            OperatorCommand::Drop { pattern } => {
                let (p, amb, axis) = match pattern {
                    DropPattern::AllAxes => ("all", None, None),
                    DropPattern::OneAxisBothAmbs { axis } => ("axis", None, Some(axis)),
                    DropPattern::OneAmb { amb } => ("amb", Some(amb), None),
                    DropPattern::OneAxisOneAmb { amb, axis } => ("amb-axis", Some(amb), Some(axis)),
                };
                r.pattern = Some(p.into());
                r.amb = amb.map(|a| a as u64);
                r.axis = axis.map(axis_name);
                "drop"
            }
            OperatorCommand::Brake { seconds_to_rest } => {
                r.value = seconds_to_rest;
                "brake"
            }
            OperatorCommand::Coast => "coast",
            OperatorCommand::EStop => "estop",
            OperatorCommand::Reset => "reset",
        }
        .into();
        r
    }

    /// The command back; the error names what is wrong with the record.
    pub fn command(&self) -> Result<OperatorCommand, String> {
        let value = |what: &str| {
            self.value
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{} at cycle {}: {what} missing", self.command, self.cycle))
        };
        let axis = || match self.axis.as_deref() {
            Some("x") => Ok(BearingAxis::X),
            Some("y") => Ok(BearingAxis::Y),
            other => Err(format!(
                "drop at cycle {}: axis {other:?} (x or y)",
                self.cycle
            )),
        };
        let amb = || {
            self.amb
                .filter(|a| *a < 64)
                .map(|a| a as usize)
                .ok_or_else(|| format!("drop at cycle {}: AMB index missing", self.cycle))
        };
        Ok(match self.command.as_str() {
            "arm" => OperatorCommand::Arm,
            "levitate" => OperatorCommand::Levitate,
            "spin" => OperatorCommand::Spin {
                speed_rad_s: value("speed")?,
            },
            "drop" => OperatorCommand::Drop {
                pattern: match self.pattern.as_deref() {
                    Some("all") => DropPattern::AllAxes,
                    Some("axis") => DropPattern::OneAxisBothAmbs { axis: axis()? },
                    Some("amb") => DropPattern::OneAmb { amb: amb()? },
                    Some("amb-axis") => DropPattern::OneAxisOneAmb {
                        amb: amb()?,
                        axis: axis()?,
                    },
                    other => {
                        return Err(format!(
                            "drop at cycle {}: pattern {other:?} (all, axis, amb, amb-axis)",
                            self.cycle
                        ))
                    }
                },
            },
            "brake" => OperatorCommand::Brake {
                seconds_to_rest: self.value,
            },
            "coast" => OperatorCommand::Coast,
            "estop" => OperatorCommand::EStop,
            "reset" => OperatorCommand::Reset,
            other => return Err(format!("cycle {}: unknown command `{other}`", self.cycle)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_round_trips_exactly() {
        for c in [
            OperatorCommand::Arm,
            OperatorCommand::Levitate,
            OperatorCommand::Spin {
                speed_rad_s: 2_094.395_102_393_195_3,
            },
            OperatorCommand::Drop {
                pattern: DropPattern::OneAxisOneAmb {
                    amb: 1,
                    axis: BearingAxis::Y,
                },
            },
            OperatorCommand::Drop {
                pattern: DropPattern::OneAxisBothAmbs {
                    axis: BearingAxis::X,
                },
            },
            OperatorCommand::Drop {
                pattern: DropPattern::OneAmb { amb: 0 },
            },
            OperatorCommand::Drop {
                pattern: DropPattern::AllAxes,
            },
            OperatorCommand::Brake {
                seconds_to_rest: Some(12.5),
            },
            OperatorCommand::Brake {
                seconds_to_rest: None,
            },
            OperatorCommand::Coast,
            OperatorCommand::EStop,
            OperatorCommand::Reset,
        ] {
            let j = serde_json::to_string(&CommandRecord::new(1.0, 7, c, true)).unwrap();
            let r: CommandRecord = serde_json::from_str(&j).unwrap();
            assert_eq!(r.command().unwrap(), c, "{j}");
        }
        let bad: CommandRecord = serde_json::from_str(
            r#"{"t_s":0,"cycle":3,"command":"drop","pattern":"amb-axis","amb":0,"axis":"z","accepted":true}"#,
        )
        .unwrap();
        assert!(bad.command().unwrap_err().contains("axis"));
    }

    #[test]
    fn a_tuning_change_round_trips_to_the_bit() {
        use amb_controller::tuning::Change;
        let mut c = Change::parse("filter 2 0 frequency_hz 900").unwrap();
        c.value = 900.0 + 1.0 / 3.0;
        let e = crate::recorder::sample::TuneEvent {
            change: c,
            accepted: false,
            code: crate::convert::TUNE_ZONE_D,
        };
        let j = serde_json::to_string(&TuneRecord::new(0.5, 5000, &e)).unwrap();
        let r: TuneRecord = serde_json::from_str(&j).unwrap();
        let back = r.change().unwrap();
        assert_eq!(back.value.to_bits(), c.value.to_bits(), "{j}");
        assert_eq!(back, c);
        assert!(r.result.contains("zone D"), "{j}");
    }
}
