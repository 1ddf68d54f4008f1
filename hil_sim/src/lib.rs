//! Hardware-in-the-loop for the headway firmware (issue 5).
//!
//! So far: [`ecu::native`], the native ECU runner. It runs exactly the
//! firmware's `Controller` and `slcan` code, through the same sans-IO main
//! loop as the bare-metal ECU (`firmware::ecu_loop`), in a std process that
//! serves SLCAN over TCP like the QEMU ECU's UART0: same replies, same
//! acknowledgements, same 10 Hz cycle, same embedded policy blob. For the same
//! inputs at the same times it emits the same bytes as the target and as the
//! in-process controller (`tests/tests/native_ecu.rs` checks both).
//!
//! # Running it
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
//! host load (see [`ecu::native`]).
//!
//! # Talking to it with python-can
//!
//! ```text
//! import can
//! bus = can.Bus(interface="slcan", channel="socket://127.0.0.1:7777", bitrate=500000)
//! bus.send(can.Message(arbitration_id=0x200, data=..., is_extended_id=False))
//! msg = bus.recv(1.0)   # AccelCommand (0x100) every 100 ms once opened
//! ```
//!
//! From Rust, start it on a thread with [`ecu::native::NativeEcu::spawn`]
//! (port 0 picks a free port).
#![deny(missing_docs)]

pub mod ecu;
