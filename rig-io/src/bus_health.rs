//! The health of a CAN bus as one node sees it: the controller's error state (from the
//! kernel's error frames and error counters), and what its own socket lost (transmit
//! queue full, receive queue overruns). One definition for the transports, the
//! heartbeat, the console and the record.
//!
//! Error frames are SocketCAN's (`linux/can/error.h`): the class in the identifier
//! (`CAN_ERR_FLAG` set), the details in the 8 data bytes:
//!
//! | class bit | meaning | data |
//! |---|---|---|
//! | `CAN_ERR_CRTL` 0x004 | controller problem | `data[1]`: RX/TX overflow, warning, passive, back to active |
//! | `CAN_ERR_BUSOFF` 0x040 | bus off | — |
//! | `CAN_ERR_BUSERROR` 0x080 | a bus error (error frame seen on the wire) | `data[2..4]` protocol details |
//! | `CAN_ERR_RESTARTED` 0x100 | the controller restarted (`restart-ms`) | — |
//! | `CAN_ERR_CNT` 0x200 | the error counters are valid | `data[6]` TX, `data[7]` RX |
//!
//! The state follows ISO 11898-1's fault confinement: error-active below 96 on both
//! counters, warning from 96, error-passive from 128, bus-off after the TX counter
//! passes 255 (the kernel says so with `CAN_ERR_BUSOFF`). A state the kernel reports in
//! `data[1]` (or with `CAN_ERR_BUSOFF`) wins over the counters; counters alone raise
//! the state only.

use std::time::Duration;

/// `CAN_ERR_FLAG`: the identifier word of an error frame.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
pub const CAN_ERR_TX_TIMEOUT: u32 = 0x001;
pub const CAN_ERR_LOSTARB: u32 = 0x002;
pub const CAN_ERR_CRTL: u32 = 0x004;
pub const CAN_ERR_PROT: u32 = 0x008;
pub const CAN_ERR_TRX: u32 = 0x010;
pub const CAN_ERR_ACK: u32 = 0x020;
pub const CAN_ERR_BUSOFF: u32 = 0x040;
pub const CAN_ERR_BUSERROR: u32 = 0x080;
pub const CAN_ERR_RESTARTED: u32 = 0x100;
pub const CAN_ERR_CNT: u32 = 0x200;
/// Every error class (`CAN_ERR_MASK`).
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;

/// `data[1]` of a `CAN_ERR_CRTL` frame.
pub const CAN_ERR_CRTL_RX_OVERFLOW: u8 = 0x01;
pub const CAN_ERR_CRTL_TX_OVERFLOW: u8 = 0x02;
pub const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
pub const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
pub const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
pub const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
pub const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;

/// Error-counter thresholds of ISO 11898-1 fault confinement.
pub const WARNING_LIMIT: u8 = 96;
pub const PASSIVE_LIMIT: u8 = 128;

/// The CAN controller's fault-confinement state.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Default,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum BusState {
    #[default]
    ErrorActive,
    /// A counter at 96 or more.
    Warning,
    /// A counter at 128 or more: the node may no longer signal errors actively.
    ErrorPassive,
    /// The node has left the bus (TX counter past 255) until it is restarted.
    BusOff,
}

impl BusState {
    /// Its code in the heartbeat (2 bits).
    pub fn code(self) -> u8 {
        match self {
            BusState::ErrorActive => 0,
            BusState::Warning => 1,
            BusState::ErrorPassive => 2,
            BusState::BusOff => 3,
        }
    }

