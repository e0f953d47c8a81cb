//! From what the sensors measure to what the actuators act on, for the radial axes.
//!
//! Two optional stages, both linear, folded into one 4 × 4 matrix at construction so a
//! cycle costs 16 multiply-adds whatever is enabled:
//!
//! 1. **Axis rotation.** Sensor axes and actuator axes are each rotated by their
//!    `axis_angle_deg` from the reference x axis (45° on the expander of 003_… and the
//!    9 t motor of 002_…, to share gravity between the axes). A sensor frame at θ_s reads
//!    `[u, v] = Rᵀ(θ_s) [x, y]`, with axis 1 along `(cos θ, sin θ)` and axis 2 90° ahead,
//!    exactly as the plant model's sensors; the actuator frame at θ_a wants
//!    `Rᵀ(θ_a) [x, y]`. Without the stage the sensor axes are taken as the bearing axes.
//! 2. **Plane interpolation.** The sensors sit beside the actuators (003_…: between the
//!    magnetic and the backup bearings). For a rigid rotor the displacement is linear
//!    along the shaft, so the displacement at an actuator plane is the linear
//!    interpolation (or extrapolation) of the two sensor planes:
//!    `x(z_a) = x₁ (z₂ − z_a)/(z₂ − z₁) + x₂ (z_a − z₁)/(z₂ − z₁)`. Bending between the
//!    planes is not rigid-body motion and is not corrected (the notch filters handle
//!    the modes). Without the stage sensor plane `i` feeds radial AMB `i`.
//!
//! Control runs in the bearing (actuator) axes, so the current commands go to the
//! amplifiers as they are and need no transform back;
//! [`SensorToBearing::bearing_to_reference`] rotates a bearing-axes vector (position,
//! current or force) into the reference frame for display and logging.

use crate::layout::{MAX_RADIAL_AMBS, MAX_SENSOR_PLANES};

/// A rotation of a 2-axis frame by its angle from the reference x axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation2 {
    cos: f64,
    sin: f64,
}

impl Rotation2 {
    pub const IDENTITY: Rotation2 = Rotation2 { cos: 1.0, sin: 0.0 };

    pub fn from_degrees(angle_deg: f64) -> Rotation2 {
        let (sin, cos) = angle_deg.to_radians().sin_cos();
        Rotation2 { cos, sin }
    }

    /// Coordinates in this frame → reference frame.
    pub fn to_reference(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.cos * p[0] - self.sin * p[1],
            self.sin * p[0] + self.cos * p[1],
        ]
    }

    /// Reference frame → coordinates in this frame.
    pub fn from_reference(&self, r: [f64; 2]) -> [f64; 2] {
        [
            self.cos * r[0] + self.sin * r[1],
            -self.sin * r[0] + self.cos * r[1],
        ]
    }

    /// The 2 × 2 matrix taking this frame's coordinates to the reference frame.
    fn matrix(&self) -> [[f64; 2]; 2] {
        [[self.cos, -self.sin], [self.sin, self.cos]]
    }
}

/// Where a sensor or actuator plane sits along the shaft and how its axes are turned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneGeometry {
    /// Axial position along the shaft, m (any origin, the same for all planes).
    pub position_m: f64,
    /// Angle of the plane's first axis from the reference x axis, degrees.
    pub axis_angle_deg: f64,
}

/// Which of the two stages are applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stages {
    pub rotate_axes: bool,
    pub interpolate_planes: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TransformError {
    #[error("{planes} sensor plane(s) and {ambs} radial AMB(s): need 1 or 2 of each")]
    Count { planes: usize, ambs: usize },
    #[error("without plane interpolation each radial AMB needs its own sensor plane ({planes} planes for {ambs} AMBs)")]
    PlanesPerAmb { planes: usize, ambs: usize },
    #[error("interpolation to {ambs} AMBs needs two sensor planes (got {planes})")]
    TooFewPlanes { planes: usize, ambs: usize },
    #[error("the two sensor planes are at the same position ({position_m} m): interpolation is singular")]
    CoincidentPlanes { position_m: f64 },
    #[error("positions and angles must be finite")]
    NotFinite,
}

/// The radial sensor → bearing transform.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorToBearing {
    /// `bearing[2a + k] = Σ m[2a + k][2p + j] · sensor[p][j]`.
    m: [[f64; 2 * MAX_SENSOR_PLANES]; 2 * MAX_RADIAL_AMBS],
    amb_frames: [Rotation2; MAX_RADIAL_AMBS],
    planes: usize,
    ambs: usize,
}

