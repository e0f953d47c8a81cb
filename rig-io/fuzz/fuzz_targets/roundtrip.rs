//! Arbitrary SensorMsg, CommandMsg and AmpStatusMsg values (from the fuzzer's bytes: raw f64 bit
//! patterns, NaN and infinities included, or integers on the signal's LSB grid),
//! encoded and decoded in both shapes: the decoded values are within half an LSB of
//! the sent ones, or saturated to the signal's range limit (NaN: 0), integers and
//! flags exact, and nothing panics.

#![no_main]
#![allow(clippy::needless_range_loop)] // parallel arrays of values and signal names

use libfuzzer_sys::fuzz_target;
use rig_io::codec::Frames;
use rig_io::layout::{Signal, AMP_STATUS, COMMAND, SENSOR};
use rig_io::message::{AmpStatusMsg, CommandMsg, SensorMsg};
use rig_io::{Decoder, Encoder, Message, Shape};

struct Bytes<'a>(&'a [u8], usize);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let b = self.0.get(self.1).copied().unwrap_or(0);
        self.1 += 1;
        b
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    fn u64(&mut self) -> u64 {
        (self.u32() as u64) | (self.u32() as u64) << 32
    }
    fn bool(&mut self) -> bool {
        self.u8() & 1 != 0
    }
    /// A value for signal `s`: raw bits, or near the LSB grid, or near the range limit.
    fn value(&mut self, s: &Signal) -> f64 {
        let sel = self.u8();
        let x = self.u64();
        match sel % 4 {
            0 => f64::from_bits(x),
            1 => (x as i32) as f64 * s.factor,
            2 => (x as i64 as f64) * s.factor * 1e-6,
            _ => {
                let (lo, hi) = s.range();
                let t = (x >> 11) as f64 / (1u64 << 53) as f64; // [0, 1)
                lo + (hi - lo) * (1.2 * t - 0.1)
            }
        }
    }
}

fn sig(l: &rig_io::layout::MessageLayout, n: &str) -> &'static Signal {
    l.signal(n).unwrap()
}

/// `got` is `sent` to within half an LSB, or saturated.
fn check(s: &Signal, sent: f64, got: f64) {
    let (lo, hi) = s.range();
    let (rlo, rhi) = s.raw_range();
    if sent.is_nan() {
        assert_eq!(got, 0.0, "{}: NaN sent", s.name);
        return;
    }
    let r = (sent / s.factor).round();
    if r > rhi as f64 {
        assert_eq!(got, hi, "{}: {sent} saturates high", s.name);
    } else if r < rlo as f64 {
        assert_eq!(got, lo, "{}: {sent} saturates low", s.name);
    } else {
        let tol = 0.5 * s.factor + 4.0 * f64::EPSILON * sent.abs().max(got.abs());
        assert!(
            (got - sent).abs() <= tol,
            "{}: sent {sent}, got {got}, LSB {}",
            s.name,
            s.factor
        );
    }
}

fn check_sensor(a: &SensorMsg, b: &SensorMsg) {
    let names = [["Radial0X", "Radial0Y"], ["Radial1X", "Radial1Y"]];
    for j in 0..2 {
        for k in 0..2 {
            check(
                sig(&SENSOR, names[j][k]),
                a.radial_m[j][k],
                b.radial_m[j][k],
            );
        }
    }
    check(sig(&SENSOR, "Axial"), a.axial_m, b.axial_m);
    check(sig(&SENSOR, "Speed"), a.speed_rad_s, b.speed_rad_s);
    assert_eq!(
        (
            a.cycle,
            a.radial_valid,
            a.axial_valid,
            a.speed_valid,
            a.amp_enabled
        ),
        (
            b.cycle,
            b.radial_valid,
            b.axial_valid,
            b.speed_valid,
            b.amp_enabled
        )
    );
}

