//! The scenario file (`configs/scenarios/*.toml`): a timed list of operator commands
//! for a closed-loop run, plus what the run starts from.
//!
//! ```toml
//! [scenario]
//! name = "expander-drop-patterns"
//! rig = "expander"                 # must equal `[rig] name` of the rig file
//! duration_s = 90.0                # hard end of the run (simulated), s
//! seed = 0                         # optional: overrides `[rig] seed` (sensor noise)
//! log_rate_hz = 2000.0             # optional, default 2000: MCAP sample rate, divides the loop rate
//! on_refusal = "stop"              # optional: "stop" (default) or "continue"
//!
//! [initial]                        # optional: rotor at t = 0 (amplifiers off)
//! position_m = [0.0, -0.09e-3]     # relative to the backup-bearing centres, plant frame (default centre)
//! velocity_m_s = [0.0, 0.0]        # default at rest (000_… section 7 releases it with v0)
//! speed_rpm = 0.0                  # default 0
//!
//! [drive.speed_controller]         # optional: the drive's speed loop when the rig file has none
//! kp_n_m_s = 0.5                   #   (same keys as the rig's [drive.speed_controller]; overrides it)
//! ki_n_m = 5.0
//! torque_limit_n_m = 40.0
//! [drive.brake]                    # optional: replaces the rig's [drive.brake] (same keys)
//!
//! [[steps]]                        # fired in order, each once
//! at = { time_s = 0.3 }            # trigger (all given conditions at once, then after_s)
//! do = "arm"
//! [[steps]]
//! do = "levitate"                  # no `at`: as soon as the previous step has fired
//! [[steps]]
//! at = { state = "levitated", after_s = 0.2 }
//! do = "spin"
//! speed_rpm = 30000.0
//! [[steps]]
//! at = { speed_above_rpm = 29900.0, after_s = 0.5 }
//! do = "drop"
//! pattern = { kind = "one-axis-one-amb", amb = 0, axis = "x" }
//! [[steps]]
//! at = { state = "landed" }
//! do = "end"
//! ```
//!
//! Trigger keys (all optional, checked every cycle once the previous step has fired):
//! `time_s` (simulated time reached), `state` (controller state: `landed`,
//! `levitating`, `levitated`, `spinning`, `dropped`, `coast-down`, `e-stop`),
//! `speed_above_rpm` / `speed_below_rpm` (|measured speed|), `after_s` (delay from the
//! moment the conditions first hold). Actions (`do`): `arm`, `levitate`,
//! `spin` (`speed_rpm`), `drop` (`pattern`, the supervisor's drop pattern),
//! `brake` (optional `seconds_to_rest`), `coast`, `estop`, `reset`, `end` (ends the run),
//! and live changes in the operator's words: `gain AXIS NAME VALUE` (`do = "gain 2 kp
//! 1.2e4"`; kp, ki, kd, derivative_filter_s, setpoint_weight_p, setpoint_weight_d, SI
//! as in `[controller]`) and `filter AXIS SECTION NAME VALUE` (`do = "filter 2 0
//! frequency_hz 900"`), judged by the linear closed loop when they fire (see
//! `crate::tuning`; a refusal is a refused step).
//!
//! Why a separate file and not `[controller.scenario]`: that section scripts a single
//! drop inside the supervisor (it is what a rig's controller would run on its own); a
//! scenario drives the whole test campaign from outside, exactly as an operator would,
//! so every command goes through the supervisor's checks and can be refused.

use amb_controller::tuning::Change;
use amb_controller::{DropPattern, OperatorCommand, State};
use plant_model::config::{BrakeConfig, SpeedControllerConfig};
use serde::Deserialize;
use std::path::Path;

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub scenario: ScenarioInfo,
    #[serde(default)]
    pub initial: InitialConfig,
    #[serde(default)]
    pub drive: DriveOverride,
    #[serde(default)]
    pub steps: Vec<StepConfig>,
}

/// `[scenario]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioInfo {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// The rig this scenario is written for (`[rig] name`).
    pub rig: String,
    /// Hard end of the run, simulated s.
    pub duration_s: f64,
    /// Sensor-noise seed; the rig's `[rig] seed` when absent.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Rate of the periodic MCAP channels, Hz; must divide the loop rate.
    #[serde(default = "default_log_rate_hz")]
    pub log_rate_hz: f64,
    #[serde(default)]
    pub on_refusal: OnRefusal,
}

/// 2 kHz: above the 1750 Hz logging rate of 003_… that the severity analysis needs,
/// a fifth of the 10 kHz loop (a 90 s campaign stays a few tens of MB).
pub fn default_log_rate_hz() -> f64 {
    2000.0
}

