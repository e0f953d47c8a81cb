//! Load-time stability check of the closed loop: the plant linearised at the centre,
//! discretised at the loop rate, closed with the controller's linear state space, and
//! the eigenvalues of the coupled discrete system.
//!
//! **Plant, linearised** ([`plant_model::linear`]: continuous time, then zero-order
//! hold at the loop period T, exactly as the plant holds a command over an interface
//! period): the reduced modal rotor at the given spin speed (the same retained modes,
//! modal damping and gyroscopic matrix `amb sim` integrates), per AMB the controller
//! drives the linearised magnetic force `ks x + ki i` and its coil current as a
//! first-order lag, the passive stiffness of the AMBs it does not drive and of the
//! `[[passive_stiffness]]` springs, and the pedestals (decoupled from the levitated
//! rotor: their modes are reported as `pedestal`, the controller cannot move them).
//!
//! **Sensors**: the reading of each sensor plane at its own node, in its own axes, times
//! its gain, delayed by its `delay_samples` (one shift register per channel). Noise and
//! quantisation do not enter a linear model.
//!
//! **Controller** ([`amb_controller::linear`]): the folded sensor → bearing transform,
//! then per radial axis the PID with filtered derivative and its sections, from the
//! same coefficients the running controller uses; input `e = −position`, output the
//! current command of that axis of the AMB with the same index.
//!
//! **Timing** (what `amb sim --closed-loop` does each cycle): the controller reads the
//! sample formed after plant step k, its command is held over step k → k + 1. The
//! reading itself is `delay_samples` old. [`CheckOptions::command_delay_samples`] adds
//! whole samples of command latency (a bus, a slower computer) to test robustness.
//!
//! **Result**: eigenvalues z of the closed-loop matrix, mapped to `s = ln(z)/T`
//! (frequency `Im s/2π`, damping `−Re s/|s|`). Frequencies are only defined up to the
//! loop rate: a structural mode above the Nyquist frequency appears aliased into
//! [0, f_s/2]; its |z|, and so the stability verdict, is exact. Eigenvalues at z ≈ 0
//! (pure delays of the discrete controller) have no continuous counterpart and are
//! only counted. Any |z| ≥ 1 refuses the configuration with a report naming the
//! unstable modes. Each mode is labelled with the part of the system with the largest
//! participation in it (rotor modal coordinate, pedestal, coil currents, delay
//! registers or controller states; participation factors |vᵢ wᵢ| of the right and left
//! eigenvectors, which need no choice of units) and, for rotor modes at speed, its whirl
//! from the rotor part of the eigenvector.

use amb_controller::config::ControllerConfig;
use amb_controller::linear::{LinearController, StateKind};
use nalgebra::{Complex, DMatrix, DVector};
use plant_model::analysis::Whirl;
use plant_model::linear::{inverse_iteration, LinearError, LinearPlant, OperatingPoint};
use plant_model::rotor::RotorFe;
use plant_model::{Plant, RigConfig};
use std::fmt;

/// Below this |z| an eigenvalue is a pure delay (deadbeat), not a mode.
const DEADBEAT_ABS_Z: f64 = 1e-9;

/// Controller and rig positions further apart than this are noted in the report (the
/// closed-loop runner refuses them at the same tolerance).
const POSITION_NOTE_M: f64 = 0.5e-3;

/// How many of the lowest modes `Display` prints.
const LOWEST_SHOWN: usize = 12;

/// What else to model than the defaults of [`check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckOptions {
    /// Spin speed for the gyroscopic terms, rad/s.
    pub speed_rad_s: f64,
    /// Extra whole samples between the controller's output and the amplifier input
    /// (0: the command is applied over the next plant step, as in the in-process loop).
    pub command_delay_samples: usize,
}

impl CheckOptions {
    pub fn at_speed(speed_rad_s: f64) -> CheckOptions {
        CheckOptions {
            speed_rad_s,
            command_delay_samples: 0,
        }
    }
}

