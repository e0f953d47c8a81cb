//! The controller as a linear discrete-time system, for the load-time stability check.
//!
//! Each axis controller (PID with filtered derivative, then its filter sections) is,
//! while nothing saturates, a linear time-invariant system at the loop rate. This
//! module writes it as a state space `x' = A x + B e`, `u = C x + D e` with input the
//! position error `e = r − y` (m) and output the control current (A), built from the
//! same coefficients the running controller uses (the Tustin PID of [`crate::pid`], the
//! direct-form-II-transposed sections of [`crate::filters`]), so a simulation of this
//! state space and [`AxisController::step`] agree to rounding (tests below).
//!
//! Why with input `e`: with the setpoint held at zero, the proportional, integral and
//! derivative paths all see `e = −y` whatever the setpoint weights, so the regulator a
//! stability analysis needs is `u = H(z) e`, and `H` has the signs of the gains.
//!
//! What is left out on purpose: the current limits and anti-windup (not active in
//! small-signal operation around the centre), and states that cannot affect the output
//! (an integrator without integral gain would be a pole at z = 1 that no feedback can
//! move, and the Tustin derivative filter of a zero derivative gain with τ = 0 a pole at
//! z = −1; neither exists in the running controller's response, so neither is built).
//!
//! Allocation: this runs at load time (tools), never in the loop; it uses `Vec`.

use crate::axis::AxisController;
use crate::config::{ConfigError, ControllerConfig};
use crate::controller::Controller;
use crate::filters::Biquad;
use crate::layout::{MAX_RADIAL_AMBS, MAX_SENSOR_PLANES};
use crate::pid::PidGains;

/// What a state of a [`StateSpace`] holds (for labelling modes, not for the maths).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateKind {
    /// The PID's integral, A.
    Integral,
    /// The PID's filtered derivative, A.
    Derivative,
    /// The PID's memory of the previous error `e_{k−1}`, m: a one-sample delay.
    PreviousError,
    /// A state of a filter section, A.
    Section,
}

/// A single-input single-output discrete state space of order `n`: `x' = A x + B e`,
/// `u = C x + D e`. `A` is row-major `n × n`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    n: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    kinds: Vec<StateKind>,
}

impl StateSpace {
    /// From its matrices (`a` row-major, `n × n`); every state counts as a
    /// [`StateKind::Section`] state. Panics on inconsistent sizes.
    pub fn new(a: Vec<f64>, b: Vec<f64>, c: Vec<f64>, d: f64) -> StateSpace {
        let n = b.len();
        assert_eq!(a.len(), n * n, "A must be n × n with n = len(B)");
        assert_eq!(c.len(), n, "C must have n entries");
        StateSpace {
            n,
            a,
            b,
            c,
            d,
            kinds: vec![StateKind::Section; n],
        }
    }

    /// What each state holds.
    pub fn state_kinds(&self) -> &[StateKind] {
        &self.kinds
    }

    /// A static gain (no states).
    pub fn gain(d: f64) -> StateSpace {
        StateSpace::new(Vec::new(), Vec::new(), Vec::new(), d)
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.n
    }

    /// `A[i][j]`.
    pub fn a(&self, i: usize, j: usize) -> f64 {
        self.a[i * self.n + j]
    }

    pub fn b(&self) -> &[f64] {
        &self.b
    }

    pub fn c(&self) -> &[f64] {
        &self.c
    }

    pub fn d(&self) -> f64 {
        self.d
    }

    /// `self` followed by `next` (the output of `self` is the input of `next`):
    /// `A = [[A₁, 0], [B₂C₁, A₂]]`, `B = [B₁; B₂D₁]`, `C = [D₂C₁, C₂]`, `D = D₂D₁`.
    pub fn then(&self, next: &StateSpace) -> StateSpace {
        let (n1, n2) = (self.n, next.n);
        let n = n1 + n2;
        let mut a = vec![0.0; n * n];
        for i in 0..n1 {
            for j in 0..n1 {
                a[i * n + j] = self.a(i, j);
            }
        }
        for i in 0..n2 {
            for j in 0..n1 {
                a[(n1 + i) * n + j] = next.b[i] * self.c[j];
            }
            for j in 0..n2 {
                a[(n1 + i) * n + n1 + j] = next.a(i, j);
            }
        }
        let b = self
            .b
            .iter()
            .copied()
            .chain(next.b.iter().map(|b2| b2 * self.d))
            .collect();
        let c = self
            .c
            .iter()
            .map(|c1| next.d * c1)
            .chain(next.c.iter().copied())
            .collect();
        let mut ss = StateSpace::new(a, b, c, next.d * self.d);
        ss.kinds = self.kinds.iter().chain(&next.kinds).copied().collect();
        ss
    }

