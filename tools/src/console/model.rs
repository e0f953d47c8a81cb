//! What the console knows about the rig: gathered from the frames on the bus (the
//! controller's heartbeat and alarms, the plant's sensor samples and amplifier status,
//! the controller's commands) and from the answers to its own commands.

use plant_model::RigConfig;
use rig_io::message::{AlarmMsg, BusHealthMsg, Message, StatusMsg, AXES, PLANES};
use std::collections::VecDeque;
use std::time::Instant;

/// Sensor samples kept per plane for the orbit trail (0.2 s at a 10 kHz loop).
pub const TRAIL: usize = 2048;
/// Lines kept in the log pane.
pub const LOG_LINES: usize = 400;

/// A fixed-size ring of the latest points, oldest overwritten.
#[derive(Debug, Clone)]
pub struct Ring {
    buf: Vec<(f64, f64)>,
    head: usize,
    len: usize,
}

impl Ring {
    pub fn new(capacity: usize) -> Ring {
        Ring {
            buf: vec![(0.0, 0.0); capacity.max(1)],
            head: 0,
            len: 0,
        }
    }

    pub fn push(&mut self, p: (f64, f64)) {
        let cap = self.buf.len();
        self.buf[(self.head + self.len) % cap] = p;
        if self.len < cap {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % cap;
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Oldest first.
    pub fn iter(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let cap = self.buf.len();
        (0..self.len).map(move |i| self.buf[(self.head + i) % cap])
    }

    pub fn last(&self) -> Option<(f64, f64)> {
        (self.len > 0).then(|| self.buf[(self.head + self.len - 1) % self.buf.len()])
    }
}

/// What a rig file tells the console (all optional: without `--rig` the console shows
/// the sensors' own axes and no clearance circle).
#[derive(Debug, Clone, Default)]
pub struct RigInfo {
    pub name: String,
    /// Per radial sensor plane.
    pub planes: Vec<PlaneInfo>,
    /// Per control axis on the wire.
    pub axis_names: Vec<String>,
    /// Largest control current per axis, A.
    pub max_current_a: Vec<f64>,
    /// The rig's `[controller]` (what `gains save` starts from).
    pub controller: Option<amb_controller::ControllerConfig>,
}

#[derive(Debug, Clone, Default)]
pub struct PlaneInfo {
    pub name: String,
    /// The sensor axes' rotation from the rig's x axis (horizontal; y is up), rad.
    pub axis_angle_rad: f64,
    /// Radial clearance of the backup bearing of this plane, m.
    pub clearance_m: Option<f64>,
    /// Magnetic air gap of the AMB of this plane, m.
    pub air_gap_m: Option<f64>,
}

impl RigInfo {
    /// Sensor plane j goes with backup bearing j and radial AMB j (in file order).
    pub fn from_rig(cfg: &RigConfig) -> RigInfo {
        let planes = cfg
            .sensors
            .iter()
            .take(PLANES)
            .enumerate()
            .map(|(j, s)| PlaneInfo {
                name: s.name.clone(),
                axis_angle_rad: s.axis_angle_deg.to_radians(),
                clearance_m: cfg.backup_bearings.get(j).map(|b| b.radial_clearance_m),
                air_gap_m: cfg.ambs.get(j).map(|a| a.air_gap_m),
            })
            .collect();
        let mut axis_names = Vec::new();
        let mut max_current_a = Vec::new();
        for a in cfg.ambs.iter().take(2) {
            let imax = a
                .actuator
                .as_ref()
                .map(|x| x.max_control_current_a)
                .unwrap_or(0.0);
            for ax in ["x", "y"] {
                axis_names.push(format!("{}-{ax}", a.name));
                max_current_a.push(imax);
            }
        }
        RigInfo {
            name: cfg.rig.name.clone(),
            planes,
            axis_names,
            max_current_a,
            controller: crate::cosim::setup::controller_config(cfg, &cfg.rig.name).ok(),
        }
    }
}

/// How a log line is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogKind {
    /// A line the operator typed.
    Input,
    /// An accepted command, a reached wait, a status line.
    Ok,
    /// The controller refused a command (with its reason).
    Refused,
    /// A wait timed out, no answer, a bad line, a bus error.
    Error,
    /// Events seen on the bus (alarms, state changes).
    Event,
}

#[derive(Debug, Clone)]
pub struct LogLine {
    pub kind: LogKind,
    pub text: String,
}

/// Everything the console shows.
#[derive(Debug, Clone)]
pub struct Model {
    pub bus: String,
    pub node: u8,
    pub rig: Option<RigInfo>,
    /// The controller's last heartbeat and when it came.
    pub status: Option<StatusMsg>,
    pub status_at: Option<Instant>,
    /// The last sensor sample's cycle and measured speed.
    pub sample_cycle: Option<u32>,
    pub measured_speed_rad_s: Option<f64>,
    /// Orbit trail per radial sensor plane, m: in the rig's axes (x horizontal, y up)
    /// when a rig file is known, else in the sensor's own axes.
    pub orbit: Vec<Ring>,
    /// The planes' last readings were valid (both axes).
    pub plane_valid: [bool; PLANES],
    /// The controller's last command: control current per axis, enables, setpoint.
    pub current_cmd_a: Option<[f64; AXES]>,
    pub enable_mask: u8,
    pub setpoint_rad_s: Option<f64>,
    pub drive_enabled: bool,
    pub brake_engaged: bool,
    /// The amplifiers' measured currents and enables.
    pub current_meas_a: Option<[f64; AXES]>,
    pub amp_enabled: u8,
    pub amp_timeout: bool,
    pub last_alarm: Option<AlarmMsg>,
    /// The controller's last bus health (`ControllerBusHealth`; never on a link
    /// without a CAN controller).
    pub bus_health: Option<BusHealthMsg>,
    /// The last answer to one of this console's commands.
    pub last_answer: Option<LogLine>,
    /// What the console is running (a script line), if anything.
    pub busy: Option<String>,
    pub log: VecDeque<LogLine>,
    /// Frames decoded.
    pub messages: u64,
}

impl Model {
    /// The rig's `[controller]`, when the console was given the rig file.
    pub fn rig_controller(&self) -> Option<amb_controller::ControllerConfig> {
        self.rig.as_ref().and_then(|r| r.controller.clone())
    }

