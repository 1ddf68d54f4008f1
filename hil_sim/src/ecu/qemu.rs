//! The QEMU ECU runner: the Cortex-M4F ECU binary (`cargo xtask ecu`) in
//! `qemu-system-arm -machine mps2-an386`, UART0 on a TCP server socket with
//! `nodelay=on`, bridged onto a socketcand bus: frames from the bus go to
//! UART0 as SLCAN `t` lines, the ECU's `t` lines go on the bus.
//!
//! Two builds of the ECU ([`QemuConfig::elf`], [`QemuConfig::lockstep_elf`]):
//! - `headway-ecu` runs on its board timer (QEMU's virtual clock follows
//!   host time), so its cycle is 10 Hz of wall time: the realtime runs.
//! - `headway-ecu-lockstep` (lockstep runs) cycles as soon as one
//!   `RadarTarget` and one `EgoMotion` have arrived, on virtual time, with
//!   the native lockstep ECU's time stamps
//!   (`firmware::ecu_loop::LockstepClock`): as fast as QEMU answers, and
//!   its commands equal the in-process replay's bit for bit.
//!
//! Only the ECU's input identifiers are forwarded to UART0 (an acceptance
//! filter, as a CAN controller has).
//!
//! ```no_run
//! use hil_sim::ecu::qemu::{QemuConfig, QemuEcu};
//! let cfg = QemuConfig::new("qemu-system-arm".into(), "headway-ecu".into());
//! let ecu = QemuEcu::spawn(&cfg, "127.0.0.1:29536", "vcan0")?;
//! // ... the ECU is on the bus until `ecu` is dropped
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use firmware::slcan::{encode, parse_line, Command as SlcanCommand, BELL, CR};
use firmware::wire::{CanFrame, MessageKind};

use crate::bus::slcan::OPEN_SEQUENCE;
use crate::bus::socketcand::Client;
use crate::bus::CanBus;

/// Where QEMU and the ECU binary are.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct QemuConfig {
    /// `qemu-system-arm`.
    pub qemu: PathBuf,
    /// The ECU ELF on the board timer
    /// (`firmware/ecu/target/thumbv7em-none-eabihf/release/headway-ecu`).
    pub elf: PathBuf,
    /// The lockstep ECU ELF (`.../release/headway-ecu-lockstep`), used for
    /// lockstep runs.
    pub lockstep_elf: PathBuf,
    /// How long QEMU may take to open UART0's port, ms.
    pub boot_timeout_ms: u64,
    /// Further QEMU arguments (e.g. `-icount shift=0,sleep=off`).
    pub extra_args: Vec<String>,
}

impl QemuConfig {
    /// QEMU `qemu` running `elf` (and `headway-ecu-lockstep` beside it for
    /// lockstep runs), 10 s to boot.
    ///
    /// ```
    /// use hil_sim::ecu::qemu::QemuConfig;
    /// let c = QemuConfig::new("qemu-system-arm".into(), "/fw/headway-ecu".into());
    /// assert_eq!(c.lockstep_elf, std::path::Path::new("/fw/headway-ecu-lockstep"));
    /// ```
    pub fn new(qemu: PathBuf, elf: PathBuf) -> Self {
        Self {
            qemu,
            lockstep_elf: Self::lockstep_beside(&elf),
            elf,
            boot_timeout_ms: 10_000,
            extra_args: Vec::new(),
        }
    }

    /// The lockstep build beside a timer build `elf`.
    pub fn lockstep_beside(elf: &std::path::Path) -> PathBuf {
        elf.with_file_name("headway-ecu-lockstep")
    }

    /// The same QEMU running the lockstep ELF; an error naming the file
    /// (and how to build or set it) when it is not there.
    pub fn lockstep(&self) -> Result<Self> {
        if !self.lockstep_elf.is_file() {
            bail!(
                "lockstep ECU ELF {} not found (build it with `cargo xtask ecu`, or set \
                 HEADWAY_ECU_LOCKSTEP_ELF / --elf-lockstep)",
                self.lockstep_elf.display()
            );
        }
        Ok(Self {
            elf: self.lockstep_elf.clone(),
            ..self.clone()
        })
    }

    /// From `HEADWAY_QEMU` (default `qemu-system-arm`), `HEADWAY_ECU_ELF`
    /// (default the `cargo xtask ecu` output under `root`) and
    /// `HEADWAY_ECU_LOCKSTEP_ELF` (default `headway-ecu-lockstep` beside it).
    pub fn from_env(root: &std::path::Path) -> Self {
        let qemu = std::env::var_os("HEADWAY_QEMU")
            .filter(|v| !v.is_empty())
            .map_or_else(|| PathBuf::from("qemu-system-arm"), PathBuf::from);
        let elf = std::env::var_os("HEADWAY_ECU_ELF")
            .filter(|v| !v.is_empty())
            .map_or_else(
                || root.join("firmware/ecu/target/thumbv7em-none-eabihf/release/headway-ecu"),
                PathBuf::from,
            );
        let mut c = Self::new(qemu, elf);
        if let Some(p) = std::env::var_os("HEADWAY_ECU_LOCKSTEP_ELF").filter(|v| !v.is_empty()) {
            c.lockstep_elf = PathBuf::from(p);
        }
        c
    }
}

