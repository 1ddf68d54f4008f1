//! `cargo xtask vcan`: the SocketCAN tests in a small Linux guest under
//! QEMU, for machines whose kernel has no `AF_CAN` (and CI).
//!
//! [`prepare`] installs what is missing (`qemu-system-x86`,
//! `busybox-static`, the `x86_64-unknown-linux-musl` target), fetches the
//! kernel package ([`kernel`]) and builds the guest's programs, static, for
//! musl, in their own target folder (`target/vcan/cargo`, so the build can
//! run beside the workspace build): `hil-sim` and the SocketCAN test binary
//! (`hil_sim/tests/socketcan.rs`). [`boot_and_check`] packs the initramfs
//! ([`newc`]: busybox, the modules, the programs, `init.sh`, `steps.sh`, the
//! shipped test events and policy blob), boots it ([`guest`]), reads the
//! steps' exit codes and the results archive from the second serial port,
//! and runs the host-side checks on the results (`tests/tests/vcan_guest.rs`:
//! the closed loop and the faults on vcan0 against the socketcand bus, the
//! candump log of vcan0 decoded with cantools).
//!
//! A missing kernel package, a failed step or a boot timeout is an error,
//! with the guest log printed under `CI=true` (kept in
//! `target/vcan/guest/console.log` either way). Outside CI, where the tools
//! cannot be installed (not root, no apt-get), the step says so and is
//! skipped.

pub mod guest;
pub mod kernel;
pub mod newc;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use crate::setup::{self, have, root, run, which};

/// The rustup target of the guest's programs.
pub const MUSL: &str = "x86_64-unknown-linux-musl";
/// Debian packages the guest needs: (program or file that shows it, package).
pub const APT_PACKAGES: &[(&str, &str)] = &[
    ("qemu-system-x86_64", "qemu-system-x86"),
    ("/bin/busybox", "busybox-static"),
];
/// Guest memory, MiB (the initramfs unpacks into it).
const MEMORY_MIB: u32 = 512;
/// Boot timeout, s (`HEADWAY_VCAN_TIMEOUT_S` overrides).
const TIMEOUT_S: u64 = 420;

/// The guest's `/init` and its steps.
const INIT_SH: &str = include_str!("init.sh");
const STEPS_SH: &str = include_str!("steps.sh");

/// Everything the guest needs, built or fetched.
#[derive(Debug, Clone)]
pub struct Guest {
    /// `qemu-system-x86_64`.
    pub qemu: PathBuf,
    /// Static busybox.
    pub busybox: PathBuf,
    /// The kernel and its CAN modules.
    pub kernel: kernel::Kernel,
    /// `hil-sim`, static musl.
    pub hil_sim: PathBuf,
    /// The SocketCAN test binary, static musl.
    pub socketcan_test: PathBuf,
}

/// What [`prepare`] found.
#[derive(Debug, Clone)]
pub enum Prepared {
    /// Ready to boot.
    Ready(Guest),
    /// The tools cannot be installed here (outside CI only): why.
    Unavailable(String),
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

fn installed(probe: &str, package: &str) -> bool {
    if probe.starts_with('/') {
        // A file another package may also provide (busybox): ask dpkg.
        Path::new(probe).is_file()
            && Command::new("dpkg-query")
                .args(["-W", "-f=${Status}", package])
                .output()
                .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
    } else {
        have(probe)
    }
}

/// Install the Debian packages and the musl target where missing; `Err`
/// with the reason when they are missing and cannot be installed here.
fn install() -> Result<Result<(), String>, String> {
    let missing: Vec<&str> = APT_PACKAGES
        .iter()
        .filter(|(probe, pkg)| !installed(probe, pkg))
        .map(|(_, pkg)| *pkg)
        .collect();
    if !missing.is_empty() {
        if !have("apt-get") || !is_root() {
            return Ok(Err(format!(
                "the vcan guest needs the Debian packages {missing:?}, and they cannot be \
                 installed here (apt-get as root)"
            )));
        }
        let install = || {
            run(Command::new("apt-get")
                .args(["install", "-y", "-q", "--no-install-recommends"])
                .args(&missing)
                .env("DEBIAN_FRONTEND", "noninteractive"))
        };
        if install().is_err() {
            run(Command::new("apt-get").args(["update", "-q"]))?;
            install()?;
        }
    }
    setup::rustup_target(MUSL)?;
    Ok(Ok(()))
}

/// The cargo target folder of the guest's build.
fn build_dir() -> PathBuf {
    root().join("target/vcan/cargo")
}

/// Build `hil-sim` and the SocketCAN test binary for musl (release, no
/// debug info, stripped: a smaller initramfs); their paths.
pub fn build_programs() -> Result<(PathBuf, PathBuf), String> {
    let mut cmd = Command::new("cargo");
    cmd.current_dir(root())
        .args(["test", "--release", "--no-run", "--target", MUSL])
        .args(["-p", "headway-hil", "--test", "socketcan"])
        .args(["--message-format", "json-render-diagnostics"])
        .env("CARGO_TARGET_DIR", build_dir())
        .env("CARGO_PROFILE_RELEASE_DEBUG", "false")
        .env("CARGO_PROFILE_RELEASE_STRIP", "symbols");
    eprintln!("xtask: $ {cmd:?}");
    let out = cmd
        .stderr(std::process::Stdio::inherit())
        .output()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "the musl build of the guest's programs failed ({})",
            out.status
        ));
    }
    // The test binary's path from cargo's JSON messages (xtask has no JSON
    // parser: the one `executable` of the `socketcan` test target).
    let stdout = String::from_utf8_lossy(&out.stdout);
    let test = stdout
        .lines()
        .filter(|l| {
            l.contains("\"reason\":\"compiler-artifact\"") && l.contains("\"name\":\"socketcan\"")
        })
        .find_map(|l| {
            let at = l.find("\"executable\":\"")? + "\"executable\":\"".len();
            let end = l[at..].find('"')?;
            Some(PathBuf::from(&l[at..at + end]))
        })
        .ok_or("the musl build named no executable for the socketcan test")?;
    let hil_sim = build_dir().join(MUSL).join("release/hil-sim");
    for p in [&test, &hil_sim] {
        if !p.is_file() {
            return Err(format!("{} is missing after the musl build", p.display()));
        }
    }
    Ok((hil_sim, test))
}

