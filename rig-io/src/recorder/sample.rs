//! One recorded sample: what the controller saw and did in a cycle (`Copy`, fixed
//! size, so that the loop hands it over without allocating). Together with the
//! operator commands it received, the sample is every input of the controller's step,
//! so that a record replays the controller exactly (`amb replay --controller`).

use crate::bus_health::ChannelsHealth;
use amb_controller::excitation::ExcitationSpec;
use amb_controller::layout::{MAX_AXES, MAX_SENSOR_PLANES};
use amb_controller::tuning::Change;
use amb_controller::OperatorCommand;

/// Event bits of a sample.
pub const EV_DROP: u8 = 1;
pub const EV_ALARM: u8 = 2;

/// Bits of [`RecordSample::valid`]: plane j axis k at bit 2j + k, then these.
pub const VALID_AXIAL: u8 = 1 << 4;
pub const VALID_SPEED: u8 = 1 << 5;

/// Most operator commands recorded with one sample (more in a 100 µs cycle would be a
/// flood; they are counted in `commands_lost`).
pub const MAX_SAMPLE_COMMANDS: usize = 4;

/// Most live tuning changes recorded with one sample (the controller takes one
/// verdict per cycle; more are counted in `tunes_lost`).
pub const MAX_SAMPLE_TUNES: usize = 2;

/// One live change and its verdict, recorded with the sample of the cycle it took
/// effect in (accepted: the first step with the new set) or was refused in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TuneEvent {
    pub change: Change,
    pub accepted: bool,
    /// The reason code (`convert::TUNE_*`, 0 when accepted).
    pub code: u8,
}

/// Backup bearings and planetary units per bearing whose truth a record carries.
pub const TRUTH_BEARINGS: usize = 2;
pub const TRUTH_UNITS: usize = crate::message::TRUTH_UNITS;

/// The co-simulated plant's truth for one backup bearing (the `PlantTruth` frames).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BearingTruth {
    /// Largest normal force since the previous recorded sample (the plant's internal
    /// steps included), N: what a force verdict needs.
    pub peak_force_n: f64,
    /// Resultant normal and tangential contact force, N.
    pub normal_force_n: f64,
    pub tangential_force_n: f64,
    /// Penetration of the rotor into the bearing (0 out of contact), m.
    pub penetration_m: f64,
    /// Inner race (sleeve) speed, rad/s.
    pub race_speed_rad_s: f64,
    /// Planetary units: normal force and roller speed per unit (0 for other bearings).
    pub unit_force_n: [f64; TRUTH_UNITS],
    pub roller_speed_rad_s: [f64; TRUTH_UNITS],
    /// Rotor centre relative to the bearing centre, plant frame (y up), m.
    pub x_m: f64,
    pub y_m: f64,
    /// Planetary units reported.
    pub units: u8,
}

impl From<&crate::message::TruthMsg> for BearingTruth {
    fn from(t: &crate::message::TruthMsg) -> BearingTruth {
        BearingTruth {
            peak_force_n: t.peak_force_n,
            normal_force_n: t.normal_force_n,
            tangential_force_n: t.tangential_force_n,
            penetration_m: t.penetration_m,
            race_speed_rad_s: t.race_speed_rad_s,
            unit_force_n: t.unit_force_n,
            roller_speed_rad_s: t.roller_speed_rad_s,
            x_m: t.x_m,
            y_m: t.y_m,
            units: t.units,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RecordSample {
    /// Controller cycle (64-bit, extended from the wire).
    pub cycle: u64,
    /// Rig time of the sample, s.
    pub time_s: f64,
    /// Sensor readings per plane in sensor axes, m.
    pub sensor_m: [[f64; 2]; MAX_SENSOR_PLANES],
    /// Axial sensor reading, m.
    pub axial_m: f64,
    /// Channel validity the sensor frame reported (`VALID_*`, plane bits).
    pub valid: u8,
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
    /// Operator commands received before this cycle's step, and whether accepted.
    pub commands: [Option<(OperatorCommand, bool)>; MAX_SAMPLE_COMMANDS],
    pub commands_lost: u8,
    /// Live tuning changes of this cycle (see [`TuneEvent`]).
    pub tunes: [Option<TuneEvent>; MAX_SAMPLE_TUNES],
    pub tunes_lost: u8,
    /// An excitation started before this cycle's step (its first value is added in
    /// it): the whole spec, so that a replay starts the same one here.
    pub excitation_start: Option<ExcitationSpec>,
    /// The excitation added at the summing point this cycle: (control axis, A).
    pub excitation: Option<(u8, f64)>,
    /// Plant truth for this cycle, when a co-simulated plant sends it.
    pub truth: Option<[BearingTruth; TRUTH_BEARINGS]>,
    /// Bearings the truth covers.
    pub truth_bearings: u8,
    /// The bus health the link reported before this step, per channel (SocketCAN;
    /// `None` on links without a CAN controller).
    pub bus: Option<ChannelsHealth>,
    /// The controller's bus-fault input of this step (the bus alarm's condition: the
    /// rig's `[bus.faults]` judgement of `bus`).
    pub bus_fault: bool,
}

impl RecordSample {
    /// Record a received command (counted in `commands_lost` when full).
    pub fn add_command(&mut self, c: OperatorCommand, accepted: bool) {
        match self.commands.iter_mut().find(|x| x.is_none()) {
            Some(slot) => *slot = Some((c, accepted)),
            None => self.commands_lost = self.commands_lost.saturating_add(1),
        }
    }

    /// Record a tuning change (counted in `tunes_lost` when full).
    pub fn add_tune(&mut self, t: TuneEvent) {
        match self.tunes.iter_mut().find(|x| x.is_none()) {
            Some(slot) => *slot = Some(t),
            None => self.tunes_lost = self.tunes_lost.saturating_add(1),
        }
    }
}
