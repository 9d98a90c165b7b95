//! [`CanRig`]: the SocketCAN backend behind [`Rig`] (docs/can.md).
//!
//! Per cycle: `read` drains every pending frame without blocking (kernel receive timestamps via
//! SO_TIMESTAMPNS), decodes the mapped ones and returns the sample with per-signal staleness; `write`
//! sends the command frame and then, with `sync` on, the SYNC frame, so a node samples right after the
//! command it will be held at and its answer waits in the socket for the next `read` (the lockstep
//! call order: read, decide, write). Error frames, bus-off and a vanished interface are [`HalError`]s.
//! Neither call allocates: the layout, the frames and the error strings are built in [`CanRig::new`].
//!
//! An interface that is deleted (ENODEV on read, ENXIO on write: the socket's binding died with it)
//! leaves the socket useless even when an interface of the same name comes back. The backend then
//! reports a HAL error every cycle and, from `read`, tries to open and bind a new socket by name at
//! most every [`REOPEN_INTERVAL_NS`]; [`CanRig::take_reopened`] says when that worked.

use std::io::ErrorKind;
use std::time::SystemTime;

use socketcan::{
    CanDataFrame, CanFrame, CanSocket, EmbeddedFrame, ExtendedId, Frame, Id, Socket, SocketOptions, StandardId,
};

use super::config::CanConfig;
use super::layout::{CanConfigError, CanLayout};
use super::receiver::Receiver;
use crate::{Command, HalError, Rig, Sample};

/// Most frames one `read` takes in, so a flooded bus cannot hold the RT thread.
pub const MAX_FRAMES_PER_READ: usize = 1024;

/// How often a vanished interface is looked for again, ns. An attempt is done on the RT thread
/// inside `read`: if_nametoindex (a socket, an ioctl, a close) while the interface is absent, plus
/// socket, bind, four socket options and a drain when it is back; a few syscalls and no allocation,
/// bounded and rare enough not to disturb the cycle (a side thread would add a hand-over for nothing).
pub const REOPEN_INTERVAL_NS: u64 = 200_000_000;

// linux/can/error.h: classes in the error frame's id word.
const CAN_ERR_TX_TIMEOUT: u32 = 0x001;
const CAN_ERR_LOSTARB: u32 = 0x002;
const CAN_ERR_CRTL: u32 = 0x004;
const CAN_ERR_PROT: u32 = 0x008;
const CAN_ERR_TRX: u32 = 0x010;
const CAN_ERR_ACK: u32 = 0x020;
const CAN_ERR_BUSOFF: u32 = 0x040;
const CAN_ERR_BUSERROR: u32 = 0x080;
const CAN_ERR_RESTARTED: u32 = 0x100;

/// The error classes that make a cycle's data untrustworthy (arbitration loss is normal on a busy bus).
const FATAL_ERRORS: u32 =
    CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_PROT | CAN_ERR_TRX | CAN_ERR_ACK | CAN_ERR_BUSOFF | CAN_ERR_BUSERROR;

/// What a CAN error frame means, for the event log.
pub fn error_class(bits: u32) -> &'static str {
    if bits & CAN_ERR_BUSOFF != 0 {
        "bus-off (error frame): the controller left the bus; check wiring, termination and bitrate, then restart the interface"
    } else if bits & CAN_ERR_ACK != 0 {
        "no acknowledge (error frame): no other node is on the bus or it runs another bitrate"
    } else if bits & CAN_ERR_TX_TIMEOUT != 0 {
        "transmit timeout (error frame): the bus is blocked"
    } else if bits & CAN_ERR_CRTL != 0 {
        "controller problem (error frame): receive overflow or error-passive/warning state"
    } else if bits & CAN_ERR_PROT != 0 {
        "protocol violation (error frame): bit, stuff or form errors on the bus"
    } else if bits & CAN_ERR_TRX != 0 {
        "transceiver problem (error frame): check CAN_H/CAN_L wiring"
    } else if bits & CAN_ERR_BUSERROR != 0 {
        "bus error (error frame)"
    } else if bits & CAN_ERR_LOSTARB != 0 {
        "lost arbitration (error frame)"
    } else {
        "error frame"
    }
}

