//! Print the protocol's DBC file, generated from `rig_io::layout`:
//!
//! ```text
//! cargo run -p rig-io --example gen_dbc > configs/can/amb-hil.dbc
//! ```

use std::io::Write;

fn main() {
    let text = rig_io::dbc::generate();
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        eprintln!("gen_dbc: {e}");
        std::process::exit(1);
    }
}
