//! Filters, PID, axis controller, transforms and watchdog against responses derived
//! independently in the test (pole mapping, closed forms, rigid-body geometry).

mod common;

use amb_controller::axis::AxisController;
use amb_controller::filters::{Biquad, FilterError};
use amb_controller::layout::MAX_SENSOR_PLANES;
use amb_controller::pid::{AntiWindup, Pid, PidError, PidGains};
use amb_controller::transform::{
    PlaneGeometry, Rotation2, SensorToBearing, Stages, TransformError,
};
use amb_controller::watchdog::Watchdog;
use common::{sine_response, C};
use std::f64::consts::PI;

const FS: f64 = 10_000.0;
const T: f64 = 1.0 / FS;

/// H(e^{jω}) of discrete coefficients, evaluated here rather than by the library.
fn discrete_h(b: [f64; 3], a: [f64; 3], f_hz: f64) -> C {
    let w = 2.0 * PI * f_hz / FS;
    let zi = C(w.cos(), -w.sin()); // z⁻¹
    let zi2 = zi.mul(zi);
    let poly = |c: [f64; 3]| C(c[0], 0.0).add(zi.scale(c[1])).add(zi2.scale(c[2]));
    poly(b).div(poly(a))
}

fn continuous_h(num: [f64; 3], den: [f64; 3], w_rad_s: f64) -> C {
    let s = C(0.0, w_rad_s);
    let poly = |c: [f64; 3]| s.mul(s).scale(c[0]).add(s.scale(c[1])).add(C(c[2], 0.0));
    poly(num).div(poly(den))
}

// ---------------------------------------------------------------- filters

#[test]
fn low_pass_step_response_equals_pole_mapped_bilinear_difference_equation() {
    let (f, zeta) = (500.0, 0.5);
    let mut lp = Biquad::low_pass(f, zeta, FS).unwrap();
    // Independent route: map the continuous poles with z = (K + s)/(K − s), K pre-warped
    // at f; the two zeros at s = ∞ go to z = −1; scale for unity DC gain.
    let w = 2.0 * PI * f;
    let k = w / (PI * f / FS).tan();
    let s = C(-zeta * w, w * (1.0 - zeta * zeta).sqrt());
    let p = C(k, 0.0).add(s).div(C(k, 0.0).sub(s));
    let (a1, a2) = (-2.0 * p.0, p.0 * p.0 + p.1 * p.1);
    let g = (1.0 + a1 + a2) / 4.0;
    let (b0, b1, b2) = (g, 2.0 * g, g);
    // Direct form I on a unit step.
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    let mut max_diff: f64 = 0.0;
    let mut y_lib = 0.0;
    for _ in 0..4000 {
        let x = 1.0;
        let y = b0 * x + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
        (x2, x1, y2, y1) = (x1, x, y1, y);
        y_lib = lp.step(x);
        max_diff = max_diff.max((y_lib - y).abs());
    }
    assert!(
        max_diff < 1e-12,
        "DF-II-T vs DF-I step response differ by {max_diff}"
    );
    assert!((y_lib - 1.0).abs() < 1e-12, "DC gain {y_lib}");
    // Pre-warping: gain at the corner is the continuous 1/(2ζ) = 1.0.
    let (gain, phase) = sine_response(|x| lp.step(x), 500.0, FS, 2000, 20_000);
    assert!(
        (gain - 1.0 / (2.0 * zeta)).abs() < 1e-3,
        "corner gain {gain}"
    );
    assert!((phase + PI / 2.0).abs() < 1e-3, "corner phase {phase}");
}

