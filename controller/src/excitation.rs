//! Excitation signals for measuring a loop's sensitivity function (ISO 14839-3): a
//! periodic signal added to one axis's control current at the summing point behind the
//! controller, so that the measured sensitivity is S = V_out / E, V_out the current the
//! amplifier is commanded (controller output + excitation).
//!
//! Both shapes are periodic in a whole number of loop samples, so the estimator can take
//! exact DFT lines over whole periods (no leakage, no window):
//!
//! - [`Shape::Multisine`]: `lines` sines on the DFT grid `k / period` between `start_hz`
//!   and `stop_hz` (log-spaced line numbers), Schroeder phases `φ_k = −π k (k − 1) / K`
//!   for a low crest factor, scaled so that the peak over a period is the amplitude.
//! - [`Shape::SteppedSine`]: one sine after another at `steps` log-spaced frequencies,
//!   each snapped to a whole number of periods in a whole number of samples, held for
//!   `settle_periods + measure_periods` periods.
//!
//! The loop calls [`Excitation::next_value`] once per cycle: no allocation, a few
//! multiplications per line (each line is a rotating phasor, restarted exactly at every
//! period so that rounding cannot drift).

/// Most lines of a multisine.
pub const MAX_LINES: usize = 64;

/// What the excitation looks like.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Shape {
    Multisine {
        start_hz: f64,
        stop_hz: f64,
        lines: u32,
        /// One period, s (the frequency resolution is its inverse).
        period_s: f64,
        /// Periods in all; the first is left to settle.
        periods: u32,
    },
    SteppedSine {
        start_hz: f64,
        stop_hz: f64,
        steps: u32,
        settle_periods: u32,
        measure_periods: u32,
    },
}

/// One excitation: which axis, how large, what shape.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationSpec {
    /// Control axis (the controller's axis index).
    pub axis: usize,
    /// Peak of the excitation current, A.
    pub amplitude_a: f64,
    pub shape: Shape,
}

/// Why an excitation cannot run.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ExcitationError {
    #[error("amplitude {got} A: it must be positive and at most {max} A")]
    Amplitude { got: f64, max: f64 },
    #[error("band {start_hz}..{stop_hz} Hz: it must lie in (0, {nyquist_hz}) Hz and start below its stop")]
    Band {
        start_hz: f64,
        stop_hz: f64,
        nyquist_hz: f64,
    },
    #[error("{0}")]
    Shape(&'static str),
}

/// One measured frequency: a DFT line of `period_samples` samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// DFT bin of one period.
    pub bin: u32,
    pub frequency_hz: f64,
}

/// A segment of the excitation that the estimator reads: `periods` periods of
/// `period_samples` from cycle `first_cycle` (after the settling), carrying `lines`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub first_cycle: u64,
    pub period_samples: u32,
    pub periods: u32,
    /// Index range into [`Excitation::lines`].
    pub lines: (usize, usize),
}

#[derive(Debug, Clone, Copy, Default)]
struct Phasor {
    /// Rotation per sample (cos, sin).
    step: (f64, f64),
    /// Value at the start of a period (cos φ, sin φ) and now.
    start: (f64, f64),
    now: (f64, f64),
    amplitude: f64,
}

/// A running excitation.
#[derive(Debug, Clone)]
pub struct Excitation {
    spec: ExcitationSpec,
    lines: heapless::Vec<Line, MAX_LINES>,
    phasors: heapless::Vec<Phasor, MAX_LINES>,
    segments: heapless::Vec<Segment, MAX_LINES>,
    /// Cycles since the start.
    n: u64,
    total: u64,
}

fn band_ok(start: f64, stop: f64, fs: f64) -> Result<(), ExcitationError> {
    if start.is_finite() && stop.is_finite() && start > 0.0 && start < stop && stop < fs / 2.0 {
        Ok(())
    } else {
        Err(ExcitationError::Band {
            start_hz: start,
            stop_hz: stop,
            nyquist_hz: fs / 2.0,
        })
    }
}

fn phasor(bin: u32, n: u32, phase: f64, amplitude: f64) -> Phasor {
    let w = 2.0 * std::f64::consts::PI * f64::from(bin) / f64::from(n);
    let start = (phase.cos(), phase.sin());
    Phasor {
        step: (w.cos(), w.sin()),
        start,
        now: start,
        amplitude,
    }
}