/// Counters of the bridge.
#[derive(Debug, Default)]
pub struct BridgeStats {
    /// Frames from the bus written to UART0.
    pub to_ecu: AtomicU64,
    /// Frames from UART0 sent on the bus.
    pub from_ecu: AtomicU64,
    /// `\r` acknowledgements from the ECU.
    pub acks: AtomicU64,
    /// `\x07` refusals from the ECU.
    pub refusals: AtomicU64,
}

/// A QEMU ECU bridged onto a socketcand bus; QEMU is killed on drop.
pub struct QemuEcu {
    child: Child,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    stats: Arc<BridgeStats>,
    uart: TcpStream,
}

fn free_port() -> Result<u16> {
    Ok(TcpListener::bind(("127.0.0.1", 0))?.local_addr()?.port())
}

impl QemuEcu {
    /// Boot the ECU, connect to UART0, open the SLCAN channel and bridge it
    /// onto `channel` of the socketcand server at `bus_addr`.
    pub fn spawn(cfg: &QemuConfig, bus_addr: &str, channel: &str) -> Result<Self> {
        if !cfg.elf.is_file() {
            bail!(
                "ECU ELF {} not found (build it with `cargo xtask ecu`)",
                cfg.elf.display()
            );
        }
        let port = free_port()?;
        let mut child = Command::new(&cfg.qemu)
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
            .arg(&cfg.elf)
            .args(&cfg.extra_args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("start {}", cfg.qemu.display()))?;
        let deadline = Instant::now() + Duration::from_millis(cfg.boot_timeout_ms);
        let uart = loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(e) if Instant::now() > deadline => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(e).context("QEMU did not open UART0's TCP port");
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        let setup = (|| -> Result<(Client, Client, TcpStream, TcpStream)> {
            uart.set_nodelay(true)?;
            let mut w = uart.try_clone()?;
            w.write_all(OPEN_SEQUENCE)?;
            let bus_rx = Client::connect(bus_addr, channel, Duration::from_secs(5))?;
            let bus_tx = bus_rx.try_clone()?;
            Ok((bus_rx, bus_tx, uart.try_clone()?, w))
        })();
        let (bus_rx, bus_tx, uart_rx, uart_tx) = match setup {
            Ok(s) => s,
            Err(e) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(e.context("bridge QEMU UART0 onto the bus"));
            }
        };
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(BridgeStats::default());
        let (s1, st1) = (Arc::clone(&stop), Arc::clone(&stats));
        let (s2, st2) = (Arc::clone(&stop), Arc::clone(&stats));
        let threads = vec![
            std::thread::spawn(move || uart_to_bus(uart_rx, bus_tx, &s1, &st1)),
            std::thread::spawn(move || bus_to_uart(bus_rx, uart_tx, &s2, &st2)),
        ];
        Ok(Self {
            child,
            stop,
            threads,
            stats,
            uart,
        })
    }

    /// The bridge's counters.
    pub fn stats(&self) -> &BridgeStats {
        &self.stats
    }
}

impl Drop for QemuEcu {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.uart.shutdown(std::net::Shutdown::Both);
        let _ = self.child.kill();
        let _ = self.child.wait();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn uart_to_bus(mut uart: TcpStream, mut bus: Client, stop: &AtomicBool, stats: &BridgeStats) {
    let _ = uart.set_read_timeout(Some(Duration::from_millis(50)));
    let mut line = Vec::new();
    let mut buf = [0u8; 1024];
    while !stop.load(Ordering::Relaxed) {
        let n = match uart.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                continue
            }
            Err(_) => return,
        };
        for &b in &buf[..n] {
            if b == CR || b == BELL {
                let l = std::mem::take(&mut line);
                if b == BELL {
                    stats.refusals.fetch_add(1, Ordering::Relaxed);
                } else if l.is_empty() {
                    stats.acks.fetch_add(1, Ordering::Relaxed);
                } else if let Ok(SlcanCommand::Transmit(f)) = parse_line::<CanFrame>(&l) {
                    if bus.send(&f).is_err() {
                        return;
                    }
                    stats.from_ecu.fetch_add(1, Ordering::Relaxed);
                }
            } else if line.len() < 64 {
                line.push(b);
            }
        }
    }
}

fn bus_to_uart(mut bus: Client, mut uart: TcpStream, stop: &AtomicBool, stats: &BridgeStats) {
    while !stop.load(Ordering::Relaxed) {
        match bus.recv(Duration::from_millis(50)) {
            Ok(Some(f)) => {
                // The acceptance filter of a CAN controller: only the
                // ECU's inputs reach UART0 (a flood of other identifiers
                // must not fill the UART).
                if !matches!(
                    MessageKind::from_id(f.raw_id()),
                    Some(MessageKind::RadarTarget | MessageKind::EgoMotion)
                ) {
                    continue;
                }
                let Ok(line) = encode(&f) else { continue };
                if uart.write_all(&line).is_err() {
                    return;
                }
                stats.to_ecu.fetch_add(1, Ordering::Relaxed);
            }
            Ok(None) => {}
            Err(_) => return,
        }
    }
}
