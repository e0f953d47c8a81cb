//! Which axis is which: the fixed numbering of control axes and the amplifier-enable
//! mask built on it.
//!
//! Why fixed: every per-axis array in the controller, every bit of the enable mask and
//! every channel of the command frame uses the same index, so a drop pattern, a current
//! command and a recorded channel can never disagree about which axis they mean.
//! Radial AMB `a` (0 or 1) has axes `2a` (its first actuator axis, "x") and `2a + 1`
//! ("y", 90° ahead of x); the axial AMB, if any, is axis 4.

use serde::Deserialize;

/// Most radial AMBs (two, one per shaft end).
pub const MAX_RADIAL_AMBS: usize = 2;
/// Most sensor planes (one per radial AMB).
pub const MAX_SENSOR_PLANES: usize = 2;
/// Most control axes: 2 radial AMBs × 2 axes + 1 axial.
pub const MAX_AXES: usize = 5;
/// Index of the axial axis.
pub const AXIAL_AXIS: usize = 4;

/// One of the two actuator axes of a radial AMB.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BearingAxis {
    /// The first actuator axis (at the AMB's `axis_angle_deg` from the reference x).
    X,
    /// The second, 90° ahead of the first.
    Y,
}

impl BearingAxis {
    pub const BOTH: [BearingAxis; 2] = [BearingAxis::X, BearingAxis::Y];

    pub fn offset(self) -> usize {
        match self {
            BearingAxis::X => 0,
            BearingAxis::Y => 1,
        }
    }
}

/// Control-axis index of axis `axis` of radial AMB `amb`.
pub fn radial_axis_index(amb: usize, axis: BearingAxis) -> usize {
    2 * amb + axis.offset()
}

/// One bit per control axis (bit `i` = axis `i`); set = amplifier enabled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct AxisMask(pub u8);

impl AxisMask {
    pub const NONE: AxisMask = AxisMask(0);

    /// The bit of axis `index` (empty for an index beyond the five axes).
    pub fn axis(index: usize) -> AxisMask {
        if index < MAX_AXES {
            AxisMask(1 << index)
        } else {
            AxisMask::NONE
        }
    }

    pub fn contains(self, index: usize) -> bool {
        index < MAX_AXES && self.0 & (1 << index) != 0
    }

    pub fn union(self, other: AxisMask) -> AxisMask {
        AxisMask(self.0 | other.0)
    }

    pub fn without(self, other: AxisMask) -> AxisMask {
        AxisMask(self.0 & !other.0)
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn count(self) -> u32 {
        self.0.count_ones()
    }
}

/// The axes a controller has: 1 or 2 radial AMBs and optionally the axial one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxisLayout {
    pub radial_ambs: usize,
    pub axial: bool,
}

impl AxisLayout {
    /// Every configured axis.
    pub fn all(self) -> AxisMask {
        let radial = (1u8 << (2 * self.radial_ambs.min(MAX_RADIAL_AMBS))) - 1;
        AxisMask(radial | if self.axial { 1 << AXIAL_AXIS } else { 0 })
    }

    pub fn has_axis(self, index: usize) -> bool {
        self.all().contains(index)
    }
}
