//! Installation of everything the tests need, idempotent: each step checks
//! first and installs only what is missing.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Python packages of the test virtual environment (interop with python-can
/// and cantools; onnxruntime/numpy check the exported ONNX actor).
pub const PYTHON_PACKAGES: &[&str] = &[
    "python-can==4.6.*",
    "cantools",
    "pyserial",
    "onnxruntime",
    "numpy",
    // The Python package (python/): its build backend, the gymnasium API
    // it implements, and onnx for the outside-actor test.
    "maturin>=1.9.4,<2",
    "gymnasium>=1.0",
    "onnx",
];

/// Debian packages the tests use.
pub const APT_PACKAGES: &[(&str, &str)] = &[
    ("qemu-system-arm", "qemu-system-arm"),
    ("arm-none-eabi-size", "binutils-arm-none-eabi"),
];

/// What set-up found or installed; exported to the tests as environment variables.
#[derive(Debug, Clone)]
pub struct Env {
    /// Python of the virtual environment (`HEADWAY_PYTHON`).
    pub python: PathBuf,
    /// `qemu-system-arm` (`HEADWAY_QEMU`).
    pub qemu: PathBuf,
}

/// The workspace root (parent of `xtask/`).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap_or(Path::new("."))
        .to_path_buf()
}

/// The cargo target folder (`$CARGO_TARGET_DIR`, else `target/` in the workspace).
pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
}

/// A binary of the workspace's release build, which must exist.
pub fn release_bin(name: &str) -> Result<PathBuf, String> {
    let p = target_dir().join("release").join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(format!(
            "{} is missing: the release build did not make it",
            p.display()
        ))
    }
}

/// Run a command, inheriting stdio; error if it fails.
pub fn run(cmd: &mut Command) -> Result<(), String> {
    eprintln!("xtask: $ {cmd:?}");
    let status = cmd
        .status()
        .map_err(|e| format!("cannot start {cmd:?}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{cmd:?} failed with {status}"))
    }
}

/// True when `prog` is found on PATH.
pub fn have(prog: &str) -> bool {
    which(prog).is_some()
}

/// Find `prog` on PATH.
pub fn which(prog: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(prog))
        .find(|p| p.is_file())
}

/// The rustup target for the ECU.
pub fn rust_target() -> Result<(), String> {
    rustup_target("thumbv7em-none-eabihf")
}

/// Add the rustup target `target` when it is not installed.
pub fn rustup_target(target: &str) -> Result<(), String> {
    let out = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output()
        .map_err(|e| format!("rustup not found: {e}"))?;
    if String::from_utf8_lossy(&out.stdout)
        .lines()
        .any(|l| l.trim() == target)
    {
        return Ok(());
    }
    run(Command::new("rustup").args(["target", "add", target]))
}

/// Whether this is a CI run (`CI=true` or `CI=1`).
pub fn is_ci() -> bool {
    matches!(
        std::env::var("CI").ok().as_deref().map(str::trim),
        Some("true" | "TRUE" | "True" | "1")
    )
}

/// Debian packages (as root with apt-get; otherwise say what to install).
pub fn apt() -> Result<(), String> {
    let missing: Vec<&str> = APT_PACKAGES
        .iter()
        .filter(|(bin, _)| !have(bin))
        .map(|(_, pkg)| *pkg)
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    if !have("apt-get") {
        return Err(format!(
            "missing programs; install the packages {missing:?}"
        ));
    }
    run(Command::new("apt-get").arg("update").arg("-q"))?;
    run(Command::new("apt-get")
        .args(["install", "-y", "-q", "--no-install-recommends"])
        .args(&missing)
        .env("DEBIAN_FRONTEND", "noninteractive"))
}

/// The Python virtual environment under `target/venv`.
pub fn python_venv() -> Result<PathBuf, String> {
    let venv = root().join("target/venv");
    let python = venv.join("bin/python");
    let stamp = venv.join(".headway-packages");
    let wanted = PYTHON_PACKAGES.join("\n");
    if python.is_file() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str())
    {
        return Ok(python);
    }
    let sys_python = which("python3").ok_or("python3 not found")?;
    run(Command::new(sys_python).args(["-m", "venv"]).arg(&venv))?;
    run(Command::new(&python)
        .args(["-m", "pip", "install", "-q", "--disable-pip-version-check"])
        .args(PYTHON_PACKAGES))?;
    std::fs::write(&stamp, wanted).map_err(|e| format!("cannot write {}: {e}", stamp.display()))?;
    Ok(python)
}

/// Nightly toolchain and cargo-fuzz (fuzzing only; the product builds on stable).
pub fn fuzz_tools() -> Result<(), String> {
    let out = Command::new("rustup")
        .args(["toolchain", "list"])
        .output()
        .map_err(|e| e.to_string())?;
    if !String::from_utf8_lossy(&out.stdout).contains("nightly") {
        run(Command::new("rustup").args([
            "toolchain",
            "install",
            "nightly",
            "--profile",
            "minimal",
        ]))?;
    }
    let ok = Command::new("cargo")
        .args(["+nightly", "fuzz", "--version"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        run(Command::new("cargo").args(["install", "cargo-fuzz", "--locked"]))?;
    }
    Ok(())
}

/// The installations that wait on the network: Debian packages, the
/// Python venv, the fuzzing tools.
pub fn installs() -> Result<Env, String> {
    apt()?;
    let python = python_venv()?;
    fuzz_tools()?;
    let qemu = which("qemu-system-arm").ok_or("qemu-system-arm still missing after apt")?;
    Ok(Env { python, qemu })
}

/// Every installation step.
pub fn all() -> Result<Env, String> {
    rust_target()?;
    installs()
}
