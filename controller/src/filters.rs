//! Second-order sections (biquads) for the loop, discretised with the bilinear
//! (Tustin) transform at the loop rate.
//!
//! Why Tustin: it maps the whole stable left half-plane onto the unit disc, so a stable
//! continuous design stays stable at any loop rate and keeps its order; the only
//! distortion is the frequency warping ω_c = (2/T)·tan(ω_d T/2). Each design below
//! pre-warps at the one frequency that matters for it (the corner of a low-pass, the
//! centre of a notch, the centre of a lead-lag), so the discrete section has exactly the
//! continuous gain and phase there.
//!
//! Why direct form II transposed: two states per section, and the states are partial
//! sums of the output rather than of an internal signal that a low-frequency pole pair
//! can amplify by orders of magnitude (direct form II), which keeps the rounding noise
//! of narrow notches and low corners at the level of the output.

use serde::Deserialize;

/// Why a section could not be designed. The configuration layer adds the key path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("{what} must be finite and > 0 (got {value})")]
    NotPositive { what: &'static str, value: f64 },
    #[error("{what} = {value_hz} Hz must be below the Nyquist frequency {nyquist_hz} Hz")]
    AboveNyquist {
        what: &'static str,
        value_hz: f64,
        nyquist_hz: f64,
    },
    #[error("coefficients must be finite")]
    NotFinite,
    #[error("the denominator is zero")]
    ZeroDenominator,
    #[error("improper transfer function: the numerator's degree exceeds the denominator's")]
    Improper,
    #[error("unstable: a discrete pole lies on or outside the unit circle")]
    Unstable,
}

/// One section `H(z) = (b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)` with its state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s1: f64,
    s2: f64,
}

/// `tan` pre-warping constant K of `s = K (1 − z⁻¹)/(1 + z⁻¹)`: `2/T` without
/// pre-warping, `ω_p / tan(ω_p T/2)` to match the continuous response at `f_p`.
fn bilinear_k(sample_rate_hz: f64, prewarp_hz: Option<f64>) -> Result<f64, FilterError> {
    positive("sample rate", sample_rate_hz)?;
    match prewarp_hz {
        None => Ok(2.0 * sample_rate_hz),
        Some(f) => {
            below_nyquist("pre-warp frequency", f, sample_rate_hz)?;
            let w = 2.0 * core::f64::consts::PI * f;
            Ok(w / (core::f64::consts::PI * f / sample_rate_hz).tan())
        }
    }
}

fn positive(what: &'static str, value: f64) -> Result<(), FilterError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(FilterError::NotPositive { what, value })
    }
}

fn below_nyquist(what: &'static str, f_hz: f64, sample_rate_hz: f64) -> Result<(), FilterError> {
    positive(what, f_hz)?;
    let nyquist_hz = 0.5 * sample_rate_hz;
    if f_hz < nyquist_hz {
        Ok(())
    } else {
        Err(FilterError::AboveNyquist {
            what,
            value_hz: f_hz,
            nyquist_hz,
        })
    }
}

impl Biquad {
    /// The pass-through section (an empty slot behaves like no filter).
    pub const IDENTITY: Biquad = Biquad {
        b: [1.0, 0.0, 0.0],
        a: [0.0, 0.0],
        s1: 0.0,
        s2: 0.0,
    };

    /// From discrete coefficients `[b0, b1, b2]`, `[a0, a1, a2]` (normalised by `a0`).
    /// Rejects a section whose poles are not strictly inside the unit circle: the loop
    /// filters must not add an unstable or marginal mode of their own.
    pub fn from_discrete(b: [f64; 3], a: [f64; 3]) -> Result<Biquad, FilterError> {
        if !b.iter().chain(a.iter()).all(|c| c.is_finite()) {
            return Err(FilterError::NotFinite);
        }
        if a[0] == 0.0 {
            return Err(FilterError::ZeroDenominator);
        }
        let (a1, a2) = (a[1] / a[0], a[2] / a[0]);
        // Jury's conditions for z² + a1 z + a2: both roots strictly inside |z| = 1.
        if !(a2.abs() < 1.0 && a1.abs() < 1.0 + a2) {
            return Err(FilterError::Unstable);
        }
        Ok(Biquad {
            b: [b[0] / a[0], b[1] / a[0], b[2] / a[0]],
            a: [a1, a2],
            s1: 0.0,
            s2: 0.0,
        })
    }