fn check_command(a: &CommandMsg, b: &CommandMsg) {
    for k in 0..5 {
        check(
            sig(&COMMAND, &format!("Current{k}")),
            a.current_a[k],
            b.current_a[k],
        );
    }
    check(
        sig(&COMMAND, "BrakeTorque"),
        a.brake_torque_n_m,
        b.brake_torque_n_m,
    );
    check(
        sig(&COMMAND, "SpeedSetpoint"),
        a.speed_setpoint_rad_s,
        b.speed_setpoint_rad_s,
    );
    assert_eq!(
        (
            a.cycle,
            a.enable_mask,
            a.drive_enabled,
            a.brake_engaged,
            a.run_end
        ),
        (
            b.cycle,
            b.enable_mask,
            b.drive_enabled,
            b.brake_engaged,
            b.run_end
        )
    );
}

fn check_amp_status(a: &AmpStatusMsg, b: &AmpStatusMsg) {
    for k in 0..5 {
        check(
            sig(&AMP_STATUS, &format!("Measured{k}")),
            a.measured_a[k],
            b.measured_a[k],
        );
    }
    assert_eq!(
        (a.cycle, a.amp_enabled, a.command_timeout, a.rig_stopped),
        (b.cycle, b.amp_enabled, b.command_timeout, b.rig_stopped)
    );
}

fuzz_target!(|input: &[u8]| {
    let mut by = Bytes(input, 0);
    let mut msgs = Vec::new();
    // up to four rounds of the three, so counters advance too
    for _ in 0..(1 + input.len() / 160).min(4) {
        let mut s = SensorMsg {
            cycle: by.u32(),
            amp_enabled: by.u8(),
            axial_valid: by.bool(),
            speed_valid: by.bool(),
            ..SensorMsg::default()
        };
        for j in 0..2 {
            for k in 0..2 {
                s.radial_valid[j][k] = by.bool();
                s.radial_m[j][k] = by.value(sig(&SENSOR, "Radial0X"));
            }
        }
        s.axial_m = by.value(sig(&SENSOR, "Axial"));
        s.speed_rad_s = by.value(sig(&SENSOR, "Speed"));
        let mut c = CommandMsg {
            cycle: by.u32(),
            enable_mask: by.u8(),
            drive_enabled: by.bool(),
            brake_engaged: by.bool(),
            run_end: by.bool(),
            ..CommandMsg::default()
        };
        for k in 0..5 {
            c.current_a[k] = by.value(sig(&COMMAND, "Current0"));
        }
        c.brake_torque_n_m = by.value(sig(&COMMAND, "BrakeTorque"));
        c.speed_setpoint_rad_s = by.value(sig(&COMMAND, "SpeedSetpoint"));
        let mut a = AmpStatusMsg {
            cycle: by.u32(),
            amp_enabled: by.u8(),
            command_timeout: by.bool(),
            rig_stopped: by.bool(),
            ..AmpStatusMsg::default()
        };
        for k in 0..5 {
            a.measured_a[k] = by.value(sig(&AMP_STATUS, "Measured0"));
        }
        msgs.push(Message::Sensor(s));
        msgs.push(Message::Command(c));
        msgs.push(Message::AmpStatus(a));
    }
    for shape in [Shape::Fd, Shape::Classic] {
        let mut e = Encoder::new(shape);
        let mut d = Decoder::new(shape);
        let mut out = Frames::new();
        for m in &msgs {
            e.encode(m, &mut out);
            let mut got = None;
            for f in &out {
                if let Some(g) = d.decode(f).expect("an encoded frame decodes") {
                    assert!(got.is_none());
                    got = Some(g);
                }
            }
            match (m, got.expect("a whole message")) {
                (Message::Sensor(a), Message::Sensor(b)) => check_sensor(a, &b),
                (Message::Command(a), Message::Command(b)) => check_command(a, &b),
                (Message::AmpStatus(a), Message::AmpStatus(b)) => check_amp_status(a, &b),
                (a, b) => panic!("sent {a:?}, got {b:?}"),
            }
        }
        assert_eq!(d.stats.accepted, msgs.len() as u64);
        assert_eq!(d.stats.lost + d.stats.refused() + d.stats.incomplete, 0);
    }
});