#[test]
fn notch_attenuates_by_its_depth_at_its_frequency_within_one_percent() {
    // 1 kHz: 10 samples a period, so the correlation over whole periods is exact.
    let mut n = Biquad::notch(1000.0, 100.0, 40.0, FS).unwrap();
    let (gain, _) = sine_response(|x| n.step(x), 1000.0, FS, 5000, 50_000);
    assert!(
        (gain / 0.01 - 1.0).abs() < 0.01,
        "centre gain {gain}, want 0.01"
    );
    // Unity at DC and (bilinear image of s = ∞) at Nyquist.
    let (b, a) = n.coefficients();
    let dc = (b[0] + b[1] + b[2]) / (a[0] + a[1] + a[2]);
    let nyq = (b[0] - b[1] + b[2]) / (a[0] - a[1] + a[2]);
    assert!(
        (dc - 1.0).abs() < 1e-12 && (nyq - 1.0).abs() < 1e-12,
        "dc {dc} nyquist {nyq}"
    );
    // Far from the notch the signal passes.
    let (g200, _) = sine_response(|x| n.step(x), 200.0, FS, 5000, 50_000);
    assert!((g200 - 1.0).abs() < 0.01, "200 Hz gain {g200}");
    // A notch on the expander's 926 Hz mode: exact depth at its centre too.
    let n926 = Biquad::notch(926.0, 150.0, 20.0, FS).unwrap();
    let (b, a) = n926.coefficients();
    let g = discrete_h(b, a, 926.0).abs();
    assert!((g / 0.1 - 1.0).abs() < 1e-9, "926 Hz centre gain {g}");
    // Full notch.
    let full = Biquad::notch(1000.0, 100.0, f64::INFINITY, FS).unwrap();
    let (b, a) = full.coefficients();
    assert!(discrete_h(b, a, 1000.0).abs() < 1e-9);
    // −3 dB width 100 Hz: the edges of a notch of width Δ at f lie at
    // √(f² + (Δ/2)²) ∓ Δ/2 (their product is f², their difference Δ).
    let lower: f64 = (1000.0f64.powi(2) + 50.0f64.powi(2)).sqrt() - 50.0;
    for f in [lower, lower + 100.0] {
        let g = discrete_h(b, a, f).abs();
        assert!((g - 0.5f64.sqrt()).abs() < 0.01, "gain {g} at {f} Hz");
    }
}

#[test]
fn lead_lag_phase_at_its_centre_is_the_continuous_maximum() {
    let (fz, fp) = (100.0, 900.0);
    let mut ll = Biquad::lead_lag(fz, fp, FS).unwrap();
    let alpha: f64 = fp / fz;
    let phi_max = ((alpha - 1.0) / (alpha + 1.0)).asin(); // 53.13°
                                                          // Centre √(fz fp) = 300 Hz: 100 samples are 3 whole periods.
    let (gain, phase) = sine_response(|x| ll.step(x), 300.0, FS, 5000, 50_000);
    assert!(
        (phase - phi_max).abs() < 1e-3,
        "phase {phase} rad, want {phi_max}"
    );
    assert!(
        (gain - alpha.sqrt()).abs() < 1e-3,
        "centre gain {gain}, want 3"
    );
    let (b, a) = ll.coefficients();
    assert!(
        (b.iter().sum::<f64>() / a.iter().sum::<f64>() - 1.0).abs() < 1e-12,
        "DC gain"
    );
    let nyq = (b[0] - b[1] + b[2]) / (a[0] - a[1] + a[2]);
    assert!(
        (nyq - alpha).abs() < 1e-9,
        "Nyquist gain {nyq}, want {alpha}"
    );
    // The phase peaks exactly at the centre: lower on either side.
    let ph = |f| discrete_h(b, a, f).arg();
    assert!(ph(290.0) < ph(300.0) && ph(310.0) < ph(300.0));
    // First order: a second pole would show as a non-zero a2.
    assert_eq!(a[2], 0.0);
}