    /// One sample: returns `u = C x + D e` and advances `x` (length `order()`).
    pub fn step(&self, x: &mut [f64], e: f64) -> f64 {
        let u = self.c.iter().zip(x.iter()).map(|(c, x)| c * x).sum::<f64>() + self.d * e;
        let next: Vec<f64> = (0..self.n)
            .map(|i| (0..self.n).map(|j| self.a(i, j) * x[j]).sum::<f64>() + self.b[i] * e)
            .collect();
        x.copy_from_slice(&next);
        u
    }

    /// Gain and phase (rad, wrapped to (−π, π]) of `C (zI − A)⁻¹ B + D` at
    /// `z = e^{j 2π f/f_s}`.
    pub fn response(&self, f_hz: f64, sample_rate_hz: f64) -> (f64, f64) {
        let w = 2.0 * core::f64::consts::PI * f_hz / sample_rate_hz;
        let z = C64::new(w.cos(), w.sin());
        let h = self.transfer(z);
        (h.abs(), h.im.atan2(h.re))
    }

    /// `C (zI − A)⁻¹ B + D` at a complex `z = (re, im)`; returns `(re, im)`.
    pub fn transfer_at(&self, z_re: f64, z_im: f64) -> (f64, f64) {
        let h = self.transfer(C64::new(z_re, z_im));
        (h.re, h.im)
    }

    fn transfer(&self, z: C64) -> C64 {
        let n = self.n;
        // Solve (zI − A) v = B by Gaussian elimination with partial pivoting.
        let mut m: Vec<C64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                let diag = if i == j { z } else { C64::ZERO };
                diag.sub(C64::new(self.a(i, j), 0.0))
            })
            .collect();
        let mut v: Vec<C64> = self.b.iter().map(|&b| C64::new(b, 0.0)).collect();
        for col in 0..n {
            let piv = (col..n)
                .max_by(|&p, &q| m[p * n + col].abs().total_cmp(&m[q * n + col].abs()))
                .unwrap_or(col);
            if piv != col {
                for j in 0..n {
                    m.swap(col * n + j, piv * n + j);
                }
                v.swap(col, piv);
            }
            let p = m[col * n + col];
            for r in col + 1..n {
                let f = m[r * n + col].div(p);
                for j in col..n {
                    let t = m[col * n + j];
                    m[r * n + j] = m[r * n + j].sub(f.mul(t));
                }
                let t = v[col];
                v[r] = v[r].sub(f.mul(t));
            }
        }
        for r in (0..n).rev() {
            let mut s = v[r];
            for j in r + 1..n {
                s = s.sub(m[r * n + j].mul(v[j]));
            }
            v[r] = s.div(m[r * n + r]);
        }
        let cx = self
            .c
            .iter()
            .zip(&v)
            .fold(C64::ZERO, |acc, (&c, x)| acc.add(x.scale(c)));
        cx.add(C64::new(self.d, 0.0))
    }
}

/// A minimal complex number for [`StateSpace::response`] (the controller crate has no
/// numeric dependencies).
#[derive(Debug, Clone, Copy, PartialEq)]
struct C64 {
    re: f64,
    im: f64,
}

