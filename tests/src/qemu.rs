//! Running the ECU binary under QEMU (mps2-an386) with UART0 on a TCP socket.
//!
//! [`QemuEcu::start`] picks a free port, starts `qemu-system-arm` with the
//! same options as `firmware/ecu/qemu-run.sh`, connects, and kills QEMU when
//! dropped. [`require_env`] gives the paths `cargo xtask test` exports, or
//! skips (outside CI) / fails (under `CI=true`) when one is missing.

use std::io::{Read, Write};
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

/// A QEMU process running an ECU ELF, with a TCP connection to its UART0.
pub struct QemuEcu {
    child: Child,
    /// Set once connected (`None` only inside [`QemuEcu::start`], so a
    /// failed connect still kills QEMU on drop).
    stream: Option<TcpStream>,
    /// The TCP port of UART0.
    pub port: u16,
    /// Bytes received but not yet returned by [`QemuEcu::read_line`].
    pending: Vec<u8>,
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
        stream.set_nodelay(true)?;
        ecu.stream = Some(stream);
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
            stream: None,
            port,
            pending: Vec::new(),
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

    /// Write raw bytes to UART0.
    pub fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.stream()?.write_all(bytes)
    }

    fn stream(&mut self) -> std::io::Result<&mut TcpStream> {
        self.stream
            .as_mut()
            .ok_or_else(|| std::io::Error::other("not connected"))
    }

    /// The next reply "line": bytes up to and including a `\r` or `\x07`
    /// (the terminators python-can's reader uses), or `None` on timeout.
    pub fn read_line(&mut self, timeout: Duration) -> std::io::Result<Option<Vec<u8>>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(i) = self.pending.iter().position(|&b| b == b'\r' || b == 0x07) {
                let rest = self.pending.split_off(i + 1);
                return Ok(Some(std::mem::replace(&mut self.pending, rest)));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let stream = self.stream()?;
            stream.set_read_timeout(Some(left.max(Duration::from_millis(1))))?;
            let mut buf = [0u8; 512];
            match stream.read(&mut buf) {
                Ok(0) => {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::UnexpectedEof,
                        "QEMU closed UART0",
                    ))
                }
                Ok(n) => self.pending.extend_from_slice(&buf[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(e),
            }
        }
    }

    /// Read lines until `pred` accepts one (returned) or `timeout` passes.
    pub fn read_until(
        &mut self,
        timeout: Duration,
        mut pred: impl FnMut(&[u8]) -> bool,
    ) -> std::io::Result<Option<Vec<u8>>> {
        let deadline = Instant::now() + timeout;
        while let Some(line) = self.read_line(deadline.saturating_duration_since(Instant::now()))? {
            if pred(&line) {
                return Ok(Some(line));
            }
        }
        Ok(None)
    }
}

impl Drop for QemuEcu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