#[test]
fn general_biquad_satisfies_the_bilinear_identity() {
    // H_d(e^{jωT}) = H_c(j K tan(ωT/2)) for any proper section.
    let num = [2.0e-8, 3.0e-4, 2.0];
    let den = [1.0e-8, 1.0e-4, 1.0];
    for prewarp in [None, Some(700.0)] {
        let bq = Biquad::from_continuous(num, den, FS, prewarp).unwrap();
        let (b, a) = bq.coefficients();
        let k = match prewarp {
            None => 2.0 * FS,
            Some(f) => 2.0 * PI * f / (PI * f / FS).tan(),
        };
        for f in [0.0, 10.0, 123.0, 700.0, 2000.0, 4900.0] {
            let hd = discrete_h(b, a, f);
            let hc = continuous_h(num, den, k * (PI * f / FS).tan());
            let err = hd.sub(hc).abs() / hc.abs();
            assert!(
                err < 1e-10,
                "prewarp {prewarp:?}, {f} Hz: relative error {err}"
            );
        }
    }
    // At the pre-warp frequency the discrete and continuous responses coincide.
    let bq = Biquad::from_continuous(num, den, FS, Some(700.0)).unwrap();
    let (b, a) = bq.coefficients();
    let err = discrete_h(b, a, 700.0)
        .sub(continuous_h(num, den, 2.0 * PI * 700.0))
        .abs();
    assert!(err < 1e-10, "{err}");
}

#[test]
fn filter_designs_reject_bad_parameters() {
    assert!(matches!(
        Biquad::low_pass(6000.0, 0.7, FS),
        Err(FilterError::AboveNyquist { .. })
    ));
    assert!(matches!(
        Biquad::low_pass(500.0, 0.0, FS),
        Err(FilterError::NotPositive { .. })
    ));
    assert!(matches!(
        Biquad::notch(500.0, 50.0, f64::NAN, FS),
        Err(FilterError::NotPositive { .. })
    ));
    assert!(matches!(
        Biquad::lead_lag(100.0, 5000.0, FS),
        Err(FilterError::AboveNyquist { .. })
    ));
    // Right-half-plane poles stay unstable after Tustin.
    assert_eq!(
        Biquad::from_continuous([0.0, 0.0, 1.0], [1.0, -10.0, 1e6], FS, None),
        Err(FilterError::Unstable)
    );
    assert_eq!(
        Biquad::from_continuous([1.0, 0.0, 1.0], [0.0, 1.0, 1.0], FS, None),
        Err(FilterError::Improper)
    );
    assert_eq!(
        Biquad::from_continuous([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], FS, None),
        Err(FilterError::ZeroDenominator)
    );
}

#[test]
fn reset_restores_the_fresh_response() {
    let fresh = Biquad::notch(926.0, 150.0, 20.0, FS).unwrap();
    let mut used = fresh;
    for n in 0..1000 {
        used.step((n as f64 * 0.37).sin());
    }
    used.reset();
    let mut fresh = fresh;
    for n in 0..100 {
        let x = if n == 0 { 1.0 } else { 0.0 };
        assert_eq!(used.step(x), fresh.step(x));
    }
}

// ---------------------------------------------------------------- PID

fn gains(kp: f64, ki: f64, kd: f64, tau: f64, i_max: f64, aw: AntiWindup) -> PidGains {
    PidGains {
        kp_a_per_m: kp,
        ki_a_per_m_s: ki,
        kd_a_s_per_m: kd,
        derivative_filter_s: tau,
        setpoint_weight_p: 1.0,
        setpoint_weight_d: 0.0,
        max_current_a: i_max,
        anti_windup: aw,
    }
}

