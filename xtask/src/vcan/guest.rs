//! The x86-64 Linux guest under QEMU (TCG): boot `vmlinuz` with the
//! initramfs, the console (ttyS0) to `console.log`, the results channel
//! (ttyS1) to `serial1.log`, wait for the guest to power off within a
//! timeout (killed after it), and read the results between the markers.
//! (The ECU's QEMU launcher, for qemu-system-arm, is `hil_sim::ecu::qemu`;
//! this one boots a Linux VM for the SocketCAN tests.)

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Prefix of every marker line on the results channel.
pub const MARK: &str = "HEADWAY-VCAN ";

/// How to boot.
#[derive(Debug, Clone)]
pub struct Boot {
    /// `qemu-system-x86_64`.
    pub qemu: PathBuf,
    /// The kernel image.
    pub kernel: PathBuf,
    /// The initramfs.
    pub initrd: PathBuf,
    /// Guest memory, MiB.
    pub memory_mib: u32,
    /// Kill the guest after this long.
    pub timeout: Duration,
    /// Folder for `console.log` and `serial1.log`.
    pub dir: PathBuf,
}

/// What a boot left.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// QEMU spawn to exit, s.
    pub wall_s: f64,
    /// It exited by itself (not killed at the timeout).
    pub exited: bool,
    /// QEMU's exit status, as text.
    pub status: String,
    /// The console (the guest log).
    pub console: PathBuf,
    /// The results channel.
    pub serial1: PathBuf,
}

impl Boot {
    /// The QEMU command line.
    pub fn command(&self) -> Command {
        let mut c = Command::new(&self.qemu);
        c.args([
            "-nodefaults",
            "-display",
            "none",
            "-no-reboot",
            "-net",
            "none",
        ])
        .args(["-m", &self.memory_mib.to_string()])
        .arg("-kernel")
        .arg(&self.kernel)
        .arg("-initrd")
        .arg(&self.initrd)
        .args(["-append", "console=ttyS0 quiet panic=-1"])
        .arg("-serial")
        .arg(format!("file:{}", self.dir.join("console.log").display()))
        .arg("-serial")
        .arg(format!("file:{}", self.dir.join("serial1.log").display()));
        c
    }

    /// Boot and wait for power-off or the timeout.
    pub fn run(&self) -> Result<Outcome, String> {
        std::fs::create_dir_all(&self.dir)
            .map_err(|e| format!("cannot create {}: {e}", self.dir.display()))?;
        let mut cmd = self.command();
        eprintln!("xtask: $ {cmd:?}");
        let t0 = Instant::now();
        let mut child = cmd
            .stdin(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", self.qemu.display()))?;
        let (exited, status) = loop {
            match child
                .try_wait()
                .map_err(|e| format!("waiting for QEMU: {e}"))?
            {
                Some(s) => break (true, s.to_string()),
                None if t0.elapsed() >= self.timeout => {
                    let _ = child.kill();
                    let s = child.wait().map_err(|e| format!("waiting for QEMU: {e}"))?;
                    break (false, format!("killed after {:?} ({s})", self.timeout));
                }
                None => std::thread::sleep(Duration::from_millis(50)),
            }
        };
        Ok(Outcome {
            wall_s: t0.elapsed().as_secs_f64(),
            exited,
            status,
            console: self.dir.join("console.log"),
            serial1: self.dir.join("serial1.log"),
        })
    }
}

/// One `step NAME rc=N start=S end=E` marker.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Step name.
    pub name: String,
    /// Exit status.
    pub rc: i32,
    /// Guest seconds it took.
    pub secs: f64,
}

/// The results channel, parsed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Results {
    /// The steps, in order.
    pub steps: Vec<Step>,
    /// Other marker lines (boot, failures, done).
    pub notes: Vec<String>,
    /// The decoded tar.gz of `/results`, when both markers came.
    pub archive: Option<Vec<u8>>,
    /// Guest uptime at `done`, s.
    pub done_uptime_s: Option<f64>,
}

fn field<'a>(words: &'a [&str], key: &str) -> Option<&'a str> {
    words.iter().find_map(|w| w.strip_prefix(key))
}

