//! End-to-end: the ECU binary booted under QEMU (mps2-an386), spoken to in
//! SLCAN over UART0 on TCP. Needs `HEADWAY_QEMU` and `HEADWAY_ECU_ELF` (set by
//! `cargo xtask test`); skipped without them, except under `CI=true`.

use std::time::Duration;

use firmware::policy::{AlignedBuf, Kernel, Policy};
use firmware::slcan::{encode, parse_line, Command};
use firmware::wire::CanFrame;
use tests::qemu::{require_env, QemuEcu};

/// Heartbeat id of the ECU's stand-in node (`firmware/ecu/src/node.rs`).
const HEARTBEAT_ID: u16 = 0x7F0;
const T: Duration = Duration::from_secs(5);

fn boot() -> Option<QemuEcu> {
    let qemu = require_env("HEADWAY_QEMU")?;
    let elf = require_env("HEADWAY_ECU_ELF")?;
    Some(QemuEcu::start(&qemu, &elf).expect("start QEMU and connect to UART0"))
}

/// The frame of a `t` line, `None` for any other line.
fn frame_of(line: &[u8]) -> Option<CanFrame> {
    let body = line.strip_suffix(b"\r")?;
    match parse_line::<CanFrame>(body) {
        Ok(Command::Transmit(f)) => Some(f),
        _ => None,
    }
}

/// The stand-in's heartbeat: (cycle, policy id, AccelCmd in 0.001 m/s²).
fn heartbeat(f: &CanFrame) -> Option<(u16, u32, i16)> {
    match f.data() {
        &[c0, c1, i0, i1, i2, i3, a0, a1] if f.raw_id() == HEARTBEAT_ID => Some((
            u16::from_le_bytes([c0, c1]),
            u32::from_le_bytes([i0, i1, i2, i3]),
            i16::from_le_bytes([a0, a1]),
        )),
        _ => None,
    }
}

/// The state the stand-in feeds its policy (`firmware/ecu/src/node.rs`).
const STANDIN_STATE: [f32; 4] = [20.0, -1.0, 30.0, 1.5];

fn expect_line(ecu: &mut QemuEcu, want: &[u8]) {
    let got = ecu
        .read_line(T)
        .expect("read UART0")
        .expect("reply before timeout");
    assert_eq!(
        got,
        want,
        "reply {:?}, wanted {:?}",
        String::from_utf8_lossy(&got),
        String::from_utf8_lossy(want)
    );
}

#[test]
fn boots_and_answers_the_python_can_open_sequence_and_identity() {
    let Some(mut ecu) = boot() else { return };
    // Closed: no frames flow, a `t` is refused with a bell, `F` too.
    ecu.send(b"t1230\rF\r").unwrap();
    expect_line(&mut ecu, b"\x07");
    expect_line(&mut ecu, b"\x07");
    // What python-can writes for `Bus(interface="slcan", bitrate=500000)`.
    ecu.send(b"C\rS6\r\rO\rO\r").unwrap();
    for _ in 0..5 {
        expect_line(&mut ecu, b"\r");
    }
    ecu.send(b"V\rN\rT123456780\rS4\r").unwrap();
    let version = ecu
        .read_until(T, |l| l.starts_with(b"V"))
        .unwrap()
        .expect("V reply");
    assert_eq!(version, b"V1001\r");
    let serial = ecu
        .read_until(T, |l| l.starts_with(b"N"))
        .unwrap()
        .expect("N reply");
    assert_eq!(serial, b"NHW01\r");
    // Extended frame refused; bitrate change while open refused.
    let bell = ecu.read_until(T, |l| l == b"\x07").unwrap();
    assert!(bell.is_some(), "extended frame must be refused with a bell");
    let bell = ecu.read_until(T, |l| l == b"\x07").unwrap();
    assert!(bell.is_some(), "S while open must be refused with a bell");
}

