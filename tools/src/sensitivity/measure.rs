//! The measurement of `amb sensitivity` in the co-simulated loop (the plant's full
//! nonlinear model, PM-bias or bias-current actuators, coil lags, sensor noise and
//! delays): lift off (and spin, with `--speed`), then excite each radial control axis
//! in turn with the controller's own multisine at the summing point (ISO 14839-3: the
//! excitation added to the controller's output), estimate S from E and V_out
//! ([`super::estimate`]) and set it beside the linearised closed loop's prediction at
//! the same speed ([`super::predict`]).
//!
//! Why one axis at a time: the standard measures each control axis with the others
//! closed and unexcited; the cross-coupling of the rotor then appears as it does in
//! the prediction (a single-input, single-output S per axis). Between two axes the
//! loop settles for a tenth of a second, and the first period of each multisine is
//! left to settle as well (the estimator reads whole periods after it).

use super::estimate::{estimate_after, EstimateError, Point, Zone};
use super::predict::{predict, Predicted};
use crate::closed_loop::{ClosedLoop, ClosedLoopError, LinkConfig};
use crate::cosim::controller_side::ControllerSide;
use crate::cosim::scenario::ScenarioError;
use crate::cosim::setup::RigSetup;
use crate::cosim::Scenario;
use crate::rig_link::controller_node::{ControllerNode, ControllerOptions};
use crate::stability::StabilityError;
use amb_controller::controller::ExcitationRefusal;
use amb_controller::excitation::{Excitation, ExcitationSpec, Shape};
use amb_controller::State;
use amb_units::{rad_s_to_rpm, rpm_to_rad_s};
use plant_model::config::Orientation;
use serde::Serialize;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureOptions {
    /// One control axis, or every radial one.
    pub axis: Option<usize>,
    /// Spin speed during the measurement, rpm (0: at rest, levitated).
    pub speed_rpm: f64,
    /// The band of the multisine, Hz.
    pub band_hz: (f64, f64),
    /// Peak of the excitation, A; `None`: 4 % of each axis's current limit.
    pub amplitude_a: Option<f64>,
    /// Lines of the multisine (log-spaced over the band, on its DFT grid).
    pub lines: u32,
    /// Periods of the multisine averaged (after those left to settle: the first, and
    /// more for the loop's slowest decay).
    pub periods: u32,
    /// Coherence below which a line is not trusted.
    pub min_coherence: f64,
    /// Sensor-noise seed.
    pub seed: u64,
}

impl Default for MeasureOptions {
    fn default() -> Self {
        MeasureOptions {
            axis: None,
            speed_rpm: 0.0,
            band_hz: (5.0, 2000.0),
            amplitude_a: None,
            lines: 40,
            periods: 15,
            min_coherence: 0.95,
            seed: 2,
        }
    }
}

/// Share of an axis's current limit the excitation uses by default: small against the
/// bias (the loop stays linear), large against the sensor noise (coherence near 1).
pub const DEFAULT_AMPLITUDE_SHARE: f64 = 0.04;

/// One axis's measured and predicted sensitivity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisSensitivity {
    pub axis: usize,
    pub name: String,
    pub speed_rpm: f64,
    pub amplitude_a: f64,
    /// Peak |S| among the lines with coherence at least `min_coherence`, dB.
    pub peak_db: f64,
    pub peak_hz: f64,
    pub zone: Zone,
    /// The prediction's peak over the whole band (refined between its grid lines).
    pub predicted_peak_db: f64,
    pub predicted_peak_hz: f64,
    pub predicted_zone: Zone,
    /// The prediction at the measured lines: its largest where coherence is high, dB.
    pub predicted_peak_at_lines_db: f64,
    /// Largest |measured − predicted| |S| over the lines with high coherence, dB.
    pub largest_difference_db: f64,
    pub min_coherence: f64,
    /// Lines whose coherence is below `min_coherence`: not to be trusted.
    pub low_coherence_hz: Vec<f64>,
    /// Lines within 1.5 DFT bins of 1×, 2× or 3× the rotation frequency: the
    /// unbalance response is periodic there as the excitation is, so the estimate
    /// holds it too; left out of the peak and the comparison.
    pub synchronous_hz: Vec<f64>,
    /// Periods left to settle before the averaged ones (the first, and more for the
    /// loop's slowest decay: 5 time constants).
    pub settle_periods: u32,
    /// Periods averaged.
    pub averaged_periods: u32,
    /// Measured lines.
    pub measured: Vec<Point>,
    /// The prediction at the measured lines: (Hz, dB, deg).
    pub predicted_at_lines: Vec<(f64, f64, f64)>,
    /// The prediction over the band: (Hz, dB, deg).
    pub predicted: Vec<(f64, f64, f64)>,
}