/// Parse the results channel's text.
pub fn parse(text: &str) -> Result<Results, String> {
    let mut r = Results::default();
    let mut b64: Option<String> = None;
    for line in text.lines().map(|l| l.trim_end_matches('\r')) {
        let Some(m) = line.strip_prefix(MARK) else {
            if let Some(b) = b64.as_mut() {
                b.push_str(line.trim());
            }
            continue;
        };
        let words: Vec<&str> = m.split_whitespace().collect();
        match words.first().copied() {
            Some("results-begin") => b64 = Some(String::new()),
            Some("results-end") => {
                let text = b64.take().ok_or("results-end before results-begin")?;
                r.archive = Some(base64_decode(&text)?);
            }
            Some("step") => {
                let name = words
                    .get(1)
                    .ok_or("step marker without a name")?
                    .to_string();
                let rc = field(&words, "rc=")
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| format!("step {name}: no rc= in `{m}`"))?;
                let t = |k| field(&words, k).and_then(|v| v.parse::<f64>().ok());
                let secs = match (t("start="), t("end=")) {
                    (Some(a), Some(b)) => b - a,
                    _ => f64::NAN,
                };
                r.steps.push(Step { name, rc, secs });
            }
            Some("done") => {
                r.done_uptime_s = field(&words, "uptime=").and_then(|v| v.parse().ok());
                r.notes.push(m.to_string());
            }
            _ => r.notes.push(m.to_string()),
        }
    }
    Ok(r)
}

/// Standard base64 (RFC 4648, with padding; whitespace ignored).
pub fn base64_decode(text: &str) -> Result<Vec<u8>, String> {
    let val = |c: u8| -> Result<u32, String> {
        Ok(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return Err(format!("base64: unexpected byte {c:#04x}")),
        } as u32)
    };
    let clean: Vec<u8> = text.bytes().filter(|b| !b.is_ascii_whitespace()).collect();
    if !clean.len().is_multiple_of(4) {
        return Err(format!(
            "base64: {} characters, not a multiple of 4",
            clean.len()
        ));
    }
    let mut out = Vec::with_capacity(clean.len() / 4 * 3);
    for chunk in clean.chunks(4) {
        let pad = chunk.iter().rev().take_while(|&&c| c == b'=').count();
        if pad > 2 || chunk[..4 - pad].contains(&b'=') {
            return Err("base64: misplaced padding".into());
        }
        let mut n = 0u32;
        for &c in &chunk[..4 - pad] {
            n = n << 6 | val(c)?;
        }
        n <<= 6 * pad as u32;
        let bytes = n.to_be_bytes();
        out.extend_from_slice(&bytes[1..4 - pad]);
    }
    Ok(out)
}

/// The last `max` bytes of a text file, lossy (for error messages).
pub fn tail(path: &Path, max: usize) -> String {
    let b = std::fs::read(path).unwrap_or_default();
    let from = b.len().saturating_sub(max);
    String::from_utf8_lossy(&b[from..]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_what_busybox_writes() {
        // `printf 'headway\0\xff' | base64` and RFC 4648's vectors.
        assert_eq!(base64_decode("aGVhZHdheQD/").unwrap(), b"headway\0\xff");
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foobar", "Zm9v\nYmFy\r\n"),
        ] {
            assert_eq!(base64_decode(enc).unwrap(), plain.as_bytes(), "{enc:?}");
        }
        assert!(base64_decode("Zm9").is_err());
        assert!(base64_decode("Z=9v").is_err());
        assert!(base64_decode("Zm9*").is_err());
    }

    #[test]
    fn the_results_channel_is_read_between_its_markers() {
        let text = "HEADWAY-VCAN boot uptime=0.91 kernel=6.1.0\r\n\
                    HEADWAY-VCAN step socketcan-test rc=0 start=1.50 end=2.75\n\
                    HEADWAY-VCAN step run-socketcan rc=101 start=2.75 end=3.00\n\
                    HEADWAY-VCAN results-begin\nZm9v\r\nYmFy\nHEADWAY-VCAN results-end\n\
                    HEADWAY-VCAN done uptime=9.50\n";
        let r = parse(text).unwrap();
        assert_eq!(r.steps.len(), 2);
        assert_eq!(
            (r.steps[0].name.as_str(), r.steps[0].rc),
            ("socketcan-test", 0)
        );
        assert!((r.steps[0].secs - 1.25).abs() < 1e-9);
        assert_eq!(r.steps[1].rc, 101);
        assert_eq!(r.archive.as_deref(), Some(&b"foobar"[..]));
        assert_eq!(r.done_uptime_s, Some(9.5));
        // A guest that died before its results: no archive.
        let cut = parse("HEADWAY-VCAN results-begin\nZm9v\n").unwrap();
        assert_eq!(cut.archive, None);
        assert!(parse("HEADWAY-VCAN results-end\n").is_err());
    }
}
