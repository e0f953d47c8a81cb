//! The sensitivity function from a measurement (ISO 14839-3): the excitation E added at
//! the summing point and the signal after it, V_out (the commanded current), per
//! excited DFT line over whole periods of a periodic excitation
//! ([`amb_controller::excitation`]): S = Σ_p V_p Ē_p / Σ_p |E_p|² (the H1 estimate
//! over the periods p) and the coherence γ² = |Σ V Ē|² / (Σ |E|² Σ |V|²), which falls
//! below 1 where noise or nonlinearity adds what the excitation does not explain.
//!
//! ISO 14839-3 grades the peak of |S| (Table 1 of the standard): zone A below 3
//! (9.5 dB), B below 4 (12 dB), C below 5 (14 dB), D above.

use amb_controller::excitation::{Excitation, Segment};

/// One frequency of a measured sensitivity.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Point {
    pub frequency_hz: f64,
    pub re: f64,
    pub im: f64,
    pub magnitude_db: f64,
    pub phase_deg: f64,
    pub coherence: f64,
}

/// An ISO 14839-3 zone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Zone {
    A,
    B,
    C,
    D,
}

impl Zone {
    /// The zone of a peak |S| (linear).
    pub fn of_peak(peak: f64) -> Zone {
        if peak < 3.0 {
            Zone::A
        } else if peak < 4.0 {
            Zone::B
        } else if peak < 5.0 {
            Zone::C
        } else {
            Zone::D
        }
    }
}

/// Why a record cannot be estimated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EstimateError {
    #[error("{got} samples recorded, the excitation needs {need}")]
    Short { got: usize, need: u64 },
    #[error("excitation and output differ in length ({e} vs {v})")]
    Lengths { e: usize, v: usize },
}

fn dft(x: &[f64], bin: u32) -> (f64, f64) {
    let n = x.len() as f64;
    let (mut re, mut im) = (0.0, 0.0);
    // A rotating phasor, exact enough over one period (≤ 10⁶ samples).
    let w = -2.0 * std::f64::consts::PI * f64::from(bin) / n;
    let (c, s) = (w.cos(), w.sin());
    let (mut pr, mut pi) = (1.0, 0.0);
    for v in x {
        re += v * pr;
        im += v * pi;
        let t = pr * c - pi * s;
        pi = pr * s + pi * c;
        pr = t;
    }
    (re, im)
}

/// S at every line of `exc` from the excitation `e` and the summing point's output
/// `v_out`, both one value per cycle from the excitation's first cycle.
pub fn estimate(exc: &Excitation, e: &[f64], v_out: &[f64]) -> Result<Vec<Point>, EstimateError> {
    if e.len() != v_out.len() {
        return Err(EstimateError::Lengths {
            e: e.len(),
            v: v_out.len(),
        });
    }
    if (e.len() as u64) < exc.total_cycles() {
        return Err(EstimateError::Short {
            got: e.len(),
            need: exc.total_cycles(),
        });
    }
    estimate_after(exc, e, v_out, 0)
}

/// [`estimate`] leaving `skip_periods` more periods of each segment to settle (at
/// most all but one): the loop's slowest decay may outlast the one settling period the
/// excitation has.
pub fn estimate_after(
    exc: &Excitation,
    e: &[f64],
    v_out: &[f64],
    skip_periods: u32,
) -> Result<Vec<Point>, EstimateError> {
    if e.len() != v_out.len() {
        return Err(EstimateError::Lengths {
            e: e.len(),
            v: v_out.len(),
        });
    }
    if (e.len() as u64) < exc.total_cycles() {
        return Err(EstimateError::Short {
            got: e.len(),
            need: exc.total_cycles(),
        });
    }
    let mut out = Vec::new();
    for s in exc.segments() {
        let k = skip_periods.min(s.periods.saturating_sub(1));
        let s = Segment {
            first_cycle: s.first_cycle + u64::from(k) * u64::from(s.period_samples),
            periods: s.periods - k,
            ..*s
        };
        out.extend(segment(exc, &s, e, v_out));
    }
    Ok(out)
}