    pub fn new(bus: &str, node: u8, rig: Option<RigInfo>) -> Model {
        Model {
            bus: bus.to_string(),
            node,
            rig,
            status: None,
            status_at: None,
            sample_cycle: None,
            measured_speed_rad_s: None,
            orbit: (0..PLANES).map(|_| Ring::new(TRAIL)).collect(),
            plane_valid: [false; PLANES],
            current_cmd_a: None,
            enable_mask: 0,
            setpoint_rad_s: None,
            drive_enabled: false,
            brake_engaged: false,
            current_meas_a: None,
            amp_enabled: 0,
            amp_timeout: false,
            last_alarm: None,
            bus_health: None,
            last_answer: None,
            busy: None,
            log: VecDeque::with_capacity(LOG_LINES),
            messages: 0,
        }
    }

    pub fn log(&mut self, kind: LogKind, text: impl Into<String>) {
        if self.log.len() >= LOG_LINES {
            self.log.pop_front();
        }
        let l = LogLine {
            kind,
            text: text.into(),
        };
        if matches!(kind, LogKind::Ok | LogKind::Refused | LogKind::Error) {
            self.last_answer = Some(l.clone());
        }
        self.log.push_back(l);
    }

    /// A message seen on the bus. Never panics: every value is taken as it comes
    /// (a decoded frame has passed its CRC and layout checks; values may still be odd).
    pub fn update(&mut self, m: &Message) {
        self.messages = self.messages.wrapping_add(1);
        match m {
            Message::Status(s) => {
                if let Some(old) = self.status {
                    if old.state != s.state {
                        self.log(
                            LogKind::Event,
                            format!(
                                "state {} -> {}",
                                rig_io::convert::state_name(old.state),
                                rig_io::convert::state_name(s.state)
                            ),
                        );
                    }
                    if old.drop_counter != s.drop_counter {
                        self.log(LogKind::Event, format!("drop counter {}", s.drop_counter));
                    }
                }
                self.status = Some(*s);
                self.status_at = Some(Instant::now());
            }
            Message::Sensor(s) => {
                self.sample_cycle = Some(s.cycle);
                if s.speed_valid {
                    self.measured_speed_rad_s = Some(s.speed_rad_s);
                }
                for j in 0..PLANES {
                    let [u, v] = s.radial_m[j];
                    let valid = s.radial_valid[j][0] && s.radial_valid[j][1];
                    self.plane_valid[j] = valid;
                    if !(valid && u.is_finite() && v.is_finite()) {
                        continue;
                    }
                    let angle = self
                        .rig
                        .as_ref()
                        .and_then(|r| r.planes.get(j))
                        .map_or(0.0, |p| p.axis_angle_rad);
                    // Sensor axes rotated by `angle` from the rig's: back to the rig's.
                    let (sn, cs) = angle.sin_cos();
                    let p = (u * cs - v * sn, u * sn + v * cs);
                    if let Some(r) = self.orbit.get_mut(j) {
                        r.push(p);
                    }
                }
            }
            Message::Command(c) => {
                self.current_cmd_a = Some(c.current_a);
                self.enable_mask = c.enable_mask;
                self.setpoint_rad_s = Some(c.speed_setpoint_rad_s);
                self.drive_enabled = c.drive_enabled;
                self.brake_engaged = c.brake_engaged;
            }
            Message::AmpStatus(a) => {
                self.current_meas_a = Some(a.measured_a);
                self.amp_enabled = a.amp_enabled;
                self.amp_timeout = a.command_timeout;
            }
            Message::Alarm(a) => {
                self.log(
                    LogKind::Event,
                    format!(
                        "ALARM {} (latched {}) in state {} at cycle {}",
                        amb_controller::AlarmFlags(a.raised),
                        amb_controller::AlarmFlags(a.latched),
                        rig_io::convert::state_name(a.state),
                        a.cycle
                    ),
                );
                self.last_alarm = Some(*a);
            }
            Message::BusHealth(b) => {
                let old = self.bus_health.unwrap_or_default();
                let n = (b.channels as usize).min(b.channel.len());
                let mut lines = Vec::new();
                for (k, (c, name)) in b.channel[..n].iter().zip(self.bus.split('+')).enumerate() {
                    let was = (k < old.channels as usize).then(|| old.channel[k].state);
                    if was.is_some_and(|w| w != c.state) || (was.is_none() && c.state != 0) {
                        lines.push(format!(
                            "bus {name} {} (TX errors {}, RX errors {})",
                            rig_io::convert::bus_state_name(c.state),
                            c.tx_errors,
                            c.rx_errors
                        ));
                    }
                }
                for l in lines {
                    self.log(LogKind::Event, l);
                }
                if b.fault != old.fault {
                    self.log(
                        LogKind::Event,
                        if b.fault {
                            "bus fault: the controller's bus alarm"
                        } else {
                            "bus fault over (the alarm stays latched until reset)"
                        },
                    );
                }
                self.bus_health = Some(*b);
            }
            _ => {}
        }
    }