    /// Bilinear transform of `(b2 s² + b1 s + b0)/(a2 s² + a1 s + a0)` (arrays are
    /// highest power first, as written). A first-order quotient (`a2 = b2 = 0`) is
    /// transformed as first order: doing it as second order would leave a cancelled
    /// pole at z = −1 on the unit circle, which rounding does not cancel.
    pub fn from_continuous(
        numerator: [f64; 3],
        denominator: [f64; 3],
        sample_rate_hz: f64,
        prewarp_hz: Option<f64>,
    ) -> Result<Biquad, FilterError> {
        let [b2, b1, b0] = numerator;
        let [a2, a1, a0] = denominator;
        if !numerator
            .iter()
            .chain(denominator.iter())
            .all(|c| c.is_finite())
        {
            return Err(FilterError::NotFinite);
        }
        let degree = |c2: f64, c1: f64| {
            if c2 != 0.0 {
                2
            } else if c1 != 0.0 {
                1
            } else {
                0
            }
        };
        let (dn, dd) = (degree(b2, b1), degree(a2, a1));
        if dd == 0 && a0 == 0.0 {
            return Err(FilterError::ZeroDenominator);
        }
        if dn > dd {
            return Err(FilterError::Improper);
        }
        let k = bilinear_k(sample_rate_hz, prewarp_hz)?;
        let k2 = k * k;
        match dd {
            2 => Biquad::from_discrete(
                [
                    b2 * k2 + b1 * k + b0,
                    2.0 * (b0 - b2 * k2),
                    b2 * k2 - b1 * k + b0,
                ],
                [
                    a2 * k2 + a1 * k + a0,
                    2.0 * (a0 - a2 * k2),
                    a2 * k2 - a1 * k + a0,
                ],
            ),
            1 => Biquad::from_discrete(
                [b1 * k + b0, b0 - b1 * k, 0.0],
                [a1 * k + a0, a0 - a1 * k, 0.0],
            ),
            _ => Biquad::from_discrete([b0, 0.0, 0.0], [a0, 0.0, 0.0]),
        }
    }

    /// Second-order low-pass `ω²/(s² + 2ζω s + ω²)`, unity DC gain, pre-warped so the
    /// gain at `frequency_hz` is exactly the continuous `1/(2ζ)`.
    pub fn low_pass(
        frequency_hz: f64,
        damping: f64,
        sample_rate_hz: f64,
    ) -> Result<Biquad, FilterError> {
        below_nyquist("low-pass frequency", frequency_hz, sample_rate_hz)?;
        positive("low-pass damping", damping)?;
        let w = 2.0 * core::f64::consts::PI * frequency_hz;
        Biquad::from_continuous(
            [0.0, 0.0, w * w],
            [1.0, 2.0 * damping * w, w * w],
            sample_rate_hz,
            Some(frequency_hz),
        )
    }

    /// Notch `(s² + 2ζ_z ω s + ω²)/(s² + 2ζ_p ω s + ω²)`: unity gain at DC and (exactly,
    /// after Tustin) at Nyquist. `width_hz` is the −3 dB width of the full notch,
    /// `2 ζ_p f` in s, widened by the local Tustin warping so that it holds in z;
    /// `depth_db` the attenuation at the centre, `ζ_z = ζ_p 10^(−depth/20)`
    /// (`inf` for a full notch). Pre-warped at the centre so the depth is exact there.
    pub fn notch(
        frequency_hz: f64,
        width_hz: f64,
        depth_db: f64,
        sample_rate_hz: f64,
    ) -> Result<Biquad, FilterError> {
        below_nyquist("notch frequency", frequency_hz, sample_rate_hz)?;
        positive("notch width", width_hz)?;
        if depth_db.is_nan() || depth_db <= 0.0 {
            return Err(FilterError::NotPositive {
                what: "notch depth (dB)",
                value: depth_db,
            });
        }
        let w = 2.0 * core::f64::consts::PI * frequency_hz;
        // Tustin compresses frequencies around the centre by dΩ/dω = 2θ/sin 2θ,
        // θ = π f/f_s (1.07 at a tenth of the loop rate): widen the continuous notch by
        // that factor so the discrete −3 dB width is the one asked for.
        let theta = core::f64::consts::PI * frequency_hz / sample_rate_hz;
        let zeta_p = width_hz / (2.0 * frequency_hz) * (2.0 * theta / (2.0 * theta).sin());
        let zeta_z = zeta_p * 10f64.powf(-depth_db / 20.0);
        Biquad::from_continuous(
            [1.0, 2.0 * zeta_z * w, w * w],
            [1.0, 2.0 * zeta_p * w, w * w],
            sample_rate_hz,
            Some(frequency_hz),
        )
    }

