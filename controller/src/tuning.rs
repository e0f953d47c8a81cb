//! Live tuning: one change of one axis's PID gain or filter-section parameter, as an
//! operator types it (`gain 2 kp 1.2e4`, `filter 2 0 frequency_hz 900`), applied to a
//! `[controller]` configuration, and the axis's whole new set ([`AxisSet`]: the PID's
//! gains and every section designed into its [`Biquad`]) that
//! [`crate::Controller::request_axis_set`] double-buffers to the next cycle boundary.
//!
//! Why the change works on the configuration and not on the running controller: the
//! configuration is what a person reads, saves (`gains save`) and reloads, and what the
//! tools' linear check judges; the controller only ever receives a whole, checked set
//! of one axis, so a cycle never runs with half a change. Axis numbers are the control
//! axes of [`crate::layout`] (radial AMB `a`: `2a` and `2a + 1`, axial: 4), values in
//! SI as in the configuration (kp A/m, ki A/(m s), kd A s/m, τ s, frequencies Hz).

use crate::axis::MAX_FILTER_SECTIONS;
use crate::config::{AxisConfig, ControllerConfig};
use crate::filters::{Biquad, FilterError, FilterSpec};
use crate::layout::{AXIAL_AXIS, MAX_AXES};
use crate::pid::{Pid, PidError, PidGains};
use core::fmt;

/// A PID gain a change can set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Gain {
    /// `kp`, A/m.
    Kp,
    /// `ki`, A/(m s).
    Ki,
    /// `kd`, A s/m.
    Kd,
    /// `derivative_filter_s`, s.
    DerivativeFilterS,
    SetpointWeightP,
    SetpointWeightD,
}

impl Gain {
    pub const ALL: [Gain; 6] = [
        Gain::Kp,
        Gain::Ki,
        Gain::Kd,
        Gain::DerivativeFilterS,
        Gain::SetpointWeightP,
        Gain::SetpointWeightD,
    ];

    /// The operator's word.
    pub fn name(self) -> &'static str {
        match self {
            Gain::Kp => "kp",
            Gain::Ki => "ki",
            Gain::Kd => "kd",
            Gain::DerivativeFilterS => "derivative_filter_s",
            Gain::SetpointWeightP => "setpoint_weight_p",
            Gain::SetpointWeightD => "setpoint_weight_d",
        }
    }

    pub fn from_name(word: &str) -> Option<Gain> {
        Gain::ALL.into_iter().find(|g| g.name() == word)
    }
}

/// A filter section's parameter a change can set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FilterParam {
    FrequencyHz,
    Damping,
    WidthHz,
    DepthDb,
    ZeroHz,
    PoleHz,
}

impl FilterParam {
    pub const ALL: [FilterParam; 6] = [
        FilterParam::FrequencyHz,
        FilterParam::Damping,
        FilterParam::WidthHz,
        FilterParam::DepthDb,
        FilterParam::ZeroHz,
        FilterParam::PoleHz,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FilterParam::FrequencyHz => "frequency_hz",
            FilterParam::Damping => "damping",
            FilterParam::WidthHz => "width_hz",
            FilterParam::DepthDb => "depth_db",
            FilterParam::ZeroHz => "zero_hz",
            FilterParam::PoleHz => "pole_hz",
        }
    }

    pub fn from_name(word: &str) -> Option<FilterParam> {
        FilterParam::ALL.into_iter().find(|p| p.name() == word)
    }
}

/// What a change sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Target {
    Gain(Gain),
    /// Parameter `param` of filter section `section` (0-based, in the order of the
    /// axis's `filters`).
    Filter {
        section: usize,
        param: FilterParam,
    },
}

/// One live change: `target` of control axis `axis` to `value` (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Change {
    pub axis: usize,
    pub target: Target,
    pub value: f64,
}

