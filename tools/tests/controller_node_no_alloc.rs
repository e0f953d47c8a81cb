//! The controller's loop allocates nothing per cycle: a counting allocator watches the
//! loop thread (receive, decode, operator commands and acknowledgements, the controller
//! step, command, status and alarm frames) while a second thread plays the rig in
//! lockstep.
//!
//! On SocketCAN (AMB_TEST_CAN=vcan0+vcan1, run in the vcan guest) the count must be
//! zero. On shared memory iceoryx2 0.10 itself allocates one small `Rc` per loaned
//! sample (`Publisher::loan_uninit` → `ChunkMutSharedState::new`), so there the count
//! must be exactly one per frame sent: everything of ours allocates nothing.

#[path = "../../controller/tests/watch_alloc/mod.rs"]
mod watch_alloc;

#[global_allocator]
static GLOBAL: watch_alloc::Counting = watch_alloc::Counting;

use amb_controller::OperatorCommand;
use amb_tools::cosim::setup::controller_config;
use amb_tools::rig_link::controller_node::{ControllerNode, ControllerOptions};
use plant_model::RigConfig;
use rig_io::bus_health::{BusHealth, ChannelsHealth};
use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::message::{Message, SensorMsg};
use rig_io::transport::{self, AnyBus};
use rig_io::{convert, Bus, BusError, Frame};
use std::cell::Cell;
use std::path::Path;
use std::rc::Rc;
use std::time::Duration;

const WARM_UP: u32 = 2000;
const WATCHED: u32 = 5000;

#[test]
fn the_controller_loop_allocates_nothing_per_cycle() {
    // AMB_ROOT: the repository elsewhere (the vcan guest runs this binary in /work).
    let root = std::env::var_os("AMB_ROOT")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
    let rig = root.join("configs/rigs/expander.toml");
    let cfg = RigConfig::load(&rig).unwrap();
    let ctrl = controller_config(&cfg, "expander.toml").unwrap();
    let can = std::env::var("AMB_TEST_CAN").ok();
    let spec = can
        .clone()
        .unwrap_or_else(|| format!("shm:noalloc-{}", std::process::id()));
    let sends = Rc::new(Cell::new(0u64));
    let bus = Counted {
        inner: transport::open(&spec, 2).unwrap(),
        sends: sends.clone(),
    };
    let mut node = ControllerNode::new(bus, &ctrl, None, ControllerOptions::default()).unwrap();

    let rig_spec = spec.clone();
    let rig_side = std::thread::spawn(move || {
        let mut bus = transport::open(&rig_spec, 1).unwrap();
        let mut enc = Encoder::new(Shape::Fd);
        let mut op = Encoder::new(Shape::Fd);
        let mut dec = Decoder::new(Shape::Fd);
        let mut frames = Frames::new();
        // The controller's heartbeat first.
        loop {
            if let Some(f) = bus.recv(Some(Duration::from_secs(5))).unwrap() {
                if let Ok(Some(Message::Status(_))) = dec.decode(&f) {
                    break;
                }
            }
        }
        let total = WARM_UP + WATCHED + 10;
        let mut answered = 0;
        for k in 0..total {
            // Arm and lift off during the watched cycles too: operator frames and acks
            // are part of the loop.
            if k == 10 || k == WARM_UP + 100 || k == WARM_UP + 101 {
                let c = match k {
                    10 => OperatorCommand::Arm,
                    _ => OperatorCommand::Levitate,
                };
                let m = convert::operator_msg(&c, 16, k as u8);
                op.encode(&Message::OperatorCommand(m), &mut frames);
                for f in frames.iter() {
                    bus.send(f).unwrap();
                }
            }
            let s = SensorMsg {
                cycle: k,
                radial_m: [[2e-6 * ((k % 50) as f64 / 50.0), -1e-6], [0.5e-6, 0.0]],
                radial_valid: [[true; 2]; 2],
                speed_valid: true,
                ..SensorMsg::default()
            };
            enc.encode(&Message::Sensor(s), &mut frames);
            for f in frames.iter() {
                bus.send(f).unwrap();
            }
            // wait for this cycle's command
            loop {
                match bus.recv(Some(Duration::from_secs(5))).unwrap() {
                    Some(f) => {
                        if let Ok(Some(Message::Command(c))) = dec.decode(&f) {
                            if c.cycle == k {
                                answered += 1;
                                break;
                            }
                        }
                    }
                    None => panic!("no command for cycle {k}"),
                }
            }
        }
        answered
    });

    let mut cycles = 0u32;
    let mut watched = 0u32;
    let mut allocs = 0usize;
    let mut sent = 0u64;
    while cycles < WARM_UP + WATCHED {
        let before = node_cycles(&node);
        if cycles == WARM_UP {
            sent = sends.get();
            watch_alloc::watch(true);
            allocs = watch_alloc::count();
        }
        let end = node.poll().unwrap();
        assert!(end.is_none(), "{end:?}");
        cycles += (node_cycles(&node) - before) as u32;
        if cycles > WARM_UP {
            watched += 1;
        }
    }
    watch_alloc::watch(false);
    let n = watch_alloc::count() - allocs;
    let sent = sends.get() - sent;
    // let the rig side finish its last cycles
    for _ in 0..20 {
        let _ = node.poll();
    }
    let answered = rig_side.join().unwrap();
    assert!(answered >= WARM_UP + WATCHED);
    assert!(watched >= WATCHED);
    assert!(sent as u32 >= WATCHED, "{sent} frames sent");
    let iceoryx2_loans = if can.is_some() { 0 } else { sent as usize };
    assert_eq!(
        n, iceoryx2_loans,
        "{n} allocations in {watched} polls of the controller loop ({sent} frames sent on {spec})"
    );
    // The lift-off commanded inside the watched window happened.
    assert!(matches!(
        node.state(),
        amb_controller::State::Levitating | amb_controller::State::Levitated
    ));
}

fn node_cycles<B: Bus>(n: &ControllerNode<B>) -> u64 {
    n.cycles()
}

/// Counts the frames the loop sends.
struct Counted {
    inner: AnyBus,
    sends: Rc<Cell<u64>>,
}

impl Bus for Counted {
    fn send(&mut self, f: &Frame) -> Result<(), BusError> {
        self.sends.set(self.sends.get() + 1);
        self.inner.send(f)
    }
    fn recv(&mut self, t: Option<Duration>) -> Result<Option<Frame>, BusError> {
        self.inner.recv(t)
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    /// A healthy two-channel report where the transport has none (shared memory): the
    /// loop then polls it every receive and sends the bus-health frame with every
    /// heartbeat, as on SocketCAN.
    fn health(&self) -> Option<ChannelsHealth> {
        Some(
            self.inner
                .health()
                .unwrap_or_else(|| ChannelsHealth::of(&[BusHealth::default(); 2])),
        )
    }
}
