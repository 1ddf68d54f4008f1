//! The test steps of `cargo xtask test`, in order.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use crate::setup::{self, root, run, Env};
use crate::vcan;

/// The lockstep ECU ELF built beside the timer ELF `elf` by [`build_ecu`].
pub fn lockstep_elf(elf: &std::path::Path) -> PathBuf {
    elf.with_file_name("headway-ecu-lockstep")
}

/// Cross-build the ECU binaries (release: `headway-ecu` on the board timer,
/// `headway-ecu-lockstep` for lockstep simulation, `kernel-check`) and
/// return the timer ELF's path (the lockstep one: [`lockstep_elf`]).
pub fn build_ecu() -> Result<PathBuf, String> {
    let ecu = root().join("firmware/ecu");
    if !ecu.join("Cargo.toml").is_file() {
        return Err("firmware/ecu/Cargo.toml is missing".into());
    }
    run(Command::new("cargo")
        .current_dir(&ecu)
        .args(["build", "--release"]))?;
    Ok(ecu.join("target/thumbv7em-none-eabihf/release/headway-ecu"))
}

/// Build every fuzz target (`cargo fuzz build`), so that [`fuzz`] only runs them.
pub fn build_fuzz_targets() -> Result<(), String> {
    if !root().join("fuzz/Cargo.toml").is_file() {
        return Ok(());
    }
    run(Command::new("cargo")
        .current_dir(root())
        .args(["+nightly", "fuzz", "build"]))
}

/// Bounded run of every fuzz target (`fuzz/`), `secs` seconds each.
pub fn fuzz(_env: &Env, secs: u64) -> Result<(), String> {
    let fuzz_dir = root().join("fuzz");
    if !fuzz_dir.join("Cargo.toml").is_file() {
        eprintln!("xtask: no fuzz/ folder yet, nothing to fuzz");
        return Ok(());
    }
    let out = Command::new("cargo")
        .current_dir(root())
        .args(["+nightly", "fuzz", "list"])
        .output()
        .map_err(|e| e.to_string())?;
    let list = String::from_utf8_lossy(&out.stdout).to_string();
    for target in list.lines().map(str::trim).filter(|l| !l.is_empty()) {
        run(Command::new("cargo").current_dir(root()).args([
            "+nightly",
            "fuzz",
            "run",
            target,
            "--",
            &format!("-max_total_time={secs}"),
        ]))?;
    }
    Ok(())
}