/// Why a measurement failed.
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    #[error("scenario of the measurement: {0}")]
    Scenario(#[from] ScenarioError),
    #[error("{0}")]
    Loop(#[from] ClosedLoopError),
    #[error("prediction: {0}")]
    Prediction(#[from] StabilityError),
    #[error("excitation: {0}")]
    Excitation(#[from] amb_controller::excitation::ExcitationError),
    #[error("excitation of axis {axis}: {source}")]
    Refused {
        axis: usize,
        source: ExcitationRefusal,
    },
    #[error("estimate of axis {axis}: {source}")]
    Estimate { axis: usize, source: EstimateError },
    #[error("axis {axis}: the controller has {radial} radial control axes (0..{radial})")]
    NoAxis { axis: usize, radial: usize },
    #[error("{0}")]
    Option(String),
    #[error("bus: {0}")]
    Bus(String),
    #[error("the rotor did not {what} (state {state:?} at t = {t_s:.2} s)")]
    NotReady {
        what: &'static str,
        state: State,
        t_s: f64,
    },
    #[error("axis {axis}: no line has coherence ≥ {min} (the excitation is too small against the noise, or the loop is not linear)")]
    NoCoherentLine { axis: usize, min: f64 },
}

/// The radial control axes of the controller: (index, name).
pub fn radial_axes(setup: &RigSetup) -> Vec<(usize, String)> {
    setup
        .controller
        .ambs
        .iter()
        .enumerate()
        .flat_map(|(j, a)| {
            [
                (2 * j, format!("{} x", a.name)),
                (2 * j + 1, format!("{} y", a.name)),
            ]
        })
        .collect()
}

impl MeasureOptions {
    /// Check the options against the rig (before anything runs).
    pub fn check(&self, setup: &RigSetup) -> Result<(), MeasureError> {
        let bad = |m: String| Err(MeasureError::Option(m));
        let radial = radial_axes(setup).len();
        if let Some(a) = self.axis {
            if a >= radial {
                return Err(MeasureError::NoAxis { axis: a, radial });
            }
        }
        let (lo, hi) = self.band_hz;
        let nyq = setup.controller.loop_rate_hz / 2.0;
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.5 && lo < hi && hi < nyq) {
            return bad(format!(
                "--band {lo}..{hi} Hz: it must start at 0.5 Hz or above, below its stop, and end below the Nyquist frequency {nyq} Hz"
            ));
        }
        let top = setup.rig.rig.top_speed_rpm;
        if !(self.speed_rpm.is_finite() && self.speed_rpm >= 0.0 && self.speed_rpm <= top) {
            return bad(format!(
                "--speed {} rpm: it must be in 0..{top} rpm (the rig's top speed)",
                self.speed_rpm
            ));
        }
        if !(self.min_coherence > 0.0 && self.min_coherence < 1.0) {
            return bad(format!(
                "--min-coherence {}: it must be in (0, 1)",
                self.min_coherence
            ));
        }
        if !(2..=1000).contains(&self.periods) {
            return bad(format!(
                "--periods {}: 2 to 1000 periods are averaged",
                self.periods
            ));
        }
        Ok(())
    }

    /// One period of the multisine: the inverse of the band's start (its resolution),
    /// at least 0.1 s so that a tenth of a second of loop dynamics settles in it.
    pub fn period_s(&self) -> f64 {
        (1.0 / self.band_hz.0).max(0.1)
    }
}

/// The hold (and spin) scenario of the measurement.
fn scenario(
    setup: &RigSetup,
    o: &MeasureOptions,
    duration_s: f64,
) -> Result<Scenario, MeasureError> {
    let c = setup
        .rig
        .backup_bearings
        .iter()
        .map(|b| b.radial_clearance_m)
        .fold(f64::INFINITY, f64::min);
    // At rest on the backup bearings: under gravity (horizontal), or leaning against
    // one side (vertical: the PM motor's negative stiffness pulls it there).
    let pos = match setup.rig.rig.orientation {
        Orientation::Horizontal => [0.0, -c],
        Orientation::Vertical => [0.9 * c, 0.0],
    };
    let mut text = format!(
        "[scenario]\nname = \"sensitivity\"\nrig = \"{}\"\nduration_s = {duration_s}\nseed = {}\non_refusal = \"stop\"\n\
         [initial]\nposition_m = [{:e}, {:e}]\n\
         [[steps]]\nat = {{ time_s = 0.05 }}\ndo = \"arm\"\n[[steps]]\ndo = \"levitate\"\n",
        setup.rig.rig.name, o.seed, pos[0], pos[1]
    );
    if o.speed_rpm > 0.0 {
        text.push_str(&format!(
            "[[steps]]\nat = {{ state = \"levitated\", after_s = 0.2 }}\ndo = \"spin\"\nspeed_rpm = {}\n",
            o.speed_rpm
        ));
    }
    Ok(Scenario::from_toml_str(
        &text,
        "(the measurement's scenario)",
    )?)
}

/// Where a measurement is.
#[derive(Debug)]
enum Phase {
    /// Lift-off (and the first settling) until `LIFT_S`.
    Lift,
    /// Spinning up: since when the speed has been held.
    Spin {
        held_since_s: Option<f64>,
    },
    /// Between two axes: the loop settles until then.
    Gap {
        until_s: f64,
    },
    /// One axis excited.
    Exciting {
        k: usize,
        exc: Box<Excitation>,
        e: Vec<f64>,
        v: Vec<f64>,
    },
    Done,
}

/// Lift-off and settling before anything is excited, s.
const LIFT_S: f64 = 0.8;
/// The loop settles this long between two axes, s.
const GAP_S: f64 = 0.1;
/// The speed counts as reached within this share of the setpoint.
const SPEED_TOLERANCE: f64 = 0.005;
/// How long the speed must be held before the excitation starts, s.
const SPEED_HOLD_S: f64 = 0.3;
/// Longest spin-up allowed, s.
const SPIN_ALLOW_S: f64 = 120.0;

/// One measurement, driven cycle by cycle from the controller side of whatever link
/// runs the loop (the in-process closed loop, or `amb controller`'s node on a bus):
/// after each cycle [`Session::on_cycle`] looks at the controller side and starts the
/// next excitation. Its decisions depend only on what the controller saw, so a
/// lockstep bus and the in-process loop measure the same, to the bit.
pub struct Session<'a> {
    setup: &'a RigSetup,
    o: MeasureOptions,
    axes: Vec<(usize, String)>,
    skip: u32,
    total_periods: u32,
    phase: Phase,
    last_cycle: Option<u32>,
    spin_deadline_s: f64,
    raw: Vec<(usize, String, f64, Vec<Point>)>,
}

impl<'a> Session<'a> {
    /// Check the options, plan the run; the scenario that lifts off (and spins) is for
    /// the controller side to run.
    pub fn new(
        setup: &'a RigSetup,
        o: &MeasureOptions,
    ) -> Result<(Session<'a>, Scenario), MeasureError> {
        o.check(setup)?;
        let axes: Vec<(usize, String)> = radial_axes(setup)
            .into_iter()
            .filter(|(a, _)| o.axis.is_none_or(|x| x == *a))
            .collect();
        let period_s = o.period_s();
        let skip = settle_extra_periods(setup, rpm_to_rad_s(o.speed_rpm), period_s)?;
        let total_periods = o.periods + 1 + skip;
        let per_axis_s = period_s * f64::from(total_periods) + 2.0 * GAP_S;
        let spin_s = if o.speed_rpm > 0.0 { SPIN_ALLOW_S } else { 0.0 };
        let duration_s = LIFT_S + spin_s + per_axis_s * axes.len() as f64 + 1.0;
        let sc = scenario(setup, o, duration_s)?;
        Ok((
            Session {
                setup,
                o: o.clone(),
                axes,
                skip,
                total_periods,
                phase: Phase::Lift,
                last_cycle: None,
                spin_deadline_s: f64::INFINITY,
                raw: Vec::new(),
            },
            sc,
        ))
    }

    fn not_ready(what: &'static str, side: &ControllerSide) -> MeasureError {
        MeasureError::NotReady {
            what,
            state: side.state(),
            t_s: side.last_command().time_s,
        }
    }

    /// After one cycle of the controller side: `true` once every axis is measured.
    pub fn on_cycle(&mut self, side: &mut ControllerSide) -> Result<bool, MeasureError> {
        let (cycle, t) = {
            let c = side.last_command();
            (c.cycle, c.time_s)
        };
        if self.last_cycle == Some(cycle) {
            return Ok(matches!(self.phase, Phase::Done));
        }
        self.last_cycle = Some(cycle);
        let state = side.state();
        let levitated = matches!(state, State::Levitated | State::Spinning);
        loop {
            match &mut self.phase {
                Phase::Lift => {
                    if t < LIFT_S {
                        return Ok(false);
                    }
                    if !levitated {
                        return Err(Self::not_ready("lift off", side));
                    }
                    if self.o.speed_rpm > 0.0 {
                        self.spin_deadline_s = t + SPIN_ALLOW_S;
                        self.phase = Phase::Spin { held_since_s: None };
                    } else {
                        self.phase = Phase::Gap { until_s: t };
                    }
                }
                Phase::Spin { held_since_s } => {
                    let want = rpm_to_rad_s(self.o.speed_rpm);
                    let w = side.speed_rad_s();
                    if state == State::Spinning && (w - want).abs() <= SPEED_TOLERANCE * want {
                        let since = *held_since_s.get_or_insert(t);
                        if t - since >= SPEED_HOLD_S {
                            self.phase = Phase::Gap { until_s: t };
                            continue;
                        }
                    } else {
                        *held_since_s = None;
                    }
                    if t >= self.spin_deadline_s || side.ended().is_some() {
                        return Err(Self::not_ready("reach the speed", side));
                    }
                    return Ok(false);
                }
                Phase::Gap { until_s } => {
                    if t < *until_s {
                        return Ok(false);
                    }
                    if !levitated {
                        return Err(Self::not_ready("stay levitated", side));
                    }
                    let k = self.raw.len();
                    let Some(&(axis, _)) = self.axes.get(k) else {
                        self.phase = Phase::Done;
                        return Ok(true);
                    };
                    let amplitude_a = self
                        .o
                        .amplitude_a
                        .unwrap_or(DEFAULT_AMPLITUDE_SHARE * setup_axis_limit(self.setup, axis));
                    let spec = ExcitationSpec {
                        axis,
                        amplitude_a,
                        shape: Shape::Multisine {
                            start_hz: self.o.band_hz.0,
                            stop_hz: self.o.band_hz.1,
                            lines: self.o.lines,
                            period_s: self.o.period_s(),
                            periods: self.total_periods,
                        },
                    };
                    side.start_excitation(spec)
                        .map_err(|source| MeasureError::Refused { axis, source })?;
                    let Some(exc) = side.controller().excitation().cloned() else {
                        return Err(Self::not_ready("accept the excitation", side));
                    };
                    let n = exc.total_cycles() as usize;
                    self.phase = Phase::Exciting {
                        k,
                        exc: Box::new(exc),
                        e: Vec::with_capacity(n),
                        v: Vec::with_capacity(n),
                    };
                    return Ok(false);
                }
                Phase::Exciting { k, exc, e, v } => {
                    let (axis, name) = self.axes[*k].clone();
                    let c = side.last_command();
                    if let Some((a, x)) = c.excitation {
                        if a == axis {
                            e.push(x);
                            v.push(c.current_a[a]);
                        }
                    }
                    if side.controller().excitation().is_some() {
                        return Ok(false);
                    }
                    if (e.len() as u64) < exc.total_cycles() {
                        return Err(Self::not_ready(
                            "stay levitated through the excitation",
                            side,
                        ));
                    }
                    let pts = estimate_after(exc, e, v, self.skip)
                        .map_err(|source| MeasureError::Estimate { axis, source })?;
                    let amplitude_a = exc.spec().amplitude_a;
                    self.raw.push((axis, name, amplitude_a, pts));
                    self.phase = Phase::Gap { until_s: t + GAP_S };
                    return Ok(false);
                }
                Phase::Done => return Ok(true),
            }
        }
    }

    /// The measured axes against the prediction at the measurement's speed.
    pub fn finish(self) -> Result<Vec<AxisSensitivity>, MeasureError> {
        let speed_rad_s = rpm_to_rad_s(self.o.speed_rpm);
        let predicted = predict(
            &self.setup.rig,
            &self.setup.controller,
            speed_rad_s,
            None,
            self.o.band_hz,
            300,
        )?;
        let mut out = Vec::new();
        for (axis, name, amplitude_a, pts) in self.raw {
            let mut r = compare(
                axis,
                name,
                &self.o,
                amplitude_a,
                pts,
                &predicted[axis],
                self.setup,
                speed_rad_s,
            )?;
            r.settle_periods = 1 + self.skip;
            out.push(r);
        }
        Ok(out)
    }
}

/// Measure in the co-simulated loop (in one process, in lockstep).
pub fn measure(setup: &RigSetup, o: &MeasureOptions) -> Result<Vec<AxisSensitivity>, MeasureError> {
    let (mut s, sc) = Session::new(setup, o)?;
    let link = LinkConfig {
        bus: setup.bus.clone(),
        mapping: setup.mapping.clone(),
        ..LinkConfig::default()
    };
    let mut cl = ClosedLoop::with_link(&setup.rig, &setup.controller, &sc, &setup.file(), link)?;
    // One cycle per call: run_until stops half a period before its time.
    let cycle_s = 1.0 / setup.controller.loop_rate_hz;
    let mut none = |_: &_, _: &_, _: &_| Ok(());
    loop {
        let t = cl.time_s() + cycle_s;
        cl.run_until(t, &mut none)?;
        let (_, c) = cl.sides();
        if s.on_cycle(c)? {
            break;
        }
        if cl.ended().is_some() {
            let (_, c) = cl.sides();
            return Err(Session::not_ready("finish within the run", c));
        }
    }
    s.finish()
}

/// Measure with this process as the controller on a bus (`amb sensitivity --bus`):
/// the rig at the other end (`amb plant` on the same bus, or a real one) runs as it
/// does for `amb controller`; the controller's loop is the same [`ControllerNode`],
/// paced by the rig's samples. At the end the run is ended as a scenario's `end`
/// step ends it, so the rig hears it in the next command.
pub fn measure_on_bus<B: rig_io::Bus>(
    setup: &RigSetup,
    o: &MeasureOptions,
    bus: B,
) -> Result<Vec<AxisSensitivity>, MeasureError> {
    let (mut s, sc) = Session::new(setup, o)?;
    let opts = ControllerOptions {
        shape: setup.bus.shape,
        status_rate_hz: setup.bus.status_rate_hz.min(setup.controller.loop_rate_hz),
        mapping: setup.mapping.clone(),
        bus_faults: setup.bus.faults,
        ..ControllerOptions::default()
    };
    let mut node =
        ControllerNode::new(bus, &setup.controller, Some(&sc), opts).map_err(MeasureError::Bus)?;
    loop {
        let before = node.cycles();
        if let Some(end) = node.poll().map_err(MeasureError::Bus)? {
            return Err(MeasureError::Bus(format!(
                "the run ended before the measurement did: {end}"
            )));
        }
        if node.cycles() > before && s.on_cycle(node.side_mut())? {
            break;
        }
    }
    // Tell the rig: one more answered cycle carries the end.
    node.side_mut().end_run();
    let n = node.cycles();
    for _ in 0..100 {
        if node.poll().map_err(MeasureError::Bus)?.is_some() || node.cycles() > n {
            break;
        }
    }
    s.finish()
}

/// Periods beyond the excitation's first to leave for settling: five time constants
/// of the closed loop's slowest decaying mode (the pedestals, decoupled while
/// levitated, excluded), at most 100.
pub fn settle_extra_periods(
    setup: &RigSetup,
    speed_rad_s: f64,
    period_s: f64,
) -> Result<u32, MeasureError> {
    let rep = crate::stability::analyse(
        &setup.rig,
        &setup.controller,
        crate::stability::CheckOptions::at_speed(speed_rad_s),
    )?;
    let sigma = rep
        .modes
        .iter()
        .filter(|m| !matches!(m.part, crate::stability::Part::Pedestal { .. }))
        .map(|m| -m.s_re)
        .filter(|s| *s > 0.0)
        .fold(f64::INFINITY, f64::min);
    if !sigma.is_finite() {
        return Ok(0);
    }
    let need = (5.0 / sigma / period_s).ceil() as u32;
    Ok(need.saturating_sub(1).min(100))
}

fn setup_axis_limit(setup: &RigSetup, axis: usize) -> f64 {
    setup
        .controller
        .ambs
        .get(axis / 2)
        .map(|a| {
            if axis.is_multiple_of(2) {
                a.x.max_current_a
            } else {
                a.y.max_current_a
            }
        })
        .unwrap_or(0.0)
}

/// One axis's measured lines against the prediction (at the same lines and over the
/// band).
#[allow(clippy::too_many_arguments)]
pub fn compare(
    axis: usize,
    name: String,
    o: &MeasureOptions,
    amplitude_a: f64,
    pts: Vec<Point>,
    band: &Predicted,
    setup: &RigSetup,
    speed_rad_s: f64,
) -> Result<AxisSensitivity, MeasureError> {
    let freqs: Vec<f64> = pts.iter().map(|p| p.frequency_hz).collect();
    let at = crate::stability::predicted_sensitivity(
        &setup.rig,
        &setup.controller,
        crate::stability::CheckOptions::at_speed(speed_rad_s),
        axis,
        &freqs,
    )?;
    let at: Vec<(f64, f64, f64)> = freqs
        .iter()
        .zip(&at)
        .map(|(&f, &(re, im))| (f, 20.0 * re.hypot(im).log10(), im.atan2(re).to_degrees()))
        .collect();
    // Lines the unbalance response shares with the excitation.
    let f_rot = speed_rad_s.abs() / (2.0 * std::f64::consts::PI);
    let bin_hz = 1.0 / o.period_s();
    let synchronous =
        |f: f64| f_rot > 0.0 && (1..=3).any(|n| (f - n as f64 * f_rot).abs() <= 1.5 * bin_hz);
    let trusted = |p: &Point| p.coherence >= o.min_coherence && !synchronous(p.frequency_hz);
    let m = pts
        .iter()
        .filter(|p| trusted(p))
        .max_by(|a, b| a.magnitude_db.total_cmp(&b.magnitude_db))
        .copied()
        .ok_or(MeasureError::NoCoherentLine {
            axis,
            min: o.min_coherence,
        })?;
    let (mut largest, mut pred_at) = (0.0f64, f64::NEG_INFINITY);
    for (p, q) in pts.iter().zip(&at) {
        if trusted(p) {
            largest = largest.max((p.magnitude_db - q.1).abs());
            pred_at = pred_at.max(q.1);
        }
    }
    Ok(AxisSensitivity {
        axis,
        name,
        speed_rpm: rad_s_to_rpm(speed_rad_s),
        amplitude_a,
        peak_db: m.magnitude_db,
        peak_hz: m.frequency_hz,
        zone: Zone::of_peak(10f64.powf(m.magnitude_db / 20.0)),
        predicted_peak_db: band.peak_db,
        predicted_peak_hz: band.peak_hz,
        predicted_zone: band.zone,
        predicted_peak_at_lines_db: pred_at,
        largest_difference_db: largest,
        min_coherence: o.min_coherence,
        low_coherence_hz: pts
            .iter()
            .filter(|p| p.coherence < o.min_coherence)
            .map(|p| p.frequency_hz)
            .collect(),
        synchronous_hz: pts
            .iter()
            .filter(|p| synchronous(p.frequency_hz))
            .map(|p| p.frequency_hz)
            .collect(),
        settle_periods: 1,
        averaged_periods: o.periods,
        measured: pts,
        predicted_at_lines: at,
        predicted: band.curve.clone(),
    })
}
