//! Position and speed sensors as the controller sees them: rotated axes, gain,
//! quantisation, a delay of exactly N samples, seeded noise with the configured rms,
//! bit-identical with the same seed, different with another, and never touching the
//! dynamics.

use plant_model::config::{workspace_config, SpeedSensorConfig};
use plant_model::sensor::PositionSensor;
use plant_model::{InitialCondition, Plant, RigConfig};

fn expander(noise: f64, q: f64, delay: usize) -> RigConfig {
    let mut cfg = RigConfig::load(&workspace_config("rigs/expander.toml")).unwrap();
    for s in cfg.sensors.iter_mut() {
        s.noise_rms_m = noise;
        s.quantization_m = q;
        s.delay_samples = delay;
    }
    cfg.speed_sensor = Some(SpeedSensorConfig {
        noise_rms_rad_s: 0.0,
        quantization_rad_s: 0.0,
        delay_samples: delay,
    });
    cfg
}

fn start(p: &mut Plant, position_m: [f64; 2], velocity_m_s: [f64; 2], speed_rad_s: f64) {
    p.set_initial(InitialCondition {
        speed_rad_s,
        position_m,
        velocity_m_s,
    });
}

#[test]
fn sensor_axes_are_rotated_45_degrees() {
    let mut cfg = expander(0.0, 0.0, 0);
    cfg.sensors[1].gain = 1.02;
    let mut p = Plant::new(&cfg).unwrap();
    start(&mut p, [0.0; 2], [0.0; 2], 0.0);
    let base = p.output().sensors.clone();
    // 10 µm along plant x: +7.07 µm on the 45° axis, −7.07 µm on the 135° axis.
    start(&mut p, [10e-6, 0.0], [0.0; 2], 0.0);
    let o = p.output();
    let c = 10e-6 / 2f64.sqrt();
    for (s, b) in o.sensors.iter().zip(&base) {
        let d = [s[0] - b[0], s[1] - b[1]];
        assert!(
            (d[0] - c).abs() < 1e-15 && (d[1] + c).abs() < 1e-15,
            "{d:?}"
        );
    }
    // Straight down (gravity's direction): −7.07 µm on both axes, as in 003_… Fig. 5.
    start(&mut p, [0.0, -10e-6], [0.0; 2], 0.0);
    let o = p.output();
    for (s, b) in o.sensors.iter().zip(&base) {
        let d = [s[0] - b[0], s[1] - b[1]];
        assert!(
            (d[0] + c).abs() < 1e-15 && (d[1] + c).abs() < 1e-15,
            "{d:?}"
        );
    }
    // Ideal sensor: the reading is the truth; with a gain, gain × truth.
    assert_eq!(o.sensor_readings[0], o.sensors[0]);
    for k in 0..2 {
        assert_eq!(o.sensor_readings[1][k], 1.02 * o.sensors[1][k]);
    }
    assert_eq!(p.position_sensors()[0].axis_angle_rad, 45f64.to_radians());
}

#[test]
fn readings_are_quantised_to_the_lsb() {
    let q = 0.5e-6;
    let mut p = Plant::new(&expander(0.0, q, 0)).unwrap();
    let mut levels = Vec::new();
    for k in 0..=400 {
        let x = k as f64 * 0.01e-6;
        start(&mut p, [x, 0.0], [0.0; 2], 0.0);
        let o = p.output();
        for (r, t) in o.sensor_readings.iter().zip(&o.sensors) {
            for ax in 0..2 {
                let n = r[ax] / q;
                assert!(
                    (n - n.round()).abs() < 1e-9,
                    "{} is not a multiple of {q}",
                    r[ax]
                );
                assert!(
                    (r[ax] - t[ax]).abs() <= 0.5 * q * (1.0 + 1e-9),
                    "{r:?} vs {t:?}"
                );
            }
        }
        levels.push(o.sensor_readings[0][0]);
    }
    levels.dedup();
    // 4 µm along x is 2.83 µm along the 45° axis: 6 steps of exactly one LSB.
    assert!(levels.len() >= 6, "{levels:?}");
    for w in levels.windows(2) {
        assert!(
            ((w[1] - w[0]) / q - 1.0).abs() < 1e-9,
            "step {} m",
            w[1] - w[0]
        );
    }
}