    pub fn from_code(c: u8) -> Option<BusState> {
        Some(match c {
            0 => BusState::ErrorActive,
            1 => BusState::Warning,
            2 => BusState::ErrorPassive,
            3 => BusState::BusOff,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            BusState::ErrorActive => "error-active",
            BusState::Warning => "warning",
            BusState::ErrorPassive => "error-passive",
            BusState::BusOff => "bus-off",
        }
    }

    /// The state the error counters alone imply.
    pub fn of_counters(tx: u8, rx: u8) -> BusState {
        let m = tx.max(rx);
        if m >= PASSIVE_LIMIT {
            BusState::ErrorPassive
        } else if m >= WARNING_LIMIT {
            BusState::Warning
        } else {
            BusState::ErrorActive
        }
    }
}

/// One error frame, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ErrorFrame {
    /// The error classes (`CAN_ERR_*` bits of the identifier).
    pub class: u32,
    /// `data[1]`: the controller's status bits (`CAN_ERR_CRTL_*`).
    pub controller: u8,
    /// The error counters, when the frame carries them (`CAN_ERR_CNT`).
    pub counters: Option<(u8, u8)>,
}

impl ErrorFrame {
    /// Decode an error frame's identifier word (with or without `CAN_ERR_FLAG`) and data
    /// (shorter data reads as zeros: a frame is never refused).
    pub fn decode(id: u32, data: &[u8]) -> ErrorFrame {
        let byte = |i: usize| data.get(i).copied().unwrap_or(0);
        let class = id & CAN_ERR_MASK;
        ErrorFrame {
            class,
            controller: byte(1),
            counters: (class & CAN_ERR_CNT != 0).then(|| (byte(6), byte(7))),
        }
    }

    /// The frame a CAN controller driver sends for this (for tests and fault injection
    /// on vcan): the identifier word with `CAN_ERR_FLAG`, and 8 data bytes.
    pub fn encode(&self) -> (u32, [u8; 8]) {
        let mut d = [0u8; 8];
        d[1] = self.controller;
        let mut class = self.class;
        if let Some((tx, rx)) = self.counters {
            class |= CAN_ERR_CNT;
            d[6] = tx;
            d[7] = rx;
        }
        (CAN_ERR_FLAG | class, d)
    }

    /// The state the frame reports, if it reports one: bus-off, passive, warning, or
    /// back to error-active.
    pub fn reported_state(&self) -> Option<BusState> {
        let c = self.controller;
        if self.class & CAN_ERR_BUSOFF != 0 {
            Some(BusState::BusOff)
        } else if self.class & CAN_ERR_RESTARTED != 0 {
            Some(BusState::ErrorActive)
        } else if self.class & CAN_ERR_CRTL == 0 {
            None
        } else if c & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE) != 0 {
            Some(BusState::ErrorPassive)
        } else if c & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING) != 0 {
            Some(BusState::Warning)
        } else if c & CAN_ERR_CRTL_ACTIVE != 0 {
            Some(BusState::ErrorActive)
        } else {
            None
        }
    }
}

/// A change of state, with when it happened (time since the bus was opened).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    pub from: BusState,
    pub to: BusState,
    pub at: Duration,
}

/// What one node knows of its bus: the state, the counters and what its socket lost.
/// `Copy`, fixed size: the control loop reads it every cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct BusHealth {
    pub state: BusState,
    /// The last error counters reported (TX, RX).
    pub tx_errors: u8,
    pub rx_errors: u8,
    /// Error frames received.
    pub error_frames: u64,
    /// Bus errors the controller saw on the wire (`CAN_ERR_BUSERROR`, `CAN_ERR_PROT`).
    pub bus_errors: u64,
    /// Times the node went bus-off, and times it was restarted.
    pub bus_off_count: u32,
    pub restarts: u32,
    /// Frames not sent because the transmit queue was full (`ENOBUFS`, `EAGAIN`).
    pub tx_queue_full: u64,
    /// Frames the kernel dropped because this socket's receive queue was full
    /// (`SO_RXQ_OVFL`), and the controller's own RX/TX overflows (`CAN_ERR_CRTL`).
    pub rx_overruns: u64,
    pub controller_overflows: u64,
    /// When the state last changed, since the bus was opened (`None`: never).
    #[serde(skip)]
    pub since: Option<Duration>,
}