/// Which part of the coupled system dominates a mode's eigenvector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// A rotor modal coordinate: 0 rigid translation, 1 rigid tilt, 2.. bending 1, 2, ….
    Rotor { coordinate: usize },
    /// The pedestal of backup bearing `bearing` (decoupled while levitated).
    Pedestal { bearing: usize },
    /// The AMB coil currents.
    Coil,
    /// The controller's own dynamic states (PID integral and derivative, filter sections).
    Controller,
    /// Delay registers only (sensor and command delays, the PID's previous error).
    Delay,
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Part::Rotor { coordinate: 0 } => write!(f, "rotor rigid translation"),
            Part::Rotor { coordinate: 1 } => write!(f, "rotor rigid tilt"),
            Part::Rotor { coordinate } => write!(f, "rotor bending {}", coordinate - 1),
            Part::Pedestal { bearing } => write!(f, "pedestal {bearing}"),
            Part::Coil => write!(f, "coil currents"),
            Part::Controller => write!(f, "controller states"),
            Part::Delay => write!(f, "delay registers"),
        }
    }
}

/// One closed-loop mode: a real eigenvalue or one of a conjugate pair (Im z > 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosedLoopMode {
    pub z_re: f64,
    pub z_im: f64,
    /// |z|: ≥ 1 is unstable.
    pub z_abs: f64,
    /// s = ln(z)/T, 1/s.
    pub s_re: f64,
    pub s_im: f64,
    /// Damped frequency Im(s)/2π, Hz (0 for a real mode; f_s/2 for a negative real z).
    pub frequency_hz: f64,
    /// |s|/2π, Hz.
    pub natural_frequency_hz: f64,
    /// −Re(s)/|s| (negative: unstable).
    pub damping_ratio: f64,
    /// Dominant part (largest participation) and its share (0..1) of all participation.
    pub part: Part,
    pub share: f64,
    pub whirl: Whirl,
    /// +1 circular forward, −1 circular backward (rotor coordinates).
    pub whirl_ratio: f64,
}

impl ClosedLoopMode {
    pub fn is_unstable(&self) -> bool {
        self.z_abs >= 1.0
    }

    /// A real eigenvalue (one state, not a pair).
    pub fn is_real(&self) -> bool {
        self.z_im == 0.0
    }

    /// How the mode moves: "real, divergent (doubles in 3.1 ms)", "oscillating at
    /// 61.2 Hz, decaying", ….
    pub fn describe(&self) -> String {
        let sense = if self.is_unstable() {
            if self.s_re > 0.0 {
                format!(
                    "divergent, grows ×2 in {}",
                    fmt_time(std::f64::consts::LN_2 / self.s_re)
                )
            } else {
                "marginal (|z| = 1)".to_string()
            }
        } else {
            "decaying".to_string()
        };
        if self.is_real() && self.z_re > 0.0 {
            format!("real, {sense}")
        } else if self.is_real() {
            format!("real negative z: sign-alternating at f_s/2, {sense}")
        } else {
            format!("oscillating at {:.1} Hz, {sense}", self.frequency_hz)
        }
    }
}

fn fmt_time(t: f64) -> String {
    if t < 1e-3 {
        format!("{:.1} µs", t * 1e6)
    } else if t < 1.0 {
        format!("{:.1} ms", t * 1e3)
    } else {
        format!("{t:.2} s")
    }
}

/// The closed-loop eigen-analysis of one rig and controller at one speed.
#[derive(Debug, Clone, PartialEq)]
pub struct StabilityReport {
    pub rig: String,
    pub speed_rad_s: f64,
    pub loop_rate_hz: f64,
    pub command_delay_samples: usize,
    /// State counts: rotor (4 per retained mode), coil currents, pedestals (4 each),
    /// delay registers (sensor + command), controller.
    pub rotor_states: usize,
    pub coil_states: usize,
    pub pedestal_states: usize,
    pub delay_states: usize,
    pub controller_states: usize,
    /// Every mode (one per real eigenvalue or conjugate pair), by natural frequency.
    pub modes: Vec<ClosedLoopMode>,
    /// Eigenvalues at z ≈ 0 (pure discrete delays).
    pub deadbeat: usize,
    /// Largest |z|.
    pub max_abs_z: f64,
    /// Differences between the controller's idea of the rig and the rig (positions,
    /// angles), parts not analysed (an axial axis), plant AMBs left uncontrolled.
    pub notes: Vec<String>,
}