impl SensorToBearing {
    pub fn new(
        planes: &[PlaneGeometry],
        ambs: &[PlaneGeometry],
        stages: Stages,
    ) -> Result<SensorToBearing, TransformError> {
        let (np, na) = (planes.len(), ambs.len());
        if !(1..=MAX_SENSOR_PLANES).contains(&np) || !(1..=MAX_RADIAL_AMBS).contains(&na) {
            return Err(TransformError::Count {
                planes: np,
                ambs: na,
            });
        }
        if !planes
            .iter()
            .chain(ambs)
            .all(|p| p.position_m.is_finite() && p.axis_angle_deg.is_finite())
        {
            return Err(TransformError::NotFinite);
        }
        // weights[a][p]: share of sensor plane p in the displacement at AMB a.
        let mut weights = [[0.0; MAX_SENSOR_PLANES]; MAX_RADIAL_AMBS];
        if stages.interpolate_planes {
            if np == 1 {
                if na != 1 {
                    return Err(TransformError::TooFewPlanes {
                        planes: np,
                        ambs: na,
                    });
                }
                weights[0][0] = 1.0;
            } else {
                let (z1, z2) = (planes[0].position_m, planes[1].position_m);
                if (z2 - z1).abs() <= 1e-9 {
                    return Err(TransformError::CoincidentPlanes { position_m: z1 });
                }
                for (w, amb) in weights.iter_mut().zip(ambs) {
                    let za = amb.position_m;
                    *w = [(z2 - za) / (z2 - z1), (za - z1) / (z2 - z1)];
                }
            }
        } else {
            if np != na {
                return Err(TransformError::PlanesPerAmb {
                    planes: np,
                    ambs: na,
                });
            }
            for (a, w) in weights.iter_mut().enumerate().take(na) {
                w[a] = 1.0;
            }
        }
        let frame = |p: &PlaneGeometry| {
            if stages.rotate_axes {
                Rotation2::from_degrees(p.axis_angle_deg)
            } else {
                Rotation2::IDENTITY
            }
        };
        let mut amb_frames = [Rotation2::IDENTITY; MAX_RADIAL_AMBS];
        let mut m = [[0.0; 2 * MAX_SENSOR_PLANES]; 2 * MAX_RADIAL_AMBS];
        for (a, amb) in ambs.iter().enumerate() {
            amb_frames[a] = frame(amb);
            // Rᵀ(θ_a): reference → bearing axes.
            let ra = amb_frames[a].matrix();
            for (p, plane) in planes.iter().enumerate() {
                let rp = frame(plane).matrix();
                for i in 0..2 {
                    for j in 0..2 {
                        let rot: f64 = (0..2).map(|k| ra[k][i] * rp[k][j]).sum();
                        m[2 * a + i][2 * p + j] = weights[a][p] * rot;
                    }
                }
            }
        }
        Ok(SensorToBearing {
            m,
            amb_frames,
            planes: np,
            ambs: na,
        })
    }

    /// Sensor readings per plane (sensor axes, m) → displacement per radial AMB in its
    /// bearing axes, m. Entries of absent planes/AMBs are ignored/zero.
    #[inline]
    pub fn apply(&self, sensor_m: &[[f64; 2]; MAX_SENSOR_PLANES]) -> [[f64; 2]; MAX_RADIAL_AMBS] {
        // An absent plane's channels may hold anything (NaN included): never read them.
        let mut s = [0.0; 2 * MAX_SENSOR_PLANES];
        for (p, plane) in sensor_m.iter().enumerate().take(self.planes) {
            s[2 * p] = plane[0];
            s[2 * p + 1] = plane[1];
        }
        let mut out = [[0.0; 2]; MAX_RADIAL_AMBS];
        for (row, o) in self.m.iter().zip(out.iter_mut().flatten()) {
            *o = row.iter().zip(&s).map(|(a, b)| a * b).sum();
        }
        out
    }

    /// The folded matrix (rows: bearing axes `2a + k`, columns: sensor axes `2p + j`).
    pub fn matrix(&self) -> &[[f64; 2 * MAX_SENSOR_PLANES]; 2 * MAX_RADIAL_AMBS] {
        &self.m
    }

    /// A vector in the bearing axes of radial AMB `amb` (position, current, force) in
    /// the reference frame; None for an AMB that is not configured.
    pub fn bearing_to_reference(&self, amb: usize, v: [f64; 2]) -> Option<[f64; 2]> {
        (amb < self.ambs).then(|| self.amb_frames[amb].to_reference(v))
    }
}
