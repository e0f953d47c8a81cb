//! The plant as a linear continuous-time system at an operating point, for the
//! load-time stability check: the twin of `amb_controller::linear`, which does the same
//! for the controller. As Drake's `LinearSystem` (systems/primitives/linear_system.h):
//! `x' = A x + B u`, `y = C x + D u`, with `A`, `B`, `C`, `D` of the plant linearised
//! at the operating point.
//!
//! **Operating point** ([`OperatingPoint`]): the rotor levitated at the centre and
//! spinning at a held speed Ω, the amplifiers of the first `driven_ambs` AMBs under
//! control, carrying the weight with steady control currents; the rest of the rig as it
//! is with those amplifiers off.
//!
//! **States** (in this order, see [`LinearPlant`] for where each block starts):
//! - the reduced modal rotor of [`Plant::modal`] (the same retained modes, modal
//!   damping and gyroscopic matrix the time simulation integrates), `η_x, η_y, η̇_x,
//!   η̇_y` (4 per retained mode): `M η̈ + (D + Ω G) η̇ + K η = Φᵀ f`, both bending planes;
//! - per driven AMB the coil current of each of its two axes as a first-order lag
//!   `i' = 2π f_bw (i_cmd − i)` (small signal: no slew or current limit); the
//!   linearised magnetic force `F = ks x + ki i` along each actuator axis at the
//!   actuator node, at the static operating point ([`static_linearisations`]: at the
//!   centre, with the steady control current that carries the axis's share of the
//!   rotor's weight on a horizontal rig, so ks = 4k(i0² + i_s²)/g0³ grows with the
//!   load and differs between the axes). For em-bias only the differential current `(i₊ − i₋)/2` carries
//!   force at the centre; the common mode is a decoupled stable lag at −2π f_bw and is
//!   not built;
//! - per pedestal `x, y, ẋ, ẏ` with its mass, stiffness and damping. Levitated, the rotor
//!   is out of contact with the backup bearings, so the bearings are not in the model and
//!   the pedestals are decoupled from the rotor.
//!
//! AMBs that are not driven keep their passive stiffness (pm-bias `4 k i0²/g0³` from the
//! actuator model, or the configured linear value), and the `[[passive_stiffness]]`
//! springs act as they do in the simulation.
//!
//! **Inputs** `u`: the control current command of each axis of the driven AMBs, A,
//! index `2a + k` (AMB `a`, its own axis `k`).
//!
//! **Outputs** `y`: the reading of each of the first `sensor_planes` position sensors at
//! its own node, in its own axes, times its gain, m, index `2p + j` (plane `p`, axis
//! `j`), before the sensor's delay; the delays (whole interface samples) are in
//! [`LinearPlant::sensor_delay_samples`], for a discrete model to add. Noise and
//! quantisation do not enter a linear model. `D = 0`.
//!
//! [`LinearPlant::zoh`] discretises at a period T with a zero-order hold, exactly as the
//! plant holds a command over an interface period.
//!
//! [`crate::analysis`] is the second-order counterpart for the rig with its AMBs off
//! (resting in the backup bearings or free-free); both find eigenvectors with
//! [`inverse_iteration`].
//!
//! Allocation: this runs at load time, never in the loop.

use crate::config::{PedestalConfig, RigConfig};
use crate::plant::Plant;
use nalgebra::{Complex, DMatrix, DVector};

/// Where the plant is linearised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    /// Spin speed for the gyroscopic terms, rad/s.
    pub speed_rad_s: f64,
    /// The first `driven_ambs` AMBs have their amplifiers under control (inputs).
    pub driven_ambs: usize,
    /// The first `sensor_planes` position sensors are read (outputs).
    pub sensor_planes: usize,
}

/// Why an operating point does not fit the rig.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinearError {
    /// The spin speed is not a number.
    #[error("speed {0} rad/s is not finite")]
    Speed(f64),
    /// More driven AMBs than the rig has.
    #[error("{driven} AMBs driven, the rig has {rig}")]
    TooManyAmbs { driven: usize, rig: usize },
    /// More sensor planes read than the rig has.
    #[error("{read} sensor planes read, the rig has {rig}")]
    TooManySensorPlanes { read: usize, rig: usize },
    /// A driven AMB without an actuator model: its force cannot follow a current.
    #[error("AMB {amb} `{name}` has no [ambs.actuator]: its force cannot follow a current")]
    NoActuator { amb: usize, name: String },
}

