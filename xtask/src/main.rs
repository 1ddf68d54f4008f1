//! `cargo xtask`: the project's developer tasks, std only.
//!
//! - `cargo xtask test`: install what is missing (rustup target, Debian
//!   packages, the Python virtual environment under `target/venv`, the
//!   nightly toolchain and cargo-fuzz), then run every test: the workspace
//!   tests (the sharded-sweep test among them), the ECU cross build, QEMU
//!   and interop tests, `headway reproduce --quick` with the shipped policy
//!   (`policies/td3-i80`; without it the IDM parts), bounded fuzzing.
//! - `cargo xtask setup`: only the installation part.
//! - `cargo xtask ecu`: cross-build the ECU binary (release).
//! - `cargo xtask fuzz [SECONDS]`: bounded run of every fuzz target.
//! - `cargo xtask bench-firmware`: exact instruction counts per inference
//!   under QEMU (portable and DSP kernels, 4-64-64-1 and 4-256-256-1) and the
//!   ECU's flash and RAM.
//! - `cargo xtask mutants`: cargo-mutants over the E2E, envelope and
//!   controller modules (kill rate; not part of `test`).

mod bench;
mod setup;
mod steps;

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cmd = args.first().map(String::as_str).unwrap_or("help");
    let result = match cmd {
        "test" => steps::test(&args[1..]),
        "setup" => setup::all().map(|_| ()),
        "ecu" => steps::build_ecu().map(|_| ()),
        "fuzz" => {
            let secs = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
            setup::all().and_then(|env| steps::fuzz(&env, secs))
        }
        "bench-firmware" => bench::bench_firmware(),
        "mutants" => steps::mutants(),
        "help" | "--help" | "-h" => {
            println!("usage: cargo xtask <test|setup|ecu|fuzz [SECONDS]|bench-firmware|mutants>");
            Ok(())
        }
        other => Err(format!(
            "unknown xtask command `{other}` (try `cargo xtask help`)"
        )),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}
