//! CAN buses: one interface ([`CanBus`]: send a frame, receive one with a
//! timeout) over several backends, chosen by a URL ([`open`]):
//!
//! | URL | backend |
//! |---|---|
//! | `socketcand://HOST:PORT[/CHANNEL]` | [`socketcand::Client`]: a socketcand server, e.g. `hil-sim bus serve` ([`socketcand::server`]) |
//! | `socket://HOST:PORT` | [`slcan::SlcanBus`] over TCP (the QEMU ECU's UART0, the native ECU's SLCAN server, serial-over-TCP adapters) |
//! | `slcan:/dev/ttyACM0[@BAUD]` or `/dev/tty...` | [`slcan::SlcanBus`] over a serial device (USB-CAN adapters), through `serialport` |
//! | `socketcan:IFACE` (`socketcan:vcan0`, `socketcan:can0`) | [`socketcan_bus::SocketCanBus`], Linux SocketCAN |
//!
//! ```
//! use headway_hil::bus::{BusUrl, socketcand};
//! let url: BusUrl = "socketcand://127.0.0.1:29536/vcan0".parse()?;
//! assert_eq!(url, BusUrl::Socketcand { addr: "127.0.0.1:29536".into(), channel: "vcan0".into() });
//! assert!("ftp://x".parse::<BusUrl>().is_err());
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod candump;
pub mod logger;
pub mod slcan;
pub mod socketcan_bus;
pub mod socketcand;

use std::time::Duration;

use anyhow::{bail, Context, Result};
use headway_firmware::wire::CanFrame;

/// A CAN bus endpoint: frames sent go to every other node on the bus;
/// frames from other nodes are received in order.
pub trait CanBus: Send {
    /// Send one frame (blocks only as long as the transport needs).
    fn send(&mut self, frame: &CanFrame) -> Result<()>;
    /// The next frame from the bus, or `None` when none came within `timeout`.
    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>>;
    /// From now on receive only frames with these identifiers, where the
    /// backend can filter below this process (SocketCAN's kernel filters):
    /// `Ok(true)`. `Ok(false)`: the backend has no filters and delivers
    /// every frame as before (the caller ignores what it does not read).
    fn set_acceptance_filter(&mut self, ids: &[u16]) -> Result<bool> {
        let _ = ids;
        Ok(false)
    }
}

/// Where a bus is, parsed from the URLs in the [module docs](self).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusUrl {
    /// A socketcand server and the channel to open on it.
    Socketcand {
        /// `HOST:PORT`.
        addr: String,
        /// Channel name (`vcan0` when the URL gives none).
        channel: String,
    },
    /// SLCAN over TCP, `HOST:PORT`.
    SlcanTcp(String),
    /// SLCAN over a serial device.
    SlcanSerial {
        /// Device path.
        path: String,
        /// Baud rate (115200 when the URL gives none).
        baud: u32,
    },
    /// A Linux SocketCAN interface.
    SocketCan(String),
}

/// The channel a socketcand URL opens when it names none.
pub const DEFAULT_CHANNEL: &str = "vcan0";
/// The serial baud rate when an SLCAN device URL names none.
pub const DEFAULT_BAUD: u32 = 115_200;

impl std::str::FromStr for BusUrl {
    type Err = anyhow::Error;

    fn from_str(url: &str) -> Result<Self> {
        if let Some(rest) = url.strip_prefix("socketcand://") {
            let (addr, channel) = match rest.split_once('/') {
                Some((a, c)) if !c.is_empty() => (a, c),
                Some((a, _)) => (a, DEFAULT_CHANNEL),
                None => (rest, DEFAULT_CHANNEL),
            };
            check_host_port(addr, url)?;
            if !channel
                .bytes()
                .all(|b| b.is_ascii_graphic() && b != b'<' && b != b'>')
            {
                bail!(
                    "bus URL `{url}`: channel `{channel}` must be printable ASCII without `<`/`>`"
                );
            }
            return Ok(Self::Socketcand {
                addr: addr.into(),
                channel: channel.into(),
            });
        }
        if let Some(addr) = url.strip_prefix("socket://") {
            check_host_port(addr, url)?;
            return Ok(Self::SlcanTcp(addr.into()));
        }
        if let Some(iface) = url.strip_prefix("socketcan:") {
            if iface.is_empty() || iface.len() > 15 {
                bail!("bus URL `{url}`: a SocketCAN interface name has 1 to 15 characters");
            }
            return Ok(Self::SocketCan(iface.into()));
        }
        let dev = url
            .strip_prefix("slcan:")
            .or_else(|| url.starts_with("/dev/").then_some(url));
        if let Some(dev) = dev {
            let (path, baud) = match dev.rsplit_once('@') {
                Some((p, b)) => (
                    p,
                    b.parse()
                        .with_context(|| format!("bus URL `{url}`: baud rate `{b}`"))?,
                ),
                None => (dev, DEFAULT_BAUD),
            };
            if path.is_empty() {
                bail!("bus URL `{url}`: no serial device path");
            }
            return Ok(Self::SlcanSerial {
                path: path.into(),
                baud,
            });
        }
        bail!(
            "bus URL `{url}`: expected socketcand://HOST:PORT[/CHANNEL], socket://HOST:PORT, \
             slcan:/dev/DEVICE[@BAUD] or socketcan:IFACE"
        )
    }
}

fn check_host_port(addr: &str, url: &str) -> Result<()> {
    match addr.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(()),
        _ => bail!("bus URL `{url}`: expected HOST:PORT, got `{addr}`"),
    }
}

/// Connect to the bus at `url` (see the [module docs](self)).
pub fn open(url: &str) -> Result<Box<dyn CanBus>> {
    let parsed: BusUrl = url.parse()?;
    open_url(&parsed).with_context(|| format!("open bus {url}"))
}

/// Connect to a parsed bus URL.
pub fn open_url(url: &BusUrl) -> Result<Box<dyn CanBus>> {
    Ok(match url {
        BusUrl::Socketcand { addr, channel } => Box::new(socketcand::Client::connect(
            addr,
            channel,
            Duration::from_secs(5),
        )?),
        BusUrl::SlcanTcp(addr) => Box::new(slcan::SlcanBus::connect_tcp(addr)?),
        BusUrl::SlcanSerial { path, baud } => Box::new(slcan::SlcanBus::open_serial(path, *baud)?),
        BusUrl::SocketCan(iface) => Box::new(socketcan_bus::SocketCanBus::open(iface)?),
    })
}