/// The plant linearised at an [`OperatingPoint`]: `x' = A x + B u`, `y = C x + D u`
/// (continuous time; see the module documentation for states, inputs and outputs).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearPlant {
    /// `states × states`.
    pub a: DMatrix<f64>,
    /// `states × inputs`.
    pub b: DMatrix<f64>,
    /// `outputs × states`.
    pub c: DMatrix<f64>,
    /// `outputs × inputs` (zero: no feedthrough).
    pub d: DMatrix<f64>,
    /// The operating point's spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Retained modes per plane `m`: the rotor states are `0..4m`.
    pub modes: usize,
    /// First coil-current state (`coil + 2a + k`).
    pub coil: usize,
    /// First pedestal state (`pedestal + 4q`: x, y, ẋ, ẏ of pedestal `q`).
    pub pedestal: usize,
    /// The backup bearing of each pedestal, in the order of the pedestal states.
    pub pedestal_bearings: Vec<usize>,
    /// Per output channel `2p + j`, the sensor's delay in interface samples.
    pub sensor_delay_samples: Vec<usize>,
}

/// Each driven AMB axis linearised at the static operating point: the steady control
/// current that holds its share of the rotor's weight at the centre (horizontal rigs;
/// the rigid-rotor lever rule over two driven AMBs, equal shares otherwise; a vertical
/// rig carries no radial weight), through the actuator's own force law
/// ([`AmbActuator::linearise`](crate::AmbActuator::linearise) at x = 0).
pub fn static_linearisations(
    cfg: &RigConfig,
    acts: &[&crate::AmbActuator],
) -> Vec<[crate::Linearisation; 2]> {
    let na = acts.len();
    let fe = crate::rotor::RotorFe::from_config(cfg);
    let weight_n = match cfg.rig.orientation {
        crate::config::Orientation::Horizontal => fe.props.mass_kg * cfg.rig.gravity_m_s2,
        crate::config::Orientation::Vertical => 0.0,
    };
    let shares: Vec<f64> = if na == 2 {
        let (za, zb) = (fe.node_z[cfg.ambs[0].node], fe.node_z[cfg.ambs[1].node]);
        if (zb - za).abs() > 1e-9 {
            let sa = (zb - fe.props.cg_m) / (zb - za);
            vec![sa, 1.0 - sa]
        } else {
            vec![0.5, 0.5]
        }
    } else {
        vec![1.0 / na.max(1) as f64; na]
    };
    acts.iter()
        .zip(&shares)
        .map(|(act, share)| {
            // The support force points up (+y): F = (0, share · W).
            let f = [0.0, share * weight_n];
            let mut out = [act.linearise(0.0, 0.0); 2];
            for (k, o) in out.iter_mut().enumerate() {
                let mut e = [0.0; 2];
                e[k] = 1.0;
                let d = act.from_axes(e);
                let fk = d[0] * f[0] + d[1] * f[1];
                *o = act.linearise(0.0, act.current_for_force_a(fk));
            }
            out
        })
        .collect()
}

