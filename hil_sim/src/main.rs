//! `hil-sim`: hardware-in-the-loop for the headway firmware; see
//! `hil_sim/README.md`.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use headway_hil::bus::socketcand::server::{BusServer, ServerConfig};
use headway_hil::ecu::native::{check_blob, serve, Blob, ClockMode, NativeEcuConfig};
use headway_hil::ecu::on_bus::{run_on_bus, BusClock, EcuControl, OnBusConfig};
use headway_hil::ecu::qemu::process::QemuProcess;
use headway_hil::ecu::qemu::{QemuConfig, Trace, Uart0};
use headway_hil::sim::faults::FaultSpec;
use headway_hil::sim::run::LoopMode;
use headway_hil::sim::session::{EcuKind, SessionConfig};

/// Hardware-in-the-loop for the headway firmware.
#[derive(Debug, Parser)]
#[command(name = "hil-sim", version)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// CAN buses.
    Bus {
        #[command(subcommand)]
        command: BusCmd,
    },
    /// Run the native ECU (the firmware's controller in this process) until
    /// killed: as an SLCAN server over TCP (`--slcan-listen`, like the QEMU
    /// ECU's UART) or as a node on a bus (`--bus URL`).
    Ecu {
        /// Serve SLCAN on this address, e.g. 127.0.0.1:7777 (port 0: any
        /// free port, printed at start).
        #[arg(
            long,
            value_name = "ADDR",
            conflicts_with = "bus",
            required_unless_present = "bus"
        )]
        slcan_listen: Option<SocketAddr>,
        /// Attach to this bus: socketcand://HOST:PORT[/CH], socket://HOST:PORT,
        /// slcan:/dev/DEV[@BAUD] or socketcan:IFACE.
        #[arg(long, value_name = "URL")]
        bus: Option<String>,
        /// Policy blob (.hwp) instead of the embedded policies/td3-i80/policy.hwp;
        /// a blob that fails the boot check is an error.
        #[arg(long, value_name = "FILE")]
        blob: Option<PathBuf>,
        /// With --slcan-listen: `wall`, `lockstep` or `inputs` (the lockstep QEMU
        /// build's schedule; see the library docs).
        #[arg(long, value_enum, default_value_t = ClockMode::Wall)]
        clock: ClockMode,
        /// With --bus: `lockstep` (cycle per complete input set, virtual
        /// time), `triggered` (same, wall time) or `timer` (free 10 Hz).
        #[arg(long, value_enum, default_value_t = BusClock::Timer)]
        bus_clock: BusClock,
    },
    /// Closed loop over NGSIM events: writes DIR/hil.json, steps.csv, bus.log.
    Run(RunArgs),
    /// Fault-injection matrix over a fixed sample of events: DIR/faults.json.
    Faults(FaultArgs),
    /// Throughput and latency figures (lockstep cycles/s, realtime latency).
    Bench(BenchArgs),
    /// Run an ECU binary under QEMU with the launcher's options (the one
    /// list: firmware/ecu/qemu.args) until it exits, and exit with its
    /// code; killed after --timeout-s. Stdout is the program's semihosting
    /// output, stderr QEMU's (and the trace). `cargo xtask bench-firmware`
    /// runs the benchmark so.
    Qemu(QemuRunArgs),
}

#[derive(Debug, Args)]
struct QemuRunArgs {
    /// The ELF to run.
    #[arg(value_name = "ELF")]
    elf: PathBuf,
    /// qemu-system-arm (default $HEADWAY_QEMU, else on PATH).
    #[arg(long, value_name = "FILE")]
    qemu: Option<PathBuf>,
    /// UART0 on this loopback TCP port (default: unconnected).
    #[arg(long, value_name = "PORT")]
    uart_port: Option<u16>,
    /// Log every executed instruction to stderr (one per translation
    /// block, unchained), for instruction counts.
    #[arg(long)]
    trace_exec: bool,
    /// A virtual clock of 2^SHIFT ns per instruction (`-icount`).
    #[arg(long, value_name = "SHIFT")]
    icount: Option<u8>,
    /// Kill QEMU (and fail) after this many seconds.
    #[arg(long, default_value_t = QemuConfig::new(PathBuf::new(), PathBuf::new()).run_timeout_ms / 1000)]
    timeout_s: u64,
    /// Print the command line instead of running it.
    #[arg(long)]
    print: bool,
    /// Further QEMU arguments, after `--`.
    #[arg(last = true, value_name = "QEMU_ARG")]
    extra: Vec<String>,
}

