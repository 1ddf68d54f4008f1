//! Running the ECU binary under QEMU (mps2-an386) with UART0 on a TCP socket.
//!
//! [`QemuEcu::start`] picks a free port, starts `qemu-system-arm` with the
//! same options as `firmware/ecu/qemu-run.sh`, connects (an
//! [`crate::slcan_ecu::SlcanEcu`], the same connection type the native ECU's
//! tests use), and kills QEMU when dropped. [`require_env`] gives the paths `cargo xtask test` exports, or
//! skips (outside CI) / fails (under `CI=true`) when one is missing.

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The path in environment variable `var`, or `None` after
/// [`crate::skip_or_fail`] (so under `CI=true` a missing variable fails the
/// test).
pub fn require_env(var: &str) -> Option<PathBuf> {
    match std::env::var_os(var) {
        Some(v) if !v.is_empty() => Some(PathBuf::from(v)),
        _ => {
            crate::skip_or_fail(&format!(
                "{var} is not set (run the tests through `cargo xtask test`)"
            ));
            None
        }
    }
}

use crate::slcan_ecu::SlcanEcu;

/// A QEMU process running an ECU ELF, with a TCP connection to its UART0.
pub struct QemuEcu {
    child: Child,
    /// Set once connected (`None` inside [`QemuEcu::start`], so a failed
    /// connect still kills QEMU on drop, and after
    /// [`QemuEcu::start_unconnected`]).
    link: Option<SlcanEcu>,
    /// The TCP port of UART0.
    pub port: u16,
}

/// A port that was free a moment ago (QEMU binds it next).
pub fn free_port() -> std::io::Result<u16> {
    Ok(TcpListener::bind(("127.0.0.1", 0))?.local_addr()?.port())
}

impl QemuEcu {
    /// Boot `elf` under `qemu` and connect to UART0 (retrying for up to 10 s
    /// while QEMU starts).
    pub fn start(qemu: &Path, elf: &Path) -> std::io::Result<Self> {
        let mut ecu = Self::spawn(qemu, elf)?;
        let stream = ecu.wait_listening()?;
        ecu.link = Some(SlcanEcu::from_stream(stream)?);
        Ok(ecu)
    }

    /// Boot `elf` and wait until UART0's port accepts connections, without
    /// staying connected (QEMU serves one client at a time), so another
    /// client (python-can) can connect to [`QemuEcu::port`].
    pub fn start_unconnected(qemu: &Path, elf: &Path) -> std::io::Result<Self> {
        let mut ecu = Self::spawn(qemu, elf)?;
        drop(ecu.wait_listening()?);
        Ok(ecu)
    }

    fn spawn(qemu: &Path, elf: &Path) -> std::io::Result<Self> {
        let port = free_port()?;
        let child = Command::new(qemu)
            .args(["-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic"])
            .args([
                "-monitor",
                "none",
                "-semihosting-config",
                "enable=on,target=native",
            ])
            .arg("-serial")
            .arg(format!(
                "tcp:127.0.0.1:{port},server=on,wait=off,nodelay=on"
            ))
            .arg("-kernel")
            .arg(elf)
            .stdin(Stdio::null())
            .stdout(Stdio::inherit())
            .stderr(Stdio::inherit())
            .spawn()?;
        Ok(Self {
            child,
            link: None,
            port,
        })
    }

    fn wait_listening(&mut self) -> std::io::Result<TcpStream> {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match TcpStream::connect(("127.0.0.1", self.port)) {
                Ok(s) => return Ok(s),
                Err(e) if Instant::now() > deadline => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
    }

    /// The SLCAN connection to UART0 (an error after
    /// [`QemuEcu::start_unconnected`]).
    pub fn link(&mut self) -> std::io::Result<&mut SlcanEcu> {
        self.link
            .as_mut()
            .ok_or_else(|| std::io::Error::other("not connected"))
    }

    /// Write raw bytes to UART0.
    pub fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.link()?.send(bytes)
    }

    /// The next reply line (see [`SlcanEcu::read_line`]).
    pub fn read_line(&mut self, timeout: Duration) -> std::io::Result<Option<Vec<u8>>> {
        self.link()?.read_line(timeout)
    }

    /// Read lines until `pred` accepts one (see [`SlcanEcu::read_until`]).
    pub fn read_until(
        &mut self,
        timeout: Duration,
        pred: impl FnMut(&[u8]) -> bool,
    ) -> std::io::Result<Option<Vec<u8>>> {
        self.link()?.read_until(timeout, pred)
    }
}

impl Drop for QemuEcu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