impl LinearPlant {
    /// Linearise `plant`, built from `cfg` (`Plant::new(cfg)`), at `op`.
    pub fn levitated(
        cfg: &RigConfig,
        plant: &Plant,
        op: &OperatingPoint,
    ) -> Result<LinearPlant, LinearError> {
        if !op.speed_rad_s.is_finite() {
            return Err(LinearError::Speed(op.speed_rad_s));
        }
        let md = plant.modal();
        let m = md.modes();
        let na = op.driven_ambs;
        let nplanes = op.sensor_planes;
        if na > plant.amb_count() {
            return Err(LinearError::TooManyAmbs {
                driven: na,
                rig: plant.amb_count(),
            });
        }
        if nplanes > cfg.sensors.len() {
            return Err(LinearError::TooManySensorPlanes {
                read: nplanes,
                rig: cfg.sensors.len(),
            });
        }
        let mut acts = Vec::with_capacity(na);
        for a in 0..na {
            acts.push(plant.actuator(a).ok_or_else(|| LinearError::NoActuator {
                amb: a,
                name: cfg.ambs[a].name.clone(),
            })?);
        }
        let peds: Vec<(usize, &PedestalConfig)> = cfg
            .backup_bearings
            .iter()
            .enumerate()
            .filter_map(|(b, bb)| bb.pedestal.as_ref().map(|p| (b, p)))
            .collect();
        let nu = 2 * na;
        let coil = 4 * m;
        let ped = coil + nu;
        let np = ped + 4 * peds.len();

        // ---- Rotor: stiffness and damping with the gyroscopic terms at Ω ----
        let omega = op.speed_rad_s;
        let mut kk = DMatrix::<f64>::zeros(2 * m, 2 * m);
        let mut cc = DMatrix::<f64>::zeros(2 * m, 2 * m);
        for i in 0..m {
            for p in 0..2 {
                kk[(p * m + i, p * m + i)] = md.stiffness[i];
                cc[(p * m + i, p * m + i)] = md.damping[i];
            }
            for j in 0..m {
                cc[(i, m + j)] += omega * md.gyro[(i, j)];
                cc[(m + i, j)] -= omega * md.gyro[(i, j)];
            }
        }
        // A spring to ground of stiffness k at a node (force −k r), both planes.
        let add_spring = |kk: &mut DMatrix<f64>, row: &[f64], k: f64| {
            for o in [0, m] {
                for i in 0..m {
                    for j in 0..m {
                        kk[(o + i, o + j)] += k * row[i] * row[j];
                    }
                }
            }
        };
        // The driven AMBs at the static operating point: each axis carries its share
        // of the weight with a steady control current i_s, so that its stiffness is
        // ks = 2k[(i0 + i_s)² + (i0 − i_s)²]/g0³ = 4k(i0² + i_s²)/g0³ and its ki
        // 4k i0/g0² (both unless a magnet saturates), along the actuator axis.
        let lins = static_linearisations(cfg, &acts);
        for (j, a) in cfg.ambs.iter().enumerate() {
            let row = md.translation_row(a.node);
            if j < na {
                // −Σ_k ks_k d_k d_kᵀ in the plant's (x, y), d_k the actuator axis k.
                for (k, lin) in lins[j].iter().enumerate() {
                    let mut e = [0.0; 2];
                    e[k] = 1.0;
                    let d = acts[j].from_axes(e);
                    for p in 0..2 {
                        for q in 0..2 {
                            let kpq = -lin.ks_n_m * d[p] * d[q];
                            if kpq == 0.0 {
                                continue;
                            }
                            for i in 0..m {
                                for jj in 0..m {
                                    kk[(p * m + i, q * m + jj)] += kpq * row[i] * row[jj];
                                }
                            }
                        }
                    }
                }
                continue;
            }
            let ks = match plant.actuator(j) {
                Some(act) => act.passive_stiffness_n_m(),
                None => a.passive_negative_stiffness_n_m,
            };
            if ks != 0.0 {
                add_spring(&mut kk, &row, -ks);
            }
        }
        for p in &cfg.passive_stiffness {
            add_spring(&mut kk, &md.translation_row(p.node), p.stiffness_n_m);
        }

        // ---- x' = A x + B u ----
        let mut ac = DMatrix::<f64>::zeros(np, np);
        let mut bc = DMatrix::<f64>::zeros(np, nu);
        for r in 0..2 * m {
            ac[(r, 2 * m + r)] = 1.0;
            let mass = md.mass[r % m];
            for c in 0..2 * m {
                ac[(2 * m + r, c)] = -kk[(r, c)] / mass;
                ac[(2 * m + r, 2 * m + c)] = -cc[(r, c)] / mass;
            }
        }
        for (a, act) in acts.iter().enumerate() {
            let row = md.translation_row(cfg.ambs[a].node);
            for k in 0..2 {
                let ki = lins[a][k].ki_n_a;
                let mut e = [0.0; 2];
                e[k] = 1.0;
                let dir = act.from_axes(e);
                let s = coil + 2 * a + k;
                for i in 0..m {
                    ac[(2 * m + i, s)] += ki * row[i] * dir[0] / md.mass[i];
                    ac[(3 * m + i, s)] += ki * row[i] * dir[1] / md.mass[i];
                }
                ac[(s, s)] = -act.bandwidth_rad_s;
                bc[(s, 2 * a + k)] = act.bandwidth_rad_s;
            }
        }
        for (q, (_, pc)) in peds.iter().enumerate() {
            let o = ped + 4 * q;
            // x, y, ẋ, ẏ
            ac[(o, o + 2)] = 1.0;
            ac[(o + 1, o + 3)] = 1.0;
            ac[(o + 2, o)] = -pc.stiffness_x_n_m / pc.mass_kg;
            ac[(o + 3, o + 1)] = -pc.stiffness_y_n_m / pc.mass_kg;
            ac[(o + 2, o + 2)] = -pc.damping_x_n_s_m / pc.mass_kg;
            ac[(o + 3, o + 3)] = -pc.damping_y_n_s_m / pc.mass_kg;
        }

        // ---- Sensor readings (ideal, before the delay): y = C x ----
        let mut cs = DMatrix::<f64>::zeros(2 * nplanes, np);
        let mut delays = Vec::with_capacity(2 * nplanes);
        for (p, s) in plant.position_sensors().iter().take(nplanes).enumerate() {
            let row = md.translation_row(s.node);
            for j in 0..2 {
                for i in 0..m {
                    // Reading j = gain · (to_axes([u, v]))_j, u = row·η_x, v = row·η_y.
                    let mut ex = [0.0; 2];
                    ex[0] = 1.0;
                    let cx = s.to_axes(ex)[j];
                    let cy = s.to_axes([0.0, 1.0])[j];
                    cs[(2 * p + j, i)] = s.gain * cx * row[i];
                    cs[(2 * p + j, m + i)] = s.gain * cy * row[i];
                }
                delays.push(s.delay_samples());
            }
        }
        Ok(LinearPlant {
            a: ac,
            b: bc,
            c: cs,
            d: DMatrix::zeros(2 * nplanes, nu),
            speed_rad_s: omega,
            modes: m,
            coil,
            pedestal: ped,
            pedestal_bearings: peds.iter().map(|(b, _)| *b).collect(),
            sensor_delay_samples: delays,
        })
    }