#[derive(Debug, Subcommand)]
enum BusCmd {
    /// A socketcand-compatible virtual CAN bus (python-can:
    /// `can.Bus(interface="socketcand", host=..., port=..., channel="vcan0")`).
    /// Runs until killed.
    Serve {
        /// Listen address (loopback unless told otherwise).
        #[arg(long, default_value = "127.0.0.1:29536")]
        listen: String,
        /// Most clients at once.
        #[arg(long, default_value_t = ServerConfig::default().max_clients)]
        max_clients: usize,
        /// Frames queued per client before frames to it are dropped.
        #[arg(long, default_value_t = ServerConfig::default().queue_frames)]
        queue_frames: usize,
    },
}

#[derive(Debug, Args)]
struct Common {
    /// Events CSV (default: the 403 test events of $HEADWAY_DATA, else of the shipped data/).
    #[arg(long, value_name = "FILE")]
    events: Option<PathBuf>,
    /// Policy blob (.hwp) instead of the embedded one.
    #[arg(long, value_name = "FILE")]
    blob: Option<PathBuf>,
    /// qemu-system-arm (default $HEADWAY_QEMU, else on PATH).
    #[arg(long, value_name = "FILE")]
    qemu: Option<PathBuf>,
    /// ECU ELF (default $HEADWAY_ECU_ELF, else the `cargo xtask ecu` output).
    #[arg(long, value_name = "FILE")]
    elf: Option<PathBuf>,
    /// Lockstep ECU ELF, used in lockstep mode (default
    /// $HEADWAY_ECU_LOCKSTEP_ELF, else `headway-ecu-lockstep` beside the ELF).
    #[arg(long, value_name = "FILE")]
    elf_lockstep: Option<PathBuf>,
    /// QEMU on a virtual clock of 2^SHIFT ns per instruction (`-icount
    /// shift=SHIFT,sleep=off`) instead of host time.
    #[arg(long, value_name = "SHIFT")]
    icount: Option<u8>,
    /// Extra QEMU argument (repeatable), e.g. `--qemu-arg=-d
    /// --qemu-arg=guest_errors`.
    #[arg(long = "qemu-arg", value_name = "ARG", allow_hyphen_values = true)]
    qemu_args: Vec<String>,
}

#[derive(Debug, Args)]
struct RunArgs {
    #[command(flatten)]
    common: Common,
    /// ECU runner.
    #[arg(long, value_enum)]
    ecu: EcuKind,
    /// Desired time gap T sent in EgoMotion, s.
    #[arg(long, default_value_t = 1.5)]
    time_gap: f64,
    /// Lockstep (deterministic) or realtime (10 Hz wall clock).
    #[arg(long, value_enum, default_value_t = LoopMode::Lockstep)]
    mode: LoopMode,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Only the first N events.
    #[arg(long)]
    limit: Option<usize>,
    /// Parallel sessions, each with its own bus and ECU (a QEMU ECU runs at
    /// its 10 Hz board clock, so all 403 events need many).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Run on this SocketCAN interface instead of a socketcand bus of the
    /// run's own: socketcan:IFACE (socketcan:vcan0, or socketcan:can0 with a
    /// USB-CAN adapter); the native ECU and the simulator each open a socket
    /// on it, and bus.log is a logger socket's record.
    #[arg(long, value_name = "URL")]
    bus: Option<String>,
    /// Bus listen address (port 0: any; printed), for loggers to join.
    #[arg(long, default_value = "127.0.0.1:0", conflicts_with = "bus")]
    bus_listen: String,
    /// Wait for this many more bus clients (e.g. a python-can logger) before the first cycle.
    #[arg(long, default_value_t = 0)]
    wait_clients: usize,
}

