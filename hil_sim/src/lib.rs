//! Hardware-in-the-loop for the headway firmware (issue 5); the user guide
//! is `hil_sim/README.md`.
//!
//! - [`bus`]: one CAN bus interface ([`bus::CanBus`]) over a
//!   socketcand-compatible virtual bus (server and client), SLCAN (TCP or
//!   serial) and Linux SocketCAN.
//! - [`ecu`]: ECU runners: the firmware as a native process (an SLCAN
//!   server, [`ecu::native`], or attached to a bus, [`ecu::on_bus`]) and the
//!   Cortex-M4F binary under QEMU bridged onto a bus ([`ecu::qemu`]).
//!
//! # The native ECU over SLCAN
//!
//! ```text
//! cargo run -p hil_sim --bin hil-sim -- ecu --slcan-listen 127.0.0.1:7777
//! cargo run -p hil_sim --bin hil-sim -- ecu --slcan-listen 127.0.0.1:7777 \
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
pub mod sim;
