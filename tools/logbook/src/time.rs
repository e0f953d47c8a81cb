//! UTC time stamps (RFC 3339, second resolution) without a calendar dependency.

use std::time::{SystemTime, UNIX_EPOCH};

/// `YYYY-MM-DDTHH:MM:SSZ` of `unix_s` seconds since 1970-01-01 UTC (proleptic
/// Gregorian; H. Hinnant's days-to-civil algorithm).
pub fn utc(unix_s: i64) -> String {
    let days = unix_s.div_euclid(86_400);
    let secs = unix_s.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        secs / 3600,
        secs % 3600 / 60,
        secs % 60
    )
}

/// Now, UTC.
pub fn now_utc() -> String {
    let s = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    utc(s)
}

/// Whether `s` is a date `YYYY-MM-DD` or a time `YYYY-MM-DDTHH:MM:SSZ` (the forms the
/// logbook stores; they sort as text in time order).
pub fn is_utc_stamp(s: &str) -> bool {
    let b = s.as_bytes();
    let digits =
        |r: std::ops::Range<usize>| r.clone().all(|i| b.get(i).is_some_and(u8::is_ascii_digit));
    let date = b.len() >= 10
        && digits(0..4)
        && b[4] == b'-'
        && digits(5..7)
        && b[7] == b'-'
        && digits(8..10);
    let num = |r: std::ops::Range<usize>| s[r].parse::<u32>().unwrap_or(u32::MAX);
    let in_range = |r: std::ops::Range<usize>, lo: u32, hi: u32| (lo..=hi).contains(&num(r));
    let date = date && in_range(5..7, 1, 12) && in_range(8..10, 1, 31);
    match b.len() {
        10 => date,
        20 => {
            date && b[10] == b'T'
                && digits(11..13)
                && b[13] == b':'
                && digits(14..16)
                && b[16] == b':'
                && digits(17..19)
                && b[19] == b'Z'
                && in_range(11..13, 0, 23)
                && in_range(14..16, 0, 59)
                && in_range(17..19, 0, 60)
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_instants() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        // 2000-02-29 12:34:56 UTC (a leap day of a century leap year).
        assert_eq!(utc(951_827_696), "2000-02-29T12:34:56Z");
        assert_eq!(utc(1_798_156_800), "2026-12-25T00:00:00Z");
        assert!(is_utc_stamp("2026-12-25") && is_utc_stamp(&utc(1_798_156_800)));
        assert!(!is_utc_stamp("25.12.2026") && !is_utc_stamp("2026-12-25 10:00"));
        assert!(!is_utc_stamp("2026-13-01") && !is_utc_stamp("2026-12-00"));
        assert!(!is_utc_stamp("2026-12-25T24:00:00Z") && !is_utc_stamp("2026-12-25T10:61:00Z"));
    }
}
