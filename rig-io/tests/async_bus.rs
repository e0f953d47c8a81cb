//! The async bus (console, recorder) receives what a blocking node sends, in order:
//! on shared memory here, on vcan0+vcan1 in the vcan guest (AMB_TEST_CAN).

use rig_io::codec::{Decoder, Encoder, Frames, Shape};
use rig_io::message::{Message, StatusMsg};
use rig_io::transport::{self, aio::AsyncBus};
use rig_io::Bus;
use std::time::Duration;

#[test]
fn async_receiver_gets_every_frame_in_order() {
    let spec = std::env::var("AMB_TEST_CAN")
        .unwrap_or_else(|_| format!("shm:async-{}", std::process::id()));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let rx_bus = transport::open(&spec, 3).unwrap();
    let tx_spec = spec.clone();
    const N: u32 = 500;
    let got = rt.block_on(async move {
        let mut rx = AsyncBus::new(rx_bus).unwrap();
        let sender = std::thread::spawn(move || {
            let mut tx = transport::open(&tx_spec, 4).unwrap();
            let mut enc = Encoder::new(Shape::Fd);
            let mut frames = Frames::new();
            std::thread::sleep(Duration::from_millis(100));
            for k in 0..N {
                let m = StatusMsg {
                    cycle: k,
                    state: 2,
                    speed_rad_s: k as f64,
                    ..StatusMsg::default()
                };
                enc.encode(&Message::Status(m), &mut frames);
                for f in frames.iter() {
                    tx.send(f).unwrap();
                }
                // paced: 500 frames in about 50 ms
                std::thread::sleep(Duration::from_micros(100));
            }
        });
        let mut dec = Decoder::new(Shape::Fd);
        let mut cycles = Vec::new();
        while cycles.len() < N as usize {
            let f = tokio::time::timeout(Duration::from_secs(10), rx.recv())
                .await
                .expect("a frame within 10 s")
                .unwrap();
            if let Ok(Some(Message::Status(s))) = dec.decode(&f) {
                cycles.push(s.cycle);
            }
        }
        sender.join().unwrap();
        (cycles, dec.stats)
    });
    let (cycles, stats) = got;
    assert_eq!(cycles, (0..N).collect::<Vec<_>>());
    assert_eq!(stats.lost, 0);
}
