//! # firmware
//!
//! The `#![no_std]`, allocation-free core of the headway ECU. Every module is
//! sans-IO: it is fed bytes and timestamps and returns bytes, so the same code
//! runs on the Cortex-M4F target (under QEMU or on hardware), in a native ECU
//! process, and in-process on the host for replay, with bit-identical output.
//!
//! Module map (dependency order, lowest first):
//! - [`wire`]: CAN frames of `headway.dbc`, smoltcp-style views and reprs.
//! - [`e2e`]: alive counter + CRC-8/SAE-J1850 protection and receive checks.
//! - [`plausibility`]: physical-range and stuck-signal checks of the inputs.
//! - [`policy`]: the `.hwp` policy blob and the fixed-point MLP forward pass.
//! - [`envelope`]: the safety envelope applied after the policy.
//! - [`controller`]: the 10 Hz sans-IO state machine tying it all together.
//! - [`slcan`]: the Lawicel ASCII protocol used over the ECU's UART.
//! - [`ecu_loop`]: the sans-IO main loop (SLCAN bytes + time in, bytes out)
//!   shared by the bare-metal ECU and the native ECU process.
//!
//! `unsafe` is denied crate-wide; the only exception, `policy::kernel::dsp`
//! (the SMLAL inline assembly), opts out with `#[allow(unsafe_code)]` on its
//! module declaration, so the compiler enforces "unsafe only in the DSP
//! kernel".
#![no_std]
#![deny(unsafe_code)]
#![forbid(unsafe_op_in_unsafe_fn)]
#![deny(missing_docs)]

pub mod controller;
pub mod e2e;
pub mod ecu_loop;
pub mod envelope;
pub mod plausibility;
pub mod policy;
pub mod slcan;
pub mod wire;
