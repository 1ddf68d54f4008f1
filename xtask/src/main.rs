//! `cargo xtask`: the project's developer tasks, std only.
//!
//! - `cargo xtask test`: install what is missing (rustup target, Debian
//!   packages, the Python virtual environment under `target/venv`, the
//!   nightly toolchain and cargo-fuzz), then run every test: the workspace
//!   tests (the sharded-sweep test among them), the ECU cross build, QEMU
//!   and interop tests, `headway reproduce --quick` with the shipped policy
//!   (`policies/td3-i80`; without it the IDM parts), bounded fuzzing.
//! - `cargo xtask setup`: only the installation part.
//! - `cargo xtask ecu`: cross-build the ECU binaries (release): the
//!   wall-clock `headway-ecu` and the lockstep `headway-ecu-lockstep`.
//! - `cargo xtask fuzz [SECONDS]`: bounded run of every fuzz target.
//! - `cargo xtask bench-firmware`: exact instruction counts per inference
//!   under QEMU (portable and DSP kernels, 4-64-64-1 and 4-256-256-1) and the
//!   ECU's flash and RAM.
//! - `cargo xtask hil-all [JOBS]`: the closed loop over all 403 test
//!   events with the native ECU and with the QEMU ECU (its lockstep build;
//!   JOBS parallel QEMU sessions, default one per core), lockstep; writes `target/hil/all-{native,qemu}/hil.json`.
//! - `cargo xtask vcan`: the SocketCAN tests (`socketcan:vcan0`: the bus
//!   tests, the closed loop and the bus-level faults) in a small Linux guest
//!   under QEMU (x86-64, TCG) with the CAN modules of Debian's generic
//!   kernel; a step of `test` (see `vcan/mod.rs`).
//! - `cargo xtask python`: the Python package alone (a step of `test`):
//!   the venv, the wheel into `target/wheels` (maturin), its install, and
//!   `python/tests` against the release `headway` binary (build it first).
//! - `cargo xtask mutants`: cargo-mutants over the E2E, envelope and
//!   controller modules (kill rate; not part of `test`).

mod bench;
mod setup;
mod steps;
mod vcan;

use std::process::ExitCode;

/// `cargo xtask hil-all [JOBS]`: `hil-sim run` over all 403 test events,
/// lockstep, with the native ECU and then the QEMU ECU (JOBS sessions, default
/// one per core).
fn hil_all(jobs: Option<&str>) -> Result<(), String> {
    let jobs: usize = match jobs {
        Some(j) => j
            .parse()
            .map_err(|_| format!("hil-all: JOBS `{j}` is not a number"))?,
        None => std::thread::available_parallelism().map_or(2, |n| n.get()),
    };
    let env = setup::all()?;
    let elf = steps::build_ecu()?;
    let out = setup::root().join("target/hil");
    for (ecu, j) in [("native", 1), ("qemu", jobs)] {
        let dir = out.join(format!("all-{ecu}"));
        setup::run(
            std::process::Command::new("cargo")
                .current_dir(setup::root())
                .args([
                    "run",
                    "--release",
                    "-p",
                    "headway-hil",
                    "--bin",
                    "hil-sim",
                    "--",
                    "run",
                ])
                .args(["--ecu", ecu, "--mode", "lockstep", "--jobs", &j.to_string()])
                .arg("--out")
                .arg(&dir)
                .arg("--elf")
                .arg(&elf)
                .arg("--elf-lockstep")
                .arg(steps::lockstep_elf(&elf))
                .arg("--qemu")
                .arg(&env.qemu),
        )?;
    }
    Ok(())
}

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
        "vcan" => vcan::vcan(),
        "python" => setup::python_venv().and_then(|python| {
            steps::python_package(&setup::Env {
                python,
                qemu: std::path::PathBuf::new(),
            })
        }),
        "hil-all" => hil_all(args.get(1).map(String::as_str)),
        "help" | "--help" | "-h" => {
            println!("usage: cargo xtask <test|setup|ecu|fuzz [SECONDS]|bench-firmware|mutants|hil-all [JOBS]|vcan|python>");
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