/// What a refused command does to the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnRefusal {
    /// End the run at the refusal (the summary says which step and why).
    #[default]
    Stop,
    /// Record it and go on with the next step.
    Continue,
}

/// `[initial]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// Rotor position relative to the backup-bearing centres, plant frame, m.
    #[serde(default)]
    pub position_m: [f64; 2],
    /// Rotor velocity in the bearing planes, m/s: a rotor released in motion, as the
    /// drop simulations of 000_… section 7 start (v0 in backward-whirl direction).
    #[serde(default)]
    pub velocity_m_s: [f64; 2],
    #[serde(default)]
    pub speed_rpm: f64,
}

impl Default for InitialConfig {
    fn default() -> Self {
        InitialConfig {
            position_m: [0.0; 2],
            velocity_m_s: [0.0; 2],
            speed_rpm: 0.0,
        }
    }
}

/// `[drive]`: replaces parts of the rig's `[drive]` for this run.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveOverride {
    #[serde(default)]
    pub speed_controller: Option<SpeedControllerCfg>,
    #[serde(default)]
    pub brake: Option<BrakeCfg>,
}

/// The rig schema's `[drive.speed_controller]` (same keys).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedControllerCfg {
    pub kp_n_m_s: f64,
    pub ki_n_m: f64,
    pub torque_limit_n_m: f64,
}

/// The rig schema's `[drive.brake]` (same keys).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrakeCfg {
    #[serde(default)]
    pub torque_n_m: Option<f64>,
    #[serde(default)]
    pub stop_time_s: Option<f64>,
    #[serde(default)]
    pub from_speed_rpm: Option<f64>,
    #[serde(default)]
    pub delay_s: f64,
}

impl SpeedControllerCfg {
    pub fn to_rig(self) -> SpeedControllerConfig {
        SpeedControllerConfig {
            kp_n_m_s: self.kp_n_m_s,
            ki_n_m: self.ki_n_m,
            torque_limit_n_m: self.torque_limit_n_m,
        }
    }
}

impl BrakeCfg {
    pub fn to_rig(self) -> BrakeConfig {
        BrakeConfig {
            torque_n_m: self.torque_n_m,
            stop_time_s: self.stop_time_s,
            from_speed_rpm: self.from_speed_rpm,
            delay_s: self.delay_s,
        }
    }
}

/// One `[[steps]]` entry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepConfig {
    #[serde(default)]
    pub at: Trigger,
    #[serde(rename = "do")]
    pub action: ActionKind,
    /// `spin`: speed setpoint, rpm.
    #[serde(default)]
    pub speed_rpm: Option<f64>,
    /// `drop`: which amplifiers.
    #[serde(default)]
    pub pattern: Option<DropPattern>,
    /// `brake`: time to rest (constant torque I_p |Ω| / t); full torque without it.
    #[serde(default)]
    pub seconds_to_rest: Option<f64>,
    /// Free text, shown in the summary.
    #[serde(default)]
    pub note: String,
}

/// When a step fires.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trigger {
    #[serde(default)]
    pub time_s: Option<f64>,
    #[serde(default)]
    pub state: Option<StateName>,
    #[serde(default)]
    pub speed_above_rpm: Option<f64>,
    #[serde(default)]
    pub speed_below_rpm: Option<f64>,
    /// Delay after the conditions first hold, s.
    #[serde(default)]
    pub after_s: f64,
}

/// A supervisor state, as written in a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StateName {
    Landed,
    Levitating,
    Levitated,
    Spinning,
    Dropped,
    CoastDown,
    EStop,
}

impl StateName {
    pub fn state(self) -> State {
        match self {
            StateName::Landed => State::Landed,
            StateName::Levitating => State::Levitating,
            StateName::Levitated => State::Levitated,
            StateName::Spinning => State::Spinning,
            StateName::Dropped => State::Dropped,
            StateName::CoastDown => State::CoastDown,
            StateName::EStop => State::EStop,
        }
    }
}

/// `do = "…"`: a command word, or a live change in the operator's words
/// (`do = "gain 2 kp 1.2e4"`, `do = "filter 2 0 frequency_hz 900"`), judged like an
/// operator's (refused when the linear loop would be unstable or a zone D).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActionKind {
    Arm,
    Levitate,
    Spin,
    Drop,
    Brake,
    Coast,
    Estop,
    Reset,
    End,
    Tune(Change),
}