#[derive(Debug, Args)]
struct FaultArgs {
    #[command(flatten)]
    common: Common,
    /// ECU runner (native: the reset fault needs it).
    #[arg(long, value_enum, default_value_t = EcuKind::Native)]
    ecu: EcuKind,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Events in the fixed sample (every k-th test event).
    #[arg(long, default_value_t = 8)]
    sample: usize,
    /// Only these faults (names, comma separated; default all).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Desired time gap T, s.
    #[arg(long, default_value_t = 1.5)]
    time_gap: f64,
    /// Run on this SocketCAN interface instead of a socketcand bus of the
    /// run's own: socketcan:IFACE (socketcan:vcan0, or socketcan:can0 with a
    /// USB-CAN adapter); the native ECU and the simulator each open a socket
    /// on it, and bus.log is a logger socket's record.
    #[arg(long, value_name = "URL")]
    bus: Option<String>,
}

#[derive(Debug, Args)]
struct BenchArgs {
    #[command(flatten)]
    common: Common,
    /// Events for the lockstep figures (native).
    #[arg(long, default_value_t = 40)]
    events_native: usize,
    /// Events for the QEMU lockstep figure (0: skip QEMU).
    #[arg(long, default_value_t = 40)]
    events_qemu: usize,
    /// Length of the realtime run, s.
    #[arg(long, default_value_t = 60.0)]
    realtime_s: f64,
    /// Output folder for bench.json (optional).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

fn main() -> Result<()> {
    // Before any thread starts: every thread then leaves SIGTERM and
    // SIGINT to the handler, which stops the QEMU children and exits.
    headway_hil::signals::install()?;
    match Cli::parse().command {
        Cmd::Bus {
            command:
                BusCmd::Serve {
                    listen,
                    max_clients,
                    queue_frames,
                },
        } => {
            let cfg = ServerConfig {
                max_clients,
                queue_frames,
                log_frames: false,
                ..ServerConfig::default()
            };
            let server = BusServer::spawn(listen.as_str(), cfg)
                .with_context(|| format!("--listen {listen}"))?;
            eprintln!(
                "hil-sim bus: socketcand on {} (channel any, e.g. vcan0)",
                server.addr()
            );
            loop {
                std::thread::sleep(Duration::from_secs(10));
                let s = server.stats();
                eprintln!(
                    "hil-sim bus: {} frames, {} dropped, {} errors, {} refused",
                    s.frames, s.dropped, s.errors, s.refused
                );
            }
        }
        Cmd::Ecu {
            slcan_listen,
            bus,
            blob,
            clock,
            bus_clock,
        } => {
            let (blob, name) = load_blob(blob.as_deref())?;
            let id = check_blob(blob.bytes()).with_context(|| format!("--blob {name}"))?;
            match (slcan_listen, bus) {
                (Some(listen), _) => run_slcan_ecu(listen, &blob, &name, id, clock),
                (None, Some(url)) => {
                    let mut b =
                        headway_hil::bus::open(&url).with_context(|| format!("--bus {url}"))?;
                    eprintln!("hil-sim ecu: on {url}, blob {name} (policy id {id:#010x}), clock {bus_clock:?}");
                    let cfg = OnBusConfig {
                        clock: bus_clock,
                        ..OnBusConfig::default()
                    };
                    run_on_bus(b.as_mut(), blob.bytes(), &cfg, &EcuControl::default())
                }
                (None, None) => bail!("give --slcan-listen ADDR or --bus URL"),
            }
        }
        Cmd::Run(a) => cmd_run(a),
        Cmd::Faults(a) => headway_hil::fault_matrix::run(&faults_inputs(a)?),
        Cmd::Bench(a) => cmd_bench(a),
        Cmd::Qemu(a) => cmd_qemu(a),
    }
}

fn load_blob(path: Option<&Path>) -> Result<(Blob, String)> {
    Ok(match path {
        Some(p) => (Blob::from_file(p)?, p.display().to_string()),
        None => (
            Blob::embedded(),
            "embedded policies/td3-i80/policy.hwp".into(),
        ),
    })
}

fn run_slcan_ecu(
    listen: SocketAddr,
    blob: &Blob,
    name: &str,
    id: u32,
    clock: ClockMode,
) -> Result<()> {
    let listener = std::net::TcpListener::bind(listen)
        .with_context(|| format!("--slcan-listen {listen}: bind"))?;
    let addr = listener.local_addr().context("local address")?;
    eprintln!("hil-sim ecu: SLCAN on socket://{addr}, blob {name} (policy id {id:#010x}), clock {clock:?}");
    let config = NativeEcuConfig {
        clock,
        ..NativeEcuConfig::default()
    };
    serve(listener, blob.bytes(), &config, &AtomicBool::new(false))
}

fn events_path(flag: Option<&Path>) -> Result<PathBuf> {
    match flag {
        Some(p) => Ok(p.to_path_buf()),
        None => Ok(headway_io::data_dir::test_events(
            &headway_io::data_dir::resolve(None)?,
        )),
    }
}

fn qemu_config(c: &Common) -> QemuConfig {
    let mut q = QemuConfig::from_env(&headway_io::data_dir::workspace_root());
    if let Some(p) = &c.qemu {
        q.qemu = p.clone();
    }
    if let Some(p) = &c.elf {
        q.elf = p.clone();
        if std::env::var_os("HEADWAY_ECU_LOCKSTEP_ELF").is_none() {
            q.lockstep_elf = headway_hil::ecu::qemu::QemuConfig::lockstep_beside(p);
        }
    }
    if let Some(p) = &c.elf_lockstep {
        q.lockstep_elf = p.clone();
    }
    q.icount_shift = c.icount;
    q.extra_args = c.qemu_args.clone();
    q
}

fn session_config(
    ecu: EcuKind,
    mode: LoopMode,
    time_gap: f64,
    blob: &Blob,
    c: &Common,
) -> Result<SessionConfig> {
    headway_hil::ecu::native::check_time_gap(blob.bytes(), time_gap)?;
    let mut cfg = SessionConfig::new(ecu);
    cfg.run.mode = mode;
    cfg.run.plant.time_gap_s = time_gap;
    if ecu == EcuKind::Qemu {
        cfg.qemu = Some(qemu_config(c));
    }
    Ok(cfg)
}

fn cmd_run(a: RunArgs) -> Result<()> {
    let path = events_path(a.common.events.as_deref())?;
    let mut events = headway_io::events::read_events(&path)?;
    if let Some(n) = a.limit {
        events.truncate(n);
    }
    if events.is_empty() {
        bail!("{}: no events to run", path.display());
    }
    let (blob, name) = load_blob(a.common.blob.as_deref())?;
    let id = check_blob(blob.bytes()).with_context(|| format!("--blob {name}"))?;
    let mut cfg = session_config(a.ecu, a.mode, a.time_gap, &blob, &a.common)?;
    cfg.bus_listen = a.bus_listen.clone();
    cfg.wait_clients = a.wait_clients;
    cfg.bus = a.bus.clone();
    if let Some(iface) = headway_hil::sim::session::external_iface(&cfg)? {
        cfg.channel = iface.clone();
        if a.wait_clients > 0 {
            bail!("--wait-clients with --bus: a SocketCAN logger (candump -l {iface}) needs no waiting; start it first");
        }
        eprintln!("hil-sim run: bus socketcan:{iface}");
    }
    let out = headway_io::output::OutDir::create(&a.out)?;
    let announce = |addr: SocketAddr| eprintln!("hil-sim run: bus on socketcand://{addr}/vcan0");
    let merged = headway_hil::sim::output::run_parallel(
        &events,
        &blob,
        &cfg,
        &FaultSpec::none(),
        a.jobs,
        &announce,
    )?;
    let report = headway_hil::sim::output::report(&merged, &cfg, &path, &name, id)?;
    headway_hil::sim::output::write(&out, &report, &merged, &cfg.channel)?;
    println!(
        "hil-sim run: {} events, {} steps, {} collisions, min gap {:.2} m, max |jerk| {:.2} m/s³, {} bound violations, \
         {} fallback cycles, replay identical: {}, latency p50 {:.3} / p99 {:.3} / max {:.3} ms, {} deadline misses, \
         {:.0} cycles/s ({} jobs, {:.1} s) -> {}",
        report.metrics.events, report.metrics.steps, report.metrics.collisions, report.metrics.min_gap_m,
        report.metrics.max_abs_jerk, report.metrics.accel_bound_violations, report.metrics.fallback_cycles,
        report.replay_identical, report.latency_ms.p50, report.latency_ms.p99, report.latency_ms.max,
        report.deadline_misses, report.cycles_per_s, report.jobs, report.wall_s, a.out.display()
    );
    Ok(())
}

fn faults_inputs(a: FaultArgs) -> Result<headway_hil::fault_matrix::FaultsInputs> {
    let path = events_path(a.common.events.as_deref())?;
    let (blob, name) = load_blob(a.common.blob.as_deref())?;
    check_blob(blob.bytes()).with_context(|| format!("--blob {name}"))?;
    let mut cfg = session_config(a.ecu, LoopMode::Lockstep, a.time_gap, &blob, &a.common)?;
    cfg.bus = a.bus;
    if let Some(iface) = headway_hil::sim::session::external_iface(&cfg)? {
        cfg.channel = iface;
    }
    Ok(headway_hil::fault_matrix::FaultsInputs {
        events_file: path,
        blob,
        blob_name: name,
        session: cfg,
        sample: a.sample,
        only: a.only,
        out: a.out,
    })
}

fn cmd_bench(a: BenchArgs) -> Result<()> {
    let path = events_path(a.common.events.as_deref())?;
    let events = headway_io::events::read_events(&path)?;
    let (blob, _) = load_blob(a.common.blob.as_deref())?;
    let qemu = qemu_config(&a.common);
    let b = headway_hil::bench::run(
        &events,
        &blob,
        &qemu,
        a.events_native,
        a.events_qemu,
        a.realtime_s,
    )?;
    println!("{}", b.text());
    if let Some(dir) = a.out {
        let out = headway_io::output::OutDir::create(&dir)?;
        out.write_json("bench.json", &b)?;
    }
    Ok(())
}

fn cmd_qemu(a: QemuRunArgs) -> Result<()> {
    let mut cfg = QemuConfig::from_env(&headway_io::data_dir::workspace_root());
    if let Some(q) = a.qemu {
        cfg.qemu = q;
    }
    cfg.icount_shift = a.icount;
    cfg.extra_args = a.extra;
    let uart0 = a.uart_port.map_or(Uart0::Off, |port| Uart0::Tcp { port });
    let trace = if a.trace_exec {
        Trace::Exec
    } else {
        Trace::Off
    };
    let cmd = cfg.command(&a.elf, uart0, trace)?;
    if a.print {
        println!("{cmd:?}");
        return Ok(());
    }
    if !a.elf.is_file() {
        bail!(
            "{}: no such ELF (build it with `cargo xtask ecu`)",
            a.elf.display()
        );
    }
    let mut cmd = headway_hil::ecu::qemu::process::guarded(&cmd);
    eprintln!("hil-sim qemu: $ {cmd:?}");
    let mut qemu = QemuProcess::spawn(&mut cmd, "QEMU")?;
    let status = qemu.wait_timeout(Duration::from_secs(a.timeout_s))?;
    if !status.success() {
        eprintln!("hil-sim qemu: QEMU exited with {status}");
        std::process::exit(status.code().unwrap_or(1));
    }
    Ok(())
}