/// Why a change could not be read or applied: what is wrong, by name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChangeError {
    #[error(
        "empty tuning command: expected `gain AXIS NAME VALUE` or `filter AXIS SECTION NAME VALUE`"
    )]
    Empty,
    #[error("unknown tuning command `{0}`: expected `gain AXIS NAME VALUE` or `filter AXIS SECTION NAME VALUE`")]
    UnknownCommand(String),
    #[error("`{command}` takes {expected} words after it ({usage}), got {got}")]
    WordCount {
        command: &'static str,
        usage: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("axis `{0}` is not an axis number (0 to 4)")]
    BadAxis(String),
    #[error("unknown gain `{0}` (kp, ki, kd, derivative_filter_s, setpoint_weight_p, setpoint_weight_d)")]
    UnknownGain(String),
    #[error("filter section `{0}` is not a section number")]
    BadSection(String),
    #[error("unknown filter parameter `{0}` (frequency_hz, damping, width_hz, depth_db, zero_hz, pole_hz)")]
    UnknownParam(String),
    #[error("value `{0}` is not a number")]
    BadValue(String),
    #[error("value {0} is not finite")]
    NotFinite(f64),
    #[error("axis {0} is not a controlled axis of this controller")]
    NoAxis(usize),
    #[error("axis {axis} has {sections} filter section(s): section {section} is out of range")]
    SectionOutOfRange {
        axis: usize,
        section: usize,
        sections: usize,
    },
    #[error(
        "axis {axis} filter {section} is a {kind} section, which has no `{param}` (it has {has})"
    )]
    NotOfSection {
        axis: usize,
        section: usize,
        kind: &'static str,
        param: &'static str,
        has: &'static str,
    },
    #[error("axis {axis}: {source}")]
    Pid { axis: usize, source: PidError },
    #[error("axis {axis} filter {section}: {source}")]
    Filter {
        axis: usize,
        section: usize,
        source: FilterError,
    },
}

impl fmt::Display for Change {
    /// The operator's words, which [`Change::parse`] reads back exactly (`{:?}` of an
    /// f64 is its shortest round-tripping decimal).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.target {
            Target::Gain(g) => write!(f, "gain {} {} {:?}", self.axis, g.name(), self.value),
            Target::Filter { section, param } => write!(
                f,
                "filter {} {} {} {:?}",
                self.axis,
                section,
                param.name(),
                self.value
            ),
        }
    }
}

fn number(word: &str) -> Result<f64, ChangeError> {
    let v: f64 = word
        .parse()
        .map_err(|_| ChangeError::BadValue(word.to_string()))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ChangeError::NotFinite(v))
    }
}

fn axis_number(word: &str) -> Result<usize, ChangeError> {
    match word.parse::<usize>() {
        Ok(a) if a < MAX_AXES => Ok(a),
        _ => Err(ChangeError::BadAxis(word.to_string())),
    }
}

impl Change {
    /// Read the operator's words: `gain AXIS NAME VALUE` or
    /// `filter AXIS SECTION NAME VALUE`. Whether the axis and section exist is the
    /// configuration's question ([`Change::apply`]).
    pub fn parse(text: &str) -> Result<Change, ChangeError> {
        let words: Vec<&str> = text.split_whitespace().collect();
        let Some((&cmd, rest)) = words.split_first() else {
            return Err(ChangeError::Empty);
        };
        match cmd {
            "gain" => {
                let [axis, name, value] = rest else {
                    return Err(ChangeError::WordCount {
                        command: "gain",
                        usage: "AXIS NAME VALUE",
                        expected: 3,
                        got: rest.len(),
                    });
                };
                let axis = axis_number(axis)?;
                let g = Gain::from_name(name)
                    .ok_or_else(|| ChangeError::UnknownGain(name.to_string()))?;
                Ok(Change {
                    axis,
                    target: Target::Gain(g),
                    value: number(value)?,
                })
            }
            "filter" => {
                let [axis, section, name, value] = rest else {
                    return Err(ChangeError::WordCount {
                        command: "filter",
                        usage: "AXIS SECTION NAME VALUE",
                        expected: 4,
                        got: rest.len(),
                    });
                };
                let axis = axis_number(axis)?;
                let section = section
                    .parse::<usize>()
                    .map_err(|_| ChangeError::BadSection(section.to_string()))?;
                let param = FilterParam::from_name(name)
                    .ok_or_else(|| ChangeError::UnknownParam(name.to_string()))?;
                Ok(Change {
                    axis,
                    target: Target::Filter { section, param },
                    value: number(value)?,
                })
            }
            other => Err(ChangeError::UnknownCommand(other.to_string())),
        }
    }