#[test]
fn pid_step_response_equals_the_closed_form_tustin_response() {
    let (kp, ki, kd, tau) = (3000.0, 2.0e5, 4.0, 1.0e-4);
    let mut pid = Pid::new(gains(kp, ki, kd, tau, 1e6, AntiWindup::Clamping), FS).unwrap();
    // The rotor sits at the setpoint, then jumps to −e (error +e) from sample 1 on.
    let e = 1.0e-4;
    assert_eq!(pid.update(0.0, 0.0), 0.0);
    let a = (2.0 * tau - T) / (2.0 * tau + T);
    let d1 = 2.0 * kd / (2.0 * tau + T) * e;
    for n in 1..=200 {
        let u = pid.update(0.0, -e);
        let p = kp * e;
        let i = ki * T * e * (n as f64 - 0.5); // trapezoid from a zero past
        let d = d1 * a.powi(n - 1);
        let want = p + i + d;
        assert!(
            (u - want).abs() < 1e-12 * want.abs().max(1.0),
            "sample {n}: {u} vs {want}"
        );
    }
    // Derivative filter: first sample 2Kd/(2τ+T) e = 0.8 A/... ; pole 1/3 here.
    assert!((a - 1.0 / 3.0).abs() < 1e-15);
}

#[test]
fn pid_setpoint_weights_scale_the_setpoint_kick() {
    let mut g = gains(3000.0, 0.0, 4.0, 1.0e-4, 1e6, AntiWindup::Clamping);
    g.setpoint_weight_p = 0.5;
    g.setpoint_weight_d = 0.0;
    let mut pid = Pid::new(g, FS).unwrap();
    pid.update(0.0, 0.0);
    // Setpoint step with the rotor still: P sees b r, D nothing (c = 0).
    let u = pid.update(1.0e-4, 0.0);
    assert!((u - 0.5 * 3000.0 * 1.0e-4).abs() < 1e-15, "{u}");
    g.setpoint_weight_d = 1.0;
    let mut pid = Pid::new(g, FS).unwrap();
    pid.update(0.0, 0.0);
    let u = pid.update(1.0e-4, 0.0);
    let d = 2.0 * 4.0 / (2.0e-4 + T) * 1.0e-4;
    assert!((u - (0.15 + d)).abs() < 1e-12, "{u}");
}

/// Saturate with a steady error (P = 0.6 A, the integral pushes the output to the
/// 1 A limit), then reverse the error (P = −0.3 A): a sane integral (≈ 0.4 A, what the
/// limit left room for) gives ≈ 0.1 A at once. Counts the cycles until the output is
/// below 0.5 A, and returns the integral just before the reversal.
fn recovery(mut pid: impl FnMut(f64) -> (f64, f64)) -> (usize, f64) {
    let mut integral = 0.0;
    for _ in 0..5000 {
        integral = pid(-2.0e-4).1;
    }
    for k in 1..=100_000 {
        if pid(1.0e-4).0 < 0.5 {
            return (k, integral);
        }
    }
    (usize::MAX, integral)
}

#[test]
fn anti_windup_recovers_from_saturation_within_two_cycles() {
    // No derivative: its kick at the reversal would hide the integrator's state.
    let (kp, ki) = (3000.0, 2.0e5);
    let mut clamp = Pid::new(gains(kp, ki, 0.0, 0.0, 1.0, AntiWindup::Clamping), FS).unwrap();
    let (k_clamp, i_clamp) = recovery(|y| (clamp.update(0.0, y), clamp.integral_a()));
    let mut back = Pid::new(
        gains(
            kp,
            ki,
            0.0,
            0.0,
            1.0,
            AntiWindup::BackCalculation {
                tracking_time_s: 1.0e-3,
            },
        ),
        FS,
    )
    .unwrap();
    let (k_back, i_back) = recovery(|y| (back.update(0.0, y), back.integral_a()));
    // The same loop with an integral that is only bounded to ±i_max, and with a naive
    // one, written out here: both wind up.
    let integrate = |bound: f64| {
        let (mut i, mut e_prev) = (0.0f64, 0.0);
        move |y: f64| {
            let e = -y;
            i = (i + ki * T / 2.0 * (e + e_prev)).clamp(-bound, bound);
            e_prev = e;
            ((kp * e + i).clamp(-1.0, 1.0), i)
        }
    };
    let (k_bounded, _) = recovery(integrate(1.0));
    let (k_naive, i_naive) = recovery(integrate(f64::INFINITY));
    println!(
        "recovery below 0.5 A: clamping {k_clamp} (integral {i_clamp:.4} A), back-calculation \
         {k_back} ({i_back:.4} A), bounded integral {k_bounded}, naive {k_naive} ({i_naive:.1} A) cycles"
    );
    assert!(k_clamp <= 2, "clamping took {k_clamp} cycles");
    assert!(k_back <= 2, "back-calculation took {k_back} cycles");
    // Clamping froze the integral at what the limit left room for: 1 − 0.6 A.
    assert!((i_clamp - 0.4).abs() < 0.005, "{i_clamp}");
    // Back-calculation holds it where the excess balances the increment:
    // 1 − 0.6 + ki e T · T_t / T = 0.4 + 0.04 A.
    assert!((i_back - 0.44).abs() < 0.005, "{i_back}");
    assert!(
        k_bounded >= 90,
        "bounded integral recovered in {k_bounded}: the test is blind"
    );
    assert!(
        k_naive > 5000,
        "naive integrator recovered in {k_naive}: the test is blind"
    );
}

