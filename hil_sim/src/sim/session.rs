//! One closed-loop session: a bus, an ECU on it (native or QEMU), the
//! simulator on it, the replay and the metrics.
//!
//! The bus is a socketcand-compatible server of the session's own
//! ([`SessionConfig::bus`] `None`, the default), or an existing SocketCAN
//! interface (`socketcan:vcan0`, `socketcan:can0`): then the native ECU,
//! the simulator (and the rogue node of a flood) each open their own raw
//! socket on it, with kernel filters for the identifiers they read, and a
//! [`BusLogger`] socket records `bus.log`. Both transports carry the same
//! frames in the same order, so a lockstep run gives the same commands on
//! either.
//!
//! ```no_run
//! use headway_hil::sim::session::{run_session, EcuKind, SessionConfig};
//! use headway_hil::sim::faults::FaultSpec;
//! let events = headway_io::events::read_events("events.csv".as_ref())?;
//! let cfg = SessionConfig::new(EcuKind::Native);
//! let r = run_session(&events[..3], &headway_hil::ecu::native::Blob::embedded(), &cfg, &FaultSpec::none(), |_| ())?;
//! assert!(r.replay.identical);
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use headway_io::events::Event;

use super::faults::FaultSpec;
use super::replay::{replay, ReplayResult};
use super::report::{metrics, Latency, Metrics};
use super::run::{run_loop, Hooks, LoopConfig, LoopMode, LoopOutput};
use crate::bus::logger::BusLogger;
use crate::bus::socketcan_bus::SocketCanBus;
use crate::bus::socketcand::server::{BusServer, BusStats, LoggedFrame, ServerConfig};
use crate::bus::socketcand::Client;
use crate::bus::{BusUrl, CanBus};
use crate::ecu::native::Blob;
use crate::ecu::on_bus::{spawn_with_bus, BusClock, OnBusConfig};
use crate::ecu::qemu::{QemuBridge, QemuConfig, QemuEcu};
use headway_firmware::wire::MessageKind;

/// Which ECU runner.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum EcuKind {
    /// The firmware library in this process, on the bus.
    Native,
    /// The Cortex-M4F binary under QEMU, bridged onto the bus.
    Qemu,
}

/// Everything a session needs besides the events and the blob.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SessionConfig {
    /// ECU runner.
    pub ecu: EcuKind,
    /// The loop.
    pub run: LoopConfig,
    /// The native ECU (its clock is set from the loop mode).
    pub native: OnBusConfig,
    /// QEMU and the ECU ELF (for [`EcuKind::Qemu`]).
    pub qemu: Option<QemuConfig>,
    /// An existing bus to run on instead of a socketcand server of the
    /// session's own: `socketcan:IFACE` (`hil-sim run --bus`). `None`: the
    /// session's own socketcand bus.
    #[serde(default)]
    pub bus: Option<String>,
    /// Where the session's own bus listens (`127.0.0.1:0`: any free loopback port).
    pub bus_listen: String,
    /// Bus channel name.
    pub channel: String,
    /// Further bus clients (loggers) to wait for before the first cycle.
    pub wait_clients: usize,
    /// How long to wait for them, ms.
    pub wait_clients_ms: u64,
    /// The bus server's bounds.
    pub server: ServerConfig,
}

impl SessionConfig {
    /// Defaults for `ecu`: lockstep, loopback bus on any port.
    pub fn new(ecu: EcuKind) -> Self {
        Self {
            ecu,
            run: LoopConfig::default(),
            native: OnBusConfig::default(),
            qemu: None,
            bus: None,
            bus_listen: "127.0.0.1:0".into(),
            channel: crate::bus::DEFAULT_CHANNEL.into(),
            wait_clients: 0,
            wait_clients_ms: 20_000,
            server: ServerConfig::default(),
        }
    }
}

/// What a session produced.
#[derive(Debug, Clone)]
pub struct SessionResult {
    /// The loop's record.
    pub out: LoopOutput,
    /// The replay check.
    pub replay: ReplayResult,
    /// Safety and behaviour figures.
    pub metrics: Metrics,
    /// Wall latency from the last input frame to the command.
    pub latency: Latency,
    /// Cycles whose command came later than one period after the inputs
    /// (1.5 periods for an ECU on its own timer, which answers with its next
    /// cycle), or not at all (realtime: not before the next tick).
    pub deadline_misses: usize,
    /// Every frame on the bus.
    pub bus_log: Vec<LoggedFrame>,
    /// Bus counters.
    pub bus_stats: BusStats,
    /// Wall time of the loop, s.
    pub wall_s: f64,
    /// Control cycles per wall second.
    pub cycles_per_s: f64,
    /// ECU resets done (the native ECU's fresh controllers, the QEMU ECU's
    /// restarted processes).
    pub ecu_resets: u64,
}