#[test]
fn cycles_at_10_hz_and_echoes_frames() {
    let Some(mut ecu) = boot() else { return };
    ecu.send(b"O\r").unwrap();
    let mut cycles = Vec::new();
    while cycles.len() < 10 {
        let line = ecu.read_line(T).unwrap().expect("heartbeat before timeout");
        if let Some(hb) = frame_of(&line).as_ref().and_then(heartbeat) {
            cycles.push(hb);
        }
    }
    assert!(
        cycles.windows(2).all(|w| w[1].0 == w[0].0.wrapping_add(1)),
        "one heartbeat per cycle, none skipped: {cycles:?}"
    );

    // The boot check passed and the policy on the target computes what the
    // same blob computes in-process (both kernels agree bit for bit).
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../firmware/ecu/policy/synthetic-4-64-64-1.hwp"
    ))
    .expect("read the embedded blob");
    let mut buf = AlignedBuf([0u8; 16384]);
    buf.0[..bytes.len()].copy_from_slice(&bytes);
    let policy = Policy::load(&buf.0[..bytes.len()]).expect("blob loads on the host");
    let host = policy
        .forward_with(Kernel::Portable, &STANDIN_STATE)
        .unwrap();
    assert_eq!(
        policy.forward_with(Kernel::Dsp, &STANDIN_STATE).unwrap(),
        host
    );
    for &(_, id, accel) in &cycles {
        assert_eq!(id, policy.id(), "policy id (CRC-32) reported by the ECU");
        assert_eq!(
            i32::from(accel),
            host.accel_milli,
            "target vs host inference"
        );
    }

    let sent: Vec<CanFrame> = (0..5u8)
        .map(|i| {
            CanFrame::try_new(0x100 + u16::from(i), &[i, 0xA5, 0x5A][..usize::from(i % 4)]).unwrap()
        })
        .collect();
    for f in &sent {
        ecu.send(&encode(f).unwrap()).unwrap();
    }
    let mut echoed = Vec::new();
    while echoed.len() < sent.len() {
        let line = ecu.read_line(T).unwrap().expect("echo before timeout");
        if let Some(f) = frame_of(&line).filter(|f| heartbeat(f).is_none()) {
            echoed.push(f);
        }
    }
    assert_eq!(echoed, sent);

    // Closed again: the ECU stops sending frames.
    ecu.send(b"C\r").unwrap();
    let _ = ecu.read_until(Duration::from_millis(300), |_| false);
    let after = ecu
        .read_until(Duration::from_millis(500), |l| l.starts_with(b"t"))
        .unwrap();
    assert_eq!(after, None, "no frames while closed");
}

/// xorshift32, as in `firmware/ecu/src/bin/kernel-check.rs`.
struct XorShift(u32);

impl XorShift {
    fn next(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }
}

/// The checksum `kernel-check` prints, computed on the host with the
/// portable kernel over the same vectors.
fn host_kernel_checksum() -> (u32, u32) {
    const MAX_LEN: usize = 300;
    let mut rng = XorShift(0x1234_5678);
    let mut w = [0u8; 2 * MAX_LEN + 8];
    let mut x = [0i16; MAX_LEN + 2];
    let (mut vectors, mut checksum) = (0u32, 0u32);
    for len in 0..=MAX_LEN {
        for w_off in 0..4usize {
            let x_off = w_off % 2;
            let extreme = vectors % 4 == 3;
            for b in w.iter_mut() {
                *b = if extreme { 0x80 } else { rng.next() as u8 };
            }
            for v in x.iter_mut() {
                *v = if extreme { i16::MIN } else { rng.next() as i16 };
            }
            let p = firmware::policy::kernel::portable::dot(
                &w[w_off..w_off + 2 * len],
                &x[x_off..x_off + len],
            );
            vectors += 1;
            checksum = checksum.rotate_left(5) ^ (p as u32);
        }
    }
    (vectors, checksum)
}

#[test]
fn portable_and_dsp_kernels_agree_on_the_target() {
    let Some(qemu) = require_env("HEADWAY_QEMU") else {
        return;
    };
    let Some(ecu_elf) = require_env("HEADWAY_ECU_ELF") else {
        return;
    };
    let elf = ecu_elf.with_file_name("kernel-check");
    let mut child = std::process::Command::new(&qemu)
        .args([
            "-machine",
            "mps2-an386",
            "-cpu",
            "cortex-m4",
            "-nographic",
            "-monitor",
            "none",
        ])
        .args([
            "-semihosting-config",
            "enable=on,target=native",
            "-serial",
            "null",
            "-kernel",
        ])
        .arg(&elf)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("start kernel-check under QEMU");
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for QEMU") {
            break status;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("kernel-check did not exit within 120 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().expect("piped stdout"), &mut stdout)
        .expect("read kernel-check output");
    eprintln!("{stdout}");
    assert!(status.success(), "kernel-check failed ({status}): {stdout}");
    let (vectors, checksum) = host_kernel_checksum();
    let want = format!(
        "kernel-check: vectors {vectors} mismatches 0 forward 200 forward_mismatches 0 checksum {checksum:08x}"
    );
    assert!(
        stdout.lines().any(|l| l == want),
        "wanted `{want}` in the output"
    );
}
