//! Plant and controller as separate processes on a bus (`amb plant`, `amb controller`,
//! `amb operator`, `amb bus …`).
//!
//! | module | idea |
//! |---|---|
//! | [`wire`] | plant output ↔ wire messages, the in-process codec link, the frame digest |

pub mod bench;
pub mod bus_tools;
pub mod controller_node;
pub mod operator;
pub mod plant_node;
pub mod signals;
pub mod wire;