impl C64 {
    const ZERO: C64 = C64 { re: 0.0, im: 0.0 };
    fn new(re: f64, im: f64) -> C64 {
        C64 { re, im }
    }
    fn add(self, o: C64) -> C64 {
        C64::new(self.re + o.re, self.im + o.im)
    }
    fn sub(self, o: C64) -> C64 {
        C64::new(self.re - o.re, self.im - o.im)
    }
    fn mul(self, o: C64) -> C64 {
        C64::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
    fn scale(self, s: f64) -> C64 {
        C64::new(self.re * s, self.im * s)
    }
    fn div(self, o: C64) -> C64 {
        let d = o.re * o.re + o.im * o.im;
        C64::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }
    fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
}

/// The PID of [`crate::pid::Pid`] at `sample_rate_hz`, unsaturated, input `e`:
///
/// - integral (trapezoid): `I_k = I_{k−1} + (Ki T/2)(e_k + e_{k−1})`;
/// - derivative (Tustin of `Kd s/(τ s + 1)`): `D_k = a D_{k−1} + g (e_k − e_{k−1})`,
///   `a = (2τ − T)/(2τ + T)`, `g = 2 Kd/(2τ + T)`;
/// - `u_k = Kp e_k + I_k + D_k`.
///
/// States, in this order and only where their gain is non-zero: `I_{k−1}`, `D_{k−1}`,
/// `e_{k−1}` (the last one if either of the others exists).
pub fn pid(g: &PidGains, sample_rate_hz: f64) -> StateSpace {
    let t = 1.0 / sample_rate_hz;
    let h = 0.5 * g.ki_a_per_m_s * t;
    let tau = g.derivative_filter_s;
    let (dp, dg) = (
        (2.0 * tau - t) / (2.0 * tau + t),
        2.0 * g.kd_a_s_per_m / (2.0 * tau + t),
    );
    let has_i = g.ki_a_per_m_s != 0.0;
    let has_d = g.kd_a_s_per_m != 0.0;
    if !has_i && !has_d {
        return StateSpace::gain(g.kp_a_per_m);
    }
    // Indices of the states present.
    let ii = has_i.then_some(0);
    let di = has_d.then_some(usize::from(has_i));
    let ei = usize::from(has_i) + usize::from(has_d);
    let n = ei + 1;
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n];
    let mut c = vec![0.0; n];
    let mut d = g.kp_a_per_m;
    if let Some(i) = ii {
        a[i * n + i] = 1.0;
        a[i * n + ei] = h;
        b[i] = h;
        c[i] = 1.0;
        c[ei] += h;
        d += h;
    }
    if let Some(k) = di {
        a[k * n + k] = dp;
        a[k * n + ei] = -dg;
        b[k] = dg;
        c[k] = dp;
        c[ei] -= dg;
        d += dg;
    }
    // e_k becomes e_{k−1}.
    b[ei] = 1.0;
    let mut ss = StateSpace::new(a, b, c, d);
    if let Some(i) = ii {
        ss.kinds[i] = StateKind::Integral;
    }
    if let Some(k) = di {
        ss.kinds[k] = StateKind::Derivative;
    }
    ss.kinds[ei] = StateKind::PreviousError;
    ss
}

/// One section (direct form II transposed, as [`Biquad::step`]):
/// `u = s₁ + b₀ e`, `s₁' = −a₁ s₁ + s₂ + (b₁ − a₁ b₀) e`, `s₂' = −a₂ s₁ + (b₂ − a₂ b₀) e`.
/// A first-order section (`a₂ = b₂ = 0`) keeps only `s₁`; a pure gain none.
pub fn biquad(s: &Biquad) -> StateSpace {
    let ([b0, b1, b2], [_, a1, a2]) = s.coefficients();
    if a2 == 0.0 && b2 == 0.0 {
        if a1 == 0.0 && b1 == 0.0 {
            return StateSpace::gain(b0);
        }
        return StateSpace::new(vec![-a1], vec![b1 - a1 * b0], vec![1.0], b0);
    }
    StateSpace::new(
        vec![-a1, 1.0, -a2, 0.0],
        vec![b1 - a1 * b0, b2 - a2 * b0],
        vec![1.0, 0.0],
        b0,
    )
}

/// An axis controller: its PID, then each section in order.
pub fn axis(ax: &AxisController, sample_rate_hz: f64) -> StateSpace {
    ax.sections()
        .iter()
        .fold(pid(ax.pid().gains(), sample_rate_hz), |acc, s| {
            acc.then(&biquad(s))
        })
}

/// The whole controller, linear: the folded sensor → bearing transform and one state
/// space per radial control axis (index `2a + k` as in [`crate::layout`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearController {
    pub loop_rate_hz: f64,
    pub radial_ambs: usize,
    pub sensor_planes: usize,
    /// Rows: bearing axes `2a + k`; columns: sensor axes `2p + j`
    /// (see [`crate::transform::SensorToBearing::matrix`]).
    pub transform: [[f64; 2 * MAX_SENSOR_PLANES]; 2 * MAX_RADIAL_AMBS],
    /// Per radial control axis, `u = H(z) e` with `e = setpoint − position`.
    pub radial: Vec<StateSpace>,
    /// The axial axis, if configured.
    pub axial: Option<StateSpace>,
}

impl LinearController {
    /// Validate `cfg` exactly as [`Controller::new`] does and linearise the result.
    pub fn from_config(cfg: &ControllerConfig) -> Result<LinearController, ConfigError> {
        let c = Controller::new(cfg)?;
        Ok(LinearController::from_controller(
            &c,
            cfg.sensor_planes.len(),
        ))
    }

