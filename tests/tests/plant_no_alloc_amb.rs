//! `Plant::step` still allocates nothing with actuators and sensors active: coil
//! currents integrated, amplifiers switched, sensor noise drawn and delay lines
//! turned. A counting global allocator watches a levitated expander (PM bias, a PID on
//! the noisy, delayed readings) that is then dropped, and a 9 t motor (EM bias) whose
//! amplifiers ramp up and are switched off again.

use amb_integration_tests::{allocations, CountingAlloc};
use plant_model::config::workspace_config;
use plant_model::{InitialCondition, Plant, RigConfig};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn plant_step_with_actuators_and_sensors_does_not_allocate() {
    let cfg = RigConfig::load(&workspace_config("rigs/expander.toml")).unwrap();
    assert!(cfg
        .sensors
        .iter()
        .all(|s| s.noise_rms_m > 0.0 && s.delay_samples > 0));
    let mut p = Plant::new(&cfg).unwrap();
    p.set_initial(InitialCondition {
        speed_rad_s: 3000.0,
        position_m: [0.0; 2],
        velocity_m_s: [0.0; 2],
    });
    let a = p.actuator(0).unwrap().clone();
    let (ki, ks) = (a.ki_n_a(), a.ks_n_m());
    let m = p.properties().mass_kg;
    let (kp, kd, kint) = (2.0 * ks / ki, 38.0, 2.0 * ks / ki / 0.05);
    let i_ff = a.current_for_force_a(0.5 * m * 9.81 / 2f64.sqrt());
    for j in 0..2 {
        p.set_amb_currents(j, [i_ff; 2]);
    }
    let mut input = p.idle_input();
    input.set_all_amplifiers(true);
    let mut prev = [[0.0f64; 2]; 2];
    let mut int = [[0.0f64; 2]; 2];
    let dt = 1e-4;
    let (mut peak_current, mut peak_force): (f64, f64) = (0.0, 0.0);
    let before = allocations();
    for k in 0..3000 {
        if k == 1500 {
            input.set_all_amplifiers(false);
        }
        let o = p.step(dt, &input).unwrap();
        for j in 0..2 {
            for ax in 0..2 {
                let x = o.sensor_readings[j][ax];
                int[j][ax] += kint * x * dt;
                input.amb_current_cmd_a[j][ax] =
                    i_ff - kp * x - kd * (x - prev[j][ax]) / dt - int[j][ax];
                prev[j][ax] = x;
                peak_current = peak_current.max(o.amb_axes[j][ax].current_a.abs());
            }
        }
        peak_force = peak_force.max(o.bearings[0].normal_force_n);
    }
    let expander_allocs = allocations() - before;
    // 9 t motor, EM bias: amplifiers on with a command (coils ramping at the slew
    // limit), then off (decay).
    let cfg9 = RigConfig::load(&workspace_config("rigs/motor-9t.toml")).unwrap();
    let mut p9 = Plant::new(&cfg9).unwrap();
    let mut in9 = p9.idle_input();
    let mut coil: f64 = 0.0;
    let before9 = allocations();
    for k in 0..400 {
        in9.set_all_amplifiers(k < 200);
        in9.amb_current_cmd_a[0] = [2.0, -1.0];
        let o = p9.step(dt, &in9).unwrap();
        coil = coil.max(o.amb_axes[0][0].coil_current_a[0]);
    }
    let motor_allocs = allocations() - before9;
    assert!(
        peak_current > 0.1,
        "the amplifiers must work ({peak_current} A)"
    );
    assert!(
        peak_force > 50.0,
        "the drop must reach contact ({peak_force} N)"
    );
    assert!(coil > 11.0, "the 9 t coils must carry current ({coil} A)");
    assert_eq!(
        (expander_allocs, motor_allocs),
        (0, 0),
        "Plant::step allocated (expander, 9 t motor)"
    );
}
