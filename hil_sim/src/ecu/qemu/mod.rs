//! The QEMU launcher: the one place that starts `qemu-system-arm` for a
//! headway ECU binary (`cargo xtask ecu`) on the `mps2-an386` board.
//!
//! - [`args`]: the options, from the checked-in `firmware/ecu/qemu.args`
//!   (the ECU's cargo runner `firmware/ecu/qemu-run.sh` reads the same
//!   file): board, UART0 on TCP or off, the `-icount` clock, the execution
//!   trace.
//! - [`QemuConfig::command`]: the command line; [`QemuConfig`] also holds
//!   the timeouts and which ELF (the board-timer build or the lockstep one,
//!   [`QemuConfig::lockstep`]).
//! - [`process::QemuProcess`]: the child, killed and reaped on drop and on
//!   timeout, started under [`process::guarded`] (the kernel kills it when
//!   hil-sim dies, even by SIGKILL) and killed by the SIGTERM/SIGINT
//!   handler ([`crate::signals`]), so no QEMU is left behind.
//! - [`QemuEcu`]: an ECU booted with UART0 on a loopback TCP port (the SLCAN
//!   link), ready to connect to; [`QemuEcu::bridge`] puts it on a socketcand
//!   bus ([`bridge::QemuBridge`]).
//! - [`QemuConfig::run_to_exit`]: a semihosting program (`kernel-check`)
//!   run to its exit with UART0 off.
//!
//! Who uses it: `hil-sim run/faults/bench --ecu qemu` (through
//! [`crate::sim::session`]), the end-to-end tests (`tests/src/qemu.rs`),
//! and `cargo xtask bench-firmware` through `hil-sim qemu` (the std-only
//! xtask runs the binary rather than linking this crate).
//!
//! Two builds of the ECU ([`QemuConfig::elf`], [`QemuConfig::lockstep_elf`]):
//! - `headway-ecu` runs on its board timer (QEMU's virtual clock follows
//!   host time), so its cycle is 10 Hz of wall time: the realtime runs.
//! - `headway-ecu-lockstep` (lockstep runs) cycles as soon as one
//!   `RadarTarget` and one `EgoMotion` have arrived, on virtual time, with
//!   the native lockstep ECU's time stamps
//!   (`headway_firmware::ecu_loop::LockstepClock`): as fast as QEMU answers, and
//!   its commands equal the in-process replay's bit for bit.
//!
//! ```no_run
//! use headway_hil::ecu::qemu::{QemuConfig, QemuEcu};
//! let cfg = QemuConfig::new("qemu-system-arm".into(), "headway-ecu".into());
//! let bridge = QemuEcu::boot(&cfg)?.bridge("127.0.0.1:29536", "vcan0")?;
//! // ... the ECU is on the bus until `bridge` is dropped
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod args;
pub mod bridge;
pub mod process;

pub use bridge::{BridgeStats, QemuBridge};

use std::net::{TcpListener, TcpStream};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use args::{key, QemuArgs};
use process::{QemuProcess, RunOutput};

/// Where UART0 goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Uart0 {
    /// A TCP server socket on `127.0.0.1:port` (the SLCAN link).
    Tcp {
        /// The port.
        port: u16,
    },
    /// Nowhere (semihosting-only programs).
    Off,
}

/// Whether QEMU logs the executed instructions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Trace {
    /// No trace.
    #[default]
    Off,
    /// Every executed instruction (one per translation block, unchained)
    /// logged to stderr with its PC: `cargo xtask bench-firmware`.
    Exec,
}

fn default_boot_timeout_ms() -> u64 {
    10_000
}

fn default_run_timeout_ms() -> u64 {
    600_000
}

/// Where QEMU and the ECU binaries are, and how long to wait for them.
///
/// ```
/// use headway_hil::ecu::qemu::QemuConfig;
/// let c = QemuConfig::new("qemu-system-arm".into(), "/fw/headway-ecu".into());
/// assert_eq!(c.lockstep_elf, std::path::Path::new("/fw/headway-ecu-lockstep"));
/// assert_eq!((c.boot_timeout_ms, c.run_timeout_ms, c.icount_shift), (10_000, 600_000, None));
/// ```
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
    #[serde(default = "default_boot_timeout_ms")]
    pub boot_timeout_ms: u64,
    /// How long a program run to its exit ([`QemuConfig::run_to_exit`],
    /// `hil-sim qemu`) may take before it is killed, ms.
    #[serde(default = "default_run_timeout_ms")]
    pub run_timeout_ms: u64,
    /// `-icount shift=N,sleep=off`: a virtual clock of 2^N ns per
    /// instruction instead of host time (`None`: host time, as the timer
    /// build's 10 Hz wall-clock cycle needs).
    #[serde(default)]
    pub icount_shift: Option<u8>,
    /// Further QEMU arguments, last on the command line.
    pub extra_args: Vec<String>,
}

