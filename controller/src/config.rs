//! The `[controller]` section of a rig file and its validation.
//!
//! Why here and not in each module: the key path of a bad value (for example
//! `controller.ambs[1].y.filters[0].frequency_hz`) is only known where the tree is
//! walked; the modules report *what* is wrong with a number, this walk adds *where*.
//! Parsing (TOML, unknown or missing keys) is the caller's deserialiser; every struct
//! denies unknown fields so a misspelt key fails instead of silently taking a default.
//!
//! The shape, abridged (the full, sourced example for the expander of 003_… is
//! `controller/tests/data/expander-controller.toml`, which the tests parse and run):
//!
//! ```toml
//! [controller]
//! loop_rate_hz = 10000.0                       # default
//! [controller.transform]                       # both default true
//! rotate_axes = true
//! interpolate_planes = true
//! [[controller.sensor_planes]]                 # 1 or 2
//! position_m = 0.11
//! axis_angle_deg = 45.0
//! [[controller.ambs]]                          # 1 or 2 radial AMBs
//! position_m = 0.14
//! axis_angle_deg = 45.0
//! [controller.ambs.x]                          # and [controller.ambs.y]
//! kp_a_per_m = 20000.0
//! ki_a_per_m_s = 300000.0
//! kd_a_s_per_m = 27.0
//! derivative_filter_s = 1.0e-4
//! max_current_a = 3.0
//! filters = [{ type = "notch", frequency_hz = 926.0, width_hz = 150.0, depth_db = 20.0 }]
//! [controller.axial]                           # optional, same keys as an axis
//! [controller.supervisor]
//! lift_off_rate_m_s = 1.0e-3
//! max_lift_off_speed_rad_s = 10.0
//! max_speed_rad_s = 3141.6
//! landed_speed_rad_s = 1.0
//! drive_enable_delay_s = 1.0                   # default (003_…)
//! position_alarm_limit_m = 0.06e-3
//! coast_down = { mode = "brake", seconds_to_rest = 10.0 }
//! polar_inertia_kg_m2 = 0.039
//! [controller.watchdog]
//! max_consecutive_missed = 3                   # default
//! [controller.scenario]                        # optional
//! drop_at = { speed_rad_s = 3141.6 }           # or { time_s = 5.0 }
//! pattern = { kind = "one-axis-one-amb", amb = 0, axis = "x" }
//! ```

use crate::axis::{AxisController, MAX_FILTER_SECTIONS};
use crate::filters::{Biquad, FilterSpec};
use crate::layout::{AxisLayout, MAX_RADIAL_AMBS, MAX_SENSOR_PLANES};
use crate::pid::{AntiWindup, Pid, PidGains};
use crate::supervisor::{ScenarioConfig, SupervisorConfig};
use crate::transform::{PlaneGeometry, SensorToBearing, Stages, TransformError};
use serde::Deserialize;

/// A configuration error: which key, what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct ConfigError {
    /// Dotted key path from the rig file's root, e.g. `controller.ambs[0].x.kp_a_per_m`.
    pub key: String,
    pub message: String,
}

impl ConfigError {
    fn new(key: impl core::fmt::Display, message: impl core::fmt::Display) -> ConfigError {
        ConfigError {
            key: format!("controller.{key}"),
            message: message.to_string(),
        }
    }
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Loop (sample) rate, Hz.
    #[serde(default = "default_loop_rate_hz")]
    pub loop_rate_hz: f64,
    #[serde(default)]
    pub transform: TransformConfig,
    /// `[[controller.sensor_planes]]`, 1 or 2.
    pub sensor_planes: Vec<SensorPlaneConfig>,
    /// `[[controller.ambs]]`, the radial AMBs, 1 or 2.
    pub ambs: Vec<RadialAmbConfig>,
    /// `[controller.axial]`: the axial AMB's axis controller, if the rig has one.
    #[serde(default)]
    pub axial: Option<AxisConfig>,
    pub supervisor: SupervisorConfig,
    #[serde(default)]
    pub watchdog: WatchdogConfig,
    /// `[controller.scenario]`: a scripted drop.
    #[serde(default)]
    pub scenario: Option<ScenarioConfig>,
}

