//! Condition change across drops: each drop of a bearing set is compared with the
//! earlier drops of the same set at a similar speed, indicator by indicator, with the
//! modified z-score of Iglewicz & Hoaglin (1993, "How to Detect and Handle Outliers"):
//!
//!   M = (x − median) / s,  s = MAD / 0.6745  (MAD = median |x_j − median|),
//!
//! and, where more than half the peers agree exactly (MAD = 0), s = 1.253314 · MeanAD
//! (mean absolute deviation from the median; 1.253314 = √(π/2) makes both estimate σ
//! of a normal sample). s is floored at the indicator's resolution so that identical
//! peers do not turn a difference below what the record resolves into a flag. A drop
//! is flagged at |M| > 3.5, the cut Iglewicz & Hoaglin recommend.
//!
//! Peers: earlier drops of the same set whose speed is within ±[`SPEED_BAND`] of the
//! drop's, at least [`MIN_PEERS`] of them (otherwise no statistic is given). Earlier
//! flagged drops stay peers: a bearing that has changed keeps being compared with its
//! whole history, so the change shows at the drop where it happened.

use serde::Serialize;

/// |M| above which a change is flagged (Iglewicz & Hoaglin 1993).
pub const Z_LIMIT: f64 = 3.5;
/// Relative speed band of the peers (±10 %).
pub const SPEED_BAND: f64 = 0.10;
/// Fewest peers for a statistic.
pub const MIN_PEERS: usize = 4;
/// Consistency factor of the MAD for a normal sample, Φ⁻¹(3/4).
pub const MAD_FACTOR: f64 = 0.6745;
/// Consistency factor of the mean absolute deviation, √(π/2).
pub const MEAN_AD_FACTOR: f64 = 1.253314;

/// An indicator of bearing condition the logbook compares.
/// Serialised as [`Indicator::name`], the drop row's column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Indicator {
    /// Time until the last race or roller runs with the rotor surface, s.
    #[serde(rename = "sync_time_s")]
    SyncTime,
    /// Friction coefficient identified in the slip phase.
    #[serde(rename = "friction_coefficient")]
    Friction,
    /// Decay rate of the race speed after synchronisation, 1/s.
    #[serde(rename = "race_decay_rate_1_s")]
    RaceDecay,
    /// Start of the longest whirl phase after the drop, s.
    #[serde(rename = "whirl_onset_s")]
    WhirlOnset,
}

impl Indicator {
    pub const ALL: [Indicator; 4] = [
        Indicator::SyncTime,
        Indicator::Friction,
        Indicator::RaceDecay,
        Indicator::WhirlOnset,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Indicator::SyncTime => "sync_time_s",
            Indicator::Friction => "friction_coefficient",
            Indicator::RaceDecay => "race_decay_rate_1_s",
            Indicator::WhirlOnset => "whirl_onset_s",
        }
    }

    /// The smallest difference the indicator resolves: half a sample at 1 kHz for
    /// times from a record sampled at 2 kHz or more (0.5 ms), one phase window (20 ms)
    /// for the whirl onset, 0.002 for μ̂, 0.001 1/s for λ̂.
    pub fn resolution(self) -> f64 {
        match self {
            Indicator::SyncTime => 0.5e-3,
            Indicator::Friction => 0.002,
            Indicator::RaceDecay => 0.001,
            Indicator::WhirlOnset => 0.02,
        }
    }
}

/// A drop's statistic on one indicator.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Change {
    pub indicator: Indicator,
    pub value: f64,
    pub peer_median: f64,
    /// s of the statistic.
    pub scale: f64,
    /// `mad`, `mean_ad` or `resolution` (which estimate set s).
    pub scale_from: &'static str,
    pub peers: usize,
    /// M.
    pub z: f64,
    pub flagged: bool,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The modified z-score of `x` among `peers` (at least [`MIN_PEERS`]), with the scale