/// The three runs a new user makes on a fresh clone, from a folder outside
/// the workspace and with `HEADWAY_DATA` unset, so they read only what the
/// repository ships (`data/`, `policies/td3-i80/`, `configs/`), with the
/// release binary the workspace test build made (a `cargo run -p` here would
/// resolve another feature set and rebuild the dependency tree):
/// - `headway reproduce --quick`: every experiment end to end on the quick
///   protocol; its report must skip nothing (the fuel block included);
/// - `headway eval` of the shipped firmware blob on the 403 test events;
/// - `headway characterize --quick --check` of the shipped float policy and
///   of its firmware blob: the steady-state and string-stability lines of
///   docs/science.md §9.7 must hold;
/// - a short `headway train` (a few thousand steps).
pub fn standalone_runs() -> Result<(), String> {
    let headway = setup::release_bin("headway")?;
    let outside = root().join("target/xtask-standalone");
    let cwd = std::env::temp_dir().join("headway-xtask-cwd");
    for d in [&outside, &cwd] {
        let _ = std::fs::remove_dir_all(d);
        std::fs::create_dir_all(d).map_err(|e| format!("cannot create {}: {e}", d.display()))?;
    }
    let policy = root().join("policies/td3-i80");
    let headway_run = |args: &[&std::ffi::OsStr]| {
        run(Command::new(&headway)
            .current_dir(&cwd)
            .env_remove("HEADWAY_DATA")
            .env_remove("HEADWAY_SOURCE_DATA")
            .args(args))
    };
    let reproduce = outside.join("reproduce-quick");
    headway_run(&[
        "reproduce".as_ref(),
        "--quick".as_ref(),
        "--policy-dir".as_ref(),
        policy.as_os_str(),
        "--out".as_ref(),
        reproduce.as_os_str(),
    ])?;
    let report = std::fs::read_to_string(reproduce.join("report.json"))
        .map_err(|e| format!("reproduce --quick wrote no report.json: {e}"))?;
    // Pretty JSON, as every headway output (xtask keeps no JSON parser).
    if !report.contains("\"skipped\": []") {
        let at = report.find("\"skipped\"").unwrap_or(0);
        let part: String = report[at..].chars().take(600).collect();
        return Err(format!(
            "reproduce --quick on a plain clone skipped parts: {part}"
        ));
    }
    let blob = policy.join("policy.hwp");
    headway_run(&[
        "eval".as_ref(),
        "--policy".as_ref(),
        blob.as_os_str(),
        "--out".as_ref(),
        outside.join("eval").as_os_str(),
    ])?;
    for (file, out) in [
        ("actor.json", "characterize"),
        ("policy.hwp", "characterize-firmware"),
    ] {
        headway_run(&[
            "characterize".as_ref(),
            "--policy".as_ref(),
            policy.join(file).as_os_str(),
            "--quick".as_ref(),
            "--check".as_ref(),
            "--out".as_ref(),
            outside.join(out).as_os_str(),
        ])?;
    }
    let config = root().join("configs/td3.toml");
    headway_run(&[
        "train".as_ref(),
        "--config".as_ref(),
        config.as_os_str(),
        "--steps".as_ref(),
        "3000".as_ref(),
        "--out".as_ref(),
        outside.join("train").as_os_str(),
    ])?;
    for f in [
        "eval/eval.json",
        "characterize/characterize.json",
        "characterize-firmware/characterize.json",
        "train/training.json",
    ] {
        if !outside.join(f).is_file() {
            return Err(format!(
                "the plain-clone run wrote no {}",
                outside.join(f).display()
            ));
        }
    }
    eprintln!(
        "xtask: plain-clone runs in {} (report: reproduce-quick/report.md)",
        outside.display()
    );
    Ok(())
}

