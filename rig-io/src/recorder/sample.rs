//! One recorded sample: what the controller saw and did in a cycle (`Copy`, fixed
//! size, so that the loop hands it over without allocating).

use amb_controller::layout::{MAX_AXES, MAX_SENSOR_PLANES};

/// Event bits of a sample.
pub const EV_DROP: u8 = 1;
pub const EV_ALARM: u8 = 2;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RecordSample {
    /// Controller cycle (64-bit, extended from the wire).
    pub cycle: u64,
    /// Rig time of the sample, s.
    pub time_s: f64,
    /// Sensor readings per plane in sensor axes, m.
    pub sensor_m: [[f64; 2]; MAX_SENSOR_PLANES],
    /// Position per control axis in bearing axes, m.
    pub position_m: [f64; MAX_AXES],
    /// Commanded control current per axis, A.
    pub current_cmd_a: [f64; MAX_AXES],
    /// Measured control current per axis (last amplifier status), A.
    pub current_meas_a: [f64; MAX_AXES],
    pub speed_rad_s: f64,
    /// Enable mask the controller commands, and the one the amplifiers report.
    pub enable_mask: u8,
    pub amp_enabled: u8,
    /// State code (docs/can-protocol.md), latched alarms, armed.
    pub state: u8,
    pub alarms: u8,
    pub armed: bool,
    /// `EV_*` bits of this cycle; `alarm_raised` the flags raised.
    pub events: u8,
    pub alarm_raised: u8,
}
