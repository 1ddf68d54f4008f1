//! No QEMU outlives hil-sim: `hil-sim run --ecu qemu` (and `hil-sim
//! qemu`) killed with SIGTERM, SIGINT or SIGKILL while its QEMU runs leaves
//! no QEMU behind. A shell script stands in for `qemu-system-arm`: it
//! writes its pid and sleeps (it never opens UART0, so the session is
//! still booting it when the signal comes).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn fake_qemu(dir: &Path) -> PathBuf {
    let p = dir.join("qemu-system-arm");
    std::fs::write(
        &p,
        "#!/bin/sh\necho \"$$\" > \"$(dirname \"$0\")/qemu.pid\"\nexec sleep 60\n",
    )
    .unwrap();
    let mut perm = std::fs::metadata(&p).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perm, 0o755);
    std::fs::set_permissions(&p, perm).unwrap();
    p
}

/// Whether `pid` runs (a zombie does not: it has exited, and a container's
/// PID 1 may never reap what was reparented to it).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rsplit(')')
            .next()
            .and_then(|rest| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

fn wait_for_pid(dir: &Path, hil: &mut Child) -> u32 {
    let t = Instant::now();
    loop {
        if let Ok(s) = std::fs::read_to_string(dir.join("qemu.pid")) {
            if let Ok(pid) = s.trim().parse() {
                return pid;
            }
        }
        if let Ok(Some(status)) = hil.try_wait() {
            panic!("hil-sim exited ({status}) before starting QEMU");
        }
        assert!(t.elapsed() < Duration::from_secs(20), "no QEMU started");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn gone_within(pid: u32, d: Duration) -> bool {
    let t = Instant::now();
    while t.elapsed() < d {
        if !alive(pid) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    !alive(pid)
}

fn hil_run(dir: &Path, qemu: &Path) -> Child {
    let events = dir.join("events.csv");
    let mut csv = String::from(
        "event,step,t_s,gap_m,follower_speed_mps,relative_speed_mps,leader_speed_mps\n",
    );
    for i in 0..20 {
        csv.push_str(&format!("1,{i},{:.1},20,10,0,10\n", i as f64 * 0.1));
    }
    std::fs::write(&events, csv).unwrap();
    Command::new(env!("CARGO_BIN_EXE_hil-sim"))
        .args(["run", "--ecu", "qemu", "--events"])
        .arg(&events)
        .arg("--qemu")
        .arg(qemu)
        .arg("--elf")
        .arg(qemu)
        .arg("--elf-lockstep")
        .arg(qemu)
        .arg("--out")
        .arg(dir.join("out"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([format!("-{sig}"), pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig} {pid}");
}

#[test]
fn sigterm_and_sigint_stop_qemu_and_exit_128_plus_the_signal() {
    for (sig, code) in [("TERM", 143), ("INT", 130)] {
        let dir = tempfile::tempdir().unwrap();
        let qemu = fake_qemu(dir.path());
        let mut hil = hil_run(dir.path(), &qemu);
        let pid = wait_for_pid(dir.path(), &mut hil);
        assert!(alive(pid));
        signal(hil.id(), sig);
        let out = hil.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "SIG{sig}: {stderr}");
        assert!(stderr.contains("stopped 1 QEMU"), "SIG{sig}: {stderr}");
        assert!(
            gone_within(pid, Duration::from_secs(5)),
            "SIG{sig}: QEMU {pid} left running"
        );
    }
}

#[test]
fn sigkill_of_hil_sim_takes_qemu_with_it() {
    let has_setpriv = Command::new("setpriv")
        .arg("--help")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !has_setpriv {
        assert!(
            std::env::var("CI").is_err(),
            "setpriv (util-linux) missing under CI"
        );
        eprintln!("skipped: setpriv (util-linux) not installed");
        return;
    }
    for run in [true, false] {
        let dir = tempfile::tempdir().unwrap();
        let qemu = fake_qemu(dir.path());
        let mut hil = if run {
            hil_run(dir.path(), &qemu)
        } else {
            Command::new(env!("CARGO_BIN_EXE_hil-sim"))
                .arg("qemu")
                .arg("--qemu")
                .arg(&qemu)
                .arg(&qemu)
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        };
        let pid = wait_for_pid(dir.path(), &mut hil);
        hil.kill().unwrap(); // SIGKILL: no handler runs
        hil.wait().unwrap();
        assert!(
            gone_within(pid, Duration::from_secs(5)),
            "QEMU {pid} outlived a SIGKILLed hil-sim ({})",
            if run { "run" } else { "qemu" }
        );
    }
}