/// 10 kHz: the usual AMB loop rate, fast enough for the first bending modes of the
/// rigs here (926 Hz on the expander) to sit well below Nyquist.
pub fn default_loop_rate_hz() -> f64 {
    10_000.0
}

/// `[controller.transform]`: which sensor → bearing stages are applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TransformConfig {
    #[serde(default = "yes")]
    pub rotate_axes: bool,
    #[serde(default = "yes")]
    pub interpolate_planes: bool,
}

fn yes() -> bool {
    true
}

impl Default for TransformConfig {
    fn default() -> Self {
        TransformConfig {
            rotate_axes: true,
            interpolate_planes: true,
        }
    }
}

/// One radial sensor plane.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensorPlaneConfig {
    #[serde(default)]
    pub name: String,
    /// Axial position, m (same origin as the AMBs').
    pub position_m: f64,
    /// Angle of the first sensor axis from the reference x axis, degrees.
    #[serde(default)]
    pub axis_angle_deg: f64,
}

/// One radial AMB with its two axis controllers.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct RadialAmbConfig {
    #[serde(default)]
    pub name: String,
    /// Axial position of the actuator plane, m.
    pub position_m: f64,
    /// Angle of the first actuator axis from the reference x axis, degrees.
    #[serde(default)]
    pub axis_angle_deg: f64,
    pub x: AxisConfig,
    pub y: AxisConfig,
}

/// One axis controller: PID gains, limits, filter sections.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    pub kp_a_per_m: f64,
    #[serde(default)]
    pub ki_a_per_m_s: f64,
    #[serde(default)]
    pub kd_a_s_per_m: f64,
    /// Derivative filter time constant τ, s (required with a derivative gain).
    #[serde(default)]
    pub derivative_filter_s: f64,
    /// Control current limit ±i_max, A.
    pub max_current_a: f64,
    /// Bias current of an electromagnet-biased axis, A: `max_current_a` may not exceed
    /// it (the weaker coil would need a negative current). None for PM bias.
    #[serde(default)]
    pub bias_current_a: Option<f64>,
    #[serde(default = "one")]
    pub setpoint_weight_p: f64,
    #[serde(default)]
    pub setpoint_weight_d: f64,
    #[serde(default)]
    pub anti_windup: AntiWindup,
    /// Up to four sections after the PID, applied in order.
    #[serde(default)]
    pub filters: Vec<FilterSpec>,
}

fn one() -> f64 {
    1.0
}

/// `[controller.watchdog]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct WatchdogConfig {
    /// Alarm when more than this many consecutive samples are missed.
    #[serde(default = "default_max_missed")]
    pub max_consecutive_missed: u32,
}

fn default_max_missed() -> u32 {
    3
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        WatchdogConfig {
            max_consecutive_missed: default_max_missed(),
        }
    }
}

/// Build one axis controller; `key` is its path below `[controller]`.
pub(crate) fn build_axis(
    cfg: &AxisConfig,
    key: &str,
    rate_hz: f64,
) -> Result<AxisController, ConfigError> {
    if let Some(bias) = cfg.bias_current_a {
        if !(bias.is_finite() && bias > 0.0) {
            return Err(ConfigError::new(
                format_args!("{key}.bias_current_a"),
                format_args!("must be finite and > 0 (got {bias})"),
            ));
        }
        if cfg.max_current_a > bias {
            return Err(ConfigError::new(
                format_args!("{key}.max_current_a"),
                format_args!(
                    "{} A exceeds the bias current {bias} A: the weaker coil would need a negative current",
                    cfg.max_current_a
                ),
            ));
        }
    }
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
    let pid = Pid::new(gains, rate_hz).map_err(|e| {
        let field = match e {
            crate::pid::PidError::Negative { what, .. }
            | crate::pid::PidError::NotPositive { what, .. }
            | crate::pid::PidError::TooShort { what, .. } => what,
        };
        ConfigError::new(format_args!("{key}.{field}"), e)
    })?;
    if cfg.filters.len() > MAX_FILTER_SECTIONS {
        return Err(ConfigError::new(
            format_args!("{key}.filters"),
            format_args!(
                "{} sections given, at most {MAX_FILTER_SECTIONS} allowed",
                cfg.filters.len()
            ),
        ));
    }
    let mut sections: heapless::Vec<Biquad, MAX_FILTER_SECTIONS> = heapless::Vec::new();
    for (i, f) in cfg.filters.iter().enumerate() {
        let b = f
            .design(rate_hz)
            .map_err(|e| ConfigError::new(format_args!("{key}.filters[{i}]"), e))?;
        // Length checked above.
        let _ = sections.push(b);
    }
    AxisController::new(pid, &sections)
        .map_err(|e| ConfigError::new(format_args!("{key}.filters"), e))
}

