//! SocketCAN: vcan or a real CAN (FD) interface, through the socketcan crate's raw FD
//! sockets (they carry classic and FD frames).
//!
//! Blocking, non-allocating I/O for the control loop: sockets are non-blocking and a
//! receive with a timeout waits in poll(2) on every socket of the bus. With two
//! interfaces (`vcan0+vcan1`) rig → controller frames (sensor samples, amplifier
//! status) go on the first and everything else on the second, as on a rig whose
//! sensor electronics and amplifiers sit on separate buses.

use crate::bus::{Bus, BusError};
use crate::frame::Frame;
use crate::layout::Sender;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, EmbeddedFrame, ExtendedId, Frame as _, Id,
    Socket, SocketOptions, StandardId,
};
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

/// A bus of one or two SocketCAN interfaces.
pub struct CanBus {
    sockets: heapless::Vec<CanFdSocket, 2>,
    name: String,
    next: usize,
    /// Frames on the bus that are not data frames (remote, error) and were skipped.
    pub skipped: u64,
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
            let _ = sockets.push(s);
        }
        Ok(CanBus {
            sockets,
            name,
            next: 0,
            skipped: 0,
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
                match self.sockets[i].read_frame() {
                    Ok(f) => {
                        if let Some(fr) = convert_in(&f) {
                            self.next = (i + 1) % n;
                            return Ok(Some(fr));
                        }
                        self.skipped += 1;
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

fn convert_in(f: &CanAnyFrame) -> Option<Frame> {
    match f {
        CanAnyFrame::Normal(d) => Frame::new(d.raw_id(), d.is_extended(), false, d.data()).ok(),
        CanAnyFrame::Fd(d) => Frame::new(d.raw_id(), d.is_extended(), true, d.data()).ok(),
        _ => None,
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
            // A full transmit queue (ENOBUFS) is a lost frame on a real bus too; the
            // receiver's E2E counter reports it.
            Err(e) if e.raw_os_error() == Some(libc::ENOBUFS) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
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
}