#[test]
fn pid_output_stays_within_the_limit_and_rejects_bad_gains() {
    let mut pid = Pid::new(gains(1e5, 1e7, 50.0, 1e-4, 2.5, AntiWindup::Clamping), FS).unwrap();
    for n in 0..10_000 {
        let y = 1e-3 * (n as f64 * 0.01).sin();
        let u = pid.update(0.0, y);
        assert!(u.abs() <= 2.5, "{u}");
    }
    // A NaN measurement leaves the state alone.
    let before = pid.clone();
    let u = pid.update(0.0, f64::NAN);
    assert!(u.is_finite());
    assert_eq!(pid.integral_a(), before.integral_a());
    assert!(matches!(
        Pid::new(gains(-1.0, 0.0, 0.0, 0.0, 1.0, AntiWindup::Clamping), FS),
        Err(PidError::Negative {
            what: "kp_a_per_m",
            ..
        })
    ));
    assert!(matches!(
        Pid::new(gains(1.0, 0.0, 1.0, 1e-5, 1.0, AntiWindup::Clamping), FS),
        Err(PidError::TooShort {
            what: "derivative_filter_s",
            ..
        })
    ));
    assert!(matches!(
        Pid::new(gains(1.0, 0.0, 0.0, 0.0, 0.0, AntiWindup::Clamping), FS),
        Err(PidError::NotPositive {
            what: "max_current_a",
            ..
        })
    ));
}

// ---------------------------------------------------------------- axis

#[test]
fn axis_is_pid_then_sections_then_limit() {
    let g = gains(20000.0, 3.0e5, 27.0, 1e-4, 3.0, AntiWindup::Clamping);
    let notch = Biquad::notch(926.0, 150.0, 20.0, FS).unwrap();
    let lead = Biquad::lead_lag(400.0, 1600.0, FS).unwrap();
    let mut axis = AxisController::new(Pid::new(g, FS).unwrap(), &[notch, lead]).unwrap();
    let (mut pid, mut n, mut l) = (Pid::new(g, FS).unwrap(), notch, lead);
    let mut over = 0;
    for k in 0..5000 {
        let y = 2e-5 * (k as f64 * 0.05).sin() + if k > 2000 { 1e-4 } else { 0.0 };
        let want_unlimited = l.step(n.step(pid.update(0.0, y)));
        let want = want_unlimited.clamp(-3.0, 3.0);
        let got = axis.step(0.0, y);
        assert!((got - want).abs() < 1e-12, "cycle {k}: {got} vs {want}");
        if want_unlimited.abs() > 3.0 {
            over += 1;
        }
    }
    // The lead (×4 at high frequency) pushed past the PID's limit: the final limit held.
    assert!(over > 0, "the final limit was never exercised");
    assert!(AxisController::new(Pid::new(g, FS).unwrap(), &[notch; 5]).is_err());
}

