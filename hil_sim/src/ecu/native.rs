//! The native ECU: the firmware's [`Controller`] and SLCAN code, driven by
//! the shared sans-IO main loop [`headway_firmware::ecu_loop`], as a std process
//! behind a TCP SLCAN server.
//!
//! It behaves like the QEMU ECU's UART0 (`-serial tcp:...,server=on,
//! nodelay=on`): one client at a time (further clients wait in the listen
//! backlog), `TCP_NODELAY`, the same SLCAN replies and acknowledgements, and
//! the same 10 Hz cycle. The ECU state (controller, SLCAN open/closed) lives
//! as long as the server, across client connections, exactly as the board's
//! does across TCP reconnects; cycle output with no client connected is
//! dropped, as QEMU drops UART output nobody reads.
//!
//! Two clocks ([`ClockMode`]):
//! - [`ClockMode::Wall`]: ms since start from [`std::time::Instant`], like the
//!   board's timer.
//! - [`ClockMode::Lockstep`]: virtual time. A cycle runs as soon as one
//!   `RadarTarget` and one `EgoMotion` have arrived since the previous cycle
//!   (right after the acknowledgement of the one that completed the set), at
//!   the previous cycle's time plus one period; frames are stamped 1 ms after
//!   the previous cycle. While the inputs are incomplete, a cycle runs when
//!   one wall-clock period has passed since the last one (so an idle client
//!   still sees the 10 Hz `AccelCommand`). For a client that sends each
//!   cycle's inputs within a period of the previous command, the output bytes
//!   do not depend on host load.
//! - [`ClockMode::Inputs`]: `headway_firmware::ecu_loop`'s lockstep schedule
//!   ([`Schedule::Lockstep`]), the code the QEMU ECU's lockstep build
//!   (`headway-ecu-lockstep`) runs: like `Lockstep`, but no cycle before the
//!   first input frame and an incomplete set times out after
//!   [`EcuLoopConfig::lockstep_timeout_ms`]; for the same input bytes the
//!   output bytes equal that QEMU ECU's.
//!
//! ```no_run
//! use headway_hil::ecu::native::{Blob, NativeEcu, NativeEcuConfig};
//! let ecu = NativeEcu::spawn("127.0.0.1:0", Blob::embedded(), NativeEcuConfig::default())?;
//! println!("SLCAN on socket://{}", ecu.addr());
//! ecu.stop()?;
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use headway_firmware::controller::{Controller, ControllerConfig};
use headway_firmware::ecu_loop::{EcuLoop, EcuLoopConfig, Schedule};
use headway_firmware::policy::{AlignedBuf, Policy};
use headway_firmware::wire::{CanFrame, MessageKind};

/// The blob the target ECU embeds (the shipped `policies/td3-i80/policy.hwp`),
/// the same bytes.
pub static EMBEDDED_BLOB: &AlignedBuf<[u8]> =
    &AlignedBuf(*include_bytes!("../../../policies/td3-i80/policy.hwp"));

/// How the native ECU tells time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ClockMode {
    /// Monotonic wall clock, ms since start (like the board timer).
    #[default]
    Wall,
    /// Virtual time, one cycle per complete set of inputs (see the module docs).
    Lockstep,
    /// `headway_firmware::ecu_loop`'s lockstep schedule, as `headway-ecu-lockstep`.
    Inputs,
}

/// Configuration of the native ECU.
///
/// ```
/// let c = headway_hil::ecu::native::NativeEcuConfig::default();
/// assert_eq!(c.ecu.cycle_ms, 100);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NativeEcuConfig {
    /// The controller's configuration (the firmware default, as on the target).
    pub controller: ControllerConfig,
    /// Cycle period and SLCAN identity (the board's values by default).
    pub ecu: EcuLoopConfig,
    /// Wall clock or lockstep.
    pub clock: ClockMode,
    /// Server timing (poll granularity, write timeout).
    pub server: ServerConfig,
}

/// Timing of the TCP server loop.
///
/// ```
/// let s = headway_hil::ecu::native::ServerConfig::default();
/// assert!(s.max_wait_ms >= 1);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServerConfig {
    /// Longest the loop waits for input before checking the cycle, a new
    /// client and the stop flag, ms (at least 1).
    pub max_wait_ms: u64,
    /// A client that does not read for this long is disconnected, ms.
    pub write_timeout_ms: u64,
    /// Read buffer size, bytes.
    pub read_buf: usize,
}