    /// The configuration with this change made, checked: the axis's new set designs
    /// (gains valid, the section stable and below Nyquist). Whether the loop stays
    /// stable is the tools' linear check, not this.
    pub fn apply(&self, cfg: &ControllerConfig) -> Result<ControllerConfig, ChangeError> {
        if !self.value.is_finite() {
            return Err(ChangeError::NotFinite(self.value));
        }
        let mut out = cfg.clone();
        let axis = self.axis;
        let ac = axis_config_mut(&mut out, axis).ok_or(ChangeError::NoAxis(axis))?;
        match self.target {
            Target::Gain(g) => {
                let v = self.value;
                match g {
                    Gain::Kp => ac.kp_a_per_m = v,
                    Gain::Ki => ac.ki_a_per_m_s = v,
                    Gain::Kd => ac.kd_a_s_per_m = v,
                    Gain::DerivativeFilterS => ac.derivative_filter_s = v,
                    Gain::SetpointWeightP => ac.setpoint_weight_p = v,
                    Gain::SetpointWeightD => ac.setpoint_weight_d = v,
                }
            }
            Target::Filter { section, param } => {
                let sections = ac.filters.len();
                let spec = ac
                    .filters
                    .get_mut(section)
                    .ok_or(ChangeError::SectionOutOfRange {
                        axis,
                        section,
                        sections,
                    })?;
                set_param(spec, param, self.value).map_err(|(kind, has)| {
                    ChangeError::NotOfSection {
                        axis,
                        section,
                        kind,
                        param: param.name(),
                        has,
                    }
                })?;
            }
        }
        AxisSet::design(ac, axis, cfg.loop_rate_hz)?;
        Ok(out)
    }
}

/// Set `param` of `spec`; `Err((kind, fields))` when that section type has no such
/// parameter.
fn set_param(
    spec: &mut FilterSpec,
    param: FilterParam,
    v: f64,
) -> Result<(), (&'static str, &'static str)> {
    use FilterParam as P;
    match (spec, param) {
        (
            FilterSpec::LowPass {
                frequency_hz: x, ..
            },
            P::FrequencyHz,
        )
        | (FilterSpec::LowPass { damping: x, .. }, P::Damping)
        | (
            FilterSpec::Notch {
                frequency_hz: x, ..
            },
            P::FrequencyHz,
        )
        | (FilterSpec::Notch { width_hz: x, .. }, P::WidthHz)
        | (FilterSpec::Notch { depth_db: x, .. }, P::DepthDb)
        | (FilterSpec::LeadLag { zero_hz: x, .. }, P::ZeroHz)
        | (FilterSpec::LeadLag { pole_hz: x, .. }, P::PoleHz) => {
            *x = v;
            Ok(())
        }
        (FilterSpec::LowPass { .. }, _) => Err(("low-pass", "frequency_hz, damping")),
        (FilterSpec::Notch { .. }, _) => Err(("notch", "frequency_hz, width_hz, depth_db")),
        (FilterSpec::LeadLag { .. }, _) => Err(("lead-lag", "zero_hz, pole_hz")),
        (FilterSpec::Biquad { .. }, _) => Err((
            "biquad",
            "only numerator, denominator and prewarp_hz, set in the file",
        )),
    }
}

/// The configuration of control axis `axis` (see [`crate::layout`]).
pub fn axis_config(cfg: &ControllerConfig, axis: usize) -> Option<&AxisConfig> {
    if axis == AXIAL_AXIS {
        return cfg.axial.as_ref();
    }
    let amb = cfg.ambs.get(axis / 2)?;
    Some(if axis.is_multiple_of(2) {
        &amb.x
    } else {
        &amb.y
    })
}

/// [`axis_config`], mutable.
pub fn axis_config_mut(cfg: &mut ControllerConfig, axis: usize) -> Option<&mut AxisConfig> {
    if axis == AXIAL_AXIS {
        return cfg.axial.as_mut();
    }
    let amb = cfg.ambs.get_mut(axis / 2)?;
    Some(if axis.is_multiple_of(2) {
        &mut amb.x
    } else {
        &mut amb.y
    })
}

