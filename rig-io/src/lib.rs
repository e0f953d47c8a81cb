//! rig-io: the bus between the AMB controller and its rig (real or co-simulated).
//!
//! | module | idea |
//! |---|---|
//! | [`crc`] | CRC-8 SAE J1850 and CRC-16/CCITT-FALSE (AUTOSAR E2E profiles 1 and 5) |
//! | [`frame`] | one CAN / CAN FD frame, fixed size, no allocation |
//! | [`layout`] | every message and signal as data: the single source of the codec and the DBC |
//! | [`message`] | typed messages packed through the layout |
//! | [`codec`] | messages ↔ frames with E2E protection; loss, repetition and corruption detection |
//! | [`convert`] | controller types ↔ wire messages; state, command and refusal codes |
//! | [`load`] | bus load of the real CAN bus a configuration stands for |
//! | [`link_check`] | a SocketCAN interface as iproute2 reports it, graded against the `[bus]` profile and its load (`amb bus check`) |
//! | [`dbc`] | the DBC file generated from the layout |
//! | [`foreign`] | a rig's own DBC: parsed, its signals decoded and encoded (Intel / Motorola, floats, multiplexing, CAN FD) |
//! | [`bus`] | the `Bus` trait every transport implements |
//! | [`bus_health`] | a CAN bus's error state from error frames and counters; what a socket lost (TX queue full, RX overruns) |
//! | [`transport`] | SocketCAN (vcan or real), iceoryx2 shared memory, in-memory; opening by name |
//! | [`candump`] | candump `-L` log files: write and parse |
//! | [`faults`] | seeded, bounded fault injection around any bus |
//! | [`recorder`] | the drop recorder: lock-free hand-off, trigger / pretrigger window |

pub mod bus;
pub mod bus_health;
pub mod candump;
pub mod codec;
pub mod convert;
pub mod crc;
pub mod dbc;
pub mod faults;
pub mod foreign;
pub mod frame;
pub mod layout;
pub mod link_check;
pub mod load;
pub mod message;
pub mod recorder;
pub mod transport;

pub use bus::{Bus, BusError};
pub use codec::{Decoder, Encoder, Shape};
pub use frame::Frame;
pub use message::Message;