    /// Number of states (rotor, coil currents, pedestals).
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs (2 per driven AMB).
    pub fn inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Number of outputs (2 per sensor plane read).
    pub fn outputs(&self) -> usize {
        self.c.nrows()
    }

    /// Zero-order hold at the period `t_s`: `exp([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]]`,
    /// returns `(Ad, Bd)` of `x_{k+1} = Ad x_k + Bd u_k` (`C`, `D` are unchanged).
    pub fn zoh(&self, t_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let (nc, nu) = (self.states(), self.inputs());
        let mut aug = DMatrix::<f64>::zeros(nc + nu, nc + nu);
        aug.view_mut((0, 0), (nc, nc)).copy_from(&(&self.a * t_s));
        aug.view_mut((0, nc), (nc, nu)).copy_from(&(&self.b * t_s));
        let phi = aug.exp();
        (
            phi.view((0, 0), (nc, nc)).into_owned(),
            phi.view((0, nc), (nc, nu)).into_owned(),
        )
    }
}

/// An eigenvector of `a` for the eigenvalue next to `shift` by shifted inverse
/// iteration: three solves with the LU factors of `a − shift·I`, from `start`,
/// normalised after each. `shift` should be the eigenvalue moved off by a small relative
/// amount, so that the factors exist and the iteration converges in these few solves.
/// `None` when the solve fails or the iterate vanishes or overflows.
pub fn inverse_iteration(
    a: &DMatrix<Complex<f64>>,
    shift: Complex<f64>,
    start: DVector<Complex<f64>>,
) -> Option<Vec<Complex<f64>>> {
    let n = a.nrows();
    let mut s = a.clone();
    for i in 0..n {
        s[(i, i)] -= shift;
    }
    let lu = s.lu();
    let mut v = start;
    for _ in 0..3 {
        let w = lu.solve(&v)?;
        let norm = w.norm();
        if !norm.is_finite() || norm == 0.0 {
            return None;
        }
        v = w / Complex::new(norm, 0.0);
    }
    Some(v.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::workspace_config;

    fn expander() -> (RigConfig, Plant) {
        let cfg = RigConfig::load(&workspace_config("rigs/expander.toml")).unwrap();
        let plant = Plant::new(&cfg).unwrap();
        (cfg, plant)
    }

    /// The 9 t rotor (horizontal, 45° AMB axes) hangs in its AMBs with steady control
    /// currents: the lever rule's share of the weight m g, resolved on the two axes
    /// (sin 45° each), is ki i_s, and each axis's negative stiffness is
    /// 4k(i0² + i_s²)/g0³, not the no-load 4k i0²/g0³; the currents hold the weight.
    #[test]
    fn the_weight_loads_the_ambs_operating_point() {
        let cfg = RigConfig::load(&workspace_config("rigs/motor-9t.toml")).unwrap();
        let plant = Plant::new(&cfg).unwrap();
        let acts: Vec<&crate::AmbActuator> = (0..2).map(|a| plant.actuator(a).unwrap()).collect();
        let lins = static_linearisations(&cfg, &acts);
        let fe = crate::rotor::RotorFe::from_config(&cfg);
        let w = fe.props.mass_kg * cfg.rig.gravity_m_s2;
        assert!(fe.props.mass_kg > 8000.0, "{} kg", fe.props.mass_kg);
        let (za, zb) = (fe.node_z[cfg.ambs[0].node], fe.node_z[cfg.ambs[1].node]);
        let share = [
            (zb - fe.props.cg_m) / (zb - za),
            (fe.props.cg_m - za) / (zb - za),
        ];
        let mut up = 0.0;
        for a in 0..2 {
            let act = acts[a];
            let ki0 = 4.0 * act.k * act.i0 / act.g0.powi(2);
            let i_s = share[a] * w * std::f64::consts::FRAC_1_SQRT_2 / ki0;
            assert!(i_s > 0.1 * act.i0, "AMB {a}: {i_s} A");
            for (k, l) in lins[a].iter().enumerate() {
                let ks = 4.0 * act.k * (act.i0 * act.i0 + i_s * i_s) / act.g0.powi(3);
                assert!(
                    (l.ks_n_m / ks - 1.0).abs() < 1e-9,
                    "AMB {a} axis {k}: {} vs {ks}",
                    l.ks_n_m
                );
                assert!((l.ki_n_a / ki0 - 1.0).abs() < 1e-9);
                up += l.ki_n_a * i_s * std::f64::consts::FRAC_1_SQRT_2;
            }
        }
        assert!(
            (up / w - 1.0).abs() < 1e-9,
            "the currents hold {up} N of {w} N"
        );
        // A vertical rig carries no radial weight: no-load values.
        let cfg = RigConfig::load(&workspace_config("rigs/flywheel-rig.toml")).unwrap();
        let plant = Plant::new(&cfg).unwrap();
        let acts: Vec<&crate::AmbActuator> = (0..2).map(|a| plant.actuator(a).unwrap()).collect();
        for (a, l) in static_linearisations(&cfg, &acts).iter().enumerate() {
            assert_eq!(l[0].ks_n_m, acts[a].ks_n_m());
        }
    }

    #[test]
    fn sizes_and_blocks() {
        let (cfg, plant) = expander();
        let op = OperatingPoint {
            speed_rad_s: 1000.0,
            driven_ambs: 2,
            sensor_planes: 2,
        };
        let lp = LinearPlant::levitated(&cfg, &plant, &op).unwrap();
        let m = plant.modal().modes();
        let peds = cfg
            .backup_bearings
            .iter()
            .filter(|b| b.pedestal.is_some())
            .count();
        assert_eq!(lp.modes, m);
        assert_eq!(lp.coil, 4 * m);
        assert_eq!(lp.pedestal, 4 * m + 4);
        assert_eq!(lp.states(), 4 * m + 4 + 4 * peds);
        assert_eq!(lp.inputs(), 4);
        assert_eq!(lp.outputs(), 4);
        assert_eq!(lp.d.shape(), (4, 4));
        assert!(lp.d.iter().all(|&x| x == 0.0));
        assert_eq!(lp.sensor_delay_samples.len(), 4);
        // Positions integrate velocities.
        for r in 0..2 * m {
            assert_eq!(lp.a[(r, 2 * m + r)], 1.0);
        }
        // Inputs drive the coils only, each its own, at the amplifier bandwidth.
        for s in 0..lp.states() {
            for u in 0..lp.inputs() {
                let want_nonzero = s == lp.coil + u;
                assert_eq!(lp.b[(s, u)] != 0.0, want_nonzero, "B[{s}, {u}]");
                if want_nonzero {
                    assert_eq!(lp.b[(s, u)], -lp.a[(s, s)]);
                }
            }
        }
        // The sensors read rotor positions only.
        for c in 2 * m..lp.states() {
            assert!(lp.c.column(c).iter().all(|&x| x == 0.0));
        }
    }

    #[test]
    fn gyroscopic_terms_are_skew_and_follow_the_speed() {
        let (cfg, plant) = expander();
        let at = |w: f64| {
            let op = OperatingPoint {
                speed_rad_s: w,
                driven_ambs: 2,
                sensor_planes: 2,
            };
            LinearPlant::levitated(&cfg, &plant, &op).unwrap()
        };
        let (still, fast) = (at(0.0), at(3000.0));
        let m = still.modes;
        // Only the velocity → acceleration coupling between the planes changes.
        let diff = &fast.a - &still.a;
        for r in 0..still.states() {
            for c in 0..still.states() {
                let cross = (2 * m..3 * m).contains(&r) && (3 * m..4 * m).contains(&c)
                    || (3 * m..4 * m).contains(&r) && (2 * m..3 * m).contains(&c);
                if !cross {
                    assert_eq!(diff[(r, c)], 0.0, "A[{r}, {c}]");
                }
            }
        }
        assert!(diff.abs().max() > 0.0);
        // M⁻¹ Ω [[0, G], [−G, 0]] with the modal G symmetric: times the masses, the
        // coupling of the planes is skew.
        let md = plant.modal();
        let gx = |i: usize, j: usize| diff[(2 * m + i, 3 * m + j)] * md.mass[i];
        let gy = |i: usize, j: usize| diff[(3 * m + j, 2 * m + i)] * md.mass[j];
        let largest = (0..m * m)
            .map(|k| gx(k / m, k % m).abs())
            .fold(0.0, f64::max);
        assert!(largest > 0.0);
        for i in 0..m {
            for j in 0..m {
                let (a, b) = (gx(i, j), gy(i, j));
                assert!((a + b).abs() <= 1e-9 * largest, "{i} {j}: {a} {b}");
            }
        }
    }

    #[test]
    fn mismatches_are_refused() {
        let (cfg, plant) = expander();
        let op = |na, np, w| OperatingPoint {
            speed_rad_s: w,
            driven_ambs: na,
            sensor_planes: np,
        };
        assert_eq!(
            LinearPlant::levitated(&cfg, &plant, &op(9, 2, 0.0)),
            Err(LinearError::TooManyAmbs {
                driven: 9,
                rig: plant.amb_count()
            })
        );
        assert!(matches!(
            LinearPlant::levitated(&cfg, &plant, &op(2, 9, 0.0)),
            Err(LinearError::TooManySensorPlanes { read: 9, .. })
        ));
        assert!(matches!(
            LinearPlant::levitated(&cfg, &plant, &op(2, 2, f64::NAN)),
            Err(LinearError::Speed(_))
        ));
    }

    #[test]
    fn zoh_of_a_pure_lag() {
        // Coils only, no rotor coupling to check: the coil block of Ad is e^{−ω T}.
        let (cfg, plant) = expander();
        let op = OperatingPoint {
            speed_rad_s: 0.0,
            driven_ambs: 2,
            sensor_planes: 2,
        };
        let lp = LinearPlant::levitated(&cfg, &plant, &op).unwrap();
        let t = 1e-4;
        let (ad, bd) = lp.zoh(t);
        for k in 0..lp.inputs() {
            let s = lp.coil + k;
            let w = -lp.a[(s, s)];
            assert!(((ad[(s, s)]) - (-w * t).exp()).abs() < 1e-12);
            assert!((bd[(s, k)] - (1.0 - (-w * t).exp())).abs() < 1e-12);
        }
    }

    #[test]
    fn inverse_iteration_finds_the_eigenvector() {
        // [[2, 1], [0, 3]]: eigenvalue 3 has the eigenvector (1, 1)/√2.
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 0.0, 3.0]).map(|x| Complex::new(x, 0.0));
        let lam = Complex::new(3.0, 0.0);
        let v = inverse_iteration(
            &a,
            lam + Complex::new(1e-9, 1e-9),
            DVector::from_element(2, Complex::new(1.0, 0.3)),
        )
        .unwrap();
        let ratio = v[0] / v[1];
        assert!((ratio - Complex::new(1.0, 0.0)).norm() < 1e-9);
        assert!((v[0].norm_sqr() + v[1].norm_sqr() - 1.0).abs() < 1e-12);
    }
}
