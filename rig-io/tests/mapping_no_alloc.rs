//! A rig's own layout costs the loop no allocation: 5000 cycles of the expander-acme
//! mapping (a sample encoded and decoded, a command encoded and decoded with its CRC
//! and 4-bit counter against the receiver's cycle, both amplifier-status pages every
//! 5th cycle, one native end-of-run command) under a counting allocator.

#[path = "../../controller/tests/watch_alloc/mod.rs"]
mod watch_alloc;

#[global_allocator]
static GLOBAL: watch_alloc::Counting = watch_alloc::Counting;

use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::foreign::mapping::Mapping;
use rig_io::message::{AmpStatusMsg, CommandMsg, Message, SensorMsg};
use std::path::Path;
use std::sync::Arc;

#[test]
fn the_mapped_codec_allocates_nothing() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/can/mappings/expander-acme.toml");
    let map = Arc::new(Mapping::load(&path, Shape::Fd, 10_000.0).expect("mapping"));
    let mut tx = Encoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    let mut rx = Decoder::new(Shape::Fd).with_mapping(Some(map.clone()));
    let mut plant_rx = Decoder::new(Shape::Fd).with_mapping(Some(map));
    let mut frames = Frames::new();
    let mut decoded = 0u64;
    let mut cycle = |k: u32, frames: &mut Frames, decoded: &mut u64| {
        let x = 1e-6 * f64::from(k % 50);
        let s = SensorMsg {
            cycle: k,
            radial_m: [[x, -x], [0.5 * x, 2e-6]],
            speed_rad_s: 100.0,
            ..SensorMsg::default()
        };
        tx.encode(&Message::Sensor(s), frames);
        for f in frames.iter() {
            if let Ok(Some(_)) = rx.decode(f) {
                *decoded += 1;
            }
        }
        let c = CommandMsg {
            cycle: k,
            current_a: [0.1, -0.2, 0.3, -0.4, 0.0],
            enable_mask: 0x0F,
            run_end: k == 6999,
            ..CommandMsg::default()
        };
        tx.encode(&Message::Command(c), frames);
        plant_rx.set_cycle_reference(k);
        for f in frames.iter() {
            if let Ok(Some(_)) = plant_rx.decode(f) {
                *decoded += 1;
            }
        }
        if k.is_multiple_of(5) {
            let a = AmpStatusMsg {
                cycle: k,
                amp_enabled: 0x0F,
                ..AmpStatusMsg::default()
            };
            tx.encode(&Message::AmpStatus(a), frames);
            for f in frames.iter() {
                if let Ok(Some(_)) = rx.decode(f) {
                    *decoded += 1;
                }
            }
        }
    };
    for k in 0..2000 {
        cycle(k, &mut frames, &mut decoded);
    }
    let before = decoded;
    let ((), n) = watch_alloc::allocations_in(|| {
        for k in 2000..7000 {
            cycle(k, &mut frames, &mut decoded);
        }
    });
    assert_eq!(n, 0, "allocations in 5000 mapped cycles");
    // Every sample and command decoded, and both status pages made one status.
    assert_eq!(decoded - before, 5000 + 5000 + 1000);
    assert_eq!(
        (rx.stats.lost, plant_rx.stats.lost, rx.stats.crc_errors),
        (0, 0, 0)
    );
}
