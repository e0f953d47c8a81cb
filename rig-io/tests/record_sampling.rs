//! Records are uniformly sampled, every k-th loop cycle, and decimated rather than
//! resampled (they hold the controller's own samples, the inputs an exact replay
//! needs). So nothing filters above a record's Nyquist frequency: a sensor tone above
//! it shows at its alias |f − n·f_rec|, exactly as the sampling theorem predicts, and a
//! tone below it where it is. A rate that does not divide the loop rate is refused.

use rig_io::recorder::mcap_out::{RecordCompression, RecordEncoding, RecordInfo};
use rig_io::recorder::replay;
use rig_io::recorder::run::{Recorder, RecorderConfig};
use rig_io::recorder::sample::{RecordSample, VALID_SPEED};
use rig_io::recorder::window::WindowConfig;
use std::f64::consts::PI;

const LOOP_HZ: f64 = 10_000.0;
const RECORD_HZ: f64 = 2_000.0;

fn config(dir: &std::path::Path, rate: f64) -> (RecorderConfig, RecordInfo) {
    (
        RecorderConfig {
            dir: dir.to_path_buf(),
            window: WindowConfig {
                sample_rate_hz: rate,
                pretrigger_s: 0.0,
                record_s: 0.6,
                until_stopped: false,
                max_record_s: 600.0,
            },
            keep: 4,
            delevitation_m: 1.0,
            stopped_below_rad_s: 1.0,
            trigger_at_start: true,
            notify: None,
        },
        RecordInfo {
            rig: "tone".into(),
            rig_text: "[rig]\nname = \"tone\"\n".into(),
            loop_rate_hz: LOOP_HZ,
            sample_rate_hz: rate,
            pretrigger_s: 0.0,
            record_s: 0.6,
            axis_names: ["a-x", "a-y"].map(String::from).to_vec(),
            plane_names: vec!["a".into()],
            encoding: RecordEncoding::Protobuf,
            compression: RecordCompression::None,
        },
    )
}

/// Record 0.5 s of a 10 kHz loop whose sensor reads a tone of `f_hz`; the record's
/// sample times and that sensor's values.
fn record_tone(f_hz: f64, tag: &str) -> (Vec<f64>, Vec<f64>) {
    let dir = std::env::temp_dir().join(format!("amb-tone-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (cfg, info) = config(&dir, RECORD_HZ);
    let mut r = Recorder::start(cfg, info).unwrap();
    for k in 0..5_000u64 {
        let t = k as f64 / LOOP_HZ;
        let mut s = RecordSample {
            cycle: k,
            time_s: t,
            valid: 0b11 | VALID_SPEED,
            ..RecordSample::default()
        };
        s.sensor_m[0][0] = 1e-6 * (2.0 * PI * f_hz * t).sin();
        r.push_waiting(&s);
    }
    let sum = r.finish();
    let path = &sum.records[0].1;
    let rep = replay::read(&std::fs::read(path).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (
        rep.samples.iter().map(|s| s.time_s).collect(),
        rep.samples.iter().map(|s| s.sensor_m[0]).collect(),
    )
}

/// The frequency of the largest DFT line of `x` sampled at `fs` (1 Hz steps).
fn peak_hz(x: &[f64], fs: f64) -> f64 {
    let mut best = (0.0, 0.0);
    for f in 1..(fs / 2.0) as usize {
        let w = 2.0 * PI * f as f64 / fs;
        let (mut re, mut im) = (0.0, 0.0);
        for (n, v) in x.iter().enumerate() {
            re += v * (w * n as f64).cos();
            im -= v * (w * n as f64).sin();
        }
        let a = re.hypot(im);
        if a > best.1 {
            best = (f as f64, a);
        }
    }
    best.0
}

#[test]
fn a_tone_above_the_record_nyquist_shows_at_its_alias_and_the_grid_is_uniform() {
    let (t, x) = record_tone(1_300.0, "above");
    assert_eq!(x.len(), 1000, "0.5 s at 2 kHz");
    for w in t.windows(2) {
        assert!((w[1] - w[0] - 1.0 / RECORD_HZ).abs() < 1e-12, "{w:?}");
    }
    // 1300 Hz sampled at 2000 Hz: alias at 2000 − 1300 = 700 Hz.
    assert_eq!(peak_hz(&x, RECORD_HZ), 700.0);
    // Below the Nyquist frequency a tone stays where it is.
    let (_, y) = record_tone(300.0, "below");
    assert_eq!(peak_hz(&y, RECORD_HZ), 300.0);
}

#[test]
fn a_record_rate_that_does_not_divide_the_loop_rate_is_refused() {
    let dir = std::env::temp_dir().join(format!("amb-tone-1750-{}", std::process::id()));
    let (cfg, info) = config(&dir, 1750.0);
    let e = Recorder::start(cfg, info).err().unwrap();
    assert!(e.contains("does not divide the loop rate 10000 Hz"), "{e}");
    assert!(e.contains("2000"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `notify` tells each complete record; a recorder dropped without `finish` (a run
/// that ended in an error) still closes its record and hangs up, so a listener (the
/// bearing logbook) is never left waiting.
#[test]
fn a_dropped_recorder_tells_its_record_and_hangs_up() {
    let dir = std::env::temp_dir().join(format!("amb-notify-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut cfg, info) = config(&dir, RECORD_HZ);
    let (tx, rx) = std::sync::mpsc::channel();
    cfg.notify = Some(tx);
    let mut r = Recorder::start(cfg, info).unwrap();
    for k in 0..1_000u64 {
        r.push_waiting(&RecordSample {
            cycle: k,
            time_s: k as f64 / LOOP_HZ,
            valid: 0b11 | VALID_SPEED,
            ..RecordSample::default()
        });
    }
    drop(r);
    let wait = std::time::Duration::from_secs(10);
    let (n, path) = rx.recv_timeout(wait).expect("the record is told");
    assert_eq!(n, 1);
    let rep = replay::read(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(rep.samples.len(), 200, "0.1 s at 2 kHz, closed whole");
    assert!(matches!(
        rx.recv_timeout(wait),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected)
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
