//! What a SocketCAN interface is, and whether it can carry the rig's loop.
//!
//! The facts come from iproute2: `ip -details -statistics -json link show dev IF`, run
//! as a command (simpler and more portable than rtnetlink; `AMB_IP` names another `ip`
//! program). Its JSON (ip/iplink_can.c `can_print_opt` / `can_print_xstats`,
//! ip/ipaddress.c `print_linktype`) is parsed into a [`LinkInfo`]:
//!
//! - top level: `ifname`, `flags` (`UP`, `LOWER_UP`), `operstate`, `mtu` (16 classic,
//!   72 CAN FD), `txqlen`, `link_type` (`can` for every SocketCAN device), `stats64.rx`
//!   / `stats64.tx` (`errors`, `dropped`, `over_errors`) with `-statistics`;
//! - `linkinfo.info_kind` (`can`, `vcan`, `vxcan`);
//! - `linkinfo.info_data` of a real CAN device: `ctrlmode` (an array of `FD`,
//!   `BERR-REPORTING`, … absent when no flag is set), `ctrlmode_supported`, `state`
//!   (`ERROR-ACTIVE` … `STOPPED`), `berr_counter.tx|rx`, `restart_ms`,
//!   `bittiming.bitrate|sample_point` and `data_bittiming.bitrate|sample_point` (the
//!   sample point is a string `"0.875"` since iproute2 5.16, a number before), or
//!   `bittiming_bitrate` / `data_bittiming_bitrate` for controllers with fixed rates;
//! - `linkinfo.info_xstats`: `restarts`, `bus_error`, `arbitration_lost`,
//!   `error_warning`, `error_passive`, `bus_off`.
//!
//! vcan has no bit timing, no controller state and no error counters: those fields are
//! `None`, never an error. [`check`] grades the facts against the rig's
//! [`BusProfile`] and the load of [`crate::load`]: an [`Severity::Error`] finding means
//! the controller refuses the bus.

use crate::codec::Shape;
use crate::layout::{self, Sender};
use crate::load::{self, BusProfile};
use serde::{Deserialize, Serialize, Serializer};
use std::process::Command;

/// MTU of a classic CAN interface (`struct can_frame`).
pub const CLASSIC_MTU: u32 = 16;
/// MTU of a CAN FD interface (`struct canfd_frame`).
pub const FD_MTU: u32 = 72;
/// Load above which a warning is given (fraction of the bus time).
pub const LOAD_WARN: f64 = 0.7;
/// The transmit queue should hold this many cycles of one node's burst.
pub const TXQUEUE_CYCLES: u32 = 2;

/// The kind of a link (`linkinfo.info_kind`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkKind {
    /// A real CAN controller.
    Can,
    /// Virtual CAN (no bit rate).
    Vcan,
    /// Virtual CAN tunnel pair (no bit rate).
    Vxcan,
    /// Anything else (`none` when the link has no `linkinfo`).
    Other(String),
}

impl LinkKind {
    pub fn as_str(&self) -> &str {
        match self {
            LinkKind::Can => "can",
            LinkKind::Vcan => "vcan",
            LinkKind::Vxcan => "vxcan",
            LinkKind::Other(s) => s,
        }
    }

    /// vcan and vxcan: frames go through the kernel at once, with no bit timing.
    pub fn is_virtual(&self) -> bool {
        matches!(self, LinkKind::Vcan | LinkKind::Vxcan)
    }
}

impl Serialize for LinkKind {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// The CAN controller's state (`info_data.state`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CanState {
    ErrorActive,
    ErrorWarning,
    ErrorPassive,
    BusOff,
    Stopped,
    Sleeping,
    Unknown(String),
}

impl CanState {
    fn parse(s: &str) -> CanState {
        match s {
            "ERROR-ACTIVE" => CanState::ErrorActive,
            "ERROR-WARNING" => CanState::ErrorWarning,
            "ERROR-PASSIVE" => CanState::ErrorPassive,
            "BUS-OFF" => CanState::BusOff,
            "STOPPED" => CanState::Stopped,
            "SLEEPING" => CanState::Sleeping,
            other => CanState::Unknown(other.to_string()),
        }
    }

    pub fn as_str(&self) -> &str {
        match self {
            CanState::ErrorActive => "ERROR-ACTIVE",
            CanState::ErrorWarning => "ERROR-WARNING",
            CanState::ErrorPassive => "ERROR-PASSIVE",
            CanState::BusOff => "BUS-OFF",
            CanState::Stopped => "STOPPED",
            CanState::Sleeping => "SLEEPING",
            CanState::Unknown(s) => s,
        }
    }
}

impl Serialize for CanState {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// The controller's error counters (`info_data.berr_counter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct BerrCounter {
    pub tx: u32,
    pub rx: u32,
}

/// Interface statistics (`stats64`), present with `-statistics`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct LinkStats {
    pub rx_packets: u64,
    pub rx_errors: u64,
    pub rx_dropped: u64,
    /// Receive FIFO overruns.
    pub rx_over_errors: u64,
    pub tx_packets: u64,
    pub tx_errors: u64,
    pub tx_dropped: u64,
}

/// The CAN device statistics (`linkinfo.info_xstats`, real CAN only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct CanStats {
    pub restarts: u64,
    pub bus_error: u64,
    pub arbitration_lost: u64,
    pub error_warning: u64,
    pub error_passive: u64,
    pub bus_off: u64,
}

