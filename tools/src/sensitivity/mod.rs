//! `amb sensitivity`: the loop's sensitivity function measured per ISO 14839-3.
//! `estimate`: S(jω) and coherence from an excitation and the summing point's output,
//! the peak and its zone. `predict`: the linearised closed loop's S over a band, its
//! peak and zone.

pub mod estimate;
pub mod measure;
#[cfg(feature = "plots")]
pub mod plot;
pub mod predict;
