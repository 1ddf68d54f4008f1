//! Hardware-in-the-loop for the headway firmware; the user guide
//! is `hil_sim/README.md`.
//!
//! Modules, lowest first:
//!
//! - [`bus`]: one CAN bus interface ([`bus::CanBus`]) over a
//!   socketcand-compatible virtual bus ([`bus::socketcand`]: the protocol's
//!   parser, the per-connection session state machine, server and client),
//!   SLCAN (TCP or serial), Linux SocketCAN (with kernel acceptance
//!   filters), a logger node ([`bus::logger`]) and candump logs.
//! - [`ecu`]: ECU runners: the firmware as a native process (an SLCAN
//!   server, [`ecu::native`], or attached to a bus, [`ecu::on_bus`]) and the
//!   Cortex-M4F binary under QEMU ([`ecu::qemu`]: the project's one QEMU
//!   launcher, its options in `firmware/ecu/qemu.args`, and the bridge onto a
//!   bus).
//! - [`sim`]: the closed loop: the plant (vehicle and radar of one NGSIM
//!   event, [`sim::plant`]), the fault injector ([`sim::faults`]), the loop
//!   over a bus ([`sim::run`]), the in-process replay ([`sim::replay`]),
//!   metrics ([`sim::report`]), one session with its bus (its own
//!   socketcand server, or a SocketCAN interface) and ECU
//!   ([`sim::session`]) and parallel runs with their outputs
//!   ([`sim::output`]). The frames of a cycle and the replay go through the
//!   one firmware-cycle driver, `headway_sim::models::firmware`.
//! - [`fault_matrix`]: `hil-sim faults`, every fault with its expectation
//!   over a fixed sample of events.
//! - [`bench`]: `hil-sim bench`, throughput and latency figures.
//!
//! The binary `hil-sim` (`src/main.rs`) parses the command line and calls
//! one of these per command; `hil-sim qemu` runs an ECU binary with the
//! launcher's options (what `cargo xtask bench-firmware` uses).
//!
//! # The native ECU over SLCAN
//!
//! ```text
//! cargo run -p headway-hil --bin hil-sim -- ecu --slcan-listen 127.0.0.1:7777
//! cargo run -p headway-hil --bin hil-sim -- ecu --slcan-listen 127.0.0.1:7777 \
//!     --blob policy.hwp --clock lockstep
//! ```
//!
//! `--clock wall` (default) drives the cycle from a monotonic clock;
//! `--clock lockstep` runs a cycle as soon as each cycle's `RadarTarget` and
//! `EgoMotion` have arrived, on virtual time, so the output does not depend on
//! host load (see [`ecu::native`]). python-can talks to it with
//! `can.Bus(interface="slcan", channel="socket://127.0.0.1:7777")`.
#![deny(missing_docs)]

pub mod bench;
pub mod bus;
pub mod ecu;
pub mod fault_matrix;
pub mod signals;
pub mod sim;