/// One interface as iproute2 reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkInfo {
    pub name: String,
    pub exists: bool,
    /// `None` when the interface does not exist.
    pub kind: Option<LinkKind>,
    /// `link_type` (`can` for every SocketCAN device).
    pub link_type: Option<String>,
    /// Administratively up (`UP` in the flags).
    pub up: bool,
    /// Carrier (`LOWER_UP`): a real CAN device loses it in bus-off.
    pub carrier: bool,
    pub operstate: Option<String>,
    /// 16: classic frames only; 72: CAN FD.
    pub mtu: Option<u32>,
    pub txqueuelen: Option<u32>,
    /// Nominal (arbitration) bit rate, bit/s.
    pub bitrate_bps: Option<u32>,
    /// Nominal sample point (fraction of the bit).
    pub sample_point: Option<f64>,
    /// CAN FD data-phase bit rate, bit/s.
    pub data_bitrate_bps: Option<u32>,
    pub data_sample_point: Option<f64>,
    /// Control mode flags set (`FD`, `BERR-REPORTING`, …); empty when none is set.
    pub ctrlmode: Vec<String>,
    /// Flags the controller supports (newer kernels and iproute2 only).
    pub ctrlmode_supported: Option<Vec<String>>,
    /// Automatic restart after bus-off, ms (0: none).
    pub restart_ms: Option<u32>,
    pub state: Option<CanState>,
    pub berr_counter: Option<BerrCounter>,
    pub stats: Option<LinkStats>,
    pub can_stats: Option<CanStats>,
}

impl LinkInfo {
    /// An interface that does not exist.
    pub fn missing(name: &str) -> LinkInfo {
        LinkInfo {
            name: name.to_string(),
            exists: false,
            kind: None,
            link_type: None,
            up: false,
            carrier: false,
            operstate: None,
            mtu: None,
            txqueuelen: None,
            bitrate_bps: None,
            sample_point: None,
            data_bitrate_bps: None,
            data_sample_point: None,
            ctrlmode: Vec::new(),
            ctrlmode_supported: None,
            restart_ms: None,
            state: None,
            berr_counter: None,
            stats: None,
            can_stats: None,
        }
    }

    pub fn has_ctrlmode(&self, flag: &str) -> bool {
        self.ctrlmode.iter().any(|f| f == flag)
    }

    /// A real CAN controller (bit timing, state, error counters).
    pub fn is_real_can(&self) -> bool {
        self.kind == Some(LinkKind::Can)
    }

    /// One line of facts.
    pub fn describe(&self) -> String {
        if !self.exists {
            return format!("{}: does not exist", self.name);
        }
        let mut s = format!(
            "{}: {}, {}",
            self.name,
            self.kind.as_ref().map_or("?", LinkKind::as_str),
            if self.up { "up" } else { "down" }
        );
        if let Some(o) = &self.operstate {
            s += &format!(
                " (operstate {o}{})",
                if self.carrier { "" } else { ", no carrier" }
            );
        }
        if let Some(m) = self.mtu {
            let what = match m {
                CLASSIC_MTU => " (classic)",
                FD_MTU => " (CAN FD)",
                _ => "",
            };
            s += &format!(", MTU {m}{what}");
        }
        if let Some(q) = self.txqueuelen {
            s += &format!(", txqueuelen {q}");
        }
        match self.bitrate_bps {
            Some(b) => {
                s += &format!(", bitrate {b}");
                if let Some(sp) = self.sample_point {
                    s += &format!(" (sample point {sp:.3})");
                }
            }
            None => s += ", no bit timing",
        }
        if let Some(b) = self.data_bitrate_bps {
            s += &format!(", data bitrate {b}");
            if let Some(sp) = self.data_sample_point {
                s += &format!(" (sample point {sp:.3})");
            }
        }
        if self.is_real_can() {
            s += &format!(
                ", ctrlmode {}",
                if self.ctrlmode.is_empty() {
                    "none".to_string()
                } else {
                    self.ctrlmode.join(",")
                }
            );
        }
        if let Some(r) = self.restart_ms {
            s += &format!(", restart-ms {r}");
        }
        if let Some(st) = &self.state {
            s += &format!(", state {}", st.as_str());
        }
        if let Some(b) = self.berr_counter {
            s += &format!(", berr-counter tx {} rx {}", b.tx, b.rx);
        }
        if let Some(t) = self.stats {
            s += &format!(
                "\n  rx {} packets, {} errors, {} dropped, {} overruns; tx {} packets, {} errors, {} dropped",
                t.rx_packets, t.rx_errors, t.rx_dropped, t.rx_over_errors, t.tx_packets, t.tx_errors, t.tx_dropped
            );
        }
        if let Some(c) = self.can_stats {
            s += &format!(
                "\n  restarts {}, bus errors {}, arbitration lost {}, error-warning {}, error-passive {}, bus-off {}",
                c.restarts, c.bus_error, c.arbitration_lost, c.error_warning, c.error_passive, c.bus_off
            );
        }
        s
    }
}

/// Why an interface could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    #[error("cannot run `{program}` (iproute2) to read {interface}: {message}; install iproute2 (Debian: apt-get install iproute2) or set AMB_IP to its path")]
    NoIp {
        program: String,
        interface: String,
        message: String,
    },
    #[error("`{program} -details -statistics -json link show dev {interface}` failed ({status}): {stderr}")]
    Ip {
        program: String,
        interface: String,
        status: String,
        stderr: String,
    },
    #[error("{interface}: cannot read iproute2's JSON: {message}")]
    Json { interface: String, message: String },
}