impl StabilityReport {
    pub fn states(&self) -> usize {
        self.rotor_states
            + self.coil_states
            + self.pedestal_states
            + self.delay_states
            + self.controller_states
    }

    pub fn is_stable(&self) -> bool {
        self.max_abs_z < 1.0
    }

    /// The modes with |z| ≥ 1.
    pub fn unstable(&self) -> impl Iterator<Item = &ClosedLoopMode> {
        self.modes.iter().filter(|m| m.is_unstable())
    }

    /// The `n` lowest modes by natural frequency.
    pub fn lowest(&self, n: usize) -> &[ClosedLoopMode] {
        &self.modes[..n.min(self.modes.len())]
    }

    /// The least-damped mode of all.
    pub fn min_damping(&self) -> Option<&ClosedLoopMode> {
        self.min_damping_where(|_| true)
    }

    /// The least-damped mode among those `keep` accepts (e.g. leaving out the
    /// decoupled pedestals, or modes above the control bandwidth).
    pub fn min_damping_where(
        &self,
        keep: impl Fn(&ClosedLoopMode) -> bool,
    ) -> Option<&ClosedLoopMode> {
        self.modes
            .iter()
            .filter(|m| keep(m))
            .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio))
    }
}

fn whirl_str(w: Whirl) -> &'static str {
    match w {
        Whirl::Forward => "forward",
        Whirl::Backward => "backward",
        Whirl::None => "-",
    }
}

fn mode_line(f: &mut fmt::Formatter<'_>, m: &ClosedLoopMode) -> fmt::Result {
    writeln!(
        f,
        "  {:>9.2} {:>10.2} {:>8.4} {:>9.6} {:>9}  {} ({:.0} %)",
        m.frequency_hz,
        m.natural_frequency_hz,
        m.damping_ratio,
        m.z_abs,
        whirl_str(m.whirl),
        m.part,
        100.0 * m.share
    )
}

fn header(f: &mut fmt::Formatter<'_>) -> fmt::Result {
    writeln!(
        f,
        "  {:>9} {:>10} {:>8} {:>9} {:>9}  dominant part",
        "f_d [Hz]", "f_n [Hz]", "zeta", "|z|", "whirl"
    )
}

impl fmt::Display for StabilityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "closed loop of {} at {:.0} rpm, loop {:.0} Hz{}: {} states (rotor {}, coils {}, pedestals {}, delays {}, controller {}), {} deadbeat",
            self.rig,
            amb_units::rad_s_to_rpm(self.speed_rad_s),
            self.loop_rate_hz,
            if self.command_delay_samples > 0 {
                format!(" + {} command delay samples", self.command_delay_samples)
            } else {
                String::new()
            },
            self.states(),
            self.rotor_states,
            self.coil_states,
            self.pedestal_states,
            self.delay_states,
            self.controller_states,
            self.deadbeat
        )?;
        if self.is_stable() {
            write!(f, "STABLE: largest |z| = {:.6}", self.max_abs_z)?;
        } else {
            write!(
                f,
                "UNSTABLE: {} mode(s) with |z| >= 1 (largest {:.6})",
                self.unstable().count(),
                self.max_abs_z
            )?;
        }
        if let Some(m) = self.min_damping() {
            write!(
                f,
                "; least damped: zeta = {:.4} at {:.1} Hz ({})",
                m.damping_ratio, m.natural_frequency_hz, m.part
            )?;
        }
        writeln!(f)?;
        if !self.is_stable() {
            writeln!(f, "unstable modes:")?;
            header(f)?;
            for m in self.unstable() {
                mode_line(f, m)?;
                writeln!(f, "             {}", m.describe())?;
            }
        }
        writeln!(
            f,
            "lowest closed-loop modes ({} of {}):",
            self.modes.len().min(LOWEST_SHOWN),
            self.modes.len()
        )?;
        header(f)?;
        for m in self.lowest(LOWEST_SHOWN) {
            mode_line(f, m)?;
        }
        for n in &self.notes {
            writeln!(f, "note: {n}")?;
        }
        Ok(())
    }
}

