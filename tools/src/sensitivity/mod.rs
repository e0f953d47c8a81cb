//! `amb sensitivity` (issue 18, in progress): the loop's sensitivity function measured
//! per ISO 14839-3. `estimate`: S(jω) and coherence from an excitation and the summing
//! point's output, the peak and its zone.

pub mod estimate;