    /// Linearise a built controller (`sensor_planes`: how many it reads).
    pub fn from_controller(c: &Controller, sensor_planes: usize) -> LinearController {
        let rate = c.loop_rate_hz();
        let layout = c.layout();
        let radial = (0..2 * layout.radial_ambs)
            .filter_map(|i| c.axis(i).map(|ax| axis(ax, rate)))
            .collect();
        let axial = layout
            .axial
            .then(|| c.axis(crate::layout::AXIAL_AXIS).map(|ax| axis(ax, rate)))
            .flatten();
        LinearController {
            loop_rate_hz: rate,
            radial_ambs: layout.radial_ambs,
            sensor_planes,
            transform: *c.transform().matrix(),
            radial,
            axial,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::FilterSpec;
    use crate::pid::{AntiWindup, Pid};

    const RATE: f64 = 10_000.0;

    fn gains(kp: f64, ki: f64, kd: f64, tau: f64) -> PidGains {
        PidGains {
            kp_a_per_m: kp,
            ki_a_per_m_s: ki,
            kd_a_s_per_m: kd,
            derivative_filter_s: tau,
            setpoint_weight_p: 1.0,
            setpoint_weight_d: 0.0,
            max_current_a: 1e9,
            anti_windup: AntiWindup::Clamping,
        }
    }

    fn sections() -> Vec<Biquad> {
        [
            FilterSpec::Notch {
                frequency_hz: 926.0,
                width_hz: 150.0,
                depth_db: 20.0,
            },
            FilterSpec::LowPass {
                frequency_hz: 2500.0,
                damping: 0.7,
            },
            FilterSpec::LeadLag {
                zero_hz: 400.0,
                pole_hz: 1600.0,
            },
            FilterSpec::Biquad {
                numerator: [0.0, 0.0, 1.0],
                denominator: [0.0, 6.366e-5, 1.0],
                prewarp_hz: None,
            },
        ]
        .iter()
        .map(|f| f.design(RATE).unwrap())
        .collect()
    }

    /// A deterministic, rich input (steps, ramps and a chirp), small enough to stay
    /// far from the current limit, as a measured position y (setpoint 0, e = −y).
    fn input(k: usize) -> f64 {
        let t = k as f64 / RATE;
        let step = if k >= 7 { 1e-5 } else { 0.0 };
        step + 3e-6 * (2.0 * core::f64::consts::PI * (50.0 + 4000.0 * t) * t).sin()
            - 2e-6 * ((k / 37) % 2) as f64
    }

    /// The state space driven with e = −y reproduces the running axis controller
    /// (setpoint 0, position y) sample by sample. The controller primes its history
    /// with the first sample, so both start from the same first input (zero).
    #[test]
    fn axis_state_space_matches_the_running_controller() {
        for (kp, ki, kd, tau, nsec) in [
            (20000.0, 300000.0, 27.0, 1e-4, 2),
            (20000.0, 0.0, 27.0, 5e-5, 4),
            (15000.0, 150000.0, 0.0, 0.0, 1),
            (5000.0, 0.0, 0.0, 0.0, 3),
            (8000.0, 1e5, 12.0, 2e-4, 0),
        ] {
            let pid_rt = Pid::new(gains(kp, ki, kd, tau), RATE).unwrap();
            let secs = sections();
            let mut ax = AxisController::new(pid_rt, &secs[..nsec]).unwrap();
            let ss = axis(&ax, RATE);
            let order = (ki != 0.0) as usize + (kd != 0.0) as usize;
            let pid_order = if order > 0 { order + 1 } else { 0 };
            let sec_order: usize = secs[..nsec].iter().map(|s| biquad(s).order()).sum();
            assert_eq!(ss.order(), pid_order + sec_order);
            let mut x = vec![0.0; ss.order()];
            let mut worst = 0.0f64;
            let mut peak = 0.0f64;
            ax.step(0.0, 0.0);
            ss.step(&mut x, 0.0);
            for k in 1..3000 {
                let y = input(k);
                let u_rt = ax.step(0.0, y);
                let u_ss = ss.step(&mut x, -y);
                worst = worst.max((u_rt - u_ss).abs());
                peak = peak.max(u_rt.abs());
            }
            assert!(peak > 0.05, "input too small to test anything: {peak}");
            assert!(
                worst <= 1e-10 * peak,
                "kp {kp} ki {ki} kd {kd} sections {nsec}: worst |Δu| {worst:e} A (peak {peak})"
            );
        }
    }

    /// Frequency response against the analytic discrete transfer functions: the PID
    /// `Kp + (Ki T/2)(z + 1)/(z − 1) + g (z − 1)/(z − a)` and each section's own
    /// `Biquad::response`.
    #[test]
    fn response_matches_the_analytic_transfer_functions() {
        let g = gains(20000.0, 300000.0, 27.0, 1e-4);
        let ss = pid(&g, RATE);
        let t = 1.0 / RATE;
        let (a, dg) = (
            (2.0 * 1e-4 - t) / (2.0 * 1e-4 + t),
            2.0 * 27.0 / (2.0 * 1e-4 + t),
        );
        for f in [1.0, 60.0, 500.0, 2000.0, 4900.0] {
            let w = 2.0 * core::f64::consts::PI * f / RATE;
            let z = C64::new(w.cos(), w.sin());
            let one = C64::new(1.0, 0.0);
            let want = C64::new(g.kp_a_per_m, 0.0)
                .add(z.add(one).div(z.sub(one)).scale(0.5 * g.ki_a_per_m_s * t))
                .add(z.sub(one).div(z.sub(C64::new(a, 0.0))).scale(dg));
            let (gain, phase) = ss.response(f, RATE);
            assert!(
                (gain - want.abs()).abs() <= 1e-9 * want.abs(),
                "{f} Hz: {gain} vs {}",
                want.abs()
            );
            assert!(
                (phase - want.im.atan2(want.re)).abs() < 1e-9,
                "{f} Hz phase"
            );
        }
        for s in sections() {
            let ss = biquad(&s);
            for f in [10.0, 400.0, 926.0, 2500.0, 4500.0] {
                let (g1, p1) = ss.response(f, RATE);
                let (g2, p2) = s.response(f, RATE);
                assert!(
                    (g1 - g2).abs() <= 1e-12 * g2.max(1.0),
                    "{f} Hz: {g1} vs {g2}"
                );
                let dp = (p1 - p2 + core::f64::consts::PI).rem_euclid(2.0 * core::f64::consts::PI)
                    - core::f64::consts::PI;
                assert!(dp.abs() < 1e-9, "{f} Hz: phase {p1} vs {p2}");
            }
        }
    }

    /// Series composition is the product of the transfer functions.
    #[test]
    fn series_is_the_product() {
        let secs = sections();
        let (s1, s2) = (biquad(&secs[0]), biquad(&secs[2]));
        let p = pid(&gains(1000.0, 5000.0, 2.0, 2e-4), RATE);
        let all = p.then(&s1).then(&s2);
        for f in [3.0, 300.0, 926.0, 3000.0] {
            let w = 2.0 * core::f64::consts::PI * f / RATE;
            let z = C64::new(w.cos(), w.sin());
            let want = p.transfer(z).mul(s1.transfer(z)).mul(s2.transfer(z));
            let got = all.transfer(z);
            assert!(got.sub(want).abs() <= 1e-9 * want.abs(), "{f} Hz");
        }
    }

    #[test]
    fn controller_from_the_documented_config() {
        let text = include_str!("../tests/data/expander-controller.toml");
        #[derive(serde::Deserialize)]
        struct File {
            controller: ControllerConfig,
        }
        let f: File = toml::from_str(text).unwrap();
        let lc = LinearController::from_config(&f.controller).unwrap();
        assert_eq!(lc.radial_ambs, 2);
        assert_eq!(lc.sensor_planes, 2);
        assert_eq!(lc.radial.len(), 4);
        assert!(lc.axial.is_some());
        // Every axis: PID (I, D, e_prev) + notch (2) + a second section (2 or 1).
        assert_eq!(lc.radial[0].order(), 3 + 2 + 2);
        assert_eq!(lc.radial[2].order(), 3 + 2 + 1);
        assert_eq!(lc.radial[3].order(), 3 + 2 + 1);
        use StateKind::*;
        assert_eq!(
            lc.radial[2].state_kinds(),
            &[
                Integral,
                Derivative,
                PreviousError,
                Section,
                Section,
                Section
            ]
        );
        // DC gain is infinite with an integrator; at 60 Hz the PID dominates.
        let (g, _) = lc.radial[0].response(60.0, lc.loop_rate_hz);
        assert!(g > 20000.0 && g < 40000.0, "{g}");
        // Both planes at 45°, AMBs between them: rows are interpolation weights.
        let m = lc.transform;
        let w0 = (0.512 - 0.14) / (0.512 - 0.11);
        assert!((m[0][0] - w0).abs() < 1e-12 && (m[0][2] - (1.0 - w0)).abs() < 1e-12);
        assert!(m[0][1].abs() < 1e-12);
    }
}