// ---------------------------------------------------------------- transforms

fn plane(z: f64, deg: f64) -> PlaneGeometry {
    PlaneGeometry {
        position_m: z,
        axis_angle_deg: deg,
    }
}

const BOTH: Stages = Stages {
    rotate_axes: true,
    interpolate_planes: true,
};

/// What a sensor at `deg` reads of a reference-frame displacement (as the plant does).
fn sensor_reading(deg: f64, xy: [f64; 2]) -> [f64; 2] {
    let (s, c) = deg.to_radians().sin_cos();
    [c * xy[0] + s * xy[1], -s * xy[0] + c * xy[1]]
}

#[test]
fn rotation_45_degrees_maps_axes_as_the_plant_does() {
    let r = Rotation2::from_degrees(45.0);
    let h = 0.5f64.sqrt();
    let p = r.to_reference([1.0, 0.0]);
    assert!((p[0] - h).abs() < 1e-15 && (p[1] - h).abs() < 1e-15);
    let q = r.from_reference([0.0, -1.0]); // straight down: −h on both 45° axes
    assert!((q[0] + h).abs() < 1e-15 && (q[1] + h).abs() < 1e-15);
    // Sensors at 45°, actuators at 0°: the bearing axes see the reference x, y.
    let t = SensorToBearing::new(&[plane(0.1, 45.0)], &[plane(0.1, 0.0)], BOTH).unwrap();
    let xy = [3e-5, -7e-5];
    let out = t.apply(&[sensor_reading(45.0, xy), [f64::NAN; 2]]);
    assert!((out[0][0] - xy[0]).abs() < 1e-18 && (out[0][1] - xy[1]).abs() < 1e-18);
    // Without the rotation stage the sensor axes are taken as the bearing axes.
    let t = SensorToBearing::new(
        &[plane(0.1, 45.0)],
        &[plane(0.1, 0.0)],
        Stages {
            rotate_axes: false,
            interpolate_planes: true,
        },
    )
    .unwrap();
    let s = sensor_reading(45.0, xy);
    assert_eq!(t.apply(&[s, [0.0; 2]])[0], s);
}

#[test]
fn plane_interpolation_reproduces_a_rigid_rotor_at_the_actuators() {
    // A tilted, displaced rigid rotor: x(z) = x0 + θx z, y(z) = y0 + θy z.
    let line = |z: f64| [1.0e-5 + 2.0e-4 * z, -5.0e-5 + 1.0e-4 * z];
    let sensors = [plane(0.11, 45.0), plane(0.512, 30.0)];
    // Two actuators between the sensors and one outboard (extrapolation).
    for (ambs, label) in [
        ([plane(0.14, 45.0), plane(0.452, 45.0)], "expander"),
        ([plane(0.0, -10.0), plane(0.6, 90.0)], "outboard"),
    ] {
        let t = SensorToBearing::new(&sensors, &ambs, BOTH).unwrap();
        let mut readings = [[0.0; 2]; MAX_SENSOR_PLANES];
        for (r, s) in readings.iter_mut().zip(&sensors) {
            *r = sensor_reading(s.axis_angle_deg, line(s.position_m));
        }
        let out = t.apply(&readings);
        for (a, amb) in ambs.iter().enumerate() {
            let want = sensor_reading(amb.axis_angle_deg, line(amb.position_m));
            for k in 0..2 {
                assert!(
                    (out[a][k] - want[k]).abs() < 1e-18,
                    "{label} AMB {a} axis {k}: {} vs {}",
                    out[a][k],
                    want[k]
                );
            }
            // And back to the reference frame.
            let back = t.bearing_to_reference(a, out[a]).unwrap();
            let xy = line(amb.position_m);
            assert!((back[0] - xy[0]).abs() < 1e-18 && (back[1] - xy[1]).abs() < 1e-18);
        }
    }
    assert_eq!(
        SensorToBearing::new(&sensors, &[plane(0.2, 0.0)], BOTH)
            .unwrap()
            .bearing_to_reference(1, [1.0, 0.0]),
        None
    );
    // Expander weights: z_a = 0.14 between 0.11 and 0.512 → 0.92537 and 0.07463.
    let t = SensorToBearing::new(
        &[plane(0.11, 0.0), plane(0.512, 0.0)],
        &[plane(0.14, 0.0), plane(0.452, 0.0)],
        BOTH,
    )
    .unwrap();
    let m = t.matrix();
    assert!((m[0][0] - 0.372 / 0.402).abs() < 1e-15 && (m[0][2] - 0.03 / 0.402).abs() < 1e-15);
}