/// Why a bus could not be checked at all (findings are not errors).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("[bus]: {0}")]
    Profile(#[from] load::LoadError),
    #[error("a bus check takes one or two CAN interfaces, not {0}")]
    Interfaces(usize),
}

// ------------------------------------------------------------------ iproute2's JSON

#[derive(Deserialize)]
struct RawLink {
    ifname: String,
    #[serde(default)]
    flags: Vec<String>,
    mtu: Option<u32>,
    operstate: Option<String>,
    txqlen: Option<u32>,
    link_type: Option<String>,
    linkinfo: Option<RawLinkInfo>,
    stats64: Option<RawStats>,
    /// Older iproute2 without 64-bit counters.
    stats: Option<RawStats>,
}

#[derive(Deserialize)]
struct RawLinkInfo {
    info_kind: Option<String>,
    info_data: Option<RawCanData>,
    info_xstats: Option<CanStats>,
}

#[derive(Deserialize)]
struct RawCanData {
    ctrlmode: Option<Vec<String>>,
    ctrlmode_supported: Option<Vec<String>>,
    state: Option<String>,
    berr_counter: Option<BerrCounter>,
    restart_ms: Option<u32>,
    bittiming: Option<RawBittiming>,
    data_bittiming: Option<RawBittiming>,
    /// Fixed-rate controllers (`bitrate_const`).
    bittiming_bitrate: Option<u32>,
    data_bittiming_bitrate: Option<u32>,
}

#[derive(Deserialize)]
struct RawBittiming {
    bitrate: u32,
    sample_point: Option<SamplePoint>,
}

/// `"0.875"` (iproute2 ≥ 5.16) or `0.875` (older).
#[derive(Deserialize)]
#[serde(untagged)]
enum SamplePoint {
    Number(f64),
    Text(String),
}

impl SamplePoint {
    fn value(&self, interface: &str) -> Result<f64, LinkError> {
        match self {
            SamplePoint::Number(x) => Ok(*x),
            SamplePoint::Text(t) => t.trim().parse().map_err(|_| LinkError::Json {
                interface: interface.to_string(),
                message: format!("sample_point `{t}` is not a number"),
            }),
        }
    }
}

#[derive(Deserialize)]
struct RawStats {
    rx: Option<RawDir>,
    tx: Option<RawDir>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawDir {
    packets: u64,
    errors: u64,
    dropped: u64,
    over_errors: u64,
}

/// Parse the output of `ip -details -statistics -json link show dev NAME`.
pub fn parse_ip_json(name: &str, json: &str) -> Result<LinkInfo, LinkError> {
    let bad = |message: String| LinkError::Json {
        interface: name.to_string(),
        message,
    };
    let links: Vec<RawLink> = serde_json::from_str(json).map_err(|e| bad(e.to_string()))?;
    let raw = match links.into_iter().find(|l| l.ifname == name) {
        Some(l) => l,
        None => return Err(bad(format!("no link named {name} in the output"))),
    };
    let mut info = LinkInfo::missing(name);
    info.exists = true;
    info.up = raw.flags.iter().any(|f| f == "UP");
    info.carrier = raw.flags.iter().any(|f| f == "LOWER_UP");
    info.operstate = raw.operstate;
    info.mtu = raw.mtu;
    info.txqueuelen = raw.txqlen;
    info.link_type = raw.link_type;
    if let Some(s) = raw.stats64.or(raw.stats) {
        let rx = s.rx.unwrap_or_default();
        let tx = s.tx.unwrap_or_default();
        info.stats = Some(LinkStats {
            rx_packets: rx.packets,
            rx_errors: rx.errors,
            rx_dropped: rx.dropped,
            rx_over_errors: rx.over_errors,
            tx_packets: tx.packets,
            tx_errors: tx.errors,
            tx_dropped: tx.dropped,
        });
    }
    let li = raw.linkinfo;
    info.kind = Some(match li.as_ref().and_then(|l| l.info_kind.as_deref()) {
        Some("can") => LinkKind::Can,
        Some("vcan") => LinkKind::Vcan,
        Some("vxcan") => LinkKind::Vxcan,
        Some(k) => LinkKind::Other(k.to_string()),
        None => LinkKind::Other("none".into()),
    });
    if let Some(li) = li {
        info.can_stats = li.info_xstats;
        if let Some(d) = li.info_data {
            info.ctrlmode = d.ctrlmode.unwrap_or_default();
            info.ctrlmode_supported = d.ctrlmode_supported;
            info.state = d.state.as_deref().map(CanState::parse);
            info.berr_counter = d.berr_counter;
            info.restart_ms = d.restart_ms;
            info.bitrate_bps = d
                .bittiming
                .as_ref()
                .map(|b| b.bitrate)
                .or(d.bittiming_bitrate);
            info.data_bitrate_bps = d
                .data_bittiming
                .as_ref()
                .map(|b| b.bitrate)
                .or(d.data_bittiming_bitrate);
            if let Some(sp) = d.bittiming.as_ref().and_then(|b| b.sample_point.as_ref()) {
                info.sample_point = Some(sp.value(name)?);
            }
            if let Some(sp) = d
                .data_bittiming
                .as_ref()
                .and_then(|b| b.sample_point.as_ref())
            {
                info.data_sample_point = Some(sp.value(name)?);
            }
            // An unconfigured controller reports 0 bit/s.
            info.bitrate_bps = info.bitrate_bps.filter(|&b| b > 0);
            info.data_bitrate_bps = info.data_bitrate_bps.filter(|&b| b > 0);
        }
    }
    Ok(info)
}

/// The `ip` program: `AMB_IP`, else `ip` on the PATH.
pub fn ip_program() -> String {
    std::env::var("AMB_IP")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "ip".to_string())
}