    /// First-order lead-lag `(1 + s/ω_z)/(1 + s/ω_p)`, unity DC gain: a lead for
    /// `f_pole > f_zero` (phase advance `asin((f_p − f_z)/(f_p + f_z))` at the centre
    /// `√(f_z f_p)`), a lag otherwise. Pre-warped at the centre, where the phase peaks.
    pub fn lead_lag(
        zero_hz: f64,
        pole_hz: f64,
        sample_rate_hz: f64,
    ) -> Result<Biquad, FilterError> {
        below_nyquist("lead-lag zero frequency", zero_hz, sample_rate_hz)?;
        below_nyquist("lead-lag pole frequency", pole_hz, sample_rate_hz)?;
        let (wz, wp) = (
            2.0 * core::f64::consts::PI * zero_hz,
            2.0 * core::f64::consts::PI * pole_hz,
        );
        Biquad::from_continuous(
            [0.0, 1.0 / wz, 1.0],
            [0.0, 1.0 / wp, 1.0],
            sample_rate_hz,
            Some((zero_hz * pole_hz).sqrt()),
        )
    }

    /// One sample through the section (direct form II transposed).
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.s1;
        self.s1 = self.b[1] * x - self.a[0] * y + self.s2;
        self.s2 = self.b[2] * x - self.a[1] * y;
        y
    }

    /// Take `other`'s coefficients and keep this section's state (a live filter
    /// change: the partial sums of the past go on through the new section, so the
    /// output moves by the coefficients' difference only, without a restart).
    pub fn set_coefficients(&mut self, other: &Biquad) {
        self.b = other.b;
        self.a = other.a;
    }

    /// Forget the past input (states to zero, as before the first sample).
    pub fn reset(&mut self) {
        self.s1 = 0.0;
        self.s2 = 0.0;
    }

    /// Normalised coefficients `([b0, b1, b2], [1, a1, a2])`.
    pub fn coefficients(&self) -> ([f64; 3], [f64; 3]) {
        (self.b, [1.0, self.a[0], self.a[1]])
    }

    /// Gain and phase (rad) at `f_hz`, for Bode plots of a configured loop.
    pub fn response(&self, f_hz: f64, sample_rate_hz: f64) -> (f64, f64) {
        let w = 2.0 * core::f64::consts::PI * f_hz / sample_rate_hz;
        // Evaluate the polynomials in z⁻¹ = e^{−jw}.
        let poly = |c: [f64; 3]| {
            let re = c[0] + c[1] * w.cos() + c[2] * (2.0 * w).cos();
            let im = -c[1] * w.sin() - c[2] * (2.0 * w).sin();
            (re, im)
        };
        let (nr, ni) = poly(self.b);
        let (dr, di) = poly([1.0, self.a[0], self.a[1]]);
        let gain = (nr.hypot(ni)) / dr.hypot(di);
        let phase = ni.atan2(nr) - di.atan2(dr);
        // Wrap into (−π, π].
        let phase = (phase + core::f64::consts::PI).rem_euclid(2.0 * core::f64::consts::PI)
            - core::f64::consts::PI;
        (gain, phase)
    }
}

/// One filter section as configured (`filters = [...]` of an axis).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum FilterSpec {
    /// `{ type = "low-pass", frequency_hz, damping }`
    LowPass { frequency_hz: f64, damping: f64 },
    /// `{ type = "notch", frequency_hz, width_hz, depth_db }`
    Notch {
        frequency_hz: f64,
        width_hz: f64,
        depth_db: f64,
    },
    /// `{ type = "lead-lag", zero_hz, pole_hz }`
    LeadLag { zero_hz: f64, pole_hz: f64 },
    /// `{ type = "biquad", numerator = [b2, b1, b0], denominator = [a2, a1, a0], prewarp_hz }`
    /// in s, highest power first.
    Biquad {
        numerator: [f64; 3],
        denominator: [f64; 3],
        #[serde(default)]
        prewarp_hz: Option<f64>,
    },
}

impl FilterSpec {
    /// The discrete section at the loop rate.
    pub fn design(&self, sample_rate_hz: f64) -> Result<Biquad, FilterError> {
        match *self {
            FilterSpec::LowPass {
                frequency_hz,
                damping,
            } => Biquad::low_pass(frequency_hz, damping, sample_rate_hz),
            FilterSpec::Notch {
                frequency_hz,
                width_hz,
                depth_db,
            } => Biquad::notch(frequency_hz, width_hz, depth_db, sample_rate_hz),
            FilterSpec::LeadLag { zero_hz, pole_hz } => {
                Biquad::lead_lag(zero_hz, pole_hz, sample_rate_hz)
            }
            FilterSpec::Biquad {
                numerator,
                denominator,
                prewarp_hz,
            } => Biquad::from_continuous(numerator, denominator, sample_rate_hz, prewarp_hz),
        }
    }
}