/// Everything the controller is built from, validated.
pub(crate) struct Built {
    pub layout: AxisLayout,
    pub transform: SensorToBearing,
    pub axes: [Option<AxisController>; crate::layout::MAX_AXES],
}

pub(crate) fn build(cfg: &ControllerConfig) -> Result<Built, ConfigError> {
    let rate = cfg.loop_rate_hz;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(ConfigError::new(
            "loop_rate_hz",
            format_args!("must be finite and > 0 (got {rate})"),
        ));
    }
    let (np, na) = (cfg.sensor_planes.len(), cfg.ambs.len());
    if !(1..=MAX_SENSOR_PLANES).contains(&np) {
        return Err(ConfigError::new(
            "sensor_planes",
            format_args!("{np} given, need 1 to {MAX_SENSOR_PLANES}"),
        ));
    }
    if !(1..=MAX_RADIAL_AMBS).contains(&na) {
        return Err(ConfigError::new(
            "ambs",
            format_args!("{na} radial AMBs given, need 1 to {MAX_RADIAL_AMBS}"),
        ));
    }
    for (i, p) in cfg.sensor_planes.iter().enumerate() {
        finite(&format!("sensor_planes[{i}].position_m"), p.position_m)?;
        finite(
            &format!("sensor_planes[{i}].axis_angle_deg"),
            p.axis_angle_deg,
        )?;
    }
    for (i, a) in cfg.ambs.iter().enumerate() {
        finite(&format!("ambs[{i}].position_m"), a.position_m)?;
        finite(&format!("ambs[{i}].axis_angle_deg"), a.axis_angle_deg)?;
    }
    let geometry = |position_m, axis_angle_deg| PlaneGeometry {
        position_m,
        axis_angle_deg,
    };
    let planes: heapless::Vec<PlaneGeometry, MAX_SENSOR_PLANES> = cfg
        .sensor_planes
        .iter()
        .map(|p| geometry(p.position_m, p.axis_angle_deg))
        .collect();
    let ambs: heapless::Vec<PlaneGeometry, MAX_RADIAL_AMBS> = cfg
        .ambs
        .iter()
        .map(|a| geometry(a.position_m, a.axis_angle_deg))
        .collect();
    let transform = SensorToBearing::new(
        &planes,
        &ambs,
        Stages {
            rotate_axes: cfg.transform.rotate_axes,
            interpolate_planes: cfg.transform.interpolate_planes,
        },
    )
    .map_err(|e| {
        let key = match e {
            TransformError::CoincidentPlanes { .. } => "sensor_planes[1].position_m",
            TransformError::PlanesPerAmb { .. } => "transform.interpolate_planes",
            _ => "sensor_planes",
        };
        ConfigError::new(key, e)
    })?;
    let mut axes: [Option<AxisController>; crate::layout::MAX_AXES] = Default::default();
    for (a, amb) in cfg.ambs.iter().enumerate() {
        axes[2 * a] = Some(build_axis(&amb.x, &format!("ambs[{a}].x"), rate)?);
        axes[2 * a + 1] = Some(build_axis(&amb.y, &format!("ambs[{a}].y"), rate)?);
    }
    if let Some(ax) = &cfg.axial {
        axes[crate::layout::AXIAL_AXIS] = Some(build_axis(ax, "axial", rate)?);
    }
    Ok(Built {
        layout: AxisLayout {
            radial_ambs: na,
            axial: cfg.axial.is_some(),
        },
        transform,
        axes,
    })
}

fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(
            key,
            format_args!("must be finite (got {v})"),
        ))
    }
}