/// Counts of what went wrong, for `rig can-check` and the run summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CanCounters {
    /// Frames of mapped messages taken in (wrong-DLC frames not included).
    pub frames: u64,
    /// Frames of mapped ids dropped because their DLC was not the DBC's.
    pub bad_dlc: u64,
    /// Frames of ids no mapped message has (ignored).
    pub unknown_frames: u64,
    /// Distinct such ids (at most [`super::receiver::UNKNOWN_IDS`] are remembered).
    pub unknown_ids: u64,
    /// Counter jumps (frames lost) over the mapped messages.
    pub counter_gaps: u64,
    /// Error frames received.
    pub error_frames: u64,
    /// Of which bus-off.
    pub bus_off: u64,
    /// Reads that hit [`MAX_FRAMES_PER_READ`].
    pub read_limit_hits: u64,
    /// Command or SYNC frames the kernel refused (queue full, interface down or gone).
    pub tx_refused: u64,
    /// Times the interface vanished (ENODEV / ENXIO) and the socket had to be replaced.
    pub vanished: u64,
    /// Times a new socket was bound after the interface came back.
    pub reopened: u64,
    /// Attempts to open it again that found no such interface.
    pub reopen_failures: u64,
    /// Frames that came without a kernel timestamp (time of the read used).
    pub no_timestamp: u64,
}

/// The SocketCAN backend.
pub struct CanRig {
    cfg: CanConfig,
    iface: &'static str,
    rx: Receiver,
    socket: Option<CanSocket>,
    sync: Option<CanFrame>,
    cmd_id: Id,
    cmd_dlc: usize,
    /// Latched by a bus-off error frame until the controller reports a restart.
    bus_off: bool,
    counters: CanCounters,
    /// The interface name, NUL-terminated, for if_nametoindex when reopening (built once).
    iface_c: std::ffi::CString,
    /// Monotonic time the interface was found gone, while it is.
    gone_since_ns: Option<u64>,
    /// Monotonic time of the next reopen attempt.
    next_reopen_ns: u64,
    /// Reopen attempts in the current episode.
    attempts: u32,
    /// A reopen succeeded and was not yet taken: (attempts, ms gone).
    reopened: Option<(u32, u64)>,
}

impl std::fmt::Debug for CanRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CanRig({}, open: {})", self.iface, self.socket.is_some())
    }
}

fn can_id(id: u32, extended: bool) -> Option<Id> {
    if extended {
        ExtendedId::new(id).map(Id::Extended)
    } else {
        StandardId::new(id as u16).map(Id::Standard)
    }
}

/// Now, ns since the UNIX epoch (the clock SO_TIMESTAMPNS uses).
pub fn realtime_ns() -> u64 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// Now on CLOCK_MONOTONIC, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec it is given; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

impl CanRig {
    /// Compile `cfg` against the DBC (read from `cfg.dbc`); opens nothing.
    pub fn new(cfg: &CanConfig) -> Result<CanRig, CanConfigError> {
        let dbc = super::layout::load_dbc(&cfg.dbc)?;
        let layout = CanLayout::new(cfg, &dbc)?;
        Self::with_layout(cfg, layout)
    }

