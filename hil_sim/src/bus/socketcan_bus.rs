//! Linux SocketCAN (`vcan0`, `can0`) through the `socketcan` crate: a raw
//! CAN socket bound to one interface.
//!
//! What it does with frames that are not headway frames, as documented for
//! [`CanBus`]:
//! - **remote (RTR) and extended-identifier frames** from other nodes are
//!   skipped: [`SocketCanBus::recv`] goes on waiting for a standard data
//!   frame until its timeout, and counts them ([`SocketCanBus::skipped`]);
//! - **error frames** are never delivered: the socket's error mask stays 0
//!   (the kernel's default), so the kernel sends it none (the test checks
//!   that an error frame put on the bus does not come out);
//! - **CAN FD frames** are not delivered either (a classic `CanSocket`
//!   does not enable `CAN_RAW_FD_FRAMES`).
//!
//! [`CanBus::set_acceptance_filter`] installs kernel filters
//! (`CAN_RAW_FILTER`, one per identifier, standard data frames only), so a
//! node sees only the identifiers it reads: the native ECU takes only its
//! inputs, as the QEMU bridge's acceptance filter does.
//!
//! A kernel without the CAN protocol family (`AF_CAN`) fails to create the
//! socket with `EAFNOSUPPORT` (errno 97); [`SocketCanBus::open`] names that
//! case ([`is_af_can_unsupported`]) so tests can say why they did not run.
//! A real adapter's transmit queue can fill (`ENOBUFS`); [`CanBus::send`]
//! retries for [`SEND_RETRY_MS`] and then fails naming the interface.
//!
//! ```no_run
//! use headway_hil::bus::{socketcan_bus::SocketCanBus, CanBus};
//! let mut bus = SocketCanBus::open("vcan0")?;
//! bus.send(&headway_firmware::wire::CanFrame::try_new(0x110, &[0; 8]).unwrap())?;
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use headway_firmware::wire::CanFrame;
use socketcan::id::{CAN_EFF_FLAG, CAN_RTR_FLAG, CAN_SFF_MASK};
use socketcan::{CanFilter, CanSocket, EmbeddedFrame, Socket, SocketOptions, StandardId};

use crate::bus::CanBus;

/// `EAFNOSUPPORT` on Linux: the kernel has no `AF_CAN`.
pub const EAFNOSUPPORT: i32 = 97;
/// `ENOBUFS` on Linux: the interface's transmit queue is full.
pub const ENOBUFS: i32 = 105;
/// How long [`CanBus::send`] retries a full transmit queue, ms.
pub const SEND_RETRY_MS: u64 = 200;

/// Whether an error from [`SocketCanBus::open`] means the kernel has no
/// CAN protocol family (a kernel limit, not a configuration error).
pub fn is_af_can_unsupported(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        e.downcast_ref::<std::io::Error>()
            .and_then(std::io::Error::raw_os_error)
            == Some(EAFNOSUPPORT)
    })
}

/// A raw CAN socket bound to one interface.
pub struct SocketCanBus {
    socket: CanSocket,
    iface: String,
    skipped: u64,
}

impl SocketCanBus {
    /// Open `iface`. On a kernel without `AF_CAN` the error says so.
    pub fn open(iface: &str) -> Result<Self> {
        // The interface lookup runs before the socket exists, so a missing
        // interface would hide a missing AF_CAN: probe the family first
        // (interface index 0 binds to every CAN interface).
        if let Err(e) = CanSocket::open_iface(0) {
            if e.raw_os_error() == Some(EAFNOSUPPORT) {
                return Err(anyhow::Error::new(e).context(format!(
                    "SocketCAN {iface}: this kernel has no AF_CAN protocol family (EAFNOSUPPORT, errno 97)"
                )));
            }
        }
        match CanSocket::open(iface) {
            Ok(socket) => Ok(Self {
                socket,
                iface: iface.into(),
                skipped: 0,
            }),
            Err(e) if e.raw_os_error() == Some(EAFNOSUPPORT) => Err(anyhow::Error::new(e).context(
                format!("SocketCAN {iface}: this kernel has no AF_CAN protocol family (EAFNOSUPPORT, errno 97)"),
            )),
            Err(e) => Err(anyhow::Error::new(e).context(format!(
                "open SocketCAN interface {iface} (is it up? `ip link show {iface}`)"
            ))),
        }
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// Remote and extended-identifier frames skipped by [`CanBus::recv`] so far.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Ask for a receive buffer of `bytes` (`SO_RCVBUF`; the kernel caps it
    /// at `net.core.rmem_max`), for a node that must not lose frames while
    /// busy, such as a logger.
    pub fn set_recv_buffer(&mut self, bytes: usize) -> Result<()> {
        self.socket
            .as_raw_socket()
            .set_recv_buffer_size(bytes)
            .with_context(|| format!("SocketCAN {}: SO_RCVBUF {bytes}", self.iface))
    }
}

/// A kernel filter passing standard data frames with identifier `id` only
/// (the mask covers the extended and remote flags too).
fn data_filter(id: u16) -> CanFilter {
    CanFilter::new(
        u32::from(id) & CAN_SFF_MASK,
        CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG,
    )
}

impl CanBus for SocketCanBus {
    fn send(&mut self, frame: &CanFrame) -> Result<()> {
        let id = StandardId::new(frame.raw_id()).context("11-bit identifier")?;
        let f = socketcan::CanFrame::new(id, frame.data()).context("SocketCAN frame")?;
        let give_up = Instant::now() + Duration::from_millis(SEND_RETRY_MS);
        loop {
            match self.socket.write_frame(&f) {
                Ok(()) => return Ok(()),
                Err(e) if e.raw_os_error() == Some(ENOBUFS) && Instant::now() < give_up => {
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(e) if e.raw_os_error() == Some(ENOBUFS) => {
                    bail!(
                        "write to SocketCAN {}: transmit queue full for {SEND_RETRY_MS} ms (ENOBUFS; \
                         is the bus up with other nodes acknowledging? a longer queue: \
                         `ip link set {} txqueuelen 1000`)",
                        self.iface,
                        self.iface
                    )
                }
                Err(e) => {
                    return Err(e).with_context(|| format!("write to SocketCAN {}", self.iface))
                }
            }
        }
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.socket.read_frame_timeout(left) {
                Ok(socketcan::CanFrame::Data(f)) => match f.id() {
                    embedded_can::Id::Standard(id) => {
                        match CanFrame::try_new(id.as_raw(), f.data()) {
                            Ok(frame) => return Ok(Some(frame)),
                            Err(_) => self.skipped += 1,
                        }
                    }
                    // Extended identifiers are not headway frames.
                    embedded_can::Id::Extended(_) => self.skipped += 1,
                },
                // Remote frames are not headway frames; error frames do not
                // come while the error mask is 0, and are skipped if they do.
                Ok(socketcan::CanFrame::Remote(_) | socketcan::CanFrame::Error(_)) => {
                    self.skipped += 1
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(e).with_context(|| format!("read from SocketCAN {}", self.iface))
                }
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    fn set_acceptance_filter(&mut self, ids: &[u16]) -> Result<bool> {
        let filters: Vec<CanFilter> = ids.iter().map(|&id| data_filter(id)).collect();
        let set = if filters.is_empty() {
            self.socket.set_filter_drop_all()
        } else {
            self.socket.set_filters(&filters)
        };
        set.with_context(|| format!("SocketCAN {}: CAN_RAW_FILTER {ids:03x?}", self.iface))?;
        Ok(true)
    }
}
