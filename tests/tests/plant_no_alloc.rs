//! `Plant::step` allocates nothing: the plant can sit behind a real-time bus loop.
//! A counting global allocator proves it over a drop with contacts, friction, race
//! spin-up, pedestals and braking.

use amb_integration_tests::{allocations, CountingAlloc};
use plant_model::config::workspace_config;
use plant_model::{InitialCondition, Plant, RigConfig};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn plant_step_does_not_allocate() {
    let cfg = RigConfig::load(&workspace_config("rigs/expander.toml")).unwrap();
    let mut p = Plant::new(&cfg).unwrap();
    p.set_initial(InitialCondition {
        speed_rad_s: 3000.0,
        position_m: [0.0, 0.0],
        velocity_m_s: [0.0, -0.05],
    });
    let mut input = p.idle_input();
    let before = allocations();
    let mut peak = 0.0f64;
    for k in 0..2000 {
        input.brake_engaged = k > 1000;
        let o = p.step(1e-4, &input).unwrap();
        peak = peak.max(o.bearings[0].normal_force_n);
    }
    let after = allocations();
    assert!(peak > 50.0, "the run must include contact ({peak} N)");
    assert_eq!(
        after - before,
        0,
        "Plant::step allocated {} times",
        after - before
    );
}