    /// Build from an already compiled layout.
    pub fn with_layout(cfg: &CanConfig, layout: CanLayout) -> Result<CanRig, CanConfigError> {
        let sync = if cfg.sync {
            let id = can_id(cfg.sync_id, false).ok_or_else(|| CanConfigError::Mapping {
                field: "can.sync_id".into(),
                value: cfg.sync_id.to_string(),
                reason: "must be an 11-bit identifier".into(),
            })?;
            Some(CanFrame::Data(CanDataFrame::new(id, &[]).expect("an empty frame always fits")))
        } else {
            None
        };
        let cmd_id = can_id(layout.tx.id, layout.tx.extended).ok_or_else(|| CanConfigError::Mapping {
            field: "can.command.message".into(),
            value: layout.tx.name.clone(),
            reason: format!("its id {:#x} is not a valid CAN identifier; fix the DBC", layout.tx.id),
        })?;
        // The device name lives as long as the process: HalError carries &'static str.
        let iface: &'static str = Box::leak(cfg.interface.clone().into_boxed_str());
        let iface_c = std::ffi::CString::new(iface).map_err(|_| CanConfigError::Mapping {
            field: "can.interface".into(),
            value: iface.into(),
            reason: "an interface name has no NUL bytes".into(),
        })?;
        Ok(CanRig {
            cfg: cfg.clone(),
            iface,
            cmd_dlc: layout.tx.dlc as usize,
            rx: Receiver::new(layout),
            socket: None,
            sync,
            cmd_id,
            bus_off: false,
            counters: CanCounters::default(),
            iface_c,
            gone_since_ns: None,
            next_reopen_ns: 0,
            attempts: 0,
            reopened: None,
        })
    }

    /// Open and bind the socket: non-blocking, kernel receive timestamps, every error class reported,
    /// our own frames not looped back. With `sync` on, the first SYNC goes out so the first read has data.
    pub fn open(&mut self) -> Result<(), HalError> {
        let sock = self.bind_socket()?;
        self.socket = Some(sock);
        if self.sync.is_some() {
            self.send_sync()?;
        }
        Ok(())
    }