impl BusHealth {
    /// Take one error frame at time `now`; the change of state it makes, if any.
    pub fn on_error_frame(&mut self, f: &ErrorFrame, now: Duration) -> Option<Transition> {
        self.error_frames += 1;
        if f.class & (CAN_ERR_BUSERROR | CAN_ERR_PROT) != 0 {
            self.bus_errors += 1;
        }
        if f.class & CAN_ERR_CRTL != 0
            && f.controller & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW) != 0
        {
            self.controller_overflows += 1;
        }
        if let Some((tx, rx)) = f.counters {
            self.tx_errors = tx;
            self.rx_errors = rx;
        }
        let new = match f.reported_state() {
            Some(s) => s,
            // Counters alone raise the state (a bus-off stays until a restart).
            None if self.state == BusState::BusOff => BusState::BusOff,
            None => match f.counters {
                Some((tx, rx)) => self.state.max(BusState::of_counters(tx, rx)),
                None => self.state,
            },
        };
        if f.class & CAN_ERR_RESTARTED != 0 {
            self.restarts += 1;
        }
        if new == self.state {
            return None;
        }
        if new == BusState::BusOff {
            self.bus_off_count += 1;
        }
        let t = Transition {
            from: self.state,
            to: new,
            at: now,
        };
        self.state = new;
        self.since = Some(now);
        Some(t)
    }

    /// How long the bus has been error-passive (or worse) at `now`; zero otherwise.
    pub fn passive_for(&self, now: Duration) -> Duration {
        match (self.state >= BusState::ErrorPassive, self.since) {
            (true, Some(t)) => now.saturating_sub(t),
            (true, None) => now,
            _ => Duration::ZERO,
        }
    }

    /// The sum of two channels' health (the worse state, the counts added).
    pub fn merge(&self, o: &BusHealth) -> BusHealth {
        let worse = if o.state > self.state { o } else { self };
        BusHealth {
            state: worse.state,
            tx_errors: self.tx_errors.max(o.tx_errors),
            rx_errors: self.rx_errors.max(o.rx_errors),
            error_frames: self.error_frames + o.error_frames,
            bus_errors: self.bus_errors + o.bus_errors,
            bus_off_count: self.bus_off_count + o.bus_off_count,
            restarts: self.restarts + o.restarts,
            tx_queue_full: self.tx_queue_full + o.tx_queue_full,
            rx_overruns: self.rx_overruns + o.rx_overruns,
            controller_overflows: self.controller_overflows + o.controller_overflows,
            since: worse.since,
        }
    }
}

/// Channels of a bus whose health is kept apart (`vcan0+vcan1`: rig frames on the first).
pub const MAX_CHANNELS: usize = 2;

/// The health of each channel of a bus (one or two), as the heartbeat, the console and
/// the record show it; `merged` is what the fault policy judges. `Copy`, fixed size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChannelsHealth {
    /// Channels reported: 1 or 2.
    pub channels: u8,
    pub per_channel: [BusHealth; MAX_CHANNELS],
}

impl ChannelsHealth {
    /// The health of a bus of `channels.len()` channels (at most [`MAX_CHANNELS`] are kept).
    pub fn of(channels: &[BusHealth]) -> ChannelsHealth {
        let mut c = ChannelsHealth::default();
        for (slot, h) in c.per_channel.iter_mut().zip(channels) {
            *slot = *h;
            c.channels += 1;
        }
        c
    }

    /// The channels reported.
    pub fn channels(&self) -> &[BusHealth] {
        &self.per_channel[..(self.channels as usize).min(MAX_CHANNELS)]
    }

    /// The channels together: the worse state, the counts added.
    pub fn merged(&self) -> BusHealth {
        let mut it = self.channels().iter();
        let first = it.next().copied().unwrap_or_default();
        it.fold(first, |a, b| a.merge(b))
    }
}

impl From<BusHealth> for ChannelsHealth {
    fn from(h: BusHealth) -> ChannelsHealth {
        ChannelsHealth::of(&[h])
    }
}