/// Read one interface with `ip -details -statistics -json link show dev NAME`. An
/// interface that does not exist is a [`LinkInfo`] with `exists: false`.
pub fn read_link(name: &str) -> Result<LinkInfo, LinkError> {
    let program = ip_program();
    let out = Command::new(&program)
        .args([
            "-details",
            "-statistics",
            "-json",
            "link",
            "show",
            "dev",
            name,
        ])
        .output()
        .map_err(|e| LinkError::NoIp {
            program: program.clone(),
            interface: name.to_string(),
            message: e.to_string(),
        })?;
    let stderr = String::from_utf8_lossy(&out.stderr).trim().to_string();
    if !out.status.success() {
        // iproute2: `Device "can9" does not exist.`; older: `Cannot find device "can9"`.
        if stderr.contains("does not exist") || stderr.contains("Cannot find device") {
            return Ok(LinkInfo::missing(name));
        }
        return Err(LinkError::Ip {
            program,
            interface: name.to_string(),
            status: out.status.to_string(),
            stderr,
        });
    }
    parse_ip_json(name, &String::from_utf8_lossy(&out.stdout))
}

// ------------------------------------------------------------------------- the check

/// How bad a finding is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The bus can carry the loop, but something is worth fixing.
    Warning,
    /// The controller refuses this bus.
    Error,
}

/// One thing found about an interface.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    pub interface: String,
    pub severity: Severity,
    /// Stable short name: `missing`, `not-can`, `down`, `classic-mtu`, `fd-off`,
    /// `no-bit-timing`, `bitrate`, `data-bitrate`, `bus-off`, `stopped`, `overload`,
    /// `error-state`, `berr-reporting-off`, `no-restart`, `txqueuelen`, `load-high`,
    /// `virtual`, `channels`.
    pub code: &'static str,
    pub message: String,
}

/// The load one interface carries.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InterfaceLoad {
    pub interface: String,
    /// Fraction of the bus time (1.0 = 100 %).
    pub load: f64,
    /// `interface`: at the interface's own bit rates; `profile`: at the `[bus]`
    /// profile's (vcan has none).
    pub rates: &'static str,
    pub nominal_bitrate_bps: f64,
    pub data_bitrate_bps: f64,
    /// Most frames one node queues on this interface in one cycle.
    pub burst_frames: u32,
}

/// The result of a bus check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    pub shape: &'static str,
    pub loop_rate_hz: f64,
    pub profile_channels: u8,
    pub interfaces: Vec<LinkInfo>,
    pub loads: Vec<InterfaceLoad>,
    pub findings: Vec<Finding>,
    /// No error finding: the controller would start.
    pub ok: bool,
}

impl CheckReport {
    pub fn errors(&self) -> impl Iterator<Item = &Finding> {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Error)
    }

    pub fn warnings(&self) -> impl Iterator<Item = &Finding> {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Warning)
    }

    /// The error findings as one line (why the controller refuses).
    pub fn refusal(&self) -> Option<String> {
        let e: Vec<String> = self
            .errors()
            .map(|f| format!("{}: {}", f.interface, f.message))
            .collect();
        (!e.is_empty()).then(|| e.join("; "))
    }

    /// Facts and findings, for a terminal.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for i in &self.interfaces {
            s += &i.describe();
            s.push('\n');
            if let Some(l) = self.loads.iter().find(|l| l.interface == i.name) {
                s += &format!(
                    "  load {:.1} % at {} rates ({:.0} kbit/s{}), burst {} frame(s) per node and cycle\n",
                    100.0 * l.load,
                    if l.rates == "interface" { "the interface's" } else { "the profile's" },
                    l.nominal_bitrate_bps / 1e3,
                    if self.shape == "fd" {
                        format!(" / {:.0} kbit/s", l.data_bitrate_bps / 1e3)
                    } else {
                        String::new()
                    },
                    l.burst_frames
                );
            }
        }
        for f in &self.findings {
            let sev = match f.severity {
                Severity::Error => "error",
                Severity::Warning => "warning",
            };
            s += &format!("{sev} {}: {} [{}]\n", f.interface, f.message, f.code);
        }
        let (e, w) = (self.errors().count(), self.warnings().count());
        s += &format!(
            "bus check: {e} error(s), {w} warning(s): {}\n",
            if self.ok {
                "the controller would start"
            } else {
                "the controller refuses this bus"
            }
        );
        s
    }
}

/// Most frames one node (the rig, the controller) queues on channel `ch` in one cycle.
fn burst_frames(rep: &load::LoadReport, ch: u8) -> u32 {
    let mut per_sender = [0u32; 2];
    for l in rep.lines.iter().filter(|l| l.channel == ch) {
        let sender = [
            &layout::SENSOR,
            &layout::COMMAND,
            &layout::AMP_STATUS,
            &layout::STATUS,
            &layout::BUS_HEALTH,
        ]
        .iter()
        .find(|m| m.name == l.message)
        .map_or(Sender::Controller, |m| m.sender);
        let parts = match rep.profile.shape {
            Shape::Fd => 1.0,
            Shape::Classic => (l.frames_per_s / rep.loop_rate_hz.max(1e-9)).max(0.0),
        };
        // A message sent at all in a cycle sends all its parts at once.
        let n = if l.frames_per_s > 0.0 {
            parts.ceil().max(1.0) as u32
        } else {
            0
        };
        per_sender[(sender == Sender::Rig) as usize] += n;
    }
    per_sender[0].max(per_sender[1])
}