#[test]
fn delay_is_exactly_n_samples() {
    for n in [0usize, 1, 3] {
        let mut p = Plant::new(&expander(0.0, 0.0, n)).unwrap();
        assert_eq!(p.position_sensors()[0].delay_samples(), n);
        assert_eq!(p.speed_sensor().delay_samples(), n);
        // A drop at speed: the rotor moves at once, hits the bearing and loses speed.
        start(&mut p, [0.0; 2], [0.02, -0.03], 3000.0);
        let mut truth = vec![p.output().sensors.clone()];
        let mut read = vec![p.output().sensor_readings.clone()];
        let mut speed = vec![p.output().speed_rad_s];
        let mut meas = vec![p.output().measured_speed_rad_s];
        let input = p.idle_input();
        for _ in 0..300 {
            let o = p.step(1e-4, &input).unwrap();
            truth.push(o.sensors.clone());
            read.push(o.sensor_readings.clone());
            speed.push(o.speed_rad_s);
            meas.push(o.measured_speed_rad_s);
        }
        assert!(
            speed[300] < speed[0] - 1.0,
            "the speed must change: {}",
            speed[300]
        );
        for k in 0..read.len() {
            let src = k.saturating_sub(n);
            assert_eq!(read[k], truth[src], "delay {n}, sample {k}");
            assert_eq!(meas[k], speed[src], "delay {n}, sample {k}");
            if k > n && n > 0 {
                assert_ne!(read[k], truth[k], "delay {n}, sample {k} must lag");
            }
        }
    }
}

#[test]
fn noise_has_the_configured_rms_over_1e5_samples() {
    // 25 000 interface samples × 2 sensors × 2 axes of the rotor resting in its
    // bearings: reading − truth is the noise alone.
    let sigma = 0.4e-6;
    let mut p = Plant::new(&expander(sigma, 0.0, 0)).unwrap();
    start(&mut p, [0.0; 2], [0.0; 2], 0.0);
    let input = p.idle_input();
    let (mut n, mut sum, mut sum2, mut cross) = (0usize, 0.0, 0.0, 0.0);
    for _ in 0..25_000 {
        let o = p.step(1e-4, &input).unwrap();
        for (r, t) in o.sensor_readings.iter().zip(&o.sensors) {
            let e = [r[0] - t[0], r[1] - t[1]];
            for v in e {
                sum += v;
                sum2 += v * v;
                n += 1;
            }
            cross += e[0] * e[1];
        }
    }
    assert_eq!(n, 100_000);
    let rms = (sum2 / n as f64).sqrt();
    let mean = sum / n as f64;
    let corr = cross / (n as f64 / 2.0) / (sigma * sigma);
    eprintln!(
        "noise rms {:.4} µm (configured {:.4}), mean {:.2e} µm, x–y correlation {corr:.4}",
        rms * 1e6,
        sigma * 1e6,
        mean * 1e6
    );
    assert!((rms / sigma - 1.0).abs() < 0.05, "rms {rms}");
    assert!(mean.abs() < 4.0 * sigma / (n as f64).sqrt(), "mean {mean}");
    assert!(corr.abs() < 0.02, "axes correlated: {corr}");
    // Per sensor, straight from the signal chain: 1e5 samples of each axis.
    let cfg = expander(sigma, 0.0, 0);
    let mut s = PositionSensor::from_config(&cfg.sensors[0], 0, 42);
    let mut s2 = 0.0;
    for _ in 0..100_000 {
        let r = s.sample([0.0; 2]);
        s2 += r[0] * r[0];
    }
    let rms = (s2 / 1e5).sqrt();
    assert!((rms / sigma - 1.0).abs() < 0.05, "rms {rms}");
}

