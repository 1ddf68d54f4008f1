//! ECU runners: the firmware as a process the simulator talks CAN to.
//!
//! - [`native`]: the firmware library in a std process behind a TCP SLCAN
//!   server (`hil-sim ecu --slcan-listen ADDR`).
//!
//! The QEMU runner (the Cortex-M4F binary under `qemu-system-arm`) and
//! attaching either to a bus (`--bus URL`) are still to come (issue 5).

pub mod native;
