//! A QEMU child process that cannot outlive its owner: killed (and reaped)
//! on drop and on timeout; killed by the kernel when hil-sim dies, even by
//! SIGKILL ([`guarded`]: `PR_SET_PDEATHSIG` through util-linux's `setpriv`,
//! so no `unsafe` here); and killed by [`kill_all`] from the SIGTERM/SIGINT
//! handler ([`crate::signals`]).
//!
//! The parent-death signal fires when the *thread* that started the child
//! exits, so a QEMU must be started by the thread that owns it (as every
//! session does: it boots, runs and drops its QEMU on one thread).
//!
//! ```
//! use headway_hil::ecu::qemu::process::QemuProcess;
//! use std::time::Duration;
//! // Any program stands in for QEMU here.
//! let mut p = QemuProcess::spawn(std::process::Command::new("sleep").arg("30"), "sleep")?;
//! let e = p.wait_timeout(Duration::from_millis(50)).unwrap_err();
//! assert!(e.to_string().contains("did not exit within"));
//! assert!(!p.is_running()); // killed on the timeout, not left behind
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::ffi::OsStr;
use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

/// The process ids of the running [`QemuProcess`]es, for [`kill_all`].
static RUNNING: Mutex<Vec<u32>> = Mutex::new(Vec::new());

/// `setpriv` (util-linux) on `PATH`, once; `None` when absent.
fn setpriv() -> Option<&'static PathBuf> {
    static SETPRIV: OnceLock<Option<PathBuf>> = OnceLock::new();
    SETPRIV
        .get_or_init(|| {
            let path = std::env::var_os("PATH")?;
            std::env::split_paths(&path)
                .map(|d| d.join("setpriv"))
                .find(|p| p.is_file())
        })
        .as_ref()
}

/// `cmd` (program, arguments, environment and working folder; stdin
/// null, the other stdio left to the caller) run under `setpriv
/// --pdeathsig KILL`, which sets `PR_SET_PDEATHSIG` and execs the program
/// in the same process: the kernel kills it when the thread that spawned
/// it exits, even if hil-sim is killed with SIGKILL. Without `setpriv` on
/// `PATH` the command runs as it is, with a warning on stderr.
///
/// ```
/// use headway_hil::ecu::qemu::process::guarded;
/// let mut cmd = std::process::Command::new("qemu-system-arm");
/// cmd.args(["-machine", "mps2-an386"]).env("X", "1");
/// let g = guarded(&cmd);
/// let args: Vec<_> = g.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
/// assert!(args.ends_with(&["-machine".to_string(), "mps2-an386".to_string()]));
/// if g.get_program() != "qemu-system-arm" {
///     assert_eq!(args[..4], ["--pdeathsig", "KILL", "--", "qemu-system-arm"]);
/// }
/// ```
pub fn guarded(cmd: &Command) -> Command {
    let mut out = match setpriv() {
        Some(sp) => {
            let mut c = Command::new(sp);
            c.args(["--pdeathsig", "KILL", "--"]).arg(cmd.get_program());
            c
        }
        None => {
            static WARNED: OnceLock<()> = OnceLock::new();
            WARNED.get_or_init(|| {
                eprintln!(
                    "hil-sim: setpriv (util-linux) not on PATH: a QEMU may outlive a hil-sim killed with SIGKILL"
                )
            });
            Command::new(cmd.get_program())
        }
    };
    out.args(cmd.get_args());
    for (k, v) in cmd.get_envs() {
        match v {
            Some(v) => out.env(k, v),
            None => out.env_remove(k),
        };
    }
    if let Some(d) = cmd.get_current_dir() {
        out.current_dir(d);
    }
    out.stdin(Stdio::null());
    out
}

/// Kill (SIGKILL) every running [`QemuProcess`]: the signal handler's
/// last act before hil-sim exits. Returns how many it signalled.
pub fn kill_all() -> usize {
    let pids = RUNNING.lock().map(|v| v.clone()).unwrap_or_default();
    for &pid in &pids {
        if let Ok(pid) = i32::try_from(pid) {
            let _ = nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(pid),
                nix::sys::signal::Signal::SIGKILL,
            );
        }
    }
    pids.len()
}

fn register(pid: u32) {
    if let Ok(mut v) = RUNNING.lock() {
        v.push(pid);
    }
}

fn unregister(pid: u32) {
    if let Ok(mut v) = RUNNING.lock() {
        v.retain(|&p| p != pid);
    }
}

/// The program a command runs, for messages (`setpriv`'s target when
/// [`guarded`]).
fn program_name(cmd: &Command) -> &OsStr {
    let mut args = cmd.get_args();
    if args.next().is_some_and(|a| a == "--pdeathsig") {
        if let Some(target) = args.nth(2) {
            return target;
        }
    }
    cmd.get_program()
}