    /// The header's bus line (`bus: vcan0 error-active TX 0 RX 0 | … overruns 0
    /// txq-full 0 …`) and whether it needs the operator's eye (a channel not
    /// error-active, or the fault); `None` before the controller reported bus health.
    pub fn bus_line(&self) -> Option<(String, bool)> {
        self.bus_health.map(|b| {
            (
                format!("bus: {}", rig_io::convert::bus_health_text(&b, &self.bus)),
                rig_io::convert::bus_health_alarming(&b),
            )
        })
    }

    /// The name of control axis `k`.
    pub fn axis_name(&self, k: usize) -> String {
        if k == AXES - 1 {
            return "axial".into();
        }
        self.rig
            .as_ref()
            .and_then(|r| r.axis_names.get(k).cloned())
            .unwrap_or_else(|| format!("amb {} {}", k / 2, ["x", "y"][k % 2]))
    }

    /// The name of sensor plane `j`.
    pub fn plane_name(&self, j: usize) -> String {
        self.rig
            .as_ref()
            .and_then(|r| r.planes.get(j).map(|p| p.name.clone()))
            .unwrap_or_else(|| format!("plane {j}"))
    }

    pub fn plane(&self, j: usize) -> Option<&PlaneInfo> {
        self.rig.as_ref().and_then(|r| r.planes.get(j))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rig_io::message::SensorMsg;

    #[test]
    fn a_bus_health_frame_updates_the_header_and_logs_the_change() {
        use rig_io::bus_health::{BusHealth, BusState, ChannelsHealth};
        use rig_io::codec::{Decoder, Encoder, Frames, Shape};
        let mut m = Model::new("can0+can1", 16, None);
        assert_eq!(m.bus_line(), None);
        // As the controller sends it: encoded, then decoded from the frame.
        let wire = |ch1: BusHealth, fault: bool| {
            let h = ChannelsHealth::of(&[BusHealth::default(), ch1]);
            let mut enc = Encoder::new(Shape::Fd);
            let mut fr = Frames::new();
            enc.encode(
                &Message::BusHealth(rig_io::convert::bus_health_msg(&h, fault)),
                &mut fr,
            );
            Decoder::new(Shape::Fd).decode(&fr[0]).unwrap().unwrap()
        };
        m.update(&wire(BusHealth::default(), false));
        let (line, alarming) = m.bus_line().unwrap();
        assert_eq!(
            line,
            "bus: can0 error-active TX 0 RX 0 | can1 error-active TX 0 RX 0 | error frames 0 overruns 0 txq-full 0 bus-offs 0"
        );
        assert!(!alarming);
        assert!(m.log.is_empty());
        let off = BusHealth {
            state: BusState::BusOff,
            tx_errors: 255,
            error_frames: 4,
            tx_queue_full: 9,
            bus_off_count: 1,
            ..BusHealth::default()
        };
        m.update(&wire(off, true));
        let (line, alarming) = m.bus_line().unwrap();
        assert_eq!(
            line,
            "bus: can0 error-active TX 0 RX 0 | can1 bus-off TX 255 RX 0 | error frames 4 overruns 0 txq-full 9 bus-offs 1 | FAULT"
        );
        assert!(alarming);
        let log: Vec<&str> = m.log.iter().map(|l| l.text.as_str()).collect();
        assert_eq!(
            log,
            [
                "bus can1 bus-off (TX errors 255, RX errors 0)",
                "bus fault: the controller's bus alarm"
            ]
        );
    }

    #[test]
    fn the_ring_keeps_the_latest_points_in_order() {
        let mut r = Ring::new(3);
        assert!(r.is_empty() && r.last().is_none());
        for i in 0..5 {
            r.push((i as f64, 0.0));
        }
        assert_eq!(r.len(), 3);
        let xs: Vec<f64> = r.iter().map(|p| p.0).collect();
        assert_eq!(xs, vec![2.0, 3.0, 4.0]);
        assert_eq!(r.last(), Some((4.0, 0.0)));
    }

    #[test]
    fn sensor_readings_are_rotated_back_into_the_rig_axes_and_bad_ones_skipped() {
        let rig = RigInfo {
            planes: vec![PlaneInfo {
                axis_angle_rad: 45f64.to_radians(),
                ..PlaneInfo::default()
            }],
            ..RigInfo::default()
        };
        let mut m = Model::new("shm:t", 16, Some(rig));
        // The rotor straight down by d reads (-d/√2, -d/√2) in 45° sensor axes.
        let d = 90e-6;
        let h = d / 2f64.sqrt();
        let mut s = SensorMsg {
            radial_m: [[-h, -h], [f64::NAN, 0.0]],
            radial_valid: [[true, true], [true, true]],
            ..SensorMsg::default()
        };
        m.update(&Message::Sensor(s));
        let (x, y) = m.orbit[0].last().unwrap();
        assert!(x.abs() < 1e-12 && (y + d).abs() < 1e-12, "{x} {y}");
        assert!(m.orbit[1].is_empty(), "a NaN reading is not drawn");
        s.radial_valid[0][1] = false;
        m.update(&Message::Sensor(s));
        assert_eq!(m.orbit[0].len(), 1, "an invalid reading is not drawn");
    }
}
