//! The DBC description of the protocol, generated from [`crate::layout`]: every FD
//! message, and every classic part as its own message (`<Name>_P<k>`), with the E2E
//! fields (`CRC`, `Counter`, classic `Part`) as signals. `configs/can/amb-hil.dbc` is
//! this text (`amb bus dbc > configs/can/amb-hil.dbc`); a test keeps them equal and
//! another decodes captured frames with Python cantools against the file.
//!
//! Besides the messages and signals it carries a comment on every message and signal
//! (`CM_`), the names of every coded signal's values (`VAL_`: states, commands,
//! results, refusal reasons, drop patterns and axes, from the layout's one table of
//! each), and each periodic message's cycle time at the reference 10 kHz loop with
//! the default bus profile (`GenMsgCycleTime`, in ms; FLOAT, because most of them come
//! every 0.1 ms: cantools reads it as `Message.cycle_time`). Event messages (alarm,
//! operator command and answer) have none.

use crate::layout::{
    self, MessageLayout, Sender, Signal, CLASSIC_HEADER, CLASSIC_PART, FD_HEADER, MESSAGES,
};
use crate::load::BusProfile;
use std::fmt::Write;

fn receivers(s: Sender) -> &'static str {
    match s {
        Sender::Rig => "CONTROLLER",
        Sender::Controller => "RIG,OPERATOR",
        Sender::Operator => "CONTROLLER",
    }
}

fn num(v: f64) -> String {
    // Shortest text that parses back to the same f64.
    let s = format!("{v:?}");
    s.strip_suffix(".0").map(str::to_string).unwrap_or(s)
}

fn sig_line(out: &mut String, name: &str, start: usize, s: &Signal, rx: &str) {
    let (lo, hi) = s.range();
    let _ = writeln!(
        out,
        " SG_ {name} : {start}|{}@1{} ({},0) [{}|{}] \"{}\" {rx}",
        s.bits,
        if s.signed { '-' } else { '+' },
        num(s.factor),
        num(lo),
        num(hi),
        s.unit
    );
}

fn header_sig(name: &'static str, bits: u32) -> Signal {
    Signal {
        name,
        offset: 0,
        bits,
        bit: 0,
        signed: false,
        factor: 1.0,
        unit: "",
        comment: "",
        values: &[],
    }
}

/// The loop rate the DBC's cycle times are given for, Hz (every shipped rig's).
pub const REFERENCE_LOOP_RATE_HZ: f64 = 10_000.0;

/// A periodic message's cycle time at the reference loop rate with the default bus
/// profile, ms; `None` for an event message.
pub fn cycle_time_ms(m: &MessageLayout) -> Option<f64> {
    let p = BusProfile::default();
    let loop_ms = 1e3 / REFERENCE_LOOP_RATE_HZ;
    match m.fd_id {
        id if id == layout::SENSOR.fd_id
            || id == layout::COMMAND.fd_id
            || id == layout::PLANT_TRUTH.fd_id =>
        {
            Some(loop_ms)
        }
        id if id == layout::AMP_STATUS.fd_id => Some(loop_ms * p.amp_status_every as f64),
        id if id == layout::STATUS.fd_id || id == layout::BUS_HEALTH.fd_id => {
            Some(1e3 / p.status_rate_hz)
        }
        _ => None,
    }
}

/// `VAL_` lines of the coded signals of one DBC message.
fn val_lines<'a>(o: &mut String, id: u32, signals: impl Iterator<Item = &'a Signal>) {
    for s in signals.filter(|s| !s.values.is_empty()) {
        let _ = write!(o, "VAL_ {id} {}", s.name);
        for (c, n) in s.values {
            let _ = write!(o, " {c} \"{n}\"");
        }
        o.push_str(" ;\n");
    }
}

fn start_bit(s: &Signal, byte: usize) -> usize {
    8 * byte + if s.bits == 1 { s.bit as usize } else { 0 }
}