/// Installs, the kernel, the musl builds. Under `CI=true` every failure is
/// an error; outside CI, tools that cannot be installed give
/// [`Prepared::Unavailable`].
pub fn prepare() -> Result<Prepared, String> {
    if let Err(why) = install()? {
        if setup::is_ci() {
            return Err(format!("CI=true: {why}"));
        }
        return Ok(Prepared::Unavailable(why));
    }
    let kernel = kernel::fetch(&root().join("target/vcan/kernel"))?;
    let (hil_sim, socketcan_test) = build_programs()?;
    Ok(Prepared::Ready(Guest {
        qemu: which("qemu-system-x86_64").ok_or("qemu-system-x86_64 still missing after apt")?,
        busybox: PathBuf::from("/bin/busybox"),
        kernel,
        hil_sim,
        socketcan_test,
    }))
}

fn read(p: &Path) -> Result<Vec<u8>, String> {
    std::fs::read(p).map_err(|e| format!("cannot read {}: {e}", p.display()))
}

/// The initramfs: busybox, the CAN modules, the programs, the scripts, the
/// shipped test events and the policy blob.
pub fn initramfs(g: &Guest) -> Result<Vec<u8>, String> {
    use newc::Kind;
    let mut a = newc::Archive::new();
    for d in [
        "bin",
        "dev",
        "proc",
        "sys",
        "tmp",
        "lib",
        "lib/modules",
        "headway",
        "headway/data",
        "headway/data/ngsim-i80",
        "headway/data/ngsim-i80/zhu2020-test",
    ] {
        a.add(d, 0o755, &Kind::Dir);
    }
    // The console before devtmpfs is mounted: /init's first output needs it.
    a.add("dev/console", 0o600, &Kind::CharDev(5, 1));
    a.add("init", 0o755, &Kind::File(INIT_SH.as_bytes().to_vec()));
    a.add("bin/busybox", 0o755, &Kind::File(read(&g.busybox)?));
    for (m, path) in kernel::MODULES.iter().zip(&g.kernel.modules) {
        let name = Path::new(m)
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or(m);
        a.add(
            &format!("lib/modules/{name}"),
            0o644,
            &Kind::File(read(path)?),
        );
    }
    a.add("headway/hil-sim", 0o755, &Kind::File(read(&g.hil_sim)?));
    a.add(
        "headway/socketcan-test",
        0o755,
        &Kind::File(read(&g.socketcan_test)?),
    );
    a.add(
        "headway/steps.sh",
        0o644,
        &Kind::File(STEPS_SH.as_bytes().to_vec()),
    );
    a.add(
        "headway/policy.hwp",
        0o644,
        &Kind::File(read(&root().join("policies/td3-i80/policy.hwp"))?),
    );
    a.add(
        "headway/data/ngsim-i80/zhu2020-test/events.csv.gz",
        0o644,
        &Kind::File(read(
            &root().join("data/ngsim-i80/zhu2020-test/events.csv.gz"),
        )?),
    );
    Ok(a.finish())
}

/// What a guest run measured.
#[derive(Debug, Clone)]
pub struct Summary {
    /// QEMU start to power-off, s.
    pub wall_s: f64,
    /// The guest's steps.
    pub steps: Vec<guest::Step>,
}