/// Grade `links` (one or two interfaces: rig frames on the first, controller frames on
/// the second) against the rig's `[bus]` profile (its shape already the one the nodes
/// use) at `loop_rate_hz`.
pub fn check(
    links: &[LinkInfo],
    profile: &BusProfile,
    loop_rate_hz: f64,
) -> Result<CheckReport, CheckError> {
    if links.is_empty() || links.len() > 2 {
        return Err(CheckError::Interfaces(links.len()));
    }
    // A bad profile is bad input, whatever the interfaces are.
    load::report(profile, loop_rate_hz)?;
    let fd = profile.shape == Shape::Fd;
    let mut findings = Vec::new();
    let mut loads = Vec::new();
    let n = links.len() as u8;
    let mut push = |i: &LinkInfo, severity, code, message: String| {
        findings.push(Finding {
            interface: i.name.clone(),
            severity,
            code,
            message,
        })
    };
    for (k, i) in links.iter().enumerate() {
        use Severity::{Error, Warning};
        if !i.exists {
            push(
                i,
                Error,
                "missing",
                "the interface does not exist (`ip link show` lists those there are)".into(),
            );
            continue;
        }
        if i.link_type.as_deref().is_some_and(|t| t != "can") {
            push(
                i,
                Error,
                "not-can",
                format!(
                    "not a CAN interface (link type {})",
                    i.link_type.as_deref().unwrap_or("?")
                ),
            );
            continue;
        }
        if !i.up {
            push(
                i,
                Error,
                "down",
                format!("the interface is down (ip link set {} up)", i.name),
            );
        }
        if fd && i.mtu == Some(CLASSIC_MTU) {
            push(
                i,
                Error,
                "classic-mtu",
                format!(
                    "classic MTU {CLASSIC_MTU}: the profile sends CAN FD frames (MTU {FD_MTU}; {})",
                    if i.is_real_can() {
                        "`fd on` with a dbitrate"
                    } else {
                        "ip link set IF mtu 72"
                    }
                ),
            );
        }
        let real = i.is_real_can();
        if real {
            if fd && !i.has_ctrlmode("FD") && i.mtu != Some(CLASSIC_MTU) {
                push(
                    i,
                    Error,
                    "fd-off",
                    "CAN FD is off (ctrlmode without FD) where the profile sends CAN FD frames"
                        .into(),
                );
            }
            match i.bitrate_bps {
                None => push(
                    i,
                    Error,
                    "no-bit-timing",
                    "no bit rate set (ip link set IF type can bitrate …)".into(),
                ),
                Some(b) if (b as f64 - profile.nominal_bitrate).abs() > 0.5 => push(
                    i,
                    Error,
                    "bitrate",
                    format!(
                        "bitrate {b} bit/s, the profile's nominal_bitrate is {:.0} bit/s",
                        profile.nominal_bitrate
                    ),
                ),
                Some(_) => {}
            }
            if fd {
                match i.data_bitrate_bps {
                    None => push(
                        i,
                        Error,
                        "data-bitrate",
                        format!(
                            "no data bit rate set, the profile's data_bitrate is {:.0} bit/s",
                            profile.data_bitrate
                        ),
                    ),
                    Some(b) if (b as f64 - profile.data_bitrate).abs() > 0.5 => push(
                        i,
                        Error,
                        "data-bitrate",
                        format!(
                            "data bitrate {b} bit/s, the profile's data_bitrate is {:.0} bit/s",
                            profile.data_bitrate
                        ),
                    ),
                    Some(_) => {}
                }
            }
            match &i.state {
                Some(CanState::BusOff) => push(
                    i,
                    Error,
                    "bus-off",
                    format!(
                        "the controller is BUS-OFF (tx error counter {}); {}",
                        i.berr_counter.map_or("?".into(), |b| b.tx.to_string()),
                        if i.restart_ms.unwrap_or(0) == 0 {
                            "restart-ms is 0, so it stays off until `ip link set IF type can restart`"
                        } else {
                            "the kernel restarts it after restart-ms"
                        }
                    ),
                ),
                Some(CanState::Stopped) => push(
                    i,
                    Error,
                    "stopped",
                    "the controller is STOPPED (the interface is down)".into(),
                ),
                Some(s @ (CanState::ErrorPassive | CanState::ErrorWarning)) => push(
                    i,
                    Warning,
                    "error-state",
                    format!(
                        "the controller is {} (error counters tx {} rx {}): the bus has errors now",
                        s.as_str(),
                        i.berr_counter.map_or("?".into(), |b| b.tx.to_string()),
                        i.berr_counter.map_or("?".into(), |b| b.rx.to_string())
                    ),
                ),
                Some(s @ (CanState::Sleeping | CanState::Unknown(_))) => push(
                    i,
                    Warning,
                    "error-state",
                    format!("the controller's state is {}", s.as_str()),
                ),
                Some(CanState::ErrorActive) | None => {}
            }
            if !i.has_ctrlmode("BERR-REPORTING") {
                push(
                    i,
                    Warning,
                    "berr-reporting-off",
                    "berr-reporting is off: bus errors and the error counters reach the controller only with a state change (berr-reporting on)".into(),
                );
            }
            if i.restart_ms == Some(0) {
                push(
                    i,
                    Warning,
                    "no-restart",
                    "restart-ms is 0: no automatic recovery from bus-off (restart-ms 100)".into(),
                );
            }
        } else if i.kind.as_ref().is_some_and(LinkKind::is_virtual) {
            push(
                i,
                Warning,
                "virtual",
                format!(
                    "{}: no bit timing, so the load is checked against the [bus] profile only",
                    i.kind.as_ref().map_or("?", LinkKind::as_str)
                ),
            );
        }

        // The traffic this interface carries: with one interface everything, with two
        // the rig's frames on the first and the controller's on the second.
        let (nominal, data, rates) = match (real, i.bitrate_bps) {
            (true, Some(b)) => (
                b as f64,
                i.data_bitrate_bps
                    .map_or(profile.data_bitrate, |d| d as f64),
                "interface",
            ),
            _ => (profile.nominal_bitrate, profile.data_bitrate, "profile"),
        };
        let p = BusProfile {
            nominal_bitrate: nominal,
            data_bitrate: data,
            channels: n,
            ..profile.clone()
        };
        match load::report(&p, loop_rate_hz) {
            Ok(rep) => {
                let l = rep.channel_load[k];
                let burst = burst_frames(&rep, k as u8);
                loads.push(InterfaceLoad {
                    interface: i.name.clone(),
                    load: l,
                    rates,
                    nominal_bitrate_bps: nominal,
                    data_bitrate_bps: data,
                    burst_frames: burst,
                });
                let at = if rates == "interface" {
                    "at the interface's bit rates".to_string()
                } else {
                    "on a real bus at the profile's bit rates".to_string()
                };
                if l > 1.0 && rates == "interface" {
                    push(
                        i,
                        Error,
                        "overload",
                        format!(
                            "bus load {:.1} % {at} (worst-case stuffing): the loop's frames do not fit in its period",
                            100.0 * l
                        ),
                    );
                } else if l > LOAD_WARN {
                    push(
                        i,
                        Warning,
                        "load-high",
                        format!(
                            "bus load {:.1} % {at}, above {:.0} %: little room for retransmissions and error frames",
                            100.0 * l,
                            100.0 * LOAD_WARN
                        ),
                    );
                }
                if real {
                    if let Some(q) = i.txqueuelen {
                        if q < TXQUEUE_CYCLES * burst {
                            push(
                                i,
                                Warning,
                                "txqueuelen",
                                format!(
                                    "txqueuelen {q} holds less than {TXQUEUE_CYCLES} cycles of a node's burst ({burst} frames): a delayed bus fills the queue (ENOBUFS); ip link set {} txqueuelen {}",
                                    i.name,
                                    (TXQUEUE_CYCLES * burst).max(16)
                                ),
                            );
                        }
                    }
                }
            }
            Err(e) => push(
                i,
                Warning,
                "load-high",
                format!("the load at these bit rates cannot be computed: {e}"),
            ),
        }
    }
    if links.len() as u8 != profile.channels {
        let names: Vec<&str> = links.iter().map(|l| l.name.as_str()).collect();
        findings.push(Finding {
            interface: names.join("+"),
            severity: Severity::Warning,
            code: "channels",
            message: format!(
                "the [bus] profile has {} channel(s), the bus {} interface(s): the load is checked for the frames as they go ({})",
                profile.channels,
                links.len(),
                if links.len() == 1 {
                    "everything on one interface"
                } else {
                    "rig frames on the first, controller frames on the second"
                }
            ),
        });
    }
    let ok = !findings.iter().any(|f| f.severity == Severity::Error);
    Ok(CheckReport {
        shape: match profile.shape {
            Shape::Fd => "fd",
            Shape::Classic => "classic",
        },
        loop_rate_hz,
        profile_channels: profile.channels,
        interfaces: links.to_vec(),
        loads,
        findings,
        ok,
    })
}