impl Excitation {
    /// An excitation at `loop_rate_hz` whose peak may not exceed `max_amplitude_a`.
    pub fn new(
        spec: ExcitationSpec,
        loop_rate_hz: f64,
        max_amplitude_a: f64,
    ) -> Result<Excitation, ExcitationError> {
        if !(spec.amplitude_a > 0.0 && spec.amplitude_a <= max_amplitude_a) {
            return Err(ExcitationError::Amplitude {
                got: spec.amplitude_a,
                max: max_amplitude_a,
            });
        }
        let fs = loop_rate_hz;
        let mut lines = heapless::Vec::new();
        let mut phasors = heapless::Vec::new();
        let mut segments = heapless::Vec::new();
        let total;
        match spec.shape {
            Shape::Multisine {
                start_hz,
                stop_hz,
                lines: k,
                period_s,
                periods,
            } => {
                band_ok(start_hz, stop_hz, fs)?;
                if !(period_s.is_finite() && period_s > 0.0) || periods < 2 {
                    return Err(ExcitationError::Shape(
                        "a multisine needs a positive period and at least 2 periods (one settles)",
                    ));
                }
                if k == 0 || k as usize > MAX_LINES {
                    return Err(ExcitationError::Shape("a multisine has 1 to 64 lines"));
                }
                let n = (period_s * fs).round();
                if n > 1e6 {
                    return Err(ExcitationError::Shape("a period of at most 10^6 samples"));
                }
                let n = n as u32;
                let b0 = ((start_hz * f64::from(n) / fs).ceil() as u32).max(1);
                let b1 = (stop_hz * f64::from(n) / fs).floor() as u32;
                if b1 < b0 {
                    return Err(ExcitationError::Shape(
                        "no DFT line of the period in the band: lengthen period_s",
                    ));
                }
                // Log-spaced distinct bins.
                let mut last = 0u32;
                for j in 0..k {
                    let t = if k == 1 {
                        0.0
                    } else {
                        f64::from(j) / f64::from(k - 1)
                    };
                    let b =
                        (f64::from(b0) * (f64::from(b1) / f64::from(b0)).powf(t)).round() as u32;
                    let b = b.max(last + 1).min(b1);
                    if b <= last {
                        continue;
                    }
                    last = b;
                    let _ = lines.push(Line {
                        bin: b,
                        frequency_hz: f64::from(b) * fs / f64::from(n),
                    });
                }
                let kk = lines.len() as f64;
                for (j, l) in lines.iter().enumerate() {
                    let jj = j as f64 + 1.0;
                    let phase = -std::f64::consts::PI * jj * (jj - 1.0) / kk;
                    let _ = phasors.push(phasor(l.bin, n, phase, 1.0));
                }
                // Scale to the peak over one period.
                let mut peak = 0.0f64;
                let mut probe = phasors.clone();
                for _ in 0..n {
                    let v: f64 = probe.iter().map(|p| p.now.1).sum();
                    peak = peak.max(v.abs());
                    for p in probe.iter_mut() {
                        p.now = rotate(p.now, p.step);
                    }
                }
                for p in phasors.iter_mut() {
                    p.amplitude = spec.amplitude_a / peak.max(f64::MIN_POSITIVE);
                }
                let _ = segments.push(Segment {
                    first_cycle: u64::from(n),
                    period_samples: n,
                    periods: periods - 1,
                    lines: (0, lines.len()),
                });
                total = u64::from(n) * u64::from(periods);
            }
            Shape::SteppedSine {
                start_hz,
                stop_hz,
                steps,
                settle_periods,
                measure_periods,
            } => {
                band_ok(start_hz, stop_hz, fs)?;
                if steps == 0 || steps as usize > MAX_LINES || measure_periods == 0 {
                    return Err(ExcitationError::Shape(
                        "a stepped sine has 1 to 64 steps and measures at least 1 period",
                    ));
                }
                let mut at = 0u64;
                for j in 0..steps {
                    let t = if steps == 1 {
                        0.0
                    } else {
                        f64::from(j) / f64::from(steps - 1)
                    };
                    let f = start_hz * (stop_hz / start_hz).powf(t);
                    // Whole periods in whole samples: `c` periods in `n` samples.
                    let n = (fs / f).round().max(2.0) as u32;
                    let f = fs / f64::from(n);
                    let _ = lines.push(Line {
                        bin: 1,
                        frequency_hz: f,
                    });
                    let _ = phasors.push(phasor(1, n, 0.0, spec.amplitude_a));
                    let settle = u64::from(n) * u64::from(settle_periods);
                    let _ = segments.push(Segment {
                        first_cycle: at + settle,
                        period_samples: n,
                        periods: measure_periods,
                        lines: (j as usize, j as usize + 1),
                    });
                    at += settle + u64::from(n) * u64::from(measure_periods);
                }
                total = at;
            }
        }
        Ok(Excitation {
            spec,
            lines,
            phasors,
            segments,
            n: 0,
            total,
        })
    }

    pub fn spec(&self) -> &ExcitationSpec {
        &self.spec
    }

    /// The measured frequencies.
    pub fn lines(&self) -> &[Line] {
        &self.lines
    }

    /// Where the estimator reads which lines.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Cycles in all.
    pub fn total_cycles(&self) -> u64 {
        self.total
    }

