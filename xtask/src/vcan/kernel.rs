//! The guest's kernel: Debian's generic `linux-image-<ABI>-amd64`, which
//! builds CAN, CAN_RAW, CAN_DEV and VCAN as modules (the cloud kernel has
//! CAN off). The package name comes from the package index (what
//! `linux-image-amd64` depends on), not from a number written here; the
//! `.deb` is fetched with `apt-get download` into `target/vcan/kernel/` and
//! only the kernel image and the four modules are unpacked (cached).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::setup::run;

/// The meta package whose dependency names the current kernel package.
pub const META_PACKAGE: &str = "linux-image-amd64";

/// The CAN modules, in load order, as paths under `lib/modules/<ABI>/kernel/`.
pub const MODULES: &[&str] = &[
    "net/can/can.ko",
    "net/can/can-raw.ko",
    "drivers/net/can/dev/can-dev.ko",
    "drivers/net/can/vcan.ko",
];

/// A kernel image and its CAN modules, unpacked.
#[derive(Debug, Clone)]
pub struct Kernel {
    /// The package, e.g. `linux-image-6.1.0-59-amd64`.
    pub package: String,
    /// `vmlinuz-<ABI>`.
    pub vmlinuz: PathBuf,
    /// The modules of [`MODULES`], in load order.
    pub modules: Vec<PathBuf>,
}

/// The kernel package `linux-image-amd64` depends on, from
/// `apt-cache depends` output (`  Depends: linux-image-6.1.0-59-amd64`).
pub fn kernel_package(apt_cache_depends: &str) -> Option<String> {
    apt_cache_depends.lines().find_map(|l| {
        let dep = l.trim().strip_prefix("Depends:")?.trim();
        let dep = dep.trim_start_matches('<').trim_end_matches('>');
        (dep.starts_with("linux-image-") && dep.ends_with("-amd64") && dep != META_PACKAGE)
            .then(|| dep.to_string())
    })
}

/// Resolve the kernel package from the package index (after an
/// `apt-get update` when the index does not know the meta package).
pub fn resolve() -> Result<String, String> {
    let ask = || {
        Command::new("apt-cache")
            .args(["depends", META_PACKAGE])
            .output()
            .map_err(|e| format!("cannot run apt-cache: {e}"))
    };
    let mut out = ask()?;
    if kernel_package(&String::from_utf8_lossy(&out.stdout)).is_none() {
        run(Command::new("apt-get").args(["update", "-q"]))?;
        out = ask()?;
    }
    kernel_package(&String::from_utf8_lossy(&out.stdout)).ok_or_else(|| {
        format!(
            "no kernel package: `apt-cache depends {META_PACKAGE}` names no linux-image-*-amd64 \
             (stdout: {}; stderr: {})",
            String::from_utf8_lossy(&out.stdout).trim(),
            String::from_utf8_lossy(&out.stderr).trim()
        )
    })
}

/// The unpacked kernel in `dir/<package>/`, if complete.
fn unpacked(dir: &Path, package: &str) -> Option<Kernel> {
    let root = dir.join(package);
    let abi = package.strip_prefix("linux-image-")?;
    let vmlinuz = root.join(format!("boot/vmlinuz-{abi}"));
    let modules: Vec<PathBuf> = MODULES
        .iter()
        .map(|m| root.join(format!("lib/modules/{abi}/kernel/{m}")))
        .collect();
    (vmlinuz.is_file() && modules.iter().all(|m| m.is_file())).then(|| Kernel {
        package: package.into(),
        vmlinuz,
        modules,
    })
}

/// Resolve, download (once) and unpack (once) the kernel into `dir`.
pub fn fetch(dir: &Path) -> Result<Kernel, String> {
    let package = resolve()?;
    if let Some(k) = unpacked(dir, &package) {
        return Ok(k);
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let prefix = format!("{package}_");
    let find_deb = || {
        std::fs::read_dir(dir).ok().and_then(|rd| {
            rd.filter_map(Result::ok).map(|e| e.path()).find(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(&prefix) && n.ends_with(".deb"))
            })
        })
    };
    let deb = match find_deb() {
        Some(d) => d,
        None => {
            run(Command::new("apt-get")
                .current_dir(dir)
                .args(["download", "-q", &package]))
            .map_err(|e| format!("download of the kernel package {package}: {e}"))?;
            find_deb().ok_or_else(|| {
                format!(
                    "apt-get download {package} left no {prefix}*.deb in {}",
                    dir.display()
                )
            })?
        }
    };
    let abi = package.trim_start_matches("linux-image-");
    let root = dir.join(&package);
    std::fs::create_dir_all(&root).map_err(|e| format!("cannot create {}: {e}", root.display()))?;
    // Only the image and the four modules: `dpkg-deb --fsys-tarfile | tar -x MEMBERS`.
    let mut members = vec![format!("./boot/vmlinuz-{abi}")];
    members.extend(
        MODULES
            .iter()
            .map(|m| format!("./lib/modules/{abi}/kernel/{m}")),
    );
    let mut dpkg = Command::new("dpkg-deb")
        .arg("--fsys-tarfile")
        .arg(&deb)
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot run dpkg-deb: {e}"))?;
    let stdout = dpkg.stdout.take().ok_or("no dpkg-deb output")?;
    let tar = Command::new("tar")
        .arg("-x")
        .arg("-C")
        .arg(&root)
        .args(&members)
        .stdin(stdout)
        .status()
        .map_err(|e| format!("cannot run tar: {e}"))?;
    let dpkg = dpkg.wait().map_err(|e| format!("dpkg-deb: {e}"))?;
    if !tar.success() || !dpkg.success() {
        return Err(format!(
            "unpacking {} failed (dpkg-deb {dpkg}, tar {tar}): the package lacks one of {members:?} \
             (a kernel built without CAN/vcan modules?)",
            deb.display()
        ));
    }
    unpacked(dir, &package).ok_or_else(|| {
        format!(
            "{}: {members:?} not all unpacked from {}",
            root.display(),
            deb.display()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_package_comes_from_the_meta_package_dependency() {
        let out = "linux-image-amd64\n  Depends: linux-image-6.1.0-59-amd64\n";
        assert_eq!(
            kernel_package(out).as_deref(),
            Some("linux-image-6.1.0-59-amd64")
        );
        let virtual_dep = "linux-image-amd64\n  Depends: <linux-image-6.1.0-60-amd64>\n";
        assert_eq!(
            kernel_package(virtual_dep).as_deref(),
            Some("linux-image-6.1.0-60-amd64")
        );
        assert_eq!(kernel_package("linux-image-amd64\n"), None);
        assert_eq!(
            kernel_package("N: Unable to locate package linux-image-amd64\n"),
            None
        );
    }
}
