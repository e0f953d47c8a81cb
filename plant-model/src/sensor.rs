//! Sensors as the controller sees them: position sensor planes in their own (rotated)
//! axes and a speed sensor, with gain, seeded Gaussian noise, quantisation and a pure
//! delay in interface samples.
//!
//! One reading per `Plant::step` (and one at `set_initial`): the ideal value in the
//! sensor's axes, then `quantize(gain · x + n)`, n ~ N(0, σ²) (σ in the reading's unit,
//! m or rad/s), quantize(v) = q · round(v / q), then a delay line of `delay_samples`
//! entries: the reading returned at sample k is the one formed at sample k − N (the
//! line starts filled with the first reading, so the first N samples repeat it).
//!
//! Noise: one xoshiro256++ stream per sensor, all from the one seed (`[rig] seed`,
//! `Plant::set_seed`): stream 0 is the speed sensor, stream 1 + j position sensor j,
//! each `jump()`ed 2¹²⁸ draws from the previous, so adding a sensor does not change
//! the others' noise. `set_initial` restarts every stream from the seed: the same
//! config, seed and inputs give bit-identical readings. The noise never enters the
//! dynamics (the truth channels and the integrator's step sequence are unaffected).
//! Nothing here allocates after construction.

use crate::config::{SensorConfig, SpeedSensorConfig};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// A fixed delay of N samples in a preallocated ring of N + 1 entries.
#[derive(Debug, Clone)]
pub struct DelayLine<T: Copy> {
    buf: Vec<T>,
    head: usize,
}

impl<T: Copy> DelayLine<T> {
    pub fn new(delay_samples: usize, fill: T) -> DelayLine<T> {
        DelayLine {
            buf: vec![fill; delay_samples + 1],
            head: 0,
        }
    }

    pub fn delay_samples(&self) -> usize {
        self.buf.len() - 1
    }

    /// Fill the whole line with `v` (no allocation).
    pub fn reset(&mut self, v: T) {
        self.buf.iter_mut().for_each(|b| *b = v);
        self.head = 0;
    }

    /// Push the newest value, return the one pushed N samples ago.
    #[inline]
    pub fn push(&mut self, v: T) -> T {
        let n = self.buf.len();
        self.buf[self.head] = v;
        self.head = (self.head + 1) % n;
        // The oldest entry is the next to be overwritten.
        self.buf[self.head]
    }
}

/// The noise stream `stream` of `seed`.
fn stream(seed: u64, stream: usize) -> Xoshiro256PlusPlus {
    let mut r = Xoshiro256PlusPlus::seed_from_u64(seed);
    for _ in 0..stream {
        r.jump();
    }
    r
}

#[inline]
fn quantize(v: f64, q: f64) -> f64 {
    if q > 0.0 {
        q * (v / q).round()
    } else {
        v
    }
}

/// One position sensor plane: two axes at `axis_angle_deg`.
#[derive(Debug, Clone)]
pub struct PositionSensor {
    pub name: String,
    pub node: usize,
    pub axis_angle_rad: f64,
    pub gain: f64,
    pub noise_rms_m: f64,
    pub quantization_m: f64,
    sin: f64,
    cos: f64,
    stream: usize,
    rng: Xoshiro256PlusPlus,
    delay: DelayLine<[f64; 2]>,
}

impl PositionSensor {
    /// Sensor `index` of the rig (its noise stream is 1 + index).
    pub fn from_config(c: &SensorConfig, index: usize, seed: u64) -> PositionSensor {
        let a = c.axis_angle_deg.to_radians();
        let (sin, cos) = a.sin_cos();
        PositionSensor {
            name: c.name.clone(),
            node: c.node,
            axis_angle_rad: a,
            gain: c.gain,
            noise_rms_m: c.noise_rms_m,
            quantization_m: c.quantization_m,
            sin,
            cos,
            stream: 1 + index,
            rng: stream(seed, 1 + index),
            delay: DelayLine::new(c.delay_samples, [0.0; 2]),
        }
    }

    pub fn delay_samples(&self) -> usize {
        self.delay.delay_samples()
    }

    /// Plant-frame displacement → the sensor's two axes (the ideal reading).
    #[inline]
    pub fn to_axes(&self, r: [f64; 2]) -> [f64; 2] {
        [
            self.cos * r[0] + self.sin * r[1],
            -self.sin * r[0] + self.cos * r[1],
        ]
    }

    /// Restart the noise stream from `seed` (the delay line keeps its contents).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = stream(seed, self.stream);
    }

    #[inline]
    fn form(&mut self, ideal: [f64; 2]) -> [f64; 2] {
        let mut out = [0.0; 2];
        for (o, x) in out.iter_mut().zip(ideal) {
            let mut v = self.gain * x;
            if self.noise_rms_m > 0.0 {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                v += self.noise_rms_m * n;
            }
            *o = quantize(v, self.quantization_m);
        }
        out
    }

    /// Restart from `seed` and fill the delay line with the reading of `ideal`;
    /// returns that reading.
    pub fn reset(&mut self, seed: u64, ideal: [f64; 2]) -> [f64; 2] {
        self.reseed(seed);
        let r = self.form(ideal);
        self.delay.reset(r);
        r
    }

    /// One sample: the reading formed now enters the delay line, the one formed N
    /// samples ago comes out.
    #[inline]
    pub fn sample(&mut self, ideal: [f64; 2]) -> [f64; 2] {
        let r = self.form(ideal);
        self.delay.push(r)
    }
}

/// The rotor speed as measured (ideal without `[speed_sensor]`).
#[derive(Debug, Clone)]
pub struct SpeedSensor {
    pub noise_rms_rad_s: f64,
    pub quantization_rad_s: f64,
    rng: Xoshiro256PlusPlus,
    delay: DelayLine<f64>,
}

impl SpeedSensor {
    pub fn from_config(c: Option<&SpeedSensorConfig>, seed: u64) -> SpeedSensor {
        let c = c.cloned().unwrap_or_default();
        SpeedSensor {
            noise_rms_rad_s: c.noise_rms_rad_s,
            quantization_rad_s: c.quantization_rad_s,
            rng: stream(seed, 0),
            delay: DelayLine::new(c.delay_samples, 0.0),
        }
    }

    pub fn delay_samples(&self) -> usize {
        self.delay.delay_samples()
    }

    pub fn reseed(&mut self, seed: u64) {
        self.rng = stream(seed, 0);
    }

    #[inline]
    fn form(&mut self, omega: f64) -> f64 {
        let mut v = omega;
        if self.noise_rms_rad_s > 0.0 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            v += self.noise_rms_rad_s * n;
        }
        quantize(v, self.quantization_rad_s)
    }

    pub fn reset(&mut self, seed: u64, omega: f64) -> f64 {
        self.reseed(seed);
        let r = self.form(omega);
        self.delay.reset(r);
        r
    }

    #[inline]
    pub fn sample(&mut self, omega: f64) -> f64 {
        let r = self.form(omega);
        self.delay.push(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_line_delays_by_exactly_n() {
        for n in 0..4 {
            let mut d = DelayLine::new(n, -1.0);
            for k in 0..10 {
                let out = d.push(k as f64);
                let want = if k >= n { (k - n) as f64 } else { -1.0 };
                assert_eq!(out, want, "delay {n}, sample {k}");
            }
        }
    }
}