    /// This cycle's excitation current, A; `None` once it is over.
    #[inline]
    pub fn next_value(&mut self) -> Option<f64> {
        if self.n >= self.total {
            return None;
        }
        let v = match self.spec.shape {
            Shape::Multisine { .. } => {
                let n = self.segments[0].period_samples as u64;
                if self.n.is_multiple_of(n) {
                    for p in self.phasors.iter_mut() {
                        p.now = p.start;
                    }
                }
                let mut v = 0.0;
                for p in self.phasors.iter_mut() {
                    v += p.amplitude * p.now.1;
                    p.now = rotate(p.now, p.step);
                }
                v
            }
            Shape::SteppedSine { .. } => {
                // The step this cycle belongs to: its sine restarts with every period.
                let mut v = 0.0;
                let mut start = 0u64;
                for (j, s) in self.segments.iter().enumerate() {
                    let end = s.first_cycle + u64::from(s.period_samples) * u64::from(s.periods);
                    if self.n < end {
                        let p = &mut self.phasors[j];
                        if (self.n - start).is_multiple_of(u64::from(s.period_samples)) {
                            p.now = p.start;
                        }
                        v = p.amplitude * p.now.1;
                        p.now = rotate(p.now, p.step);
                        break;
                    }
                    start = end;
                }
                v
            }
        };
        self.n += 1;
        Some(v)
    }
}

#[inline]
fn rotate(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dft(x: &[f64], bin: u32) -> (f64, f64) {
        let n = x.len() as f64;
        let mut re = 0.0;
        let mut im = 0.0;
        for (i, v) in x.iter().enumerate() {
            let a = -2.0 * std::f64::consts::PI * f64::from(bin) * i as f64 / n;
            re += v * a.cos();
            im += v * a.sin();
        }
        (re, im)
    }

    #[test]
    fn a_multisine_peaks_at_its_amplitude_and_has_only_its_lines() {
        let spec = ExcitationSpec {
            axis: 0,
            amplitude_a: 0.2,
            shape: Shape::Multisine {
                start_hz: 5.0,
                stop_hz: 2000.0,
                lines: 40,
                period_s: 0.5,
                periods: 3,
            },
        };
        let mut e = Excitation::new(spec, 10_000.0, 0.5).unwrap();
        assert_eq!(e.lines().len(), 40);
        assert_eq!(e.total_cycles(), 15_000);
        let x: Vec<f64> = std::iter::from_fn(|| e.next_value()).collect();
        assert_eq!(x.len(), 15_000);
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((peak - 0.2).abs() < 1e-9, "{peak}");
        // Periodic to rounding, and each line carries the same share.
        for i in 0..5000 {
            assert!((x[i] - x[i + 10_000]).abs() < 1e-12);
        }
        let per = &x[5000..10_000];
        let lines: Vec<u32> = e.lines().iter().map(|l| l.bin).collect();
        let mags: Vec<f64> = lines
            .iter()
            .map(|&b| {
                let (r, i) = dft(per, b);
                r.hypot(i)
            })
            .collect();
        for m in &mags {
            assert!((m / mags[0] - 1.0).abs() < 1e-9);
        }
        // Between the lines, nothing.
        let free = (lines[0]..lines[39]).find(|b| !lines.contains(b)).unwrap();
        let (r, i) = dft(per, free);
        assert!(r.hypot(i) < 1e-9 * mags[0]);
        assert!(
            (e.lines()[0].frequency_hz - 6.0).abs() < 1e-12,
            "first bin on 2 Hz grid"
        );
    }

    #[test]
    fn bad_excitations_are_refused() {
        let ms = |a: f64, s: f64, f: f64| ExcitationSpec {
            axis: 0,
            amplitude_a: a,
            shape: Shape::Multisine {
                start_hz: s,
                stop_hz: f,
                lines: 10,
                period_s: 0.1,
                periods: 2,
            },
        };
        assert!(matches!(
            Excitation::new(ms(0.6, 5.0, 100.0), 1e4, 0.5),
            Err(ExcitationError::Amplitude { .. })
        ));
        assert!(matches!(
            Excitation::new(ms(0.1, 5.0, 6000.0), 1e4, 0.5),
            Err(ExcitationError::Band { .. })
        ));
        assert!(matches!(
            Excitation::new(ms(0.1, 200.0, 100.0), 1e4, 0.5),
            Err(ExcitationError::Band { .. })
        ));
        assert!(Excitation::new(ms(0.1, 5.0, 100.0), 1e4, 0.5).is_ok());
    }

    #[test]
    fn a_stepped_sine_holds_whole_periods() {
        let spec = ExcitationSpec {
            axis: 1,
            amplitude_a: 0.1,
            shape: Shape::SteppedSine {
                start_hz: 10.0,
                stop_hz: 1000.0,
                steps: 5,
                settle_periods: 3,
                measure_periods: 4,
            },
        };
        let mut e = Excitation::new(spec, 10_000.0, 0.5).unwrap();
        let segs = e.segments().to_vec();
        assert_eq!(segs.len(), 5);
        // 10 Hz: 1000 samples a period; 1000 Hz: 10.
        assert_eq!((segs[0].period_samples, segs[4].period_samples), (1000, 10));
        assert_eq!(segs[0].first_cycle, 3000);
        let x: Vec<f64> = std::iter::from_fn(|| e.next_value()).collect();
        let s = segs[2];
        let a = s.first_cycle as usize;
        let p = s.period_samples as usize;
        let (r, i) = dft(&x[a..a + p], 1);
        // A sine of amplitude 0.1 gives |X| = 0.1 N / 2 at its bin.
        assert!((r.hypot(i) - 0.1 * p as f64 / 2.0).abs() < 1e-9);
    }
}
