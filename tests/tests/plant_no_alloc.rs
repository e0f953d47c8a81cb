//! `Plant::step` allocates nothing: the plant can sit behind a real-time bus loop.
//! A counting global allocator proves it over a drop with contacts, friction, race
//! spin-up, pedestals and braking.

use plant_model::config::workspace_config;
use plant_model::{InitialCondition, Plant, RigConfig};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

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
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut peak = 0.0f64;
    for k in 0..2000 {
        input.brake_engaged = k > 1000;
        let o = p.step(1e-4, &input).unwrap();
        peak = peak.max(o.bearings[0].normal_force_n);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert!(peak > 50.0, "the run must include contact ({peak} N)");
    assert_eq!(
        after - before,
        0,
        "Plant::step allocated {} times",
        after - before
    );
}
