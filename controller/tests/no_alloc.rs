//! `Controller::step` and `Controller::command` allocate nothing: a counting global
//! allocator watches this test's thread through a whole run (lift-off, spin, every drop
//! pattern, refusals, alarms, e-stop, reset).

mod common;

use amb_controller::layout::MAX_SENSOR_PLANES;
use amb_controller::{
    BearingAxis, Controller, DropPattern, OperatorCommand as Cmd, SensorSample, State,
};
mod watch_alloc;

#[global_allocator]
static GLOBAL: watch_alloc::Counting = watch_alloc::Counting;

struct Loop {
    c: Controller,
    cycle: u32,
    speed: f64,
    /// Position of the rotor in sensor axes: follows the setpoint while levitated.
    pos: [[f64; 2]; MAX_SENSOR_PLANES],
    valid: bool,
    steps: usize,
}

impl Loop {
    fn run(&mut self, n: usize) -> State {
        for _ in 0..n {
            let mut s = SensorSample::new(self.cycle, f64::from(self.cycle) * 1e-4);
            self.cycle = self.cycle.wrapping_add(1);
            s.radial_m = self.pos;
            s.speed_rad_s = self.speed;
            s.radial_valid[0][0] = self.valid;
            let out = self.c.step(&s);
            // A rotor that follows its setpoint with a small sinusoidal error.
            let sp = out.setpoint_m;
            let wobble = 1e-6 * (f64::from(self.cycle) * 0.3).sin();
            self.pos = [[sp[0] + wobble, sp[1]], [sp[2], sp[3] - wobble]];
            self.steps += 1;
        }
        self.c.state()
    }
}

#[test]
fn step_and_command_allocate_nothing() {
    let mut cfg = common::fixture();
    cfg.scenario = None;
    cfg.supervisor.drive_enable_delay_s = 0.01;
    let mut l = Loop {
        c: Controller::new(&cfg).unwrap(),
        cycle: u32::MAX - 100, // the frame counter wraps during the run
        speed: 0.0,
        pos: [[-4.5e-5; 2]; MAX_SENSOR_PLANES],
        valid: true,
        steps: 0,
    };
    let patterns = [
        DropPattern::AllAxes,
        DropPattern::OneAxisBothAmbs {
            axis: BearingAxis::X,
        },
        DropPattern::OneAmb { amb: 1 },
        DropPattern::OneAxisOneAmb {
            amb: 0,
            axis: BearingAxis::Y,
        },
    ];
    watch_alloc::watch(true);
    let mut refused = 0;
    for pattern in patterns {
        l.run(10);
        refused += l.c.command(Cmd::Levitate).is_err() as usize; // not armed
        l.c.command(Cmd::Arm).unwrap();
        l.c.command(Cmd::Levitate).unwrap();
        refused += l.c.command(Cmd::Spin { speed_rad_s: 100.0 }).is_err() as usize; // lifting
        for _ in 0..50 {
            if l.run(100) == State::Levitated {
                break;
            }
        }
        l.c.command(Cmd::Spin {
            speed_rad_s: 2000.0,
        })
        .unwrap();
        l.speed = 2000.0;
        l.run(3000);
        l.c.command(Cmd::Brake {
            seconds_to_rest: Some(10.0),
        })
        .unwrap();
        l.c.command(Cmd::Drop { pattern }).unwrap();
        refused += l.c.command(Cmd::Drop { pattern }).is_err() as usize; // already dropped
        l.run(200);
        l.speed = 0.0;
        l.run(10);
        assert_eq!(l.c.state(), State::Landed);
    }
    // A sensor fault, a stalled frame counter, an e-stop and its reset.
    l.valid = false;
    l.run(10);
    l.valid = true;
    l.c.command(Cmd::Reset).unwrap();
    l.cycle -= 1;
    for _ in 0..10 {
        l.cycle -= 1;
        l.run(1);
    }
    l.c.command(Cmd::EStop).unwrap();
    l.run(10);
    l.c.command(Cmd::Reset).unwrap();
    l.run(10);
    watch_alloc::watch(false);
    let allocations = watch_alloc::count();
    println!(
        "{} steps, {refused} refusals, {allocations} allocations",
        l.steps
    );
    assert_eq!(refused, 12);
    assert!(l.steps > 10_000);
    assert_eq!(allocations, 0);
    // The counter works: an allocation on this thread is seen.
    watch_alloc::watch(true);
    let v = std::hint::black_box(vec![1u8; 16]);
    watch_alloc::watch(false);
    drop(v);
    assert_eq!(watch_alloc::count(), 1);
}