/// The whole DBC text.
pub fn generate() -> String {
    let mut o = String::new();
    o.push_str("VERSION \"amb-hil 1\"\n\n");
    o.push_str("NS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tBA_DEF_DEF_\n\tVAL_\n\nBS_:\n\n");
    o.push_str("BU_: RIG CONTROLLER OPERATOR\n\n");
    let mut comments = String::new();
    let mut fd_ids = Vec::new();
    for m in MESSAGES {
        fd_message(&mut o, &mut comments, m);
        fd_ids.push(m.fd_id);
    }
    for m in MESSAGES {
        classic_messages(&mut o, &mut comments, m);
    }
    o.push_str(&comments);
    o.push_str("BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n");
    o.push_str("BA_DEF_ \"BusType\" STRING ;\n");
    o.push_str("BA_DEF_ BO_ \"GenMsgCycleTime\" FLOAT 0 100000;\n");
    o.push_str("BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n");
    o.push_str("BA_DEF_DEF_ \"BusType\" \"CAN FD\";\n");
    o.push_str("BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\n");
    for id in fd_ids {
        let _ = writeln!(o, "BA_ \"VFrameFormat\" BO_ {id} 14;");
    }
    for m in MESSAGES {
        if let Some(ms) = cycle_time_ms(m) {
            let _ = writeln!(o, "BA_ \"GenMsgCycleTime\" BO_ {} {};", m.fd_id, num(ms));
            for k in 0..m.classic_parts() {
                let id = m.classic_id + k as u32;
                let _ = writeln!(o, "BA_ \"GenMsgCycleTime\" BO_ {id} {};", num(ms));
            }
        }
    }
    for m in MESSAGES {
        val_lines(&mut o, m.fd_id, m.signals.iter());
        for k in 0..m.classic_parts() {
            let part = m.signals.iter().filter(|s| s.offset / CLASSIC_PART == k);
            val_lines(&mut o, m.classic_id + k as u32, part);
        }
    }
    o
}

fn fd_message(o: &mut String, c: &mut String, m: &MessageLayout) {
    let rx = receivers(m.sender);
    let _ = writeln!(
        o,
        "BO_ {} {}: {} {}",
        m.fd_id,
        m.name,
        m.fd_len(),
        m.sender.dbc_name()
    );
    sig_line(o, "CRC", 0, &header_sig("CRC", 16), rx);
    sig_line(o, "Counter", 16, &header_sig("Counter", 8), rx);
    for s in m.signals {
        sig_line(o, s.name, start_bit(s, FD_HEADER + s.offset), s, rx);
    }
    o.push('\n');
    let _ = writeln!(c, "CM_ BO_ {} \"{}\";", m.fd_id, m.comment);
    let _ = writeln!(
        c,
        "CM_ SG_ {} CRC \"CRC-16/CCITT-FALSE over bytes 2.. and the id (E2E profile 5 style)\";",
        m.fd_id
    );
    let _ = writeln!(c, "CM_ SG_ {} Counter \"rolling counter 0-255\";", m.fd_id);
    for s in m.signals {
        let _ = writeln!(c, "CM_ SG_ {} {} \"{}\";", m.fd_id, s.name, s.comment);
    }
}

fn classic_messages(o: &mut String, c: &mut String, m: &MessageLayout) {
    let rx = receivers(m.sender);
    for k in 0..m.classic_parts() {
        let id = m.classic_id + k as u32;
        let _ = writeln!(o, "BO_ {id} {}_P{k}: 8 {}", m.name, m.sender.dbc_name());
        sig_line(o, "CRC", 0, &header_sig("CRC", 8), rx);
        sig_line(o, "Counter", 8, &header_sig("Counter", 4), rx);
        sig_line(o, "Part", 12, &header_sig("Part", 4), rx);
        for s in m.signals.iter().filter(|s| s.offset / CLASSIC_PART == k) {
            let byte = CLASSIC_HEADER + s.offset - k * CLASSIC_PART;
            sig_line(o, s.name, start_bit(s, byte), s, rx);
        }
        o.push('\n');
        let _ = writeln!(
            c,
            "CM_ BO_ {id} \"{} (classic part {k} of {})\";",
            m.comment,
            m.classic_parts()
        );
        let _ = writeln!(
            c,
            "CM_ SG_ {id} CRC \"CRC-8 SAE J1850 over the id and bytes 1-7 (E2E profile 1 style)\";"
        );
        let _ = writeln!(
            c,
            "CM_ SG_ {id} Counter \"rolling counter 0-15, the same in every part of one message\";"
        );
        let _ = writeln!(
            c,
            "CM_ SG_ {id} Part \"part index {k} (payload bytes {}-{})\";",
            k * CLASSIC_PART,
            k * CLASSIC_PART + CLASSIC_PART - 1
        );
        for s in m.signals.iter().filter(|s| s.offset / CLASSIC_PART == k) {
            let _ = writeln!(c, "CM_ SG_ {id} {} \"{}\";", s.name, s.comment);
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_signal_appears() {
        let t = super::generate();
        for m in crate::layout::MESSAGES {
            for s in m.signals {
                assert!(t.contains(&format!(" SG_ {} :", s.name)), "{}", s.name);
            }
            assert!(t.contains(&format!("BO_ {} {}:", m.fd_id, m.name)));
        }
    }
}