fn segment(exc: &Excitation, s: &Segment, e: &[f64], v: &[f64]) -> Vec<Point> {
    let n = s.period_samples as usize;
    let lines = &exc.lines()[s.lines.0..s.lines.1];
    lines
        .iter()
        .map(|l| {
            let (mut cr, mut ci, mut ee, mut vv) = (0.0, 0.0, 0.0, 0.0);
            for p in 0..s.periods as usize {
                let a = s.first_cycle as usize + p * n;
                let (er, ei) = dft(&e[a..a + n], l.bin);
                let (vr, vi) = dft(&v[a..a + n], l.bin);
                // V Ē
                cr += vr * er + vi * ei;
                ci += vi * er - vr * ei;
                ee += er * er + ei * ei;
                vv += vr * vr + vi * vi;
            }
            let (re, im) = (cr / ee, ci / ee);
            let mag = re.hypot(im);
            Point {
                frequency_hz: l.frequency_hz,
                re,
                im,
                magnitude_db: 20.0 * mag.log10(),
                phase_deg: im.atan2(re).to_degrees(),
                coherence: (cr * cr + ci * ci) / (ee * vv),
            }
        })
        .collect()
}

/// The peak of |S| among the points with coherence at least `min_coherence`.
pub fn peak(points: &[Point], min_coherence: f64) -> Option<Point> {
    points
        .iter()
        .filter(|p| p.coherence >= min_coherence)
        .copied()
        .max_by(|a, b| a.magnitude_db.total_cmp(&b.magnitude_db))
}

#[cfg(test)]
mod tests {
    use super::*;
    use amb_controller::excitation::{ExcitationSpec, Shape};

    /// A 1-DOF rotor on one AMB axis: m ẍ = ks x + ki i, zero-order hold at the loop
    /// period T (exact: Φ, Γ of the matrix exponential), discrete PD
    /// i = −kp x_k − kd (x_k − x_{k−1}) / T. The excitation adds to i at the summing
    /// point; the plant gets V_out = i + e.
    struct OneDof {
        phi: [[f64; 2]; 2],
        gamma: [f64; 2],
        kp: f64,
        kd: f64,
        t: f64,
    }

    const M: f64 = 14.5; // kg, half the expander rotor (003_… Table 1: 29 kg)
    const KS: f64 = 1.93e6; // N/m, its PM-bias negative stiffness per bearing
    const KI: f64 = 198.0; // N/A
    const FS: f64 = 10_000.0;

    fn plant(kp: f64, kd: f64) -> OneDof {
        let t = 1.0 / FS;
        let a = (KS / M).sqrt();
        let (ch, sh) = ((a * t).cosh(), (a * t).sinh());
        OneDof {
            phi: [[ch, sh / a], [a * sh, ch]],
            gamma: [KI / M * (ch - 1.0) / (a * a), KI / M * sh / a],
            kp,
            kd,
            t,
        }
    }

    impl OneDof {
        /// The analytic S(e^{jωT}) = 1 / (1 + C(z) P(z)), P(z) = [1 0] (zI − Φ)⁻¹ Γ,
        /// C(z) = kp + kd (1 − z⁻¹) / T (the loop with its sign: u = −C x).
        fn s(&self, f_hz: f64) -> (f64, f64) {
            let w = 2.0 * std::f64::consts::PI * f_hz * self.t;
            let (zr, zi) = (w.cos(), w.sin());
            // (zI − Φ)⁻¹ Γ, first row: [(z − φ22) γ1 + φ12 γ2] / det
            let (a, b, c, d) = (
                (zr - self.phi[0][0], zi),
                (-self.phi[0][1], 0.0),
                (-self.phi[1][0], 0.0),
                (zr - self.phi[1][1], zi),
            );
            let mul = |x: (f64, f64), y: (f64, f64)| (x.0 * y.0 - x.1 * y.1, x.0 * y.1 + x.1 * y.0);
            let sub = |x: (f64, f64), y: (f64, f64)| (x.0 - y.0, x.1 - y.1);
            let div = |x: (f64, f64), y: (f64, f64)| {
                let n = y.0 * y.0 + y.1 * y.1;
                ((x.0 * y.0 + x.1 * y.1) / n, (x.1 * y.0 - x.0 * y.1) / n)
            };
            let det = sub(mul(a, d), mul(b, c));
            let num = sub(mul(d, (self.gamma[0], 0.0)), mul(b, (self.gamma[1], 0.0)));
            let p = div(num, det);
            // 1 − z⁻¹
            let zinv = div((1.0, 0.0), (zr, zi));
            let cz = (
                self.kp + self.kd / self.t * (1.0 - zinv.0),
                -self.kd / self.t * zinv.1,
            );
            let l = mul(cz, p);
            div((1.0, 0.0), (1.0 + l.0, l.1))
        }

