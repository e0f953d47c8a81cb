//! SocketCAN: vcan or a real CAN (FD) interface, through the socketcan crate's raw FD
//! sockets (they carry classic and FD frames).
//!
//! Blocking, non-allocating I/O for the control loop: sockets are non-blocking and a
//! receive with a timeout waits in poll(2) on every socket of the bus. With two
//! interfaces (`vcan0+vcan1`) rig → controller frames (sensor samples, amplifier
//! status) go on the first and everything else on the second, as on a rig whose
//! sensor electronics and amplifiers sit on separate buses.
//!
//! Every socket also receives the kernel's error frames (`CAN_RAW_ERR_FILTER`, all
//! classes) and counts the frames its receive queue dropped (`SO_RXQ_OVFL`, read from
//! each `recvmsg`'s control message); a full transmit queue (`ENOBUFS`, `EAGAIN`) is
//! counted, never waited for. [`Bus::health`] gives each channel's state
//! ([`crate::bus_health::ChannelsHealth`]).

use crate::bus::{Bus, BusError};
use crate::bus_health::{BusHealth, ChannelsHealth, ErrorFrame, CAN_ERR_FLAG};
use crate::frame::Frame;
use crate::layout::Sender;
use socketcan::{
    CanDataFrame, CanFdFrame, CanFdSocket, EmbeddedFrame, ExtendedId, Id, Socket, SocketOptions,
    StandardId,
};
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

/// A bus of one or two SocketCAN interfaces.
pub struct CanBus {
    sockets: heapless::Vec<CanFdSocket, 2>,
    name: String,
    next: usize,
    /// Frames on the bus that are not data frames (remote frames) and were skipped.
    pub skipped: u64,
    /// Per channel: its health, and the last `SO_RXQ_OVFL` count (cumulative).
    /// (Boxed: it keeps the bus small beside the other transports.)
    health: Box<[BusHealth; 2]>,
    overflow_seen: [u32; 2],
    opened: Instant,
}

/// `SO_RXQ_OVFL` (linux/socket.h; not in every libc version).
const SO_RXQ_OVFL: libc::c_int = 40;
const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;
const CAN_MTU: usize = 16;
const CANFD_MTU: usize = 72;

/// One `recvmsg` of a raw CAN socket into `buf` (a `canfd_frame`), with the socket's
/// cumulative drop count when the kernel sends it. No allocation.
fn recv_raw(
    fd: std::os::fd::RawFd,
    buf: &mut [u8; CANFD_MTU],
) -> std::io::Result<(usize, Option<u32>)> {
    // u64 storage: aligned for cmsghdr.
    let mut ctrl = [0u64; 8];
    let mut iov = libc::iovec {
        iov_base: buf.as_mut_ptr().cast(),
        iov_len: buf.len(),
    };
    // SAFETY: zeroed msghdr is a valid "no name, no control" header; we set the fields.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctrl.as_mut_ptr().cast();
    msg.msg_controllen = std::mem::size_of_val(&ctrl) as _;
    // SAFETY: msg points to our stack buffers, valid for the call.
    let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let mut dropped = None;
    // SAFETY: the CMSG macros walk the control buffer the kernel filled (msg_controllen).
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(&msg);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == SO_RXQ_OVFL {
                dropped = Some(std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<u32>()));
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
    }
    Ok((n as usize, dropped))
}

/// What one raw read was.
enum Raw {
    Data(Frame),
    Error(ErrorFrame),
    Other,
}

/// A `can_frame` (16 bytes) or `canfd_frame` (72 bytes) as read.
fn parse_raw(buf: &[u8; CANFD_MTU], n: usize) -> Raw {
    let word = u32::from_ne_bytes([buf[0], buf[1], buf[2], buf[3]]);
    let len = buf[4] as usize;
    let fd = match n {
        CAN_MTU => false,
        CANFD_MTU => true,
        _ => return Raw::Other,
    };
    if word & CAN_ERR_FLAG != 0 {
        return Raw::Error(ErrorFrame::decode(word, &buf[8..8 + len.min(8)]));
    }
    if word & CAN_RTR_FLAG != 0 {
        return Raw::Other;
    }
    let extended = word & CAN_EFF_FLAG != 0;
    let id = if extended {
        word & 0x1FFF_FFFF
    } else {
        word & 0x7FF
    };
    let max = if fd { 64 } else { 8 };
    match Frame::new(id, extended, fd, &buf[8..8 + len.min(max)]) {
        Ok(f) => Raw::Data(f),
        Err(_) => Raw::Other,
    }
}