impl Default for ServerConfig {
    /// 10 ms polling, 2 s write timeout, 4 KiB reads.
    fn default() -> Self {
        Self {
            max_wait_ms: 10,
            write_timeout_ms: 2000,
            read_buf: 4096,
        }
    }
}

/// A policy blob in a 4-byte aligned buffer (the loader reads it in place).
///
/// ```
/// use headway_hil::ecu::native::Blob;
/// let b = Blob::from_bytes(&[1, 2, 3]);
/// assert_eq!(b.bytes(), &[1, 2, 3]);
/// assert_eq!(b.bytes().as_ptr() as usize % 4, 0);
/// assert!(headway_firmware::policy::Policy::load(Blob::embedded().bytes()).is_ok());
/// ```
#[derive(Debug, Clone)]
pub struct Blob {
    buf: Vec<u8>,
    off: usize,
    len: usize,
}

impl Blob {
    /// A copy of `bytes` at a 4-byte aligned address.
    pub fn from_bytes(bytes: &[u8]) -> Self {
        let mut buf = vec![0u8; bytes.len() + 3];
        let off = buf.as_ptr().align_offset(4).min(3);
        buf[off..off + bytes.len()].copy_from_slice(bytes);
        Self {
            buf,
            off,
            len: bytes.len(),
        }
    }

    /// The blob the target ECU embeds ([`EMBEDDED_BLOB`]).
    pub fn embedded() -> Self {
        Self::from_bytes(&EMBEDDED_BLOB.0)
    }

    /// Read a `.hwp` file (errors name the file).
    pub fn from_file(path: &Path) -> Result<Self> {
        let bytes =
            std::fs::read(path).with_context(|| format!("read policy blob {}", path.display()))?;
        Ok(Self::from_bytes(&bytes))
    }

    /// The blob's bytes (4-byte aligned).
    pub fn bytes(&self) -> &[u8] {
        &self.buf[self.off..self.off + self.len]
    }
}

/// The ECU's clock and, in lockstep, the input set of the current cycle.
struct Clock {
    mode: ClockMode,
    start: Instant,
    last_cycle_wall: Instant,
    cycle: Duration,
    seen_radar: bool,
    seen_ego: bool,
}

impl Clock {
    fn new(mode: ClockMode, cycle_ms: u64) -> Self {
        let now = Instant::now();
        Self {
            mode,
            start: now,
            last_cycle_wall: now,
            cycle: Duration::from_millis(cycle_ms),
            seen_radar: false,
            seen_ego: false,
        }
    }