/// One axis's whole set as the controller runs it: the PID's gains and its filter
/// sections designed at the loop rate (fixed size, so that it crosses the cycle
/// boundary without allocating).
#[derive(Debug, Clone, PartialEq)]
pub struct AxisSet {
    pub gains: PidGains,
    pub sections: heapless::Vec<Biquad, MAX_FILTER_SECTIONS>,
}

impl AxisSet {
    /// Design the set of axis `axis` from its configuration at `loop_rate_hz`.
    pub fn design(
        cfg: &AxisConfig,
        axis: usize,
        loop_rate_hz: f64,
    ) -> Result<AxisSet, ChangeError> {
        let gains = PidGains {
            kp_a_per_m: cfg.kp_a_per_m,
            ki_a_per_m_s: cfg.ki_a_per_m_s,
            kd_a_s_per_m: cfg.kd_a_s_per_m,
            derivative_filter_s: cfg.derivative_filter_s,
            setpoint_weight_p: cfg.setpoint_weight_p,
            setpoint_weight_d: cfg.setpoint_weight_d,
            max_current_a: cfg.max_current_a,
            anti_windup: cfg.anti_windup,
        };
        Pid::new(gains, loop_rate_hz).map_err(|source| ChangeError::Pid { axis, source })?;
        let mut sections = heapless::Vec::new();
        for (section, f) in cfg.filters.iter().enumerate() {
            let b = f
                .design(loop_rate_hz)
                .map_err(|source| ChangeError::Filter {
                    axis,
                    section,
                    source,
                })?;
            sections
                .push(b)
                .map_err(|_| ChangeError::SectionOutOfRange {
                    axis,
                    section,
                    sections: MAX_FILTER_SECTIONS,
                })?;
        }
        Ok(AxisSet { gains, sections })
    }

    /// The set of axis `axis` of a whole configuration.
    pub fn of(cfg: &ControllerConfig, axis: usize) -> Result<AxisSet, ChangeError> {
        let ac = axis_config(cfg, axis).ok_or(ChangeError::NoAxis(axis))?;
        AxisSet::design(ac, axis, cfg.loop_rate_hz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operator_words_parse_and_print_back_exactly() {
        for text in [
            "gain 2 kp 12000.0",
            "gain 0 derivative_filter_s 0.0001",
            "filter 2 0 frequency_hz 900.0",
            "filter 4 1 depth_db 17.25",
        ] {
            let c = Change::parse(text).unwrap();
            assert_eq!(c.to_string(), text);
        }
        let c = Change::parse("gain 2 kp 1.2e4").unwrap();
        assert_eq!(
            c,
            Change {
                axis: 2,
                target: Target::Gain(Gain::Kp),
                value: 12_000.0
            }
        );
        let v = 0.1 + 0.2;
        let c = Change { value: v, ..c };
        assert_eq!(
            Change::parse(&c.to_string()).unwrap().value.to_bits(),
            v.to_bits()
        );
    }

    #[test]
    fn bad_words_name_what_is_wrong() {
        let e = |t: &str| Change::parse(t).unwrap_err();
        assert_eq!(e(""), ChangeError::Empty);
        assert_eq!(e("gian 2 kp 1"), ChangeError::UnknownCommand("gian".into()));
        assert_eq!(e("gain 2 kq 1"), ChangeError::UnknownGain("kq".into()));
        assert_eq!(e("gain 7 kp 1"), ChangeError::BadAxis("7".into()));
        assert_eq!(e("gain 2 kp inf"), ChangeError::NotFinite(f64::INFINITY));
        assert!(matches!(e("gain 2 kp NaN"), ChangeError::NotFinite(v) if v.is_nan()));
        assert_eq!(e("gain 2 kp 1e4x"), ChangeError::BadValue("1e4x".into()));
        assert!(matches!(
            e("gain 2 kp"),
            ChangeError::WordCount { got: 2, .. }
        ));
        assert_eq!(
            e("filter 2 a frequency_hz 9"),
            ChangeError::BadSection("a".into())
        );
        assert_eq!(
            e("filter 2 0 freq 9"),
            ChangeError::UnknownParam("freq".into())
        );
        assert!(e("gain 2 kq 1").to_string().contains("unknown gain `kq`"));
    }
}