/// floored at `resolution`.
pub fn modified_z(x: f64, peers: &[f64], resolution: f64) -> Option<(f64, f64, f64, &'static str)> {
    if peers.len() < MIN_PEERS || !x.is_finite() {
        return None;
    }
    let mut p = peers.to_vec();
    let m = median(&mut p);
    let mut dev: Vec<f64> = peers.iter().map(|v| (v - m).abs()).collect();
    let mean_ad = dev.iter().sum::<f64>() / dev.len() as f64;
    let mad = median(&mut dev);
    let (s, from) = if mad > 0.0 {
        (mad / MAD_FACTOR, "mad")
    } else {
        (MEAN_AD_FACTOR * mean_ad, "mean_ad")
    };
    let (s, from) = if s < resolution {
        (resolution, "resolution")
    } else {
        (s, from)
    };
    Some(((x - m) / s, m, s, from))
}

/// One drop as the comparison sees it.
#[derive(Debug, Clone, Copy)]
pub struct Point {
    pub speed_rpm: f64,
    pub value: Option<f64>,
}

/// The statistic of every drop of a set (in drop order) on `indicator`; `None` where
/// the drop has no value or too few peers.
pub fn changes(indicator: Indicator, drops: &[Point]) -> Vec<Option<Change>> {
    drops
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let x = d.value?;
            let peers: Vec<f64> = drops[..i]
                .iter()
                .filter(|p| (p.speed_rpm - d.speed_rpm).abs() <= SPEED_BAND * d.speed_rpm.abs())
                .filter_map(|p| p.value)
                .collect();
            let (z, m, s, from) = modified_z(x, &peers, indicator.resolution())?;
            Some(Change {
                indicator,
                value: x,
                peer_median: m,
                scale: s,
                scale_from: from,
                peers: peers.len(),
                z,
                flagged: z.abs() > Z_LIMIT,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modified_z_of_the_textbook_sample() {
        // Iglewicz & Hoaglin's rule on a small sample: median 3, MAD 1, so 10 has
        // M = 0.6745 · 7 = 4.72 (an outlier) and 5 has 1.35.
        let peers = [2.0, 3.0, 3.0, 4.0, 4.0, 2.0];
        let (z, m, s, from) = modified_z(10.0, &peers, 0.0).unwrap();
        assert_eq!((m, from), (3.0, "mad"));
        assert!((s - 1.0 / MAD_FACTOR).abs() < 1e-12);
        assert!((z - 4.7215).abs() < 1e-3, "{z}");
        assert!(modified_z(5.0, &peers, 0.0).unwrap().0 < Z_LIMIT);
        // Too few peers: no statistic.
        assert!(modified_z(10.0, &peers[..3], 0.0).is_none());
    }

    #[test]
    fn identical_peers_use_the_mean_deviation_then_the_resolution() {
        let peers = [1.0, 1.0, 1.0, 1.0, 1.2];
        let (_, m, s, from) = modified_z(1.0, &peers, 0.0).unwrap();
        assert_eq!((m, from), (1.0, "mean_ad"));
        assert!((s - MEAN_AD_FACTOR * 0.04).abs() < 1e-9);
        let (z, _, s, from) = modified_z(1.0004, &[1.0; 5], 0.5e-3).unwrap();
        assert_eq!((s, from), (0.5e-3, "resolution"));
        assert!(z < Z_LIMIT);
    }

    #[test]
    fn peers_are_earlier_drops_at_a_similar_speed() {
        let mut d: Vec<Point> = (0..5)
            .map(|k| Point {
                speed_rpm: 6000.0,
                value: Some(0.10 + 0.001 * f64::from(k)),
            })
            .collect();
        // A drop at half the speed with a very different value is not a peer.
        d.push(Point {
            speed_rpm: 3000.0,
            value: Some(0.5),
        });
        d.push(Point {
            speed_rpm: 6100.0,
            value: Some(0.2),
        });
        let c = changes(Indicator::SyncTime, &d);
        assert!(c[..4].iter().all(Option::is_none));
        assert!(c[5].is_none(), "no peers at 3000 rpm");
        let last = c[6].as_ref().unwrap();
        assert_eq!(last.peers, 5);
        assert!(last.flagged, "{last:?}");
    }

    #[test]
    fn indicators_serialise_as_their_column_names() {
        for i in Indicator::ALL {
            assert_eq!(serde_json::to_value(i).unwrap(), i.name());
        }
    }
}
