//! A rig's own CAN frame layout ("bring your own rig", issue 17): its DBC file read and
//! its signals decoded and encoded, so a mapping can name `Message.Signal` and the
//! loop reads it through a compiled accessor.
//!
//! | file | what it is |
//! |---|---|
//! | [`dbc`] | the DBC parser: text → [`Dbc`] (messages, signals, multiplexing, float signals, value tables, attributes with cycle times and CAN FD, comments); errors with the line, warnings for what still decodes; name lookups → [`SignalRef`] / [`MessageRef`] |
//! | [`mapping`] | a mapping file (`configs/can/mappings/*.toml`) resolved against the DBC: which signal is which sensor plane and axis, speed, current command and enable per axis, drive, amplifier status; counters, CRCs, cycle times; the loop's allocation-free encoder and decoder with plausibility checks |
//! | [`signal`] | one signal's bits (Intel / Motorola), raw ↔ physical, encode with rounding and saturation, multiplexor conditions; no allocation |

pub mod dbc;
pub mod mapping;
pub mod signal;

pub use dbc::{Dbc, DbcError, DbcErrorKind, DbcFileError, LookupError, Message, Mux, Signal};
pub use signal::{
    BitField, ByteOrder, FieldError, Fit, MessageRef, MuxCondition, SignalCodec, SignalError,
    SignalRef, ValueType,
};