/// Fail with the guest log: all of it under CI, its end otherwise.
fn fail_with_log(what: String, console: &Path) -> String {
    let log = if setup::is_ci() {
        String::from_utf8_lossy(&std::fs::read(console).unwrap_or_default()).into_owned()
    } else {
        guest::tail(console, 6000)
    };
    eprintln!(
        "xtask: ---- guest log ({}{}) ----\n{log}\nxtask: ---- end of guest log ----",
        console.display(),
        if setup::is_ci() {
            ""
        } else {
            ", last 6000 bytes"
        }
    );
    format!("vcan guest: {what} (guest log: {})", console.display())
}

/// Pack, boot, read the results, run the host-side checks with `python`
/// (the test venv's, for cantools).
pub fn boot_and_check(g: &Guest, python: &Path) -> Result<Summary, String> {
    let dir = root().join("target/vcan/guest");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let initrd = dir.join("initramfs.cpio");
    let bytes = initramfs(g)?;
    std::fs::write(&initrd, &bytes)
        .map_err(|e| format!("cannot write {}: {e}", initrd.display()))?;
    eprintln!(
        "xtask: vcan guest: kernel {} , initramfs {:.1} MB",
        g.kernel.package,
        bytes.len() as f64 / 1e6
    );
    let timeout = std::env::var("HEADWAY_VCAN_TIMEOUT_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(TIMEOUT_S);
    let boot = guest::Boot {
        qemu: g.qemu.clone(),
        kernel: g.kernel.vmlinuz.clone(),
        initrd,
        memory_mib: MEMORY_MIB,
        timeout: Duration::from_secs(timeout),
        dir: dir.clone(),
    };
    let outcome = boot.run()?;
    let text =
        String::from_utf8_lossy(&std::fs::read(&outcome.serial1).unwrap_or_default()).into_owned();
    let results = guest::parse(&text).map_err(|e| fail_with_log(e, &outcome.console))?;
    for s in &results.steps {
        eprintln!(
            "xtask: vcan guest: step {:<18} rc {:>3} {:>6.1} s",
            s.name, s.rc, s.secs
        );
    }
    if !outcome.exited {
        return Err(fail_with_log(
            format!(
                "boot timeout: QEMU {} (HEADWAY_VCAN_TIMEOUT_S={timeout})",
                outcome.status
            ),
            &outcome.console,
        ));
    }
    let failed: Vec<String> = results
        .steps
        .iter()
        .filter(|s| s.rc != 0)
        .map(|s| format!("{} (rc {}, log results/{}.log)", s.name, s.rc, s.name))
        .collect();
    if results.steps.is_empty() || !failed.is_empty() {
        return Err(fail_with_log(
            format!(
                "steps failed: {} (notes: {:?})",
                if failed.is_empty() {
                    "no step ran".to_string()
                } else {
                    failed.join(", ")
                },
                results.notes
            ),
            &outcome.console,
        ));
    }
    let archive = results.archive.ok_or_else(|| {
        fail_with_log(
            "no results archive between the markers".into(),
            &outcome.console,
        )
    })?;
    let tgz = dir.join("results.tar.gz");
    std::fs::write(&tgz, archive).map_err(|e| format!("cannot write {}: {e}", tgz.display()))?;
    let out = dir.join("results");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    run(Command::new("tar")
        .arg("-xzf")
        .arg(&tgz)
        .arg("-C")
        .arg(&out))?;
    eprintln!(
        "xtask: vcan guest: {:.1} s wall (QEMU start to power-off; guest uptime {:.1} s), results in {}",
        outcome.wall_s,
        results.done_uptime_s.unwrap_or(f64::NAN),
        out.display()
    );
    // The host-side checks, with the feature set of the workspace build.
    run(Command::new("cargo")
        .current_dir(root())
        .args([
            "test",
            "--workspace",
            "--release",
            "--test",
            "vcan_guest",
            "--",
            "--ignored",
        ])
        .env("HEADWAY_VCAN_RESULTS", &out)
        .env("HEADWAY_PYTHON", python))?;
    Ok(Summary {
        wall_s: outcome.wall_s,
        steps: results.steps,
    })
}

/// `cargo xtask vcan`: prepare, boot, check.
pub fn vcan() -> Result<(), String> {
    let python = setup::python_venv()?;
    match prepare()? {
        Prepared::Unavailable(why) => {
            eprintln!("xtask: vcan: skipped: {why}");
            Ok(())
        }
        Prepared::Ready(g) => boot_and_check(&g, &python).map(|s| {
            eprintln!("xtask: vcan: passed; guest wall time {:.1} s", s.wall_s);
        }),
    }
}