/// When the bus counts as faulty for the controller (the rig's `[bus.faults]`): the
/// controller then raises its bus alarm and takes its alarm action (drop, or e-stop).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct BusFaultPolicy {
    /// Bus-off is a fault (default: yes).
    #[serde(default = "yes")]
    pub bus_off: bool,
    /// Error-passive (or worse) lasting longer than this is a fault, s (default 0.1:
    /// 1000 cycles at 10 kHz — estimate: the papers give none; a bus whose error
    /// counter stays above 128 loses frames every few cycles).
    #[serde(default = "default_passive_s")]
    pub passive_timeout_s: f64,
}

fn yes() -> bool {
    true
}

fn default_passive_s() -> f64 {
    0.1
}

impl Default for BusFaultPolicy {
    fn default() -> Self {
        BusFaultPolicy {
            bus_off: true,
            passive_timeout_s: default_passive_s(),
        }
    }
}

/// Why the bus counts as faulty.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BusFault {
    BusOff,
    /// Error-passive for this long, s.
    Passive {
        for_s: f64,
    },
}

impl std::fmt::Display for BusFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BusFault::BusOff => f.write_str("bus-off"),
            BusFault::Passive { for_s } => write!(f, "error-passive for {for_s:.3} s"),
        }
    }
}

impl BusFaultPolicy {
    /// The fault `h` shows at `now` (time since the bus was opened), if any.
    pub fn judge(&self, h: &BusHealth, now: Duration) -> Option<BusFault> {
        if h.state == BusState::BusOff && self.bus_off {
            return Some(BusFault::BusOff);
        }
        let p = h.passive_for(now).as_secs_f64();
        (h.state >= BusState::ErrorPassive && p >= self.passive_timeout_s.max(0.0))
            .then_some(BusFault::Passive { for_s: p })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_policy_judges_bus_off_and_long_passive() {
        let p = BusFaultPolicy::default();
        let mut h = BusHealth::default();
        assert_eq!(p.judge(&h, ms(10)), None);
        h.on_error_frame(
            &ErrorFrame {
                class: CAN_ERR_CRTL,
                controller: CAN_ERR_CRTL_TX_PASSIVE,
                counters: None,
            },
            ms(100),
        );
        assert_eq!(p.judge(&h, ms(199)), None);
        assert!(matches!(
            p.judge(&h, ms(200)),
            Some(BusFault::Passive { .. })
        ));
        h.on_error_frame(
            &ErrorFrame::decode(CAN_ERR_FLAG | CAN_ERR_BUSOFF, &[]),
            ms(210),
        );
        assert_eq!(p.judge(&h, ms(210)), Some(BusFault::BusOff));
        let lax = BusFaultPolicy {
            bus_off: false,
            passive_timeout_s: 1.0,
        };
        assert_eq!(lax.judge(&h, ms(300)), None);
        let toml: BusFaultPolicy = toml::from_str("passive_timeout_s = 0.02").unwrap();
        assert_eq!((toml.bus_off, toml.passive_timeout_s), (true, 0.02));
        assert!(toml::from_str::<BusFaultPolicy>("bus_of = false").is_err());
    }

    fn ms(x: u64) -> Duration {
        Duration::from_millis(x)
    }

    #[test]
    fn error_frames_decode_as_linux_can_error_h_lays_them_out() {
        // What `cansend vcan0 20000204#0010000000000080` (an error frame with controller
        // status RX passive and counters TX 0, RX 128) carries; the QEMU guest's vcan
        // delivers such frames written from userspace to a socket whose error filter
        // takes them (../shared/notes/vcan-vm.md).
        let f = ErrorFrame::decode(0x2000_0204, &[0, 0x10, 0, 0, 0, 0, 0, 128]);
        assert_eq!(f.class, CAN_ERR_CRTL | CAN_ERR_CNT);
        assert_eq!(f.controller, CAN_ERR_CRTL_RX_PASSIVE);
        assert_eq!(f.counters, Some((0, 128)));
        assert_eq!(f.reported_state(), Some(BusState::ErrorPassive));
        assert_eq!(ErrorFrame::decode(f.encode().0, &f.encode().1), f);
        let off = ErrorFrame::decode(CAN_ERR_FLAG | CAN_ERR_BUSOFF, &[]);
        assert_eq!(off.reported_state(), Some(BusState::BusOff));
        assert_eq!(off.counters, None);
        // A bus error alone reports no state.
        let be = ErrorFrame::decode(CAN_ERR_FLAG | CAN_ERR_BUSERROR | CAN_ERR_PROT, &[0; 8]);
        assert_eq!(be.reported_state(), None);
    }

    #[test]
    fn counters_follow_fault_confinement() {
        assert_eq!(BusState::of_counters(95, 0), BusState::ErrorActive);
        assert_eq!(BusState::of_counters(96, 0), BusState::Warning);
        assert_eq!(BusState::of_counters(0, 127), BusState::Warning);
        assert_eq!(BusState::of_counters(0, 128), BusState::ErrorPassive);
        assert_eq!(BusState::of_counters(255, 255), BusState::ErrorPassive);
    }

    #[test]
    fn a_bus_goes_passive_off_and_comes_back() {
        let mut h = BusHealth::default();
        let cnt = |tx, rx| ErrorFrame {
            class: CAN_ERR_PROT | CAN_ERR_BUSERROR,
            controller: 0,
            counters: Some((tx, rx)),
        };
        assert_eq!(h.on_error_frame(&cnt(8, 0), ms(1)), None);
        let t = h.on_error_frame(&cnt(100, 0), ms(2)).unwrap();
        assert_eq!((t.from, t.to), (BusState::ErrorActive, BusState::Warning));
        let t = h.on_error_frame(&cnt(130, 0), ms(3)).unwrap();
        assert_eq!(t.to, BusState::ErrorPassive);
        assert_eq!(h.passive_for(ms(53)), ms(50));
        let t = h
            .on_error_frame(
                &ErrorFrame::decode(CAN_ERR_FLAG | CAN_ERR_BUSOFF, &[]),
                ms(60),
            )
            .unwrap();
        assert_eq!(t.to, BusState::BusOff);
        // Counters do not lift a bus-off; only a restart does.
        assert_eq!(h.on_error_frame(&cnt(0, 0), ms(70)), None);
        assert_eq!(h.state, BusState::BusOff);
        let t = h
            .on_error_frame(
                &ErrorFrame::decode(CAN_ERR_FLAG | CAN_ERR_RESTARTED, &[]),
                ms(160),
            )
            .unwrap();
        assert_eq!((t.from, t.to), (BusState::BusOff, BusState::ErrorActive));
        assert_eq!((h.bus_off_count, h.restarts), (1, 1));
        assert_eq!(h.error_frames, 6);
        assert_eq!(h.bus_errors, 4);
        assert_eq!(h.passive_for(ms(200)), Duration::ZERO);
        // Back to active reported by the controller (data[1] = CAN_ERR_CRTL_ACTIVE).
        h.on_error_frame(&cnt(130, 0), ms(300));
        let back = ErrorFrame {
            class: CAN_ERR_CRTL,
            controller: CAN_ERR_CRTL_ACTIVE,
            counters: None,
        };
        assert_eq!(
            h.on_error_frame(&back, ms(310)).unwrap().to,
            BusState::ErrorActive
        );
    }

    #[test]
    fn two_channels_merge_to_the_worse() {
        let a = BusHealth {
            state: BusState::Warning,
            tx_queue_full: 2,
            ..BusHealth::default()
        };
        let b = BusHealth {
            state: BusState::BusOff,
            tx_queue_full: 3,
            ..BusHealth::default()
        };
        let m = a.merge(&b);
        assert_eq!(m.state, BusState::BusOff);
        assert_eq!(m.tx_queue_full, 5);
        let c = ChannelsHealth::of(&[a, b]);
        assert_eq!(c.channels().len(), 2);
        assert_eq!(c.merged(), m);
        assert_eq!(ChannelsHealth::from(a).merged(), a);
        assert_eq!(ChannelsHealth::default().merged(), BusHealth::default());
    }
}