/// The SocketCAN interface of `cfg.bus`, or an error naming the flag.
///
/// ```
/// use headway_hil::sim::session::{external_iface, EcuKind, SessionConfig};
/// let mut cfg = SessionConfig::new(EcuKind::Native);
/// assert_eq!(external_iface(&cfg).unwrap(), None);
/// cfg.bus = Some("socketcan:vcan0".into());
/// assert_eq!(external_iface(&cfg).unwrap().as_deref(), Some("vcan0"));
/// cfg.bus = Some("socket://127.0.0.1:1".into());
/// assert!(external_iface(&cfg).unwrap_err().to_string().contains("socketcan:IFACE"));
/// ```
pub fn external_iface(cfg: &SessionConfig) -> Result<Option<String>> {
    let Some(url) = &cfg.bus else {
        return Ok(None);
    };
    match url
        .parse::<BusUrl>()
        .with_context(|| format!("--bus {url}"))?
    {
        BusUrl::SocketCan(iface) => {
            if cfg.ecu == EcuKind::Qemu {
                bail!(
                    "--bus {url} with --ecu qemu: the QEMU ECU's bridge is a socketcand client, \
                     so it runs on the session's own bus (leave out --bus)"
                );
            }
            Ok(Some(iface))
        }
        _ => bail!(
            "--bus {url}: a closed loop attaches to a SocketCAN interface (socketcan:IFACE, \
             e.g. socketcan:vcan0 or socketcan:can0); without --bus it runs its own socketcand bus"
        ),
    }
}

/// The identifiers the ECU reads (its kernel filter on SocketCAN).
const ECU_INPUTS: [MessageKind; 2] = [MessageKind::RadarTarget, MessageKind::EgoMotion];
/// The identifiers the simulator reads.
const PLANT_INPUTS: [MessageKind; 2] = [MessageKind::AccelCommand, MessageKind::EcuStatus];
/// Receive buffer asked for the logger's socket (capped by `net.core.rmem_max`).
const LOGGER_RCVBUF: usize = 4 << 20;

/// The session's bus: its own socketcand server, or a SocketCAN interface
/// with a logger socket on it.
enum SessionBus {
    Own(BusServer),
    SocketCan { iface: String, logger: BusLogger },
}

impl SessionBus {
    fn open(cfg: &SessionConfig) -> Result<Self> {
        Ok(match external_iface(cfg)? {
            None => Self::Own(
                BusServer::spawn(cfg.bus_listen.as_str(), cfg.server.clone())
                    .with_context(|| format!("bus listen address {}", cfg.bus_listen))?,
            ),
            Some(iface) => {
                let mut log = SocketCanBus::open(&iface)?;
                log.set_recv_buffer(LOGGER_RCVBUF)?;
                Self::SocketCan {
                    logger: BusLogger::spawn(Box::new(log))?,
                    iface,
                }
            }
        })
    }

    /// A new node on the bus that reads only `reads` where the bus filters.
    fn node(&self, cfg: &SessionConfig, reads: &[MessageKind]) -> Result<Box<dyn CanBus>> {
        let mut bus: Box<dyn CanBus> = match self {
            Self::Own(server) => Box::new(Client::connect(
                &server.addr().to_string(),
                &cfg.channel,
                Duration::from_secs(5),
            )?),
            Self::SocketCan { iface, .. } => Box::new(SocketCanBus::open(iface)?),
        };
        let ids: Vec<u16> = reads.iter().map(|k| k.id()).collect();
        bus.set_acceptance_filter(&ids)?;
        Ok(bus)
    }

    /// Stop logging; the log and the counters.
    fn finish(self) -> Result<(Vec<LoggedFrame>, BusStats)> {
        Ok(match self {
            Self::Own(server) => (server.log(), server.stats()),
            Self::SocketCan { logger, .. } => {
                let log = logger.stop()?;
                let stats = BusStats {
                    frames: log.len() as u64,
                    ..BusStats::default()
                };
                (log, stats)
            }
        })
    }
}