        /// Run the loop with `exc`; (e, V_out) per cycle.
        fn run(&self, exc: &mut Excitation, noise: f64) -> (Vec<f64>, Vec<f64>) {
            let (mut x, mut xprev) = ([0.0f64; 2], 0.0);
            let (mut es, mut vs) = (Vec::new(), Vec::new());
            let mut seed = 0x2545_F491_4F6C_DD1Du64;
            while let Some(e) = exc.next_value() {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                let n = noise * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
                let y = x[0] + n;
                let i = -self.kp * y - self.kd * (y - xprev) / self.t;
                xprev = y;
                let u = i + e;
                es.push(e);
                vs.push(u);
                x = [
                    self.phi[0][0] * x[0] + self.phi[0][1] * x[1] + self.gamma[0] * u,
                    self.phi[1][0] * x[0] + self.phi[1][1] * x[1] + self.gamma[1] * u,
                ];
            }
            (es, vs)
        }
    }

    fn multisine() -> Excitation {
        Excitation::new(
            ExcitationSpec {
                axis: 0,
                amplitude_a: 0.05,
                shape: Shape::Multisine {
                    start_hz: 10.0,
                    stop_hz: 2000.0,
                    lines: 64,
                    period_s: 0.2,
                    periods: 6,
                },
            },
            FS,
            0.5,
        )
        .unwrap()
    }

    #[test]
    fn the_measured_peak_of_a_pd_loop_is_the_analytic_one() {
        // kp ki = 3.96e6 N/m (twice ks), kd for ζ ≈ 0.3 at the loop's natural frequency.
        let p = plant(20_000.0, 12.0);
        let mut exc = multisine();
        let (e, v) = p.run(&mut exc, 0.0);
        let pts = estimate(&exc, &e, &v).unwrap();
        assert_eq!(pts.len(), 64);
        for q in &pts {
            let (r, i) = p.s(q.frequency_hz);
            let want = 20.0 * r.hypot(i).log10();
            assert!(
                (q.magnitude_db - want).abs() < 1e-6,
                "{} Hz: {} vs {want} dB",
                q.frequency_hz,
                q.magnitude_db
            );
            assert!(q.coherence > 1.0 - 1e-9);
        }
        // The analytic peak on a fine grid vs the measured peak on the lines: within
        // 0.5 dB (the lines are 5 Hz apart at the peak).
        let analytic = (100..20_000)
            .map(|k| {
                let (r, i) = p.s(k as f64 * 0.1);
                20.0 * r.hypot(i).log10()
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let got = peak(&pts, 0.9).unwrap();
        assert!(
            (got.magnitude_db - analytic).abs() < 0.5,
            "{} vs {analytic} dB",
            got.magnitude_db
        );
        assert!(
            analytic > 6.0 && analytic < 20.0,
            "a lightly damped loop: {analytic} dB"
        );
        assert_eq!(
            Zone::of_peak(10f64.powf(analytic / 20.0)),
            Zone::of_peak(10f64.powf(got.magnitude_db / 20.0))
        );
    }

    #[test]
    fn noise_lowers_the_coherence_not_the_estimate() {
        let p = plant(20_000.0, 27.0);
        let mut exc = multisine();
        // 2 µm of sensor noise against a 0.05 A excitation.
        let (e, v) = p.run(&mut exc, 2e-6);
        let pts = estimate(&exc, &e, &v).unwrap();
        let low = pts.iter().filter(|q| q.coherence < 0.9).count();
        assert!(low > 0, "noise shows in the coherence");
        for q in pts.iter().filter(|q| q.coherence > 0.99) {
            let (r, i) = p.s(q.frequency_hz);
            let want = 20.0 * r.hypot(i).log10();
            assert!((q.magnitude_db - want).abs() < 0.5, "{} Hz", q.frequency_hz);
        }
    }

    #[test]
    fn zones_follow_iso_14839_3() {
        assert_eq!(Zone::of_peak(2.99), Zone::A);
        assert_eq!(Zone::of_peak(3.0), Zone::B);
        assert_eq!(Zone::of_peak(4.5), Zone::C);
        assert_eq!(Zone::of_peak(5.0), Zone::D);
    }
}