fn io<'a>(bus: &'a str, what: &'static str) -> impl FnOnce(std::io::Error) -> BusError + 'a {
    move |source| BusError::Io {
        bus: bus.to_string(),
        what,
        source,
    }
}

impl CanBus {
    pub fn open(interfaces: &[String]) -> Result<CanBus, BusError> {
        let name = interfaces.join("+");
        let mut sockets = heapless::Vec::new();
        for i in interfaces.iter().take(2) {
            let s = CanFdSocket::open(i).map_err(|e| {
                BusError::Setup(
                    format!(
                        "cannot open CAN interface `{i}`: {e} (does it exist? `ip link add dev {i} type vcan && ip link set {i} up`; on a kernel without CAN use shm:NAME)"
                    ),
                    name.clone(),
                )
            })?;
            s.set_nonblocking(true)
                .map_err(io(&name, "set non-blocking"))?;
            // Our own frames are not ours to receive (the default, made explicit).
            s.set_recv_own_msgs(false)
                .map_err(io(&name, "set recv_own_msgs"))?;
            // The kernel's error frames (bus errors, state changes, counters, restarts).
            s.set_error_filter_accept_all()
                .map_err(io(&name, "set the error filter"))?;
            let one: libc::c_int = 1;
            // SAFETY: a valid int option on our socket.
            let r = unsafe {
                libc::setsockopt(
                    s.as_raw_fd(),
                    libc::SOL_SOCKET,
                    SO_RXQ_OVFL,
                    (&one as *const libc::c_int).cast(),
                    std::mem::size_of::<libc::c_int>() as libc::socklen_t,
                )
            };
            if r != 0 {
                return Err(io(&name, "set SO_RXQ_OVFL")(std::io::Error::last_os_error()));
            }
            let _ = sockets.push(s);
        }
        Ok(CanBus {
            sockets,
            name,
            next: 0,
            skipped: 0,
            health: Box::new([BusHealth::default(); 2]),
            overflow_seen: [0; 2],
            opened: Instant::now(),
        })
    }

    /// The sockets' file descriptors (for readiness in [`super::aio`]).
    pub fn raw_fds(&self) -> heapless::Vec<std::os::fd::RawFd, 2> {
        self.sockets.iter().map(|s| s.as_raw_fd()).collect()
    }

    fn channel_of(&self, id: u32) -> usize {
        if self.sockets.len() < 2 {
            return 0;
        }
        match crate::codec::layout_of(id) {
            Some(l) if l.sender == Sender::Rig => 0,
            Some(_) => 1,
            None => 1,
        }
    }