/// What must hold before a session with `fault` on `cfg` can run, checked
/// without running anything (`hil-sim faults` checks every fault of its list
/// before the first run): the QEMU and ECU files of `--ecu qemu`, a bus the
/// runner can use, and a runner that can do the fault (an ECU reset: both
/// runners; the QEMU ECU is restarted).
///
/// ```
/// use headway_hil::sim::session::{preflight, EcuKind, SessionConfig};
/// use headway_hil::sim::faults::FaultSpec;
/// assert!(preflight(&SessionConfig::new(EcuKind::Native), &FaultSpec::none()).is_ok());
/// let e = preflight(&SessionConfig::new(EcuKind::Qemu), &FaultSpec::none()).unwrap_err();
/// assert!(e.to_string().contains("--ecu qemu needs"), "{e}");
/// ```
pub fn preflight(cfg: &SessionConfig, fault: &FaultSpec) -> Result<()> {
    external_iface(cfg)?;
    if cfg.ecu == EcuKind::Qemu {
        let q = qemu_of(cfg)?;
        let q = match cfg.run.mode {
            LoopMode::Lockstep => q.lockstep()?,
            LoopMode::Realtime => q.clone(),
        };
        if !q.elf.is_file() {
            bail!(
                "ECU ELF {} not found (build it with `cargo xtask ecu`, or set HEADWAY_ECU_ELF / --elf)",
                q.elf.display()
            );
        }
        if cfg.run.mode == LoopMode::Realtime && fault.kind == super::faults::FaultKind::EcuReset {
            bail!("fault `{}`: a QEMU reset restarts the process, which a realtime run's board clock cannot wait for; run it in lockstep", fault.name);
        }
    }
    Ok(())
}

fn qemu_of(cfg: &SessionConfig) -> Result<&QemuConfig> {
    cfg.qemu
        .as_ref()
        .context("--ecu qemu needs QEMU and the ECU ELF")
}

/// `err` with what became of QEMU, when it has exited: a dead QEMU
/// otherwise shows only as a missing `AccelCommand`.
///
/// ```
/// use std::os::unix::process::ExitStatusExt;
/// let st = std::process::ExitStatus::from_raw(9); // killed by signal 9
/// let e = headway_hil::sim::session::explain_qemu_exit(anyhow::anyhow!("no AccelCommand within 3s"), Some(st));
/// let text = format!("{e:#}");
/// assert!(text.starts_with("QEMU exited (signal: 9"), "{text}");
/// assert!(text.contains("no AccelCommand"), "{text}");
/// ```
pub fn explain_qemu_exit(
    err: anyhow::Error,
    status: Option<std::process::ExitStatus>,
) -> anyhow::Error {
    match status {
        Some(st) => err.context(format!("QEMU exited ({st}) during the run")),
        None => err,
    }
}

/// Boot the QEMU ECU of `q` and bridge it onto the session's bus at `addr`.
fn boot_qemu(q: &QemuConfig, mode: LoopMode, addr: &str, channel: &str) -> Result<QemuBridge> {
    match mode {
        // The lockstep build: no cycle before the first inputs, the
        // native lockstep time stamps, so no phase to sync on.
        LoopMode::Lockstep => QemuEcu::boot(&q.lockstep()?)?.bridge(addr, channel),
        // The timer build: inputs go out right after its cycle.
        LoopMode::Realtime => QemuEcu::boot(q)?.bridge(addr, channel),
    }
}

