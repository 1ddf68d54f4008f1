//! Helpers shared by the end-to-end tests in `tests/tests/`.

pub mod qemu;