impl QemuConfig {
    /// Largest `-icount` shift QEMU accepts.
    pub const MAX_ICOUNT_SHIFT: u8 = 10;

    /// QEMU `qemu` running `elf` (and `headway-ecu-lockstep` beside it for
    /// lockstep runs), 10 s to boot, 10 min to run to exit.
    pub fn new(qemu: PathBuf, elf: PathBuf) -> Self {
        Self {
            qemu,
            lockstep_elf: Self::lockstep_beside(&elf),
            elf,
            boot_timeout_ms: default_boot_timeout_ms(),
            run_timeout_ms: default_run_timeout_ms(),
            icount_shift: None,
            extra_args: Vec::new(),
        }
    }

    /// The lockstep build beside a timer build `elf`.
    ///
    /// ```
    /// let p = headway_hil::ecu::qemu::QemuConfig::lockstep_beside("/a/headway-ecu".as_ref());
    /// assert_eq!(p, std::path::Path::new("/a/headway-ecu-lockstep"));
    /// ```
    pub fn lockstep_beside(elf: &Path) -> PathBuf {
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
    pub fn from_env(root: &Path) -> Self {
        let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
        let qemu =
            var("HEADWAY_QEMU").map_or_else(|| PathBuf::from("qemu-system-arm"), PathBuf::from);
        let elf = var("HEADWAY_ECU_ELF").map_or_else(
            || root.join("firmware/ecu/target/thumbv7em-none-eabihf/release/headway-ecu"),
            PathBuf::from,
        );
        let mut c = Self::new(qemu, elf);
        if let Some(p) = var("HEADWAY_ECU_LOCKSTEP_ELF") {
            c.lockstep_elf = PathBuf::from(p);
        }
        c
    }

    /// The command line running `elf`: the board, UART0, the `-icount`
    /// clock if set, the trace, `-kernel elf`, then
    /// [`QemuConfig::extra_args`]. Stdio is left to the caller. [`Trace::Exec`]
    /// asks QEMU for its version (the option for one instruction per block
    /// changed in 8.1).
    ///
    /// ```
    /// use headway_hil::ecu::qemu::{QemuConfig, Trace, Uart0};
    /// let mut c = QemuConfig::new("qemu-system-arm".into(), "ecu.elf".into());
    /// c.icount_shift = Some(0);
    /// let cmd = c.command(&c.elf, Uart0::Tcp { port: 7777 }, Trace::Off)?;
    /// let args: Vec<_> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
    /// assert_eq!(args[..2], ["-machine", "mps2-an386"]);
    /// assert!(args.contains(&"tcp:127.0.0.1:7777,server=on,wait=off,nodelay=on".to_string()));
    /// assert!(args.contains(&"shift=0,sleep=off".to_string()));
    /// assert_eq!(args[args.len() - 2..], ["-kernel", "ecu.elf"]);
    /// # Ok::<(), anyhow::Error>(())
    /// ```
    pub fn command(&self, elf: &Path, uart0: Uart0, trace: Trace) -> Result<Command> {
        let a = QemuArgs::builtin()?;
        let mut cmd = Command::new(&self.qemu);
        cmd.args(a.expand(key::BOARD, &[])?);
        match uart0 {
            Uart0::Tcp { port } => {
                cmd.args(a.expand(key::UART0_TCP, &[("port", &port.to_string())])?)
            }
            Uart0::Off => cmd.args(a.expand(key::UART0_OFF, &[])?),
        };
        if let Some(shift) = self.icount_shift {
            if shift > Self::MAX_ICOUNT_SHIFT {
                bail!(
                    "icount shift {shift}: QEMU accepts 0..={}",
                    Self::MAX_ICOUNT_SHIFT
                );
            }
            cmd.args(a.expand(key::ICOUNT, &[("shift", &shift.to_string())])?);
        }
        if trace == Trace::Exec {
            let version = qemu_version(&self.qemu)?;
            let one_insn = if version >= (8, 1) {
                key::ONE_INSN_PER_TB
            } else {
                key::ONE_INSN_PER_TB_BEFORE_8_1
            };
            cmd.args(a.expand(one_insn, &[])?);
            cmd.args(a.expand(key::TRACE_EXEC, &[])?);
        }
        cmd.arg("-kernel").arg(elf).args(&self.extra_args);
        cmd.stdin(Stdio::null());
        Ok(cmd)
    }

    /// Run `elf` with UART0 off to its exit (at most
    /// [`QemuConfig::run_timeout_ms`], then killed): semihosting programs
    /// such as `kernel-check`. Its stdout is captured, stderr inherited.
    pub fn run_to_exit(&self, elf: &Path) -> Result<RunOutput> {
        check_file(elf, "ELF")?;
        let mut cmd = process::guarded(&self.command(elf, Uart0::Off, Trace::Off)?);
        cmd.stdout(Stdio::piped()).stderr(Stdio::inherit());
        QemuProcess::spawn(&mut cmd, &format!("QEMU ({})", elf.display()))?
            .run_to_exit(Duration::from_millis(self.run_timeout_ms))
    }
}

fn check_file(path: &Path, what: &str) -> Result<()> {
    if !path.is_file() {
        bail!(
            "{what} {} not found (build the ECU with `cargo xtask ecu`)",
            path.display()
        );
    }
    Ok(())
}

/// `(major, minor)` of `qemu --version`.
pub fn qemu_version(qemu: &Path) -> Result<(u32, u32)> {
    let out = Command::new(qemu)
        .arg("--version")
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("run {} --version", qemu.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    parse_qemu_version(&text).with_context(|| {
        format!(
            "{} --version: no `QEMU emulator version X.Y` in `{}`",
            qemu.display(),
            text.trim()
        )
    })
}

/// `(major, minor)` from `QEMU emulator version 7.2.22 (Debian ...)`.
///
/// ```
/// use headway_hil::ecu::qemu::parse_qemu_version;
/// assert_eq!(parse_qemu_version("QEMU emulator version 8.1.0\nCopyright"), Some((8, 1)));
/// assert_eq!(parse_qemu_version("qemu 9"), None);
/// ```
pub fn parse_qemu_version(text: &str) -> Option<(u32, u32)> {
    let rest = text.split("emulator version ").nth(1)?;
    let number = rest.split_whitespace().next()?;
    let mut parts = number.split('.');
    let major = parts.next()?.parse().ok()?;
    // `8.1.0`, `9.1rc2`, `10.0.0-rc1`: the digits the minor begins with.
    let minor = parts.next()?;
    let digits = minor.bytes().take_while(u8::is_ascii_digit).count();
    let minor = minor[..digits].parse().ok()?;
    Some((major, minor))
}

/// A port on loopback that was free a moment ago (QEMU binds it next).
fn free_port() -> Result<u16> {
    Ok(TcpListener::bind(("127.0.0.1", 0))
        .context("find a free loopback port for UART0")?
        .local_addr()?
        .port())
}

/// The semihosting output of the ECU: to our stderr, so it never mixes
/// with a command's report on stdout.
fn semihosting_out() -> Stdio {
    std::io::stderr()
        .as_fd()
        .try_clone_to_owned()
        .map_or_else(|_| Stdio::inherit(), Stdio::from)
}

/// An ECU under QEMU with UART0 on a loopback TCP port; QEMU is killed on
/// drop.
///
/// ```no_run
/// use headway_hil::ecu::qemu::{QemuConfig, QemuEcu};
/// use std::io::Write;
/// let mut ecu = QemuEcu::boot(&QemuConfig::from_env(".".as_ref()))?;
/// let mut uart = ecu.take_uart()?;
/// uart.write_all(b"V\r")?; // SLCAN: the version
/// # Ok::<(), anyhow::Error>(())
/// ```
#[derive(Debug)]
pub struct QemuEcu {
    process: QemuProcess,
    port: u16,
    /// The connection that proved UART0 listens, until taken.
    uart: Option<TcpStream>,
}

impl QemuEcu {
    /// Boot [`QemuConfig::elf`] and wait (at most
    /// [`QemuConfig::boot_timeout_ms`]) until UART0's port accepts a
    /// connection. QEMU's stderr is inherited, its semihosting stdout goes
    /// to our stderr.
    pub fn boot(cfg: &QemuConfig) -> Result<Self> {
        check_file(&cfg.elf, "ECU ELF")?;
        let port = free_port()?;
        let mut cmd = process::guarded(&cfg.command(&cfg.elf, Uart0::Tcp { port }, Trace::Off)?);
        cmd.stdout(semihosting_out()).stderr(Stdio::inherit());
        let mut process = QemuProcess::spawn(&mut cmd, &format!("QEMU ({})", cfg.elf.display()))?;
        let deadline = Instant::now() + Duration::from_millis(cfg.boot_timeout_ms);
        let uart = loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                // `process` is dropped on these returns: QEMU is killed.
                Err(_) if !process.is_running() => {
                    bail!("QEMU exited before opening UART0 ({})", cfg.elf.display())
                }
                Err(e) if Instant::now() > deadline => {
                    return Err(e).with_context(|| {
                        format!(
                            "QEMU did not open UART0's port {port} within {} ms",
                            cfg.boot_timeout_ms
                        )
                    })
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        uart.set_nodelay(true)?;
        Ok(Self {
            process,
            port,
            uart: Some(uart),
        })
    }

    /// UART0's TCP port on `127.0.0.1`.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// A connection to UART0 (`TCP_NODELAY`): the one made at boot, or a new
    /// one once that was taken (QEMU serves one client at a time).
    pub fn take_uart(&mut self) -> Result<TcpStream> {
        if let Some(s) = self.uart.take() {
            return Ok(s);
        }
        let s = TcpStream::connect(("127.0.0.1", self.port))
            .with_context(|| format!("connect to UART0 on port {}", self.port))?;
        s.set_nodelay(true)?;
        Ok(s)
    }

    /// Close the boot connection, so another client (python-can) can take
    /// UART0 at [`QemuEcu::port`].
    pub fn release_uart(&mut self) {
        self.uart = None;
    }

    /// Whether QEMU is still running.
    pub fn is_running(&mut self) -> bool {
        self.process.is_running()
    }

    /// How QEMU exited, once it has (`None` while it runs).
    pub fn exit_status(&mut self) -> Option<std::process::ExitStatus> {
        self.process.exit_status()
    }

    /// Kill QEMU now (drop does it too).
    pub fn kill(&mut self) {
        self.process.kill();
    }

    /// Open the SLCAN channel and bridge UART0 onto `channel` of the
    /// socketcand server at `bus_addr`.
    pub fn bridge(self, bus_addr: &str, channel: &str) -> Result<QemuBridge> {
        QemuBridge::spawn(self, bus_addr, channel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args_of(cmd: &Command) -> Vec<String> {
        cmd.get_args()
            .map(|a| a.to_string_lossy().into_owned())
            .collect()
    }

    /// A stand-in for qemu-system-arm: prints a version, otherwise sleeps
    /// (never opens a port).
    fn fake_qemu(dir: &Path, version: &str) -> PathBuf {
        let p = dir.join("qemu-system-arm");
        std::fs::write(
            &p,
            format!(
                "#!/bin/sh\nif [ \"$1\" = --version ]; then echo 'QEMU emulator version {version}'; exit 0; fi\n\
                 echo \"$$\" > \"$(dirname \"$0\")/pid\"\nexec sleep 30\n"
            ),
        )
        .unwrap();
        let mut perm = std::fs::metadata(&p).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perm, 0o755);
        std::fs::set_permissions(&p, perm).unwrap();
        p
    }

    #[test]
    fn command_lines_for_each_use() {
        let mut c = QemuConfig::new("q".into(), "/fw/headway-ecu".into());
        c.extra_args = vec!["-S".into()];
        let board = QemuArgs::builtin()
            .unwrap()
            .expand(key::BOARD, &[])
            .unwrap();
        let tcp = args_of(
            &c.command(&c.elf, Uart0::Tcp { port: 1234 }, Trace::Off)
                .unwrap(),
        );
        let mut want = board.clone();
        want.extend(
            [
                "-serial",
                "tcp:127.0.0.1:1234,server=on,wait=off,nodelay=on",
                "-kernel",
                "/fw/headway-ecu",
                "-S",
            ]
            .map(String::from),
        );
        assert_eq!(tcp, want);
        let off = args_of(&c.command(Path::new("k"), Uart0::Off, Trace::Off).unwrap());
        let mut want = board.clone();
        want.extend(["-serial", "null", "-kernel", "k", "-S"].map(String::from));
        assert_eq!(off, want);
        // icount: after UART0, before -kernel; out of range is an error.
        c.icount_shift = Some(4);
        let ic = args_of(&c.command(&c.elf, Uart0::Off, Trace::Off).unwrap());
        let at = ic.iter().position(|a| a == "-icount").unwrap();
        assert_eq!(ic[at + 1], "shift=4,sleep=off");
        assert!(at < ic.iter().position(|a| a == "-kernel").unwrap());
        c.icount_shift = Some(QemuConfig::MAX_ICOUNT_SHIFT + 1);
        let e = c.command(&c.elf, Uart0::Off, Trace::Off).unwrap_err();
        assert!(e.to_string().contains("icount shift 11"), "{e}");
    }

    #[test]
    fn the_trace_option_follows_the_qemu_version() {
        let dir = tempfile::tempdir().unwrap();
        for (version, want) in [
            ("7.2.22 (Debian 1:7.2+dfsg-7)", "-singlestep"),
            ("8.0.4", "-singlestep"),
            ("8.1.0", "-accel"),
            ("9.2.0", "-accel"),
        ] {
            let c = QemuConfig::new(fake_qemu(dir.path(), version), "e".into());
            let a = args_of(&c.command(&c.elf, Uart0::Off, Trace::Exec).unwrap());
            assert!(a.contains(&want.to_string()), "{version}: {a:?}");
            let d = a.iter().position(|x| x == "-d").unwrap();
            assert_eq!(a[d + 1], "exec,nochain");
        }
        // A QEMU whose version cannot be read: an error, no guessed option.
        let c = QemuConfig::new(PathBuf::from("/no/such/qemu"), "e".into());
        assert!(c.command(&c.elf, Uart0::Off, Trace::Exec).is_err());
    }

    #[test]
    fn versions_parse_or_are_none() {
        for (text, want) in [
            (
                "QEMU emulator version 7.2.22 (Debian 1:7.2+dfsg-7+deb12u18+b3)\n",
                Some((7, 2)),
            ),
            ("QEMU emulator version 8.1.0\n", Some((8, 1))),
            ("QEMU emulator version 10.0.0-rc1\n", Some((10, 0))),
            ("QEMU emulator version 9.1rc2\n", Some((9, 1))),
            ("QEMU emulator version 9\n", None),
            ("QEMU emulator version x.y\n", None),
            ("", None),
            ("qemu-system-arm: unknown option", None),
        ] {
            assert_eq!(parse_qemu_version(text), want, "{text:?}");
        }
    }

    #[test]
    fn a_qemu_that_never_opens_uart0_is_killed_after_the_boot_timeout() {
        let dir = tempfile::tempdir().unwrap();
        let elf = dir.path().join("headway-ecu");
        std::fs::write(&elf, b"not an ELF, the fake QEMU never reads it").unwrap();
        let mut c = QemuConfig::new(fake_qemu(dir.path(), "8.2.0"), elf);
        c.boot_timeout_ms = 300;
        let e = QemuEcu::boot(&c).unwrap_err();
        assert!(format!("{e:#}").contains("did not open UART0"), "{e:#}");
        let pid = std::fs::read_to_string(dir.path().join("pid")).unwrap();
        assert!(
            !Path::new(&format!("/proc/{}", pid.trim())).exists(),
            "the fake QEMU (pid {pid}) was left running"
        );
    }

    #[test]
    fn a_missing_elf_is_an_error_before_qemu_starts() {
        let c = QemuConfig::new("/no/such/qemu".into(), "/no/such/headway-ecu".into());
        let e = QemuEcu::boot(&c).unwrap_err();
        assert!(
            e.to_string()
                .contains("ECU ELF /no/such/headway-ecu not found"),
            "{e}"
        );
        let e = c.run_to_exit(Path::new("/no/kernel-check")).unwrap_err();
        assert!(e.to_string().contains("not found"), "{e}");
        let e = c.lockstep().unwrap_err();
        assert!(e.to_string().contains("cargo xtask ecu"), "{e}");
    }

    #[test]
    fn a_program_run_to_exit_past_its_timeout_is_killed() {
        let dir = tempfile::tempdir().unwrap();
        let elf = dir.path().join("kernel-check");
        std::fs::write(&elf, b"x").unwrap();
        let mut c = QemuConfig::new(fake_qemu(dir.path(), "8.2.0"), elf.clone());
        c.run_timeout_ms = 200;
        let e = c.run_to_exit(&elf).unwrap_err();
        assert!(format!("{e:#}").contains("did not exit within"), "{e:#}");
        let pid = std::fs::read_to_string(dir.path().join("pid")).unwrap();
        assert!(!Path::new(&format!("/proc/{}", pid.trim())).exists());
    }

    #[test]
    fn an_old_session_config_without_the_new_fields_still_reads() {
        let old =
            r#"{"qemu":"q","elf":"e","lockstep_elf":"l","boot_timeout_ms":5,"extra_args":[]}"#;
        let c: QemuConfig = serde_json::from_str(old).unwrap();
        assert_eq!(
            (c.boot_timeout_ms, c.run_timeout_ms, c.icount_shift),
            (5, 600_000, None)
        );
    }
}