#[test]
fn transform_rejects_singular_or_mismatched_geometry() {
    assert!(matches!(
        SensorToBearing::new(
            &[plane(0.1, 0.0), plane(0.1, 0.0)],
            &[plane(0.2, 0.0), plane(0.3, 0.0)],
            BOTH
        ),
        Err(TransformError::CoincidentPlanes { .. })
    ));
    assert!(matches!(
        SensorToBearing::new(
            &[plane(0.1, 0.0)],
            &[plane(0.2, 0.0), plane(0.3, 0.0)],
            BOTH
        ),
        Err(TransformError::TooFewPlanes { .. })
    ));
    let no_interp = Stages {
        rotate_axes: true,
        interpolate_planes: false,
    };
    assert!(matches!(
        SensorToBearing::new(
            &[plane(0.1, 0.0), plane(0.5, 0.0)],
            &[plane(0.2, 0.0)],
            no_interp
        ),
        Err(TransformError::PlanesPerAmb { .. })
    ));
    // Without interpolation plane i feeds AMB i.
    let t = SensorToBearing::new(
        &[plane(0.1, 0.0), plane(0.5, 0.0)],
        &[plane(0.2, 0.0), plane(0.4, 0.0)],
        no_interp,
    )
    .unwrap();
    assert_eq!(t.apply(&[[1.0, 2.0], [3.0, 4.0]]), [[1.0, 2.0], [3.0, 4.0]]);
}

// ---------------------------------------------------------------- watchdog

#[test]
fn watchdog_alarms_after_n_plus_one_consecutive_misses() {
    let n = 3;
    let mut wd = Watchdog::new(n);
    assert!(!wd.observe(100).alarm);
    assert!(!wd.observe(101).alarm);
    // N stale samples: no alarm; the (N+1)-th raises it.
    for k in 1..=n {
        let s = wd.observe(101);
        assert_eq!((s.missed, s.alarm), (1, false), "stale sample {k}");
    }
    let s = wd.observe(101);
    assert_eq!((s.missed, s.alarm), (1, true));
    // A fresh sample ends the run; the 4 stale periods were waiting for 102..105.
    let s = wd.observe(106);
    assert_eq!(s.missed, 0);
    assert!(s.alarm, "the run of 4 lost samples is still more than 3");
    assert!(!wd.observe(107).alarm);
    // Jumps: 3 lost in a row is tolerated, 4 is not.
    assert_eq!(wd.observe(111).missed, 3);
    assert!(!wd.observe(112).alarm);
    let s = wd.observe(117);
    assert_eq!((s.missed, s.alarm), (4, true));
    assert_eq!(wd.total_missed(), 4 + 3 + 4);
    // An older (out-of-order) sample counts as stale; the counter wraps.
    assert_eq!(wd.observe(116).missed, 1);
    let mut wd = Watchdog::new(n);
    wd.observe(u32::MAX);
    let s = wd.observe(0);
    assert_eq!((s.missed, s.alarm), (0, false));
}
