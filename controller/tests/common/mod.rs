//! Helpers shared by the integration tests: independent complex arithmetic and a
//! measured sine response (the library's own `Biquad::response` is not used to check
//! the library).
#![allow(dead_code)]

use amb_controller::ControllerConfig;
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct C(pub f64, pub f64);

impl C {
    pub fn add(self, o: C) -> C {
        C(self.0 + o.0, self.1 + o.1)
    }
    pub fn sub(self, o: C) -> C {
        C(self.0 - o.0, self.1 - o.1)
    }
    pub fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    pub fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C(
            (self.0 * o.0 + self.1 * o.1) / d,
            (self.1 * o.0 - self.0 * o.1) / d,
        )
    }
    pub fn scale(self, k: f64) -> C {
        C(self.0 * k, self.1 * k)
    }
    pub fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    pub fn arg(self) -> f64 {
        self.1.atan2(self.0)
    }
}

/// Steady-state gain and phase of `f` at `f_hz`, measured by feeding a sine and
/// correlating the output over `periods` whole periods after `settle` samples.
/// `f_hz` must divide the sample rate into a whole number of samples per `periods`.
pub fn sine_response(
    mut f: impl FnMut(f64) -> f64,
    f_hz: f64,
    fs_hz: f64,
    settle: usize,
    samples: usize,
) -> (f64, f64) {
    let w = 2.0 * PI * f_hz / fs_hz;
    for n in 0..settle {
        f((w * n as f64).sin());
    }
    let (mut s, mut c) = (0.0, 0.0);
    for n in settle..settle + samples {
        let y = f((w * n as f64).sin());
        s += y * (w * n as f64).sin();
        c += y * (w * n as f64).cos();
    }
    let (s, c) = (2.0 * s / samples as f64, 2.0 * c / samples as f64);
    // y = A sin(wn + φ) = A cos φ sin(wn) + A sin φ cos(wn)
    (s.hypot(c), c.atan2(s))
}

#[derive(serde::Deserialize)]
pub struct RigFile {
    pub controller: ControllerConfig,
}

/// The example `[controller]` section (expander rig of 003_…).
pub fn fixture_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/expander-controller.toml"
    ))
    .expect("fixture")
}

pub fn fixture() -> ControllerConfig {
    toml::from_str::<RigFile>(&fixture_text())
        .expect("fixture parses")
        .controller
}