/// A running QEMU (or whatever `Command` was given); killed on drop.
#[derive(Debug)]
pub struct QemuProcess {
    child: Child,
    what: String,
    status: Option<ExitStatus>,
}

/// What a program run to its exit printed (semihosting stdout).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunOutput {
    /// How it exited.
    pub status: ExitStatus,
    /// Its stdout, lossily UTF-8.
    pub stdout: String,
}

impl QemuProcess {
    /// Start `cmd`; `what` names it in errors.
    pub fn spawn(cmd: &mut Command, what: &str) -> Result<Self> {
        let child = cmd
            .spawn()
            .with_context(|| format!("start {what} ({:?})", program_name(cmd)))?;
        register(child.id());
        Ok(Self {
            child,
            what: what.to_string(),
            status: None,
        })
    }

    /// The process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// The child itself (its pipes).
    pub fn child_mut(&mut self) -> &mut Child {
        &mut self.child
    }

    /// Whether it is still running (reaps it if it has exited).
    pub fn is_running(&mut self) -> bool {
        if self.status.is_some() {
            return false;
        }
        match self.child.try_wait() {
            Ok(Some(s)) => {
                self.status = Some(s);
                unregister(self.child.id());
                false
            }
            Ok(None) => true,
            Err(_) => false,
        }
    }

    /// Kill it and reap it (nothing if it has exited already).
    pub fn kill(&mut self) {
        if self.is_running() {
            let _ = self.child.kill();
            if let Ok(s) = self.child.wait() {
                self.status = Some(s);
            }
            unregister(self.child.id());
        }
    }

    /// How it exited, once it has (`None` while running).
    pub fn exit_status(&mut self) -> Option<ExitStatus> {
        self.is_running();
        self.status
    }

    /// Wait for it to exit, at most `timeout`; past that it is killed and
    /// the result is an error.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if !self.is_running() {
                return self
                    .status
                    .with_context(|| format!("{}: lost track of the process", self.what));
            }
            if Instant::now() >= deadline {
                self.kill();
                bail!("{} did not exit within {timeout:?} (killed)", self.what);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Wait (at most `timeout`, then kill) while reading its piped stdout
    /// on a thread, so a chatty program cannot block on a full pipe.
    pub fn run_to_exit(mut self, timeout: Duration) -> Result<RunOutput> {
        let reader = self.child.stdout.take().map(|mut out| {
            std::thread::spawn(move || {
                let mut buf = Vec::new();
                let _ = out.read_to_end(&mut buf);
                buf
            })
        });
        let status = self.wait_timeout(timeout)?;
        let stdout = reader
            .map(|r| r.join().unwrap_or_default())
            .unwrap_or_default();
        Ok(RunOutput {
            status,
            stdout: String::from_utf8_lossy(&stdout).into_owned(),
        })
    }
}

impl Drop for QemuProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Stdio;

    /// Whether process `pid` exists (a zombie counts: it was not reaped).
    fn exists(pid: u32) -> bool {
        std::path::Path::new(&format!("/proc/{pid}")).exists()
    }

    fn sleeper() -> QemuProcess {
        QemuProcess::spawn(Command::new("sleep").arg("30"), "sleep").unwrap()
    }

    #[test]
    fn drop_kills_and_reaps() {
        let p = sleeper();
        let pid = p.id();
        assert!(exists(pid));
        drop(p);
        assert!(!exists(pid), "process {pid} outlived its QemuProcess");
    }

    #[test]
    fn a_timeout_kills_and_reaps() {
        let mut p = sleeper();
        let pid = p.id();
        let t = Instant::now();
        let e = p.wait_timeout(Duration::from_millis(100)).unwrap_err();
        assert!(t.elapsed() < Duration::from_secs(5));
        assert!(format!("{e}").contains("sleep did not exit within"), "{e}");
        assert!(!exists(pid));
    }

    #[test]
    fn a_program_that_exits_gives_its_status_and_output() {
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "echo hello; echo world; exit 3"])
            .stdout(Stdio::piped());
        let out = QemuProcess::spawn(&mut cmd, "sh")
            .unwrap()
            .run_to_exit(Duration::from_secs(10))
            .unwrap();
        assert_eq!(
            (out.status.code(), out.stdout.as_str()),
            (Some(3), "hello\nworld\n")
        );
        // More than a pipe holds: read while waiting, no deadlock.
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "head -c 300000 /dev/zero"])
            .stdout(Stdio::piped());
        let out = QemuProcess::spawn(&mut cmd, "sh")
            .unwrap()
            .run_to_exit(Duration::from_secs(10))
            .unwrap();
        assert_eq!(out.stdout.len(), 300_000);
    }

    #[test]
    fn a_missing_program_is_an_error_naming_it() {
        let e = QemuProcess::spawn(&mut Command::new("/no/such/qemu"), "QEMU").unwrap_err();
        assert!(format!("{e:#}").contains("start QEMU"), "{e:#}");
    }
}