impl<'de> Deserialize<'de> for ActionKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Ok(match text.as_str() {
            "arm" => ActionKind::Arm,
            "levitate" => ActionKind::Levitate,
            "spin" => ActionKind::Spin,
            "drop" => ActionKind::Drop,
            "brake" => ActionKind::Brake,
            "coast" => ActionKind::Coast,
            "estop" => ActionKind::Estop,
            "reset" => ActionKind::Reset,
            "end" => ActionKind::End,
            t if t.starts_with("gain ") || t.starts_with("filter ") => {
                ActionKind::Tune(Change::parse(t).map_err(serde::de::Error::custom)?)
            }
            other => {
                return Err(serde::de::Error::custom(format!(
                    "unknown action `{other}`: expected one of arm, levitate, spin, drop, brake, coast, estop, reset, end, `gain AXIS NAME VALUE` or `filter AXIS SECTION NAME VALUE`"
                )))
            }
        })
    }
}

/// What a step does, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    Command(OperatorCommand),
    /// A live change (judged when it fires).
    Tune(Change),
    End,
}

/// A scenario error: file, key path, problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {message}")]
pub struct ScenarioError {
    pub file: String,
    pub key: String,
    pub message: String,
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: file.clone(),
            key: "(file)".into(),
            message: format!("cannot read: {e}"),
        })?;
        Scenario::from_toml_str(&text, &file)
    }

    /// Parse and validate; `file` only names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        let err = |key: String, message: String| ScenarioError {
            file: file.into(),
            key,
            message,
        };
        let de = toml::Deserializer::parse(text)
            .map_err(|e| err("(syntax)".into(), one_line(&e.to_string())))?;
        let s: Scenario = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            err(
                if key == "." {
                    "(top level)".into()
                } else {
                    key
                },
                one_line(&e.into_inner().to_string()),
            )
        })?;
        s.validate().map_err(|(k, m)| err(k, m))?;
        Ok(s)
    }

    /// Ranges and the keys each action needs. Returns (key path, message).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |k: &str, m: String| Err((k.to_string(), m));
        let s = &self.scenario;
        if !(s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= 24.0 * 3600.0) {
            return bad(
                "scenario.duration_s",
                format!("must be in (0, 86400] s (got {})", s.duration_s),
            );
        }
        if !(s.log_rate_hz.is_finite() && s.log_rate_hz > 0.0) {
            return bad(
                "scenario.log_rate_hz",
                format!("must be finite and > 0 (got {})", s.log_rate_hz),
            );
        }
        let p = self.initial.position_m;
        if !(p[0].is_finite() && p[1].is_finite()) {
            return bad("initial.position_m", "must be finite".into());
        }
        let v = self.initial.velocity_m_s;
        if !(v[0].is_finite() && v[1].is_finite() && v[0].hypot(v[1]) <= 10.0) {
            return bad(
                "initial.velocity_m_s",
                format!("must be finite and at most 10 m/s (got {v:?})"),
            );
        }
        if !(self.initial.speed_rpm.is_finite() && self.initial.speed_rpm >= 0.0) {
            return bad(
                "initial.speed_rpm",
                format!("must be finite and >= 0 (got {})", self.initial.speed_rpm),
            );
        }
        if let Some(c) = &self.drive.speed_controller {
            for (k, v) in [
                ("kp_n_m_s", c.kp_n_m_s),
                ("ki_n_m", c.ki_n_m),
                ("torque_limit_n_m", c.torque_limit_n_m),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return bad(
                        &format!("drive.speed_controller.{k}"),
                        format!("must be finite and >= 0 (got {v})"),
                    );
                }
            }
        }
        if let Some(b) = &self.drive.brake {
            let pos = |v: Option<f64>| v.is_none_or(|x| x.is_finite() && x > 0.0);
            if !b.torque_n_m.is_none_or(|x| x.is_finite() && x >= 0.0) {
                return bad("drive.brake.torque_n_m", "must be finite and >= 0".into());
            }
            if !pos(b.stop_time_s) {
                return bad("drive.brake.stop_time_s", "must be finite and > 0".into());
            }
            if !pos(b.from_speed_rpm) {
                return bad(
                    "drive.brake.from_speed_rpm",
                    "must be finite and > 0".into(),
                );
            }
            if b.torque_n_m.is_none() && (b.stop_time_s.is_none() || b.from_speed_rpm.is_none()) {
                return bad(
                    "drive.brake",
                    "needs torque_n_m, or stop_time_s with from_speed_rpm".into(),
                );
            }
        }
        for (i, st) in self.steps.iter().enumerate() {
            let k = |f: &str| format!("steps[{i}].{f}");
            let t = &st.at;
            let nonneg = |v: Option<f64>| v.is_none_or(|x| x.is_finite() && x >= 0.0);
            if !nonneg(t.time_s) {
                return bad(&k("at.time_s"), "must be finite and >= 0".into());
            }
            if !nonneg(t.speed_above_rpm) {
                return bad(&k("at.speed_above_rpm"), "must be finite and >= 0".into());
            }
            if !nonneg(t.speed_below_rpm) {
                return bad(&k("at.speed_below_rpm"), "must be finite and >= 0".into());
            }
            if !(t.after_s.is_finite() && t.after_s >= 0.0) {
                return bad(&k("at.after_s"), "must be finite and >= 0".into());
            }
            let needs = |key: &str, given: bool| -> Result<(), (String, String)> {
                if given {
                    Ok(())
                } else {
                    Err((k(key), format!("`do = \"{:?}\"` needs it", st.action)))
                }
            };
            let forbids = |key: &str, given: bool| -> Result<(), (String, String)> {
                if given {
                    Err((
                        k(key),
                        format!("not used by `do = \"{:?}\"`", st.action).to_lowercase(),
                    ))
                } else {
                    Ok(())
                }
            };
            use ActionKind as A;
            forbids("speed_rpm", st.speed_rpm.is_some() && st.action != A::Spin)?;
            forbids("pattern", st.pattern.is_some() && st.action != A::Drop)?;
            forbids(
                "seconds_to_rest",
                st.seconds_to_rest.is_some() && st.action != A::Brake,
            )?;
            match st.action {
                A::Spin => {
                    needs("speed_rpm", st.speed_rpm.is_some())?;
                    let v = st.speed_rpm.unwrap_or(0.0);
                    if !v.is_finite() {
                        return bad(&k("speed_rpm"), "must be finite".into());
                    }
                }
                A::Drop => needs("pattern", st.pattern.is_some())?,
                A::Brake => {
                    if let Some(t) = st.seconds_to_rest {
                        if !(t.is_finite() && t > 0.0) {
                            return bad(&k("seconds_to_rest"), "must be finite and > 0".into());
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }
}

impl StepConfig {
    /// The command this step sends (validated by [`Scenario::validate`]).
    pub fn action(&self) -> Action {
        use ActionKind as A;
        let c = match self.action {
            A::Arm => OperatorCommand::Arm,
            A::Levitate => OperatorCommand::Levitate,
            A::Spin => OperatorCommand::Spin {
                speed_rad_s: amb_units::rpm_to_rad_s(self.speed_rpm.unwrap_or(0.0)),
            },
            A::Drop => OperatorCommand::Drop {
                pattern: self.pattern.unwrap_or_default(),
            },
            A::Brake => OperatorCommand::Brake {
                seconds_to_rest: self.seconds_to_rest,
            },
            A::Coast => OperatorCommand::Coast,
            A::Estop => OperatorCommand::EStop,
            A::Reset => OperatorCommand::Reset,
            A::End => return Action::End,
            A::Tune(c) => return Action::Tune(c),
        };
        Action::Command(c)
    }

    /// One line for the summary: `drop one-axis-one-amb amb 0 x`.
    pub fn describe(&self) -> String {
        use ActionKind as A;
        match self.action {
            A::Spin => format!("spin {} rpm", self.speed_rpm.unwrap_or(0.0)),
            A::Drop => format!("drop {}", pattern_name(self.pattern.unwrap_or_default())),
            A::Brake => match self.seconds_to_rest {
                Some(t) => format!("brake {t} s to rest"),
                None => "brake (full torque)".into(),
            },
            A::Tune(c) => c.to_string(),
            other => format!("{other:?}").to_lowercase(),
        }
    }
}

/// `all-axes`, `one-axis-both-ambs x`, `one-amb 1`, `one-axis-one-amb 0 x`.
pub fn pattern_name(p: DropPattern) -> String {
    let ax = |a: amb_controller::BearingAxis| match a {
        amb_controller::BearingAxis::X => "x",
        amb_controller::BearingAxis::Y => "y",
    };
    match p {
        DropPattern::AllAxes => "all-axes".into(),
        DropPattern::OneAxisBothAmbs { axis } => format!("one-axis-both-ambs {}", ax(axis)),
        DropPattern::OneAmb { amb } => format!("one-amb {amb}"),
        DropPattern::OneAxisOneAmb { amb, axis } => {
            format!("one-axis-one-amb {amb} {}", ax(axis))
        }
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