/// Run `events` with `fault` on a fresh bus and ECU. `on_listening` gets the
/// address of the session's own bus once it listens (to start loggers); it
/// is not called on a SocketCAN bus ([`SessionConfig::bus`]).
pub fn run_session(
    events: &[Event],
    blob: &Blob,
    cfg: &SessionConfig,
    fault: &FaultSpec,
    on_listening: impl FnOnce(SocketAddr),
) -> Result<SessionResult> {
    let bus = SessionBus::open(cfg)?;
    if let SessionBus::Own(server) = &bus {
        on_listening(server.addr());
    }
    let mut run_cfg = cfg.run.clone();
    let mut native_ecu = None;
    let mut _qemu: Option<QemuBridge> = None;
    let mut qemu_addr = String::new();
    let mut qemu_resets = 0u64;
    match cfg.ecu {
        EcuKind::Native => {
            let native = OnBusConfig {
                clock: match cfg.run.mode {
                    LoopMode::Lockstep => BusClock::Lockstep,
                    LoopMode::Realtime => BusClock::Triggered,
                },
                announced: cfg.run.mode == LoopMode::Lockstep,
                cycle_ms: cfg.run.cycle_ms,
                ..cfg.native
            };
            // Opened here, not on the ECU's thread: its socket is on the
            // bus before the simulator sends anything.
            let node = bus.node(cfg, &ECU_INPUTS)?;
            native_ecu = Some(spawn_with_bus(move || Ok(node), blob.clone(), native)?);
        }
        EcuKind::Qemu => {
            preflight(cfg, fault)?;
            let q = qemu_of(cfg)?;
            let SessionBus::Own(server) = &bus else {
                bail!("the QEMU ECU runs on the session's own socketcand bus");
            };
            qemu_addr = server.addr().to_string();
            _qemu = Some(boot_qemu(q, cfg.run.mode, &qemu_addr, &cfg.channel)?);
            if cfg.run.mode == LoopMode::Realtime {
                run_cfg.sync_first = true;
            }
        }
    }
    let mut plant = bus.node(cfg, &PLANT_INPUTS)?;
    let rogue_needed = matches!(fault.kind, super::faults::FaultKind::Flood { .. });
    let mut rogue = if rogue_needed {
        // The rogue node only sends.
        Some(bus.node(cfg, &[])?)
    } else {
        None
    };
    if let SessionBus::Own(server) = &bus {
        let clients = 2 + usize::from(rogue_needed) + cfg.wait_clients;
        server.wait_ready(clients, Duration::from_millis(cfg.wait_clients_ms.max(1)))?;
    }
    let control = native_ecu.as_ref().map(|e| Arc::clone(e.control()));
    let announce = |a| {
        if let Some(c) = &control {
            c.announce(a);
        }
    };
    // The QEMU ECU's reset: a new QEMU process (the old one killed), on
    // the same bus; the ECU boots as after power-on.
    let mut reset_qemu = || -> Result<()> {
        let server = match &bus {
            SessionBus::Own(server) => server,
            SessionBus::SocketCan { .. } => bail!("the QEMU ECU runs on the session's own bus"),
        };
        let clients = server.ready_clients();
        qemu_resets += 1;
        drop(_qemu.take());
        // The old bridge's client leaves the bus before the new one joins,
        // and the frames of the reset cycle go out only once it has.
        let deadline = Instant::now() + Duration::from_secs(5);
        while server.ready_clients() >= clients && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(2));
        }
        let q = qemu_of(cfg)?;
        _qemu = Some(boot_qemu(q, cfg.run.mode, &qemu_addr, &cfg.channel)?);
        server.wait_ready(clients, Duration::from_secs(5))
    };
    let hooks = Hooks {
        announce: (cfg.ecu == EcuKind::Native && cfg.run.mode == LoopMode::Lockstep)
            .then_some(&announce as &dyn Fn(_)),
        reset: (cfg.ecu == EcuKind::Qemu)
            .then_some(&mut reset_qemu as &mut dyn FnMut() -> Result<()>),
        rogue: rogue.as_mut().map(|r| r.as_mut() as &mut dyn CanBus),
        progress: None,
    };
    let start = Instant::now();
    let looped = run_loop(plant.as_mut(), events, &run_cfg, fault, hooks);
    drop(reset_qemu);
    let out = match looped {
        Ok(out) => out,
        Err(e) => {
            let status = _qemu.as_mut().and_then(|b| b.ecu().exit_status());
            return Err(explain_qemu_exit(e, status));
        }
    };
    let wall_s = start.elapsed().as_secs_f64();
    let mut ecu_resets = qemu_resets;
    if let Some(e) = native_ecu {
        ecu_resets += e
            .control()
            .resets
            .load(std::sync::atomic::Ordering::Relaxed);
        e.stop()?;
    }
    drop(_qemu);
    // Give the bus a moment to log the last frames.
    std::thread::sleep(Duration::from_millis(20));
    let (bus_log, bus_stats) = bus.finish()?;
    let controller = cfg.native.controller;
    let dt_s = cfg.run.cycle_ms as f64 / 1e3;
    let replay = replay(blob.bytes(), controller, cfg.run.cycle_ms, &out);
    let metrics = metrics(&out, &controller, dt_s);
    let lat: Vec<f64> = out.cycles.iter().filter_map(|c| c.latency_ms).collect();
    // An ECU on its own timer answers inputs sent right after its cycle
    // with its next cycle, one period later (with jitter): its deadline is
    // 1.5 periods. An announced or triggered ECU answers at once: one period.
    let period_ms = cfg.run.cycle_ms as f64 * if run_cfg.sync_first { 1.5 } else { 1.0 };
    let deadline_misses = out
        .cycles
        .iter()
        .filter(|c| c.latency_ms.is_none_or(|l| l > period_ms))
        .count();
    let cycles = out.cycles.len();
    Ok(SessionResult {
        latency: Latency::of(lat),
        deadline_misses,
        bus_log,
        bus_stats,
        replay,
        metrics,
        out,
        wall_s,
        cycles_per_s: cycles as f64 / wall_s.max(1e-9),
        ecu_resets,
    })
}