    /// A socket bound to the interface of our name (its index looked up now), set up, queue drained.
    /// Allocates nothing (the name's C string is built in `new`).
    fn bind_socket(&self) -> Result<CanSocket, HalError> {
        let iface = self.iface;
        // SAFETY: iface_c is a valid NUL-terminated string that outlives the call.
        let index = unsafe { libc::if_nametoindex(self.iface_c.as_ptr()) };
        if index == 0 {
            return Err(open_error(iface, &std::io::Error::from_raw_os_error(libc::ENODEV)));
        }
        let sock = CanSocket::open_iface(index).map_err(|e| open_error(iface, &e))?;
        let setup = |r: std::io::Result<()>, op: &'static str| {
            r.map_err(|e| HalError::Os { op, errno: e.raw_os_error().unwrap_or(0) })
        };
        setup(sock.set_nonblocking(true), "CAN set_nonblocking")?;
        setup(sock.set_recv_timestamp(true), "CAN setsockopt SO_TIMESTAMPNS")?;
        setup(sock.set_error_filter_accept_all(), "CAN setsockopt CAN_RAW_ERR_FILTER")?;
        setup(sock.set_recv_own_msgs(false), "CAN setsockopt CAN_RAW_RECV_OWN_MSGS")?;
        // Start from an empty queue: frames from before the run say nothing about now.
        while sock.read_frame().is_ok() {}
        Ok(sock)
    }

    /// The interface vanished (ENODEV or ENXIO): the socket is dead; look for the interface
    /// again from the next read on.
    fn vanished(&mut self, now_ns: u64) {
        if self.gone_since_ns.is_none() {
            self.gone_since_ns = Some(now_ns);
            self.next_reopen_ns = now_ns;
            self.attempts = 0;
            self.counters.vanished += 1;
            self.bus_off = false;
        }
    }

    /// While the interface is gone: at most every [`REOPEN_INTERVAL_NS`], bind a new socket by name.
    /// Ok when it is back (the old socket replaced, SYNC sent), else the HAL error of a gone interface.
    fn try_reopen(&mut self) -> Result<(), HalError> {
        let Some(since) = self.gone_since_ns else { return Ok(()) };
        let gone = HalError::Device { device: self.iface, reason: GONE };
        let now = monotonic_ns();
        if now < self.next_reopen_ns {
            return Err(gone);
        }
        self.next_reopen_ns = now + REOPEN_INTERVAL_NS;
        self.attempts += 1;
        match self.bind_socket() {
            Ok(sock) => {
                // Dropping the dead socket closes it: one close(2), no allocation.
                self.socket = Some(sock);
                self.gone_since_ns = None;
                self.counters.reopened += 1;
                self.reopened = Some((self.attempts, (now - since) / 1_000_000));
                if self.sync.is_some() {
                    // The node samples on the next SYNC; that this one went out is what matters.
                    let _ = self.send_sync();
                }
                Ok(())
            }
            Err(_) => {
                self.counters.reopen_failures += 1;
                Err(gone)
            }
        }
    }

    /// After the interface vanished and a new socket was bound to it again: `Some((attempts, ms
    /// the interface was gone))`, once.
    pub fn take_reopened(&mut self) -> Option<(u32, u64)> {
        self.reopened.take()
    }

    /// True while the interface is gone (the socket waits to be replaced).
    pub fn is_gone(&self) -> bool {
        self.gone_since_ns.is_some()
    }

    /// True once [`CanRig::open`] succeeded.
    pub fn is_open(&self) -> bool {
        self.socket.is_some()
    }

    /// The config it was built from.
    pub fn config(&self) -> &CanConfig {
        &self.cfg
    }

    /// The receive side: states per message, latency, unknown ids.
    pub fn receiver(&self) -> &Receiver {
        &self.rx
    }

    /// Error counts, the receive side's included.
    pub fn counters(&self) -> CanCounters {
        let st = self.rx.states();
        CanCounters {
            frames: st.iter().map(|m| m.frames).sum(),
            bad_dlc: st.iter().map(|m| m.bad_dlc).sum(),
            unknown_frames: self.rx.unknown_frames(),
            unknown_ids: self.rx.unknown_ids().count() as u64,
            counter_gaps: st.iter().map(|m| m.counter_gaps).sum(),
            ..self.counters
        }
    }

    /// The interface name.
    pub fn interface(&self) -> &'static str {
        self.iface
    }

    /// Send the SYNC frame alone (nothing without `sync`): what `rig can-check` does each period.
    pub fn send_sync(&mut self) -> Result<(), HalError> {
        let (Some(sock), Some(f)) = (self.socket.as_ref(), self.sync.as_ref()) else { return Ok(()) };
        let t = realtime_ns();
        match sock.write_frame(f) {
            Ok(()) => {
                self.rx.sync_sent(t);
                Ok(())
            }
            Err(e) => {
                self.counters.tx_refused += 1;
                if is_vanished(&e) {
                    self.vanished(monotonic_ns());
                }
                Err(io_error(self.iface, "CAN write (SYNC)", &e))
            }
        }
    }

    /// Take in what is pending. Returns the first fatal error frame's meaning, if any.
    fn drain(&mut self) -> Result<Option<&'static str>, HalError> {
        let iface = self.iface;
        let Some(sock) = self.socket.as_ref() else {
            return Err(HalError::Device { device: iface, reason: "not open (Backend::open was not called)" });
        };
        let mut fault = None;
        for n in 0.. {
            if n == MAX_FRAMES_PER_READ {
                self.counters.read_limit_hits += 1;
                break;
            }
            match sock.read_frame_with_timestamps() {
                Ok((frame, ts)) => {
                    let rx_ns = match ts.socket {
                        Some(t) => t.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64),
                        None => {
                            self.counters.no_timestamp += 1;
                            realtime_ns()
                        }
                    };
                    match frame {
                        CanFrame::Data(d) => self.rx.on_frame(d.raw_id(), d.is_extended(), d.data(), rx_ns),
                        CanFrame::Remote(_) => {}
                        CanFrame::Error(e) => {
                            let bits = e.error_bits();
                            self.counters.error_frames += 1;
                            if bits & CAN_ERR_BUSOFF != 0 {
                                self.counters.bus_off += 1;
                                self.bus_off = true;
                            }
                            if bits & CAN_ERR_RESTARTED != 0 {
                                self.bus_off = false;
                            }
                            if bits & FATAL_ERRORS != 0 {
                                fault.get_or_insert(error_class(bits));
                            }
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => {
                    if is_vanished(&e) {
                        self.vanished(monotonic_ns());
                    }
                    return Err(io_error(iface, "CAN recvmsg", &e));
                }
            }
        }
        Ok(fault)
    }
}