fn noisy_trace(p: &mut Plant) -> (Vec<u64>, Vec<u64>) {
    start(p, [1e-5, 0.0], [0.0, -0.02], 3000.0);
    let input = p.idle_input();
    let (mut read, mut truth) = (Vec::new(), Vec::new());
    for _ in 0..400 {
        let o = p.step(1e-4, &input).unwrap();
        for (r, t) in o.sensor_readings.iter().zip(&o.sensors) {
            read.extend(r.iter().map(|v| v.to_bits()));
            truth.extend(t.iter().map(|v| v.to_bits()));
        }
        read.push(o.measured_speed_rad_s.to_bits());
        for b in &o.bearings {
            truth.push(b.normal_force_n.to_bits());
        }
        truth.push(o.speed_rad_s.to_bits());
    }
    (read, truth)
}

#[test]
fn same_seed_gives_bit_identical_readings_another_seed_other_noise() {
    // The shipped config: noise, quantisation, one sample of delay, speed sensor.
    let cfg = RigConfig::load(&workspace_config("rigs/expander.toml")).unwrap();
    assert!(cfg
        .sensors
        .iter()
        .all(|s| s.noise_rms_m > 0.0 && s.delay_samples == 1));
    let (a, ta) = noisy_trace(&mut Plant::new(&cfg).unwrap());
    let mut p = Plant::new(&cfg).unwrap();
    let (b, tb) = noisy_trace(&mut p);
    // (assert! rather than assert_eq!: the traces are long.)
    assert!(a == b, "same config and seed");
    assert!(ta == tb);
    // set_initial restarts the noise (and the run): the same plant repeats itself.
    let (c, tc) = noisy_trace(&mut p);
    assert!(a == c, "set_initial restarts the streams");
    assert!(ta == tc, "set_initial restarts the run");
    // Another seed: other readings, identical dynamics.
    p.set_seed(7);
    assert_eq!(p.seed(), 7);
    let (d, td) = noisy_trace(&mut p);
    assert!(a != d);
    assert!(ta == td, "the noise must not enter the dynamics");
    let differing = a.iter().zip(&d).filter(|(x, y)| x != y).count();
    assert!(differing > a.len() / 2, "{differing} of {}", a.len());
    // The seed from the rig file.
    let mut cfg7 = cfg.clone();
    cfg7.rig.seed = 7;
    let (e, _) = noisy_trace(&mut Plant::new(&cfg7).unwrap());
    assert!(d == e, "[rig] seed = 7 is set_seed(7)");
}

#[test]
fn speed_reading_is_quantised() {
    let mut cfg = expander(0.0, 0.0, 0);
    cfg.speed_sensor = Some(SpeedSensorConfig {
        noise_rms_rad_s: 0.0,
        quantization_rad_s: 0.2,
        delay_samples: 0,
    });
    let mut p = Plant::new(&cfg).unwrap();
    start(&mut p, [0.0; 2], [0.0; 2], 3141.59);
    let input = p.idle_input();
    for _ in 0..200 {
        let o = p.step(1e-4, &input).unwrap();
        let n = o.measured_speed_rad_s / 0.2;
        assert!((n - n.round()).abs() < 1e-9, "{}", o.measured_speed_rad_s);
        assert!((o.measured_speed_rad_s - o.speed_rad_s).abs() <= 0.1 + 1e-9);
    }
    // Without [speed_sensor] the measured speed is the true one.
    cfg.speed_sensor = None;
    let mut p = Plant::new(&cfg).unwrap();
    start(&mut p, [0.0; 2], [0.0; 2], 3141.59);
    let o = p.step(1e-4, &input).unwrap();
    assert_eq!(o.measured_speed_rad_s, o.speed_rad_s);
}