/// Read `interfaces` with `ip` and [`check`] them.
pub fn check_bus(
    interfaces: &[String],
    profile: &BusProfile,
    loop_rate_hz: f64,
) -> Result<CheckReport, CheckError> {
    let links = interfaces
        .iter()
        .map(|i| read_link(i))
        .collect::<Result<Vec<_>, _>>()?;
    check(&links, profile, loop_rate_hz)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> &'static str {
        match name {
            "vcan-up" => include_str!("../../tests/fixtures/ip-link/vcan0-up.json"),
            "vcan-down" => include_str!("../../tests/fixtures/ip-link/vcan0-down.json"),
            "can-fd" => include_str!("../../tests/fixtures/ip-link/can0-fd.json"),
            "can-busoff" => include_str!("../../tests/fixtures/ip-link/can0-busoff.json"),
            "can-classic" => include_str!("../../tests/fixtures/ip-link/can1-classic.json"),
            _ => unreachable!(),
        }
    }

    fn parse(name: &str, ifname: &str) -> LinkInfo {
        parse_ip_json(ifname, fixture(name)).unwrap()
    }

    fn codes(r: &CheckReport, sev: Severity) -> Vec<&'static str> {
        r.findings
            .iter()
            .filter(|f| f.severity == sev)
            .map(|f| f.code)
            .collect()
    }

    const RATE: f64 = 10_000.0;

    #[test]
    fn vcan_up_has_no_bit_timing_and_is_checked_against_the_profile() {
        let v = parse("vcan-up", "vcan0");
        assert!(v.exists && v.up && v.carrier);
        assert_eq!(v.kind, Some(LinkKind::Vcan));
        assert_eq!(v.link_type.as_deref(), Some("can"));
        assert_eq!(v.mtu, Some(72));
        assert_eq!(v.txqueuelen, Some(1000));
        assert_eq!(v.bitrate_bps, None);
        assert_eq!(v.data_bitrate_bps, None);
        assert_eq!(v.state, None);
        assert_eq!(v.berr_counter, None);
        assert_eq!(v.restart_ms, None);
        assert_eq!(v.can_stats, None);
        let s = v.stats.unwrap();
        assert_eq!(
            (s.rx_packets, s.tx_packets, s.rx_over_errors),
            (1042, 1042, 0)
        );
        let mut v1 = v.clone();
        v1.name = "vcan1".into();
        let r = check(&[v, v1], &BusProfile::default(), RATE).unwrap();
        assert!(r.ok, "{}", r.text());
        // The default two-channel FD profile at 10 kHz: the loads of `amb bus load`,
        // 92.3 % and 81.8 % (above the 70 % warning).
        assert_eq!(
            codes(&r, Severity::Warning),
            ["virtual", "load-high", "virtual", "load-high"]
        );
        let want = load::load(&BusProfile::default(), RATE).unwrap();
        for (k, l) in r.loads.iter().enumerate() {
            assert_eq!(l.rates, "profile");
            assert_eq!(l.load, want.channel_load[k]);
            // FD: sensor + amp status from the rig; command, status and bus health
            // from the controller.
            assert_eq!(l.burst_frames, [2, 3][k]);
        }
    }

    #[test]
    fn vcan_down_is_an_error() {
        let v = parse("vcan-down", "vcan0");
        assert!(v.exists && !v.up && !v.carrier);
        assert_eq!(v.operstate.as_deref(), Some("DOWN"));
        let r = check(
            &[v],
            &BusProfile {
                channels: 1,
                ..BusProfile::default()
            },
            1000.0,
        )
        .unwrap();
        assert!(!r.ok);
        assert_eq!(codes(&r, Severity::Error), ["down"]);
        assert!(r
            .refusal()
            .unwrap()
            .contains("vcan0: the interface is down"));
    }

    #[test]
    fn real_can_fd_at_1_and_8_mbit() {
        let c = parse("can-fd", "can0");
        assert_eq!(c.kind, Some(LinkKind::Can));
        assert!(c.up && c.carrier);
        assert_eq!(c.mtu, Some(72));
        assert_eq!(c.txqueuelen, Some(10));
        assert_eq!(c.bitrate_bps, Some(1_000_000));
        assert_eq!(c.sample_point, Some(0.75));
        assert_eq!(c.data_bitrate_bps, Some(8_000_000));
        assert_eq!(c.data_sample_point, Some(0.8));
        assert_eq!(c.ctrlmode, ["BERR-REPORTING", "FD"]);
        assert!(c
            .ctrlmode_supported
            .as_ref()
            .unwrap()
            .contains(&"FD".to_string()));
        assert_eq!(c.restart_ms, Some(100));
        assert_eq!(c.state, Some(CanState::ErrorActive));
        assert_eq!(c.berr_counter, Some(BerrCounter { tx: 0, rx: 0 }));
        let x = c.can_stats.unwrap();
        assert_eq!((x.restarts, x.bus_error, x.arbitration_lost), (1, 3, 0));
        assert_eq!((x.error_warning, x.error_passive, x.bus_off), (2, 1, 1));
        let s = c.stats.unwrap();
        assert_eq!((s.rx_errors, s.rx_over_errors, s.tx_errors), (3, 0, 0));
        let mut c1 = c.clone();
        c1.name = "can1".into();
        let r = check(&[c, c1], &BusProfile::default(), RATE).unwrap();
        assert!(r.ok, "{}", r.text());
        assert_eq!(codes(&r, Severity::Warning), ["load-high", "load-high"]);
        assert!(r.loads.iter().all(|l| l.rates == "interface"));
        // The same rates as the profile: the same loads.
        let want = load::load(&BusProfile::default(), RATE).unwrap();
        assert_eq!(r.loads[1].load, want.channel_load[1]);
        // A profile at 500 k / 2 M: both rates differ, refused.
        let other = BusProfile {
            nominal_bitrate: 5e5,
            data_bitrate: 2e6,
            ..BusProfile::default()
        };
        let r = check(&[parse("can-fd", "can0")], &other, 2000.0).unwrap();
        assert_eq!(codes(&r, Severity::Error), ["bitrate", "data-bitrate"]);
    }

    #[test]
    fn one_fd_interface_at_10_khz_is_overloaded() {
        // Everything on one 1/8 Mbit/s bus: 172 % (README), over 100 % → refused.
        let r = check(&[parse("can-fd", "can0")], &BusProfile::default(), RATE).unwrap();
        assert_eq!(codes(&r, Severity::Error), ["overload"]);
        let l = r.loads[0].load;
        let one = load::report(
            &BusProfile {
                channels: 1,
                ..BusProfile::default()
            },
            RATE,
        )
        .unwrap();
        assert_eq!(l, one.channel_load[0]);
        assert!((1.6..1.8).contains(&l), "{l}");
        assert_eq!(codes(&r, Severity::Warning), ["channels"]);
        // 5 kHz on the same bus: 86 %, a warning only.
        let r = check(&[parse("can-fd", "can0")], &BusProfile::default(), 5000.0).unwrap();
        assert!(r.ok, "{}", r.text());
        assert_eq!(codes(&r, Severity::Warning), ["load-high", "channels"]);
        // The same one-interface bus as vcan: no bit rate, so no refusal.
        let r = check(&[parse("vcan-up", "vcan0")], &BusProfile::default(), RATE).unwrap();
        assert!(r.ok, "{}", r.text());
        assert_eq!(
            codes(&r, Severity::Warning),
            ["virtual", "load-high", "channels"]
        );
    }

    #[test]
    fn bus_off_is_refused() {
        let c = parse("can-busoff", "can0");
        assert_eq!(c.state, Some(CanState::BusOff));
        assert!(c.up && !c.carrier);
        assert_eq!(c.berr_counter, Some(BerrCounter { tx: 256, rx: 0 }));
        assert_eq!(c.restart_ms, Some(0));
        assert_eq!(c.can_stats.unwrap().bus_off, 1);
        assert_eq!(c.stats.unwrap().tx_errors, 41);
        let p = BusProfile {
            channels: 1,
            ..BusProfile::default()
        };
        let r = check(&[c], &p, 1000.0).unwrap();
        assert_eq!(codes(&r, Severity::Error), ["bus-off"]);
        assert_eq!(
            codes(&r, Severity::Warning),
            ["berr-reporting-off", "no-restart"]
        );
        assert!(r
            .refusal()
            .unwrap()
            .contains("BUS-OFF (tx error counter 256)"));
    }

    #[test]
    fn classic_only_at_500k() {
        let c = parse("can-classic", "can1");
        assert_eq!(c.mtu, Some(16));
        assert_eq!(c.bitrate_bps, Some(500_000));
        assert_eq!(c.sample_point, Some(0.875));
        assert_eq!(c.data_bitrate_bps, None);
        assert!(c.ctrlmode.is_empty());
        assert_eq!(c.restart_ms, Some(0));
        // Against the FD profile: classic MTU, and both bit rates wrong.
        let r = check(std::slice::from_ref(&c), &BusProfile::default(), 1000.0).unwrap();
        assert_eq!(
            codes(&r, Severity::Error),
            ["classic-mtu", "bitrate", "data-bitrate"]
        );
        // Against a classic 500 k profile at 200 Hz, the heartbeat (with the bus
        // health, 9 classic frames) every other cycle: carried, with warnings.
        let p = BusProfile {
            shape: Shape::Classic,
            nominal_bitrate: 5e5,
            channels: 1,
            status_rate_hz: 100.0,
            ..BusProfile::default()
        };
        let r = check(std::slice::from_ref(&c), &p, 200.0).unwrap();
        assert!(r.ok, "{}", r.text());
        let want = load::load(&p, 200.0).unwrap().channel_load[0];
        assert_eq!(r.loads[0].load, want);
        assert!((0.8..0.9).contains(&want), "{want}");
        // Classic: the sensor sample and the command go in several 8-byte parts; a
        // 10-frame queue holds less than two cycles of a node's burst.
        let burst = r.loads[0].burst_frames;
        let sensor_parts = layout::SENSOR.classic_parts() + layout::AMP_STATUS.classic_parts();
        let ctrl_parts = layout::COMMAND.classic_parts() + layout::STATUS.classic_parts();
        assert_eq!(burst as usize, sensor_parts.max(ctrl_parts));
        assert_eq!(
            codes(&r, Severity::Warning),
            [
                "berr-reporting-off",
                "no-restart",
                "load-high",
                "txqueuelen"
            ]
        );
        // 1 kHz on the 500 k classic bus does not fit.
        let r = check(&[c], &p, 1000.0).unwrap();
        assert_eq!(codes(&r, Severity::Error), ["overload"]);
    }

    #[test]
    fn missing_and_not_can() {
        let r = check(&[LinkInfo::missing("can9")], &BusProfile::default(), RATE).unwrap();
        assert_eq!(codes(&r, Severity::Error), ["missing"]);
        assert_eq!(
            r.refusal().unwrap(),
            "can9: the interface does not exist (`ip link show` lists those there are)"
        );
        let lo = r#"[{"ifindex":1,"ifname":"lo","flags":["LOOPBACK","UP","LOWER_UP"],"mtu":65536,"qdisc":"noqueue","operstate":"UNKNOWN","txqlen":1000,"link_type":"loopback"}]"#;
        let l = parse_ip_json("lo", lo).unwrap();
        assert_eq!(l.kind, Some(LinkKind::Other("none".into())));
        let r = check(&[l], &BusProfile::default(), RATE).unwrap();
        assert_eq!(codes(&r, Severity::Error), ["not-can"]);
    }

    #[test]
    fn older_iproute2_and_bad_json() {
        // Before 5.16 the sample point was a JSON number.
        let old = fixture("can-fd").replace("\"0.750\"", "0.750");
        assert_eq!(
            parse_ip_json("can0", &old).unwrap().sample_point,
            Some(0.75)
        );
        for bad in ["", "{}", "[]", "[{\"ifname\":\"can0\",\"mtu\":\"x\"}]"] {
            assert!(
                matches!(parse_ip_json("can0", bad), Err(LinkError::Json { .. })),
                "{bad}"
            );
        }
        let e =
            parse_ip_json("can0", &fixture("can-fd").replace("\"0.750\"", "\"x\"")).unwrap_err();
        assert!(e.to_string().contains("sample_point `x`"), "{e}");
    }
}