/// Build the Python package's wheel into `target/wheels` (maturin, the
/// workspace's release profile), install it into the test venv, and run
/// its tests (`python/tests`: gymnasium's `check_env`, the science
/// functions against the `headway` binary, an outside ONNX actor through
/// export to the firmware).
pub fn python_package(env: &Env) -> Result<(), String> {
    let wheels = setup::target_dir().join("wheels");
    // Only this build's wheel in the folder, so the install below is it.
    let _ = std::fs::remove_dir_all(&wheels);
    run(Command::new(&env.python)
        .current_dir(root().join("python"))
        .args(["-m", "maturin", "build", "--release", "--interpreter"])
        .arg(&env.python)
        .arg("--out")
        .arg(&wheels))?;
    let wheel = std::fs::read_dir(&wheels)
        .map_err(|e| format!("cannot list {}: {e}", wheels.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .ok_or_else(|| format!("maturin wrote no wheel into {}", wheels.display()))?;
    run(Command::new(&env.python)
        .args(["-m", "pip", "install", "-q", "--disable-pip-version-check"])
        .args(["--force-reinstall", "--no-deps"])
        .arg(&wheel))?;
    run(Command::new(&env.python)
        .current_dir(root())
        .args(["-m", "unittest", "discover", "-s", "python/tests", "-v"])
        .env("HEADWAY_BIN", setup::release_bin("headway")?))
}

/// Wall time of each step, printed at the end (`docs/benchmarks.md`
/// quotes it for the fresh-clone run).
struct Clock {
    started: Instant,
    steps: Vec<(&'static str, f64)>,
}

impl Clock {
    fn new() -> Self {
        Self {
            started: Instant::now(),
            steps: Vec::new(),
        }
    }

    /// Run `f` as the step `name`.
    fn step<T>(
        &mut self,
        name: &'static str,
        f: impl FnOnce() -> Result<T, String>,
    ) -> Result<T, String> {
        let t0 = Instant::now();
        let r = f();
        self.steps.push((name, t0.elapsed().as_secs_f64()));
        r
    }

    fn report(&self) {
        eprintln!("xtask: step times:");
        for (name, s) in &self.steps {
            eprintln!("xtask:   {name:<42} {s:>7.1} s");
        }
        eprintln!(
            "xtask:   {:<42} {:>7.1} s",
            "total",
            self.started.elapsed().as_secs_f64()
        );
    }
}

/// `cargo xtask test`: set-up, then every test.
///
/// The installs (Debian packages, the Python venv, the fuzzing tools) wait
/// mostly on the network and run on a thread beside the compiles. The
/// workspace is compiled once (`cargo test --workspace --release
/// --no-run`: one feature set for every crate), and later steps run the
/// binaries that build made.
pub fn test(_args: &[String]) -> Result<(), String> {
    let mut clock = Clock::new();
    setup::rust_target()?;
    // The fuzz targets' build (nightly, sanitizers, libFuzzer's C++) and the
    // vcan guest's musl build (its own target folder) run on the same thread
    // after the installs: they fill the core the workspace build leaves idle
    // in its serial stretches. A vcan failure is reported at its step.
    let installs = std::thread::spawn(|| {
        let env = setup::installs()?;
        build_fuzz_targets()?;
        let t0 = Instant::now();
        let guest = vcan::prepare();
        eprintln!(
            "xtask: vcan guest prepared (installs, kernel, musl build) in {:.1} s on the install thread",
            t0.elapsed().as_secs_f64()
        );
        Ok::<_, String>((env, guest))
    });
    let ecu = clock.step("ECU cross build", build_ecu)?;
    clock.step("workspace build (release, tests)", || {
        run(Command::new("cargo").current_dir(root()).args([
            "test",
            "--workspace",
            "--release",
            "--no-run",
        ]))
    })?;
    let (env, guest) = clock.step("installs, fuzz and vcan builds (rest)", || {
        installs
            .join()
            .map_err(|_| "the installation thread panicked".to_string())?
    })?;
    let envs = [
        ("HEADWAY_PYTHON", env.python.clone()),
        ("HEADWAY_QEMU", env.qemu.clone()),
        ("HEADWAY_ECU_LOCKSTEP_ELF", lockstep_elf(&ecu)),
        ("HEADWAY_ECU_ELF", ecu),
    ];
    clock.step("workspace tests", || {
        let mut cmd = Command::new("cargo");
        cmd.current_dir(root())
            .args(["test", "--workspace", "--release"]);
        for (k, v) in &envs {
            cmd.env(k, v);
        }
        run(&mut cmd)
    })?;
    clock.step("vcan guest (SocketCAN tests under QEMU)", || match guest? {
        vcan::Prepared::Ready(g) => {
            let s = vcan::boot_and_check(&g, &env.python)?;
            let in_steps: f64 = s.steps.iter().map(|x| x.secs).sum();
            eprintln!(
                "xtask: vcan guest wall time {:.1} s ({} steps, {in_steps:.1} s of it)",
                s.wall_s,
                s.steps.len()
            );
            Ok(())
        }
        vcan::Prepared::Unavailable(why) => {
            eprintln!("xtask: vcan guest: skipped: {why}");
            Ok(())
        }
    })?;
    clock.step("Python package (wheel, install, tests)", || {
        python_package(&env)
    })?;
    clock.step(
        "plain-clone runs (reproduce, eval, train, ...)",
        standalone_runs,
    )?;
    clock.step("fuzzing (15 s a target)", || fuzz(&env, 15))?;
    clock.report();
    eprintln!("xtask: all tests passed");
    Ok(())
}

/// `cargo xtask mutants`: mutation testing of the firmware's safety-relevant
/// modules (E2E receive checks, the envelope, the controller) with
/// cargo-mutants. Not part of `test` (it rebuilds once per mutant); the kill
/// rates it printed are recorded in the README.
pub fn mutants() -> Result<(), String> {
    let ok = Command::new("cargo")
        .args(["mutants", "--version"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        run(Command::new("cargo").args(["install", "cargo-mutants", "--locked"]))?;
    }
    run(Command::new("cargo").current_dir(root()).args([
        "mutants",
        "-p",
        "headway-firmware",
        "-f",
        "firmware/src/e2e.rs",
        "-f",
        "firmware/src/envelope.rs",
        "-f",
        "firmware/src/controller/*.rs",
        "--timeout",
        "120",
        "--",
        "--lib",
        "--tests",
    ]))
}
