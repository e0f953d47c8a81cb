//! candump `-L` log lines (`(1699999999.123456) vcan0 100##1DEADBEEF`): the format of
//! can-utils' candump and canplayer, so that a bus logged here replays with canplayer
//! and a candump capture replays here.
//!
//! Classic frames are `III#DD…` (3 hex digits, 8 for extended ids), CAN FD frames
//! `III##FDD…` with the flags nibble F (1 = bit-rate switch, 2 = error state
//! indicator). Remote and error frames are refused with the line number.

use crate::frame::Frame;

/// One logged frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    pub time_s: f64,
    pub interface: String,
    pub frame: Frame,
}

/// A line that is not a candump `-L` data frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {problem}: `{text}`")]
pub struct ParseError {
    pub line: usize,
    pub problem: String,
    pub text: String,
}

/// Format one frame as candump `-L` does (microsecond timestamp).
pub fn format_line(time_s: f64, interface: &str, f: &Frame) -> String {
    let mut s = String::with_capacity(40 + 2 * f.len());
    let secs = time_s.floor();
    let us = ((time_s - secs) * 1e6).round().min(999_999.0);
    s.push_str(&format!(
        "({:010}.{:06}) {} ",
        secs as u64, us as u64, interface
    ));
    if f.extended {
        s.push_str(&format!("{:08X}", f.id));
    } else {
        s.push_str(&format!("{:03X}", f.id));
    }
    if f.fd {
        s.push_str("##1");
    } else {
        s.push('#');
    }
    for b in f.data() {
        s.push_str(&format!("{b:02X}"));
    }
    s
}

fn hex_bytes(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| s.get(i..i + 2).and_then(|h| u8::from_str_radix(h, 16).ok()))
        .collect()
}

/// Parse one line (`line` is its number, for the error).
pub fn parse_line(text: &str, line: usize) -> Result<LogLine, ParseError> {
    let err = |p: &str| ParseError {
        line,
        problem: p.to_string(),
        text: text.chars().take(120).collect(),
    };
    let mut parts = text.split_whitespace();
    let ts = parts.next().ok_or_else(|| err("empty line"))?;
    let ts = ts
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| err("timestamp must be `(seconds.micros)`"))?;
    let time_s: f64 = ts.parse().map_err(|_| err("timestamp is not a number"))?;
    let interface = parts
        .next()
        .ok_or_else(|| err("no interface name"))?
        .to_string();
    let body = parts.next().ok_or_else(|| err("no frame"))?;
    if parts.next().is_some() {
        return Err(err("trailing text after the frame"));
    }
    let (id_s, rest) = body
        .split_once('#')
        .ok_or_else(|| err("frame without `#`"))?;
    let extended = match id_s.len() {
        3 => false,
        8 => true,
        _ => return Err(err("identifier must have 3 or 8 hex digits")),
    };
    let id = u32::from_str_radix(id_s, 16).map_err(|_| err("identifier is not hex"))?;
    let (fd, data_s) = match rest.strip_prefix('#') {
        Some(r) => {
            let mut c = r.chars();
            let flags = c
                .next()
                .ok_or_else(|| err("CAN FD frame without flags nibble"))?;
            if !flags.is_ascii_hexdigit() {
                return Err(err("CAN FD flags must be one hex digit"));
            }
            (true, c.as_str())
        }
        None => {
            if rest.starts_with('R') || rest.starts_with('r') {
                return Err(err("remote frames are not supported"));
            }
            (false, rest)
        }
    };
    let data = hex_bytes(data_s).ok_or_else(|| err("data is not an even number of hex digits"))?;
    let frame = Frame::new(id, extended, fd, &data).map_err(|e| err(&e.to_string()))?;
    Ok(LogLine {
        time_s,
        interface,
        frame,
    })
}

/// Parse a whole log; blank lines are skipped, the first bad line is an error.
pub fn parse_log(text: &str) -> Result<Vec<LogLine>, ParseError> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| parse_line(l.trim(), i + 1))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let f = Frame::new(
            0x100,
            false,
            true,
            &[0xDE, 0xAD, 0xBE, 0xEF, 0, 0, 0, 0, 1, 2, 3, 4],
        )
        .unwrap();
        let l = format_line(1699999999.123456, "vcan0", &f);
        assert_eq!(
            l,
            "(1699999999.123456) vcan0 100##1DEADBEEF0000000001020304"
        );
        let p = parse_line(&l, 1).unwrap();
        assert_eq!(p.frame, f);
        assert!((p.time_s - 1699999999.123456).abs() < 1e-6);
        let c = parse_line("(0.5) can1 12345678#0102", 1).unwrap();
        assert!(c.frame.extended && !c.frame.fd && c.frame.data() == [1, 2]);
        for bad in [
            "",
            "(x) vcan0 100#00",
            "(1.0) vcan0",
            "(1.0) vcan0 1000#00",
            "(1.0) vcan0 100#0",
            "(1.0) vcan0 100#R",
            "(1.0) vcan0 100#000000000000000000",
            "(1.0) vcan0 100##1000",
            "(1.0) vcan0 800#00",
        ] {
            assert!(parse_line(bad, 3).is_err(), "{bad}");
        }
        let e = parse_log("(1.0) vcan0 100#00\n\n(2.0) vcan0 zz#00\n").unwrap_err();
        assert_eq!(e.line, 3);
    }
}