    fn try_read(&mut self) -> Result<Option<Frame>, BusError> {
        let n = self.sockets.len();
        for k in 0..n {
            let i = (self.next + k) % n;
            loop {
                let mut buf = [0u8; CANFD_MTU];
                match recv_raw(self.sockets[i].as_raw_fd(), &mut buf) {
                    Ok((len, dropped)) => {
                        if let Some(d) = dropped {
                            let new = d.wrapping_sub(self.overflow_seen[i]);
                            self.health[i].rx_overruns += u64::from(new);
                            self.overflow_seen[i] = d;
                        }
                        match parse_raw(&buf, len) {
                            Raw::Data(fr) => {
                                self.next = (i + 1) % n;
                                return Ok(Some(fr));
                            }
                            Raw::Error(e) => {
                                let now = self.opened.elapsed();
                                self.health[i].on_error_frame(&e, now);
                            }
                            Raw::Other => self.skipped += 1,
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(e) => return Err(io(&self.name, "read")(e)),
                }
            }
        }
        Ok(None)
    }
}

fn hal_id(f: &Frame) -> Option<Id> {
    if f.extended {
        ExtendedId::new(f.id).map(Id::Extended)
    } else {
        StandardId::new(f.id as u16).map(Id::Standard)
    }
}

impl Bus for CanBus {
    fn send(&mut self, f: &Frame) -> Result<(), BusError> {
        let ch = self.channel_of(f.id);
        let id = hal_id(f)
            .ok_or_else(|| BusError::Setup(format!("bad id {:#x}", f.id), self.name.clone()))?;
        let r = if f.fd {
            let mut fr = CanFdFrame::new(id, f.data())
                .ok_or_else(|| BusError::Setup("bad FD frame".into(), self.name.clone()))?;
            fr.set_brs(true);
            self.sockets[ch].write_frame(&fr)
        } else {
            let fr = CanDataFrame::new(id, f.data())
                .ok_or_else(|| BusError::Setup("bad frame".into(), self.name.clone()))?;
            self.sockets[ch].write_frame(&fr)
        };
        match r {
            Ok(()) => Ok(()),
            // A full transmit queue (ENOBUFS) is a lost frame on a real bus too: counted
            // (the health), never waited for; the receiver's E2E counter reports it.
            Err(e)
                if e.raw_os_error() == Some(libc::ENOBUFS)
                    || e.kind() == std::io::ErrorKind::WouldBlock =>
            {
                self.health[ch].tx_queue_full += 1;
                Ok(())
            }
            Err(e) => Err(io(&self.name, "write")(e)),
        }
    }

    fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<Frame>, BusError> {
        let deadline = timeout.map(|t| Instant::now() + t);
        // Poll the non-blocking sockets (spin, then yield) before sleeping in poll(2):
        // a lockstep answer comes within microseconds, and a wake-up from poll costs
        // far more than that (hundreds of µs in an emulated guest).
        let mut spins = 0u32;
        loop {
            if let Some(f) = self.try_read()? {
                return Ok(Some(f));
            }
            let Some(d) = deadline else {
                return Ok(None);
            };
            let now = Instant::now();
            if now >= d {
                return Ok(None);
            }
            spins = spins.saturating_add(1);
            if spins < 64 {
                std::hint::spin_loop();
                continue;
            }
            if spins < 4000 {
                std::thread::yield_now();
                continue;
            }
            let ms = (d - now).as_micros().div_ceil(1000).min(i32::MAX as u128) as i32;
            let mut fds: [libc::pollfd; 2] = [libc::pollfd {
                fd: -1,
                events: 0,
                revents: 0,
            }; 2];
            for (k, s) in self.sockets.iter().enumerate() {
                fds[k].fd = s.as_raw_fd();
                fds[k].events = libc::POLLIN;
            }
            // SAFETY: fds points to `len` initialised pollfd structs on our stack.
            let r = unsafe { libc::poll(fds.as_mut_ptr(), self.sockets.len() as libc::nfds_t, ms) };
            if r < 0 {
                let e = std::io::Error::last_os_error();
                if e.kind() != std::io::ErrorKind::Interrupted {
                    return Err(io(&self.name, "poll")(e));
                }
            }
        }
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn health(&self) -> Option<ChannelsHealth> {
        let n = self.sockets.len().min(self.health.len());
        Some(ChannelsHealth::of(&self.health[..n]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(word: u32, data: &[u8], n: usize) -> [u8; CANFD_MTU] {
        let mut b = [0u8; CANFD_MTU];
        b[..4].copy_from_slice(&word.to_ne_bytes());
        b[4] = data.len() as u8;
        b[8..8 + data.len()].copy_from_slice(data);
        let _ = n;
        b
    }

    #[test]
    fn raw_frames_parse_as_the_kernel_lays_them_out() {
        let b = raw(0x123, &[1, 2, 3], CAN_MTU);
        let Raw::Data(f) = parse_raw(&b, CAN_MTU) else {
            panic!("a data frame")
        };
        assert_eq!(
            (f.id, f.extended, f.fd, f.data()),
            (0x123, false, false, &[1u8, 2, 3][..])
        );
        let b = raw(CAN_EFF_FLAG | 0x1ABC_DEF0, &[7; 12], CANFD_MTU);
        let Raw::Data(f) = parse_raw(&b, CANFD_MTU) else {
            panic!("an FD frame")
        };
        assert_eq!(
            (f.id, f.extended, f.fd, f.data().len()),
            (0x1ABC_DEF0, true, true, 12)
        );
        let b = raw(
            CAN_ERR_FLAG | 0x204,
            &[0, 0x10, 0, 0, 0, 0, 0, 128],
            CAN_MTU,
        );
        let Raw::Error(e) = parse_raw(&b, CAN_MTU) else {
            panic!("an error frame")
        };
        assert_eq!(e.counters, Some((0, 128)));
        assert!(matches!(
            parse_raw(&raw(CAN_RTR_FLAG | 5, &[], CAN_MTU), CAN_MTU),
            Raw::Other
        ));
        // A length byte beyond the frame's kind is cut, never read past the buffer.
        let mut b = raw(0x10, &[], CAN_MTU);
        b[4] = 200;
        assert!(matches!(parse_raw(&b, CAN_MTU), Raw::Data(_) | Raw::Other));
        assert!(matches!(parse_raw(&b, 3), Raw::Other));
    }
}