/// Why a configuration was not checked, or was refused.
#[derive(Debug, thiserror::Error)]
pub enum StabilityError {
    /// The `[controller]` section does not build (the key and what is wrong).
    #[error("controller configuration: {0}")]
    Controller(#[from] amb_controller::ConfigError),
    /// The rig model does not build.
    #[error("rig model: {0}")]
    Plant(String),
    /// Controller and rig do not fit together (more AMBs or sensor planes than the rig
    /// has, an AMB without an actuator model).
    #[error("controller and rig do not match: {0}")]
    Mismatch(String),
    /// The eigenvalues did not converge within their iteration bound.
    #[error("closed-loop eigenvalues: {0}")]
    Eigen(#[from] plant_model::modal::ModalError),
    /// The spin speed is not a number.
    #[error("speed {0} rad/s is not finite")]
    Speed(f64),
    /// The closed loop is unstable; the report names the unstable modes.
    #[error("refused: the closed loop is unstable\n{0}")]
    Unstable(Box<StabilityReport>),
}

/// Check the closed loop of `cfg` under `ctrl` at `speed_rad_s` (defaults otherwise).
pub fn check(
    cfg: &RigConfig,
    ctrl: &ControllerConfig,
    speed_rad_s: f64,
) -> Result<StabilityReport, StabilityError> {
    check_with(cfg, ctrl, CheckOptions::at_speed(speed_rad_s))
}

/// [`check`] with options. Refuses (`StabilityError::Unstable`) when any |z| ≥ 1.
pub fn check_with(
    cfg: &RigConfig,
    ctrl: &ControllerConfig,
    opt: CheckOptions,
) -> Result<StabilityReport, StabilityError> {
    let report = analyse(cfg, ctrl, opt)?;
    if report.is_stable() {
        Ok(report)
    } else {
        Err(StabilityError::Unstable(Box::new(report)))
    }
}

/// Where each block of the closed-loop state vector starts.
struct Layout {
    /// Rotor first (η_x, η_y, η̇_x, η̇_y: 4 m states), then the coil currents, then the
    /// pedestals from `ped` on (as in [`LinearPlant`]).
    ped: usize,
    /// Number of plant states (rotor + coils + pedestals).
    np: usize,
    /// Sensor delay registers: per channel `2p + j`, the start of its chain and length.
    sens: Vec<(usize, usize)>,
    /// Command delay registers: per axis, the start of its chain.
    cmd: Vec<usize>,
    cmd_len: usize,
    /// Controller states per radial axis: start.
    ctl: Vec<usize>,
    n: usize,
}

/// The closed loop as one discrete state space, with what the analyses read of it.
struct Built {
    lin: LinearController,
    lp: LinearPlant,
    /// Modal coordinates of the reduced rotor.
    m: usize,
    notes: Vec<String>,
    /// Where each block of the state starts (the plant's states: `lay.np`; the command
    /// delay: `lay.cmd_len`); the driven axes are `lp.inputs()`, the speed
    /// `lp.speed_rad_s`.
    lay: Layout,
    delay_end: usize,
    /// Loop period, s.
    t: f64,
    /// The plant's ZOH input matrix (np × nu).
    bd: DMatrix<f64>,
    /// The controller's output per axis as a function of the closed-loop state.
    vm: DMatrix<f64>,
    acl: DMatrix<f64>,
}

fn build(
    cfg: &RigConfig,
    ctrl: &ControllerConfig,
    opt: &CheckOptions,
) -> Result<Built, StabilityError> {
    if !opt.speed_rad_s.is_finite() {
        return Err(StabilityError::Speed(opt.speed_rad_s));
    }
    let lin = LinearController::from_config(ctrl)?;
    let plant = Plant::new(cfg).map_err(|e| StabilityError::Plant(e.to_string()))?;
    let fe = RotorFe::from_config(cfg);
    let na = lin.radial_ambs;
    let nplanes = lin.sensor_planes;
    let op = OperatingPoint {
        speed_rad_s: opt.speed_rad_s,
        driven_ambs: na,
        sensor_planes: nplanes,
    };
    let lp = LinearPlant::levitated(cfg, &plant, &op).map_err(|e| match e {
        LinearError::Speed(w) => StabilityError::Speed(w),
        LinearError::TooManyAmbs { driven, rig } => StabilityError::Mismatch(format!(
            "the controller drives {driven} radial AMBs, the rig has {rig}"
        )),
        LinearError::TooManySensorPlanes { read, rig } => StabilityError::Mismatch(format!(
            "the controller reads {read} sensor planes, the rig has {rig}"
        )),
        LinearError::NoActuator { amb, name } => StabilityError::Mismatch(format!(
            "controller.ambs[{amb}] drives rig AMB `{name}`, which has no [ambs.actuator]: its force cannot follow a current"
        )),
    })?;
    let m = lp.modes;
    let mut notes = Vec::new();
    for a in 0..na {
        let (c, r) = (&ctrl.ambs[a], &cfg.ambs[a]);
        let z = fe.node_z[r.node];
        if (c.position_m - z).abs() > POSITION_NOTE_M {
            notes.push(format!(
                "controller.ambs[{a}].position_m = {} m, rig AMB `{}` is at node {} (z = {z:.4} m)",
                c.position_m, r.name, r.node
            ));
        }
        if (c.axis_angle_deg - r.axis_angle_deg).abs() > 1e-6 {
            notes.push(format!(
                "controller.ambs[{a}].axis_angle_deg = {}°, rig AMB `{}` has {}°",
                c.axis_angle_deg, r.name, r.axis_angle_deg
            ));
        }
    }
    for (p, (c, s)) in ctrl.sensor_planes.iter().zip(&cfg.sensors).enumerate() {
        let z = fe.node_z[s.node];
        if (c.position_m - z).abs() > POSITION_NOTE_M {
            notes.push(format!(
                "controller.sensor_planes[{p}].position_m = {} m, rig sensor `{}` is at node {} (z = {z:.4} m)",
                c.position_m, s.name, s.node
            ));
        }
        if (c.axis_angle_deg - s.axis_angle_deg).abs() > 1e-6 {
            notes.push(format!(
                "controller.sensor_planes[{p}].axis_angle_deg = {}°, rig sensor `{}` has {}°",
                c.axis_angle_deg, s.name, s.axis_angle_deg
            ));
        }
    }
    for a in cfg.ambs.iter().skip(na) {
        notes.push(format!(
            "rig AMB `{}` is not driven by the controller: only its passive stiffness is modelled",
            a.name
        ));
    }
    if lin.axial.is_some() {
        notes.push("the axial axis is not analysed (the plant model has no axial dynamics)".into());
    }

    // ---- Layout: the plant's states, then the delay registers, then the controller ----
    let nu = lp.inputs();
    let np = lp.states();
    let mut next = np;
    let mut sens = Vec::new();
    for &d in &lp.sensor_delay_samples {
        sens.push((next, d));
        next += d;
    }
    let cmd_len = opt.command_delay_samples;
    let mut cmd = Vec::new();
    for _ in 0..nu {
        cmd.push(next);
        next += cmd_len;
    }
    let delay_end = next;
    let mut ctl = Vec::new();
    for ss in &lin.radial {
        ctl.push(next);
        next += ss.order();
    }
    let lay = Layout {
        ped: lp.pedestal,
        np,
        sens,
        cmd,
        cmd_len,
        ctl,
        n: next,
    };

    // ---- The plant at the loop rate (zero-order hold) and its sensor readings ----
    let t = 1.0 / lin.loop_rate_hz;
    let (ad, bd) = lp.zoh(t);
    let cs = &lp.c;

    // ---- Closed loop ----
    let n = lay.n;
    // Measured readings as a function of the closed-loop state.
    let mut cm = DMatrix::<f64>::zeros(2 * nplanes, n);
    for (ch, &(start, len)) in lay.sens.iter().enumerate() {
        if len == 0 {
            cm.view_mut((ch, 0), (1, np)).copy_from(&cs.row(ch));
        } else {
            cm[(ch, start + len - 1)] = 1.0;
        }
    }
    // Error per bearing axis: e = −T y.
    let mut tm = DMatrix::<f64>::zeros(nu, 2 * nplanes);
    for r in 0..nu {
        for c in 0..2 * nplanes {
            tm[(r, c)] = lin.transform[r][c];
        }
    }
    let em = -(&tm * &cm);
    // Controller output per axis: v = C_k x_k + D_k e_k.
    let mut vm = DMatrix::<f64>::zeros(nu, n);
    for (k, ss) in lin.radial.iter().enumerate() {
        for c in 0..n {
            vm[(k, c)] = ss.d() * em[(k, c)];
        }
        for (j, cj) in ss.c().iter().enumerate() {
            vm[(k, lay.ctl[k] + j)] += cj;
        }
    }
    // What the amplifiers get this step.
    let um = if lay.cmd_len == 0 {
        vm.clone()
    } else {
        let mut u = DMatrix::<f64>::zeros(nu, n);
        for k in 0..nu {
            u[(k, lay.cmd[k] + lay.cmd_len - 1)] = 1.0;
        }
        u
    };
    let mut acl = DMatrix::<f64>::zeros(n, n);
    acl.view_mut((0, 0), (np, np)).copy_from(&ad);
    let bu = &bd * &um;
    {
        let mut top = acl.view_mut((0, 0), (np, n));
        top += &bu;
    }
    for (ch, &(start, len)) in lay.sens.iter().enumerate() {
        if len == 0 {
            continue;
        }
        acl.view_mut((start, 0), (1, np)).copy_from(&cs.row(ch));
        for r in 1..len {
            acl[(start + r, start + r - 1)] = 1.0;
        }
    }
    if lay.cmd_len > 0 {
        for k in 0..nu {
            let s = lay.cmd[k];
            acl.view_mut((s, 0), (1, n)).copy_from(&vm.row(k));
            for r in 1..lay.cmd_len {
                acl[(s + r, s + r - 1)] = 1.0;
            }
        }
    }
    for (k, ss) in lin.radial.iter().enumerate() {
        let o = lay.ctl[k];
        for i in 0..ss.order() {
            for j in 0..ss.order() {
                acl[(o + i, o + j)] += ss.a(i, j);
            }
            for c in 0..n {
                acl[(o + i, c)] += ss.b()[i] * em[(k, c)];
            }
        }
    }

    Ok(Built {
        lin,
        lp,
        m,
        notes,
        lay,
        delay_end,
        t,
        bd,
        vm,
        acl,
    })
}

/// The predicted sensitivity function of control axis `axis` (ISO 14839-3: the
/// excitation added to the controller's output, S = V_out / E) at `freqs_hz`, from the
/// same discrete closed loop the stability check builds: S(z) = 1 + C (zI − A)⁻¹ B with
/// B where the excitation enters (the plant's input, or the first command-delay
/// register) and C the controller's output. Returns (re, im) per frequency.
pub fn predicted_sensitivity(
    cfg: &RigConfig,
    ctrl: &ControllerConfig,
    opt: CheckOptions,
    axis: usize,
    freqs_hz: &[f64],
) -> Result<Vec<(f64, f64)>, StabilityError> {
    let all = predicted_sensitivities(cfg, ctrl, opt, Some(axis), freqs_hz)?;
    Ok(all.into_iter().next().unwrap_or_default())
}

/// [`predicted_sensitivity`] of one axis (`Some`) or of every radial control axis
/// (`None`, one LU per frequency for all of them): per axis, (re, im) per frequency.
pub fn predicted_sensitivities(
    cfg: &RigConfig,
    ctrl: &ControllerConfig,
    opt: CheckOptions,
    axis: Option<usize>,
    freqs_hz: &[f64],
) -> Result<Vec<Vec<(f64, f64)>>, StabilityError> {
    let b = build(cfg, ctrl, &opt)?;
    let nu = b.lp.inputs();
    let axes: Vec<usize> = match axis {
        Some(a) if a >= nu => {
            return Err(StabilityError::Mismatch(format!(
                "axis {a}: the controller drives {nu} radial axes"
            )))
        }
        Some(a) => vec![a],
        None => (0..nu).collect(),
    };
    let n = b.lay.n;
    let mut bw = DMatrix::<Complex<f64>>::zeros(n, axes.len());
    for (j, &ax) in axes.iter().enumerate() {
        if b.lay.cmd_len == 0 {
            for r in 0..b.lay.np {
                bw[(r, j)] = Complex::new(b.bd[(r, ax)], 0.0);
            }
        } else {
            bw[(b.lay.cmd[ax], j)] = Complex::new(1.0, 0.0);
        }
    }
    let a: DMatrix<Complex<f64>> = b.acl.map(|x| Complex::new(-x, 0.0));
    let mut out = vec![Vec::with_capacity(freqs_hz.len()); axes.len()];
    for &f in freqs_hz {
        let w = 2.0 * std::f64::consts::PI * f * b.t;
        let z = Complex::new(w.cos(), w.sin());
        let mut m = a.clone();
        for i in 0..n {
            m[(i, i)] += z;
        }
        let x = m.lu().solve(&bw).ok_or_else(|| {
            StabilityError::Mismatch(format!(
                "the closed loop has a pole on the unit circle at {f} Hz"
            ))
        })?;
        for (j, &ax) in axes.iter().enumerate() {
            let mut s = Complex::new(1.0, 0.0);
            for c in 0..n {
                s += x[(c, j)] * b.vm[(ax, c)];
            }
            out[j].push((s.re, s.im));
        }
    }
    Ok(out)
}

/// The analysis without the verdict (also for unstable configurations).
pub fn analyse(
    cfg: &RigConfig,
    ctrl: &ControllerConfig,
    opt: CheckOptions,
) -> Result<StabilityReport, StabilityError> {
    let Built {
        lin,
        lp,
        m,
        notes,
        lay,
        delay_end,
        t,
        acl,
        ..
    } = build(cfg, ctrl, &opt)?;
    let (n, np, nu, cmd_len, omega) = (lay.n, lay.np, lp.inputs(), lay.cmd_len, lp.speed_rad_s);
    // ---- Eigenvalues and their modes ----
    let eig = plant_model::modal::complex_eigenvalues(acl.clone(), "closed-loop")?;
    let acl_c: DMatrix<Complex<f64>> = acl.map(|x| Complex::new(x, 0.0));
    let acl_t = acl_c.transpose();
    let ctl_kinds: Vec<StateKind> = lin
        .radial
        .iter()
        .flat_map(|ss| ss.state_kinds().iter().copied())
        .collect();
    // The part each state belongs to.
    let group = |i: usize| -> Group {
        if i < 4 * m {
            Group::Rotor(i % m)
        } else if i < lay.ped {
            Group::Coil
        } else if i < lay.np {
            Group::Pedestal((i - lay.ped) / 4)
        } else if i < delay_end {
            Group::Delay
        } else {
            // The PID's e_{k−1} is a one-sample copy of the error, a delay register.
            match ctl_kinds[i - delay_end] {
                StateKind::PreviousError => Group::Delay,
                _ => Group::Controller,
            }
        }
    };
    let bearing_of_ped = &lp.pedestal_bearings;
    let mut modes = Vec::new();
    let mut deadbeat = 0;
    let mut max_abs_z = 0.0f64;
    let tol = 1e-9 * acl.abs().max().max(1.0);
    for z in eig.iter() {
        let za = z.norm();
        max_abs_z = max_abs_z.max(za);
        if z.im < -tol {
            continue;
        }
        if za < DEADBEAT_ABS_Z {
            deadbeat += 1;
            continue;
        }
        let z_im = if z.im.abs() <= tol { 0.0 } else { z.im };
        let s_re = za.ln() / t;
        let s_im = z_im.atan2(z.re) / t;
        let s_abs = s_re.hypot(s_im);
        let two_pi = 2.0 * std::f64::consts::PI;
        // Right and left eigenvectors for the labels.
        let v = eigenvector(&acl_c, *z);
        let w = eigenvector(&acl_t, *z);
        let (part, share, whirl, whirl_ratio) = match (&v, &w) {
            (Some(v), Some(w)) => {
                classify(v, w, &group, bearing_of_ped, m, omega != 0.0 && z_im != 0.0)
            }
            _ => (Part::Delay, 0.0, Whirl::None, 0.0),
        };
        modes.push(ClosedLoopMode {
            z_re: z.re,
            z_im,
            z_abs: za,
            s_re,
            s_im,
            frequency_hz: s_im.abs() / two_pi,
            natural_frequency_hz: s_abs / two_pi,
            damping_ratio: if s_abs > 0.0 { -s_re / s_abs } else { 0.0 },
            part,
            share,
            whirl,
            whirl_ratio,
        });
    }
    modes.sort_by(|a, b| {
        a.natural_frequency_hz
            .total_cmp(&b.natural_frequency_hz)
            .then(a.frequency_hz.total_cmp(&b.frequency_hz))
    });
    Ok(StabilityReport {
        rig: cfg.rig.name.clone(),
        speed_rad_s: omega,
        loop_rate_hz: lin.loop_rate_hz,
        command_delay_samples: cmd_len,
        rotor_states: 4 * m,
        coil_states: nu,
        pedestal_states: 4 * lp.pedestal_bearings.len(),
        delay_states: delay_end - np,
        controller_states: n - delay_end,
        modes,
        deadbeat,
        max_abs_z,
        notes,
    })
}

#[derive(Debug, Clone, Copy)]
enum Group {
    /// Modal coordinate.
    Rotor(usize),
    Coil,
    /// Pedestal index (in the order of the pedestals).
    Pedestal(usize),
    Delay,
    Controller,
}

/// The dominant part of a mode by participation factors `|vᵢ wᵢ|` (right and left
/// eigenvector): dimensionless, so metres, amperes and controller states compare
/// without any choice of scales. The share is of their sum over all states; delay
/// registers (sensor and command delays, the PID's previous error) count in the sum but
/// name a mode only when no other part takes part in it.
fn classify(
    v: &[Complex<f64>],
    w: &[Complex<f64>],
    group: &impl Fn(usize) -> Group,
    bearing_of_ped: &[usize],
    m: usize,
    whirl_wanted: bool,
) -> (Part, f64, Whirl, f64) {
    let mut rotor = vec![0.0; m];
    let mut ped = vec![0.0; bearing_of_ped.len()];
    let (mut coil, mut ctl, mut delay) = (0.0, 0.0, 0.0);
    let mut total = 0.0;
    for (i, (x, y)) in v.iter().zip(w).enumerate() {
        let p = (x * y).norm();
        total += p;
        match group(i) {
            Group::Rotor(k) => rotor[k] += p,
            Group::Pedestal(q) => ped[q] += p,
            Group::Coil => coil += p,
            Group::Controller => ctl += p,
            Group::Delay => delay += p,
        }
    }
    let argmax = |v: &[f64]| {
        v.iter()
            .copied()
            .enumerate()
            .fold((0, 0.0), |acc, (k, x)| if x > acc.1 { (k, x) } else { acc })
    };
    let rotor_sum: f64 = rotor.iter().sum();
    let ped_sum: f64 = ped.iter().sum();
    let (rk, _) = argmax(&rotor);
    let (pq, _) = argmax(&ped);
    let cands = [
        (Part::Rotor { coordinate: rk }, rotor_sum),
        (
            Part::Pedestal {
                bearing: bearing_of_ped.get(pq).copied().unwrap_or(0),
            },
            ped_sum,
        ),
        (Part::Coil, coil),
        (Part::Controller, ctl),
    ];
    // Delay registers only copy what the rotor did some samples ago: they name a mode
    // only when nothing else takes part in it.
    let (part, p) = cands
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|c| c.1 > 0.0)
        .unwrap_or((Part::Delay, delay));
    let share = if total > 0.0 { p / total } else { 0.0 };
    let (mut whirl, mut ratio) = (Whirl::None, 0.0);
    if whirl_wanted && matches!(part, Part::Rotor { .. }) {
        (whirl, ratio) = plant_model::analysis::whirl_of(v, m);
    }
    (part, share, whirl, ratio)
}

/// An eigenvector of `a` for the eigenvalue `lam` by shifted inverse iteration
/// ([`inverse_iteration`]): the shift is `lam` moved by 1e-10 of |λ| (at least 1e-13)
/// in both parts, the start vector `1 + 0.01 i + 0.3 j` at state `i`.
fn eigenvector(a: &DMatrix<Complex<f64>>, lam: Complex<f64>) -> Option<Vec<Complex<f64>>> {
    let eps = lam.norm().max(1e-3) * 1e-10;
    let start = DVector::from_fn(a.nrows(), |i, _| Complex::new(1.0 + 0.01 * i as f64, 0.3));
    inverse_iteration(a, lam + Complex::new(eps, eps), start)
}