    fn wall_ms(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    /// The time stamped on a received frame.
    fn rx_ms(&self, next_cycle_ms: u64, cycle_ms: u64) -> u64 {
        match self.mode {
            // Inputs: the loop stamps frames itself; this is its timeout clock.
            ClockMode::Wall | ClockMode::Inputs => self.wall_ms(),
            ClockMode::Lockstep => next_cycle_ms.saturating_sub(cycle_ms).saturating_add(1),
        }
    }

    /// Note a received frame; in lockstep, true when the set is complete.
    fn on_frame(&mut self, frame: &CanFrame) -> bool {
        match MessageKind::from_id(frame.raw_id()) {
            Some(MessageKind::RadarTarget) => self.seen_radar = true,
            Some(MessageKind::EgoMotion) => self.seen_ego = true,
            _ => {}
        }
        self.mode == ClockMode::Lockstep && self.seen_radar && self.seen_ego
    }

    /// The time to poll the loop at now (`None`: no cycle is due yet).
    fn poll_ms(&self, next_cycle_ms: u64) -> Option<u64> {
        match self.mode {
            ClockMode::Wall | ClockMode::Inputs => Some(self.wall_ms()),
            ClockMode::Lockstep => {
                (self.last_cycle_wall.elapsed() >= self.cycle).then_some(next_cycle_ms)
            }
        }
    }

    fn cycled(&mut self) {
        self.last_cycle_wall = Instant::now();
        self.seen_radar = false;
        self.seen_ego = false;
    }

    /// How long to wait for input before the next cycle is due.
    fn wait(&self, next_cycle_ms: u64) -> Duration {
        match self.mode {
            ClockMode::Wall => Duration::from_millis(next_cycle_ms.saturating_sub(self.wall_ms())),
            ClockMode::Lockstep => self.cycle.saturating_sub(self.last_cycle_wall.elapsed()),
            ClockMode::Inputs => self.cycle,
        }
    }
}

/// Serve the native ECU on `listener` until `stop` is set: the controller
/// runs `blob` (a failing blob puts it in Fault, as on the target). Errors
/// only when the listener fails; a client that misbehaves or disconnects is
/// dropped and the next one accepted.
pub fn serve(
    listener: TcpListener,
    blob: &[u8],
    config: &NativeEcuConfig,
    stop: &AtomicBool,
) -> Result<()> {
    listener
        .set_nonblocking(true)
        .context("set the SLCAN listener non-blocking")?;
    let node = Controller::new(config.controller, blob);
    let cycle_ms = config.ecu.cycle_ms.max(1);
    let mut clock = Clock::new(config.clock, cycle_ms);
    let mut ecu_config = config.ecu;
    if config.clock == ClockMode::Inputs {
        ecu_config.schedule = Schedule::Lockstep;
    }
    let mut ecu = EcuLoop::<_>::new(ecu_config, node, 0);
    let mut client: Option<TcpStream> = None;
    let mut out = Vec::new();
    let mut buf = vec![0u8; config.server.read_buf.max(1)];
    let max_wait = Duration::from_millis(config.server.max_wait_ms.max(1));
    while !stop.load(Ordering::Relaxed) {
        if client.is_none() {
            client = accept(&listener, &config.server)?;
        }
        let wait = clock
            .wait(ecu.next_cycle_ms())
            .clamp(Duration::from_millis(1), max_wait);
        let mut drop_client = false;
        match client.as_mut() {
            Some(stream) => match read_some(stream, &mut buf, wait) {
                Ok(None) => {}
                Ok(Some(0)) => drop_client = true,
                Ok(Some(n)) => {
                    for &byte in buf.get(..n).unwrap_or(&[]) {
                        let rx = clock.rx_ms(ecu.next_cycle_ms(), cycle_ms);
                        let got = ecu.on_byte(rx, byte, &mut |b: &[u8]| out.extend_from_slice(b));
                        if got.is_some_and(|f| clock.on_frame(&f)) {
                            let at = ecu.next_cycle_ms();
                            ecu.poll(at, &mut |b: &[u8]| out.extend_from_slice(b));
                            clock.cycled();
                        }
                    }
                }
                Err(_) => drop_client = true,
            },
            None => std::thread::sleep(wait),
        }
        if let Some(at) = clock.poll_ms(ecu.next_cycle_ms()) {
            if ecu.poll(at, &mut |b: &[u8]| out.extend_from_slice(b)) {
                clock.cycled();
            }
        }
        if let Some(stream) = client.as_mut() {
            if !out.is_empty() && stream.write_all(&out).is_err() {
                drop_client = true;
            }
        }
        out.clear();
        if drop_client {
            client = None;
        }
    }
    Ok(())
}

/// Accept a waiting client, if any, set up like QEMU's `nodelay=on` socket.
fn accept(listener: &TcpListener, server: &ServerConfig) -> Result<Option<TcpStream>> {
    match listener.accept() {
        Ok((stream, _)) => {
            let setup = stream
                .set_nonblocking(false)
                .and_then(|()| stream.set_nodelay(true))
                .and_then(|()| {
                    stream.set_write_timeout(Some(Duration::from_millis(
                        server.write_timeout_ms.max(1),
                    )))
                });
            // A client whose socket cannot be set up is dropped, not fatal.
            Ok(setup.ok().map(|()| stream))
        }
        Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => Ok(None),
        Err(e) if e.kind() == ErrorKind::ConnectionAborted => Ok(None),
        Err(e) => Err(e).context("accept an SLCAN client"),
    }
}

/// Read what arrives within `wait`: `Some(0)` at end of stream, `None` when
/// nothing came.
fn read_some(
    stream: &mut TcpStream,
    buf: &mut [u8],
    wait: Duration,
) -> std::io::Result<Option<usize>> {
    stream.set_read_timeout(Some(wait))?;
    match stream.read(buf) {
        Ok(n) => Ok(Some(n)),
        Err(e)
            if matches!(
                e.kind(),
                ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
            ) =>
        {
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

/// A native ECU serving on a background thread; stopped on drop.
pub struct NativeEcu {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<()>>>,
}

impl NativeEcu {
    /// Bind `addr` (port 0 picks a free port, see [`NativeEcu::addr`]) and
    /// serve `blob` on a new thread.
    pub fn spawn(addr: impl ToSocketAddrs, blob: Blob, config: NativeEcuConfig) -> Result<Self> {
        let listener = TcpListener::bind(addr).context("bind the SLCAN listen address")?;
        let addr = listener
            .local_addr()
            .context("local address of the SLCAN listener")?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name(format!("native-ecu {addr}"))
            .spawn(move || serve(listener, blob.bytes(), &config, &flag))
            .context("spawn the native ECU thread")?;
        Ok(Self {
            addr,
            stop,
            thread: Some(thread),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop the server and return its result.
    pub fn stop(mut self) -> Result<()> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Result<()> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow::anyhow!("the native ECU thread panicked"))?,
            None => Ok(()),
        }
    }
}

impl Drop for NativeEcu {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}

/// Check a blob as the target's boot check does: its policy id, or the
/// loader's error.
///
/// ```
/// use headway_hil::ecu::native::{check_blob, Blob};
/// assert!(check_blob(Blob::embedded().bytes()).is_ok());
/// assert!(check_blob(b"junk").is_err());
/// ```
pub fn check_blob(blob: &[u8]) -> Result<u32> {
    Policy::load(blob)
        .map(|p| p.id())
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The raw `EgoMotion.TimeGap` (0.1 s steps) `time_gap_s` goes out as, once
/// checked: it must be a whole number of 0.1 s steps (otherwise the wire
/// would quietly send another value, e.g. 0.04 s as 0.0 s) and inside the
/// time gaps `blob`'s policy was validated for (the ECU would clamp it).
/// Errors name `--time-gap`.
///
/// ```
/// use headway_hil::ecu::native::{check_time_gap, Blob};
/// let blob = Blob::embedded();
/// assert_eq!(check_time_gap(blob.bytes(), 1.5).unwrap(), 15);
/// let e = check_time_gap(blob.bytes(), 0.04).unwrap_err().to_string();
/// assert!(e.contains("--time-gap 0.04") && e.contains("0.1 s steps"), "{e}");
/// let e = check_time_gap(blob.bytes(), 5.0).unwrap_err().to_string();
/// assert!(e.contains("--time-gap 5") && e.contains("[1, 2] s"), "{e}");
/// ```
pub fn check_time_gap(blob: &[u8], time_gap_s: f64) -> Result<u8> {
    let max = f64::from(headway_firmware::policy::domain::TIME_GAP_WIRE_MAX_S);
    if !(time_gap_s.is_finite() && time_gap_s > 0.0 && time_gap_s <= max) {
        anyhow::bail!(
            "--time-gap {time_gap_s}: expected a time gap in (0, {max}] s (EgoMotion.TimeGap)"
        );
    }
    let raw = (time_gap_s * 10.0).round();
    if (raw / 10.0 - time_gap_s).abs() > 1e-6 {
        anyhow::bail!(
            "--time-gap {time_gap_s}: EgoMotion.TimeGap has 0.1 s steps, so it would go out as {} s; give a multiple of 0.1 s",
            raw / 10.0
        );
    }
    let policy = Policy::load(blob).map_err(|e| anyhow::anyhow!("{e}"))?;
    let t = policy.header().domain.time_gap_s;
    let sent = raw / 10.0;
    if !(sent >= f64::from(t.min) - 1e-6 && sent <= f64::from(t.max) + 1e-6) {
        anyhow::bail!(
            "--time-gap {time_gap_s}: outside the time gaps [{}, {}] s the policy (PolicyId {:#010x}) was \
             trained and validated for; the ECU would clamp it into that range",
            t.min,
            t.max,
            policy.id()
        );
    }
    // raw <= 255: checked against the wire's maximum above.
    Ok(raw as u8)
}
