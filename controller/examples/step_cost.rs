//! Mean compute time of `Controller::step` for 5 axes (2 radial AMBs + axial) with two
//! filter sections each (notch + low-pass), levitated, over 1e6 cycles.
//!
//! `cargo run --release -p amb-controller --example step_cost`

use amb_controller::config::{TransformConfig, WatchdogConfig};
use amb_controller::filters::FilterSpec;
use amb_controller::pid::AntiWindup;
use amb_controller::supervisor::{AlarmAction, SupervisorConfig};
use amb_controller::{
    AxisConfig, CoastDownPlan, Controller, ControllerConfig, OperatorCommand, RadialAmbConfig,
    SensorPlaneConfig, SensorSample, State,
};
use std::hint::black_box;
use std::time::Instant;

fn axis() -> AxisConfig {
    AxisConfig {
        kp_a_per_m: 20_000.0,
        ki_a_per_m_s: 3.0e5,
        kd_a_s_per_m: 27.0,
        derivative_filter_s: 1.0e-4,
        max_current_a: 3.0,
        bias_current_a: None,
        setpoint_weight_p: 1.0,
        setpoint_weight_d: 0.0,
        anti_windup: AntiWindup::Clamping,
        filters: vec![
            FilterSpec::Notch {
                frequency_hz: 926.0,
                width_hz: 150.0,
                depth_db: 20.0,
            },
            FilterSpec::LowPass {
                frequency_hz: 2500.0,
                damping: 0.7,
            },
        ],
    }
}

fn main() {
    let plane = |name: &str, z| SensorPlaneConfig {
        name: name.into(),
        position_m: z,
        axis_angle_deg: 45.0,
    };
    let amb = |name: &str, z| RadialAmbConfig {
        name: name.into(),
        position_m: z,
        axis_angle_deg: 45.0,
        x: axis(),
        y: axis(),
    };
    let cfg = ControllerConfig {
        loop_rate_hz: 10_000.0,
        transform: TransformConfig::default(),
        sensor_planes: vec![plane("s1", 0.11), plane("s2", 0.512)],
        ambs: vec![amb("a1", 0.14), amb("a2", 0.452)],
        axial: Some(axis()),
        supervisor: SupervisorConfig {
            lift_off_rate_m_s: 1.0e-3,
            lift_off_timeout_s: 1.0,
            max_lift_off_speed_rad_s: 10.0,
            max_speed_rad_s: 3141.6,
            landed_speed_rad_s: 1.0,
            drive_enable_delay_s: 1.0,
            position_alarm_limit_m: 0.06e-3,
            axial_position_alarm_limit_m: None,
            alarm_action: AlarmAction::DropAll,
            coast_down: CoastDownPlan::Brake {
                seconds_to_rest: Some(10.0),
            },
            brake_torque_max_n_m: 20.0,
            polar_inertia_kg_m2: Some(0.039),
        },
        watchdog: WatchdogConfig::default(),
        scenario: None,
    };
    let mut c = Controller::new(&cfg).expect("valid config");
    let mut cycle = 0u32;
    let sample = |cycle: u32| {
        // Small displacements inside the alarm limit, different every cycle.
        let t = f64::from(cycle) * 1e-4;
        let mut s = SensorSample::new(cycle, t);
        s.radial_m = [
            [2e-6 * (900.0 * t).sin(), 2e-6 * (900.0 * t).cos()],
            [1e-6 * (1300.0 * t).sin(), -1e-6 * (700.0 * t).cos()],
        ];
        s.axial_m = 1e-6 * (400.0 * t).sin();
        s
    };
    c.step(&sample(cycle));
    c.command(OperatorCommand::Arm).unwrap();
    c.command(OperatorCommand::Levitate).unwrap();
    while c.state() != State::Levitated {
        cycle += 1;
        c.step(&sample(cycle));
    }
    // Prepare the samples outside the timed loop.
    const N: usize = 1_000_000;
    let samples: Vec<SensorSample> = (1..=N as u32).map(|k| sample(cycle + k)).collect();
    let start = Instant::now();
    let mut sum = 0.0;
    for s in &samples {
        let out = c.step(black_box(s));
        sum += out.current_a[0];
    }
    let elapsed = start.elapsed();
    black_box(sum);
    assert_eq!(c.state(), State::Levitated, "stayed levitated");
    let per_step_ns = elapsed.as_secs_f64() / N as f64 * 1e9;
    println!(
        "step: {per_step_ns:.1} ns mean over {N} cycles (5 axes, 2 sections each); {:.2} % of a 100 µs period",
        per_step_ns / 1e5 * 100.0
    );
}
