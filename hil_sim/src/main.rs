//! `hil-sim`: hardware-in-the-loop runner (issue 5). For now only `ecu`, the
//! native ECU process; see the `hil_sim` library docs.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use hil_sim::ecu::native::{check_blob, serve, Blob, ClockMode, NativeEcuConfig};

/// Hardware-in-the-loop for the headway firmware.
#[derive(Debug, Parser)]
#[command(name = "hil-sim", version)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Run the native ECU: the firmware's controller and SLCAN code in this
    /// process, serving SLCAN over TCP like the QEMU ECU's UART (one client
    /// at a time; python-can: `can.Bus(interface="slcan",
    /// channel="socket://ADDR")`). Runs until killed.
    Ecu {
        /// Address to serve SLCAN on, e.g. 127.0.0.1:7777 (port 0: any free
        /// port, printed at start).
        #[arg(long, value_name = "ADDR")]
        slcan_listen: SocketAddr,
        /// Policy blob (.hwp) to run instead of the embedded one (the target
        /// ECU's firmware/ecu/policy/synthetic-4-64-64-1.hwp). A blob that
        /// fails the boot check is an error.
        #[arg(long, value_name = "FILE")]
        blob: Option<PathBuf>,
        /// Cycle clock: `wall` (10 Hz from a monotonic clock) or `lockstep`
        /// (a cycle as soon as each cycle's RadarTarget and EgoMotion
        /// arrived, on virtual time).
        #[arg(long, value_enum, default_value_t = ClockMode::Wall)]
        clock: ClockMode,
    },
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Cmd::Ecu {
            slcan_listen,
            blob,
            clock,
        } => run_ecu(slcan_listen, blob, clock),
    }
}

fn run_ecu(listen: SocketAddr, blob: Option<PathBuf>, clock: ClockMode) -> Result<()> {
    let (blob, name) = match &blob {
        Some(path) => (Blob::from_file(path)?, path.display().to_string()),
        None => (Blob::embedded(), "embedded synthetic-4-64-64-1.hwp".into()),
    };
    let id = check_blob(blob.bytes()).with_context(|| format!("--blob {name}"))?;
    let listener = std::net::TcpListener::bind(listen)
        .with_context(|| format!("--slcan-listen {listen}: bind"))?;
    let addr = listener.local_addr().context("local address")?;
    eprintln!(
        "hil-sim ecu: SLCAN on socket://{addr}, blob {name} (policy id {id:#010x}), clock {clock:?}"
    );
    let config = NativeEcuConfig {
        clock,
        ..NativeEcuConfig::default()
    };
    serve(listener, blob.bytes(), &config, &AtomicBool::new(false))
}
