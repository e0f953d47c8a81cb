//! The DBC description of the protocol, generated from [`crate::layout`]: every FD
//! message, and every classic part as its own message (`<Name>_P<k>`), with the E2E
//! fields (`CRC`, `Counter`, classic `Part`) as signals. `configs/can/amb-hil.dbc` is
//! this text (`amb bus dbc > configs/can/amb-hil.dbc`); a test keeps them equal and
//! another decodes captured frames with Python cantools against the file.

use crate::layout::{
    MessageLayout, Sender, Signal, CLASSIC_HEADER, CLASSIC_PART, FD_HEADER, MESSAGES,
};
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
    }
}

fn start_bit(s: &Signal, byte: usize) -> usize {
    8 * byte + if s.bits == 1 { s.bit as usize } else { 0 }
}

/// The whole DBC text.
pub fn generate() -> String {
    let mut o = String::new();
    o.push_str("VERSION \"amb-hil 1\"\n\n");
    o.push_str("NS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tBA_DEF_DEF_\n\nBS_:\n\n");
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
    o.push_str("BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n");
    o.push_str("BA_DEF_DEF_ \"BusType\" \"CAN FD\";\n");
    for id in fd_ids {
        let _ = writeln!(o, "BA_ \"VFrameFormat\" BO_ {id} 14;");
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