/// The reason of the HAL error while the interface is gone.
const GONE: &str = "the interface is gone (deleted or unplugged: ENODEV/ENXIO); looking for it by name every 200 ms: \
                    check the adapter and `ip link`";

/// ENODEV (the binding died with the interface: reads) or ENXIO (no interface of that index: writes).
fn is_vanished(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::ENODEV) | Some(libc::ENXIO))
}

fn open_error(iface: &'static str, e: &std::io::Error) -> HalError {
    match e.raw_os_error() {
        Some(libc::ENODEV) | Some(libc::ENXIO) => HalError::Device {
            device: iface,
            reason: "no such network interface: check can.interface and `ip link show` (vcan: `ip link add dev vcan0 type vcan`)",
        },
        Some(libc::EAFNOSUPPORT) | Some(libc::EPROTONOSUPPORT) => HalError::Device {
            device: iface,
            reason: "the kernel has no AF_CAN raw sockets: load the can and can-raw modules (modprobe can-raw)",
        },
        Some(errno) => HalError::Os { op: "CAN socket open/bind", errno },
        None => HalError::Device { device: iface, reason: "cannot open the CAN socket" },
    }
}

fn io_error(iface: &'static str, op: &'static str, e: &std::io::Error) -> HalError {
    match e.raw_os_error() {
        Some(libc::ENODEV) | Some(libc::ENXIO) => HalError::Device { device: iface, reason: GONE },
        Some(libc::ENETDOWN) => HalError::Device {
            device: iface,
            reason:
                "the interface is down (ENETDOWN: set down, or bus-off without restart-ms): `ip link set <iface> up`",
        },
        Some(libc::ENOBUFS) | Some(libc::EAGAIN) => {
            HalError::Device { device: iface, reason: "transmit queue full (ENOBUFS): the bus does not take frames" }
        }
        Some(errno) => HalError::Os { op, errno },
        None => HalError::Device { device: iface, reason: "socket error without errno" },
    }
}

impl Rig for CanRig {
    fn read(&mut self) -> Result<Sample, HalError> {
        self.try_reopen()?;
        let fault = self.drain()?;
        if self.bus_off {
            return Err(HalError::Device { device: self.iface, reason: error_class(CAN_ERR_BUSOFF) });
        }
        if let Some(reason) = fault {
            return Err(HalError::Device { device: self.iface, reason });
        }
        let real = realtime_ns();
        let mono = monotonic_ns();
        Ok(self.rx.sample(real, mono as i64 - real as i64))
    }

    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        let iface = self.iface;
        if self.is_gone() {
            return Err(HalError::Device { device: iface, reason: GONE });
        }
        let Some(sock) = self.socket.as_ref() else {
            return Err(HalError::Device { device: iface, reason: "not open (Backend::open was not called)" });
        };
        let tx = &self.rx.layout().tx;
        let mut data = [0u8; 8];
        let current = if cmd.current.is_finite() { cmd.current } else { 0.0 };
        tx.current.encode_si(current, &mut data);
        if let (Some(s), Some(y)) = (&tx.shaker, cmd.shaker) {
            s.encode_si(y, &mut data);
        }
        let frame =
            CanDataFrame::new(self.cmd_id, &data[..self.cmd_dlc]).ok_or(HalError::BadCommand("command frame"))?;
        if let Err(e) = sock.write_frame(&frame) {
            self.counters.tx_refused += 1;
            if is_vanished(&e) {
                self.vanished(monotonic_ns());
            }
            return Err(io_error(iface, "CAN write (command)", &e));
        }
        self.send_sync()
    }

    fn period_ns(&self) -> u64 {
        self.cfg.period_ns
    }
}
