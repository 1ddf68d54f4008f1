//! End-to-end: the ECU binary booted under QEMU (mps2-an386), spoken to in
//! SLCAN over UART0 on TCP. Needs `HEADWAY_QEMU` and `HEADWAY_ECU_ELF` (set by
//! `cargo xtask test`); skipped without them, except under `CI=true`.

use std::time::{Duration, Instant};

use firmware::controller::{Controller, ControllerConfig, Faults};
use firmware::policy::{AlignedBuf, Policy};
use firmware::slcan::{encode, parse_line, Command};
use firmware::wire::signals::accel_command;
use firmware::wire::{
    CanFrame, EgoMotionRepr, Frame, Message, MessageKind, Mode, RadarTargetRepr, TargetStatus,
};
use tests::qemu::{require_env, QemuEcu};

const T: Duration = Duration::from_secs(5);

/// The ECU's embedded blob, read from the repository.
const BLOB_PATH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../firmware/ecu/policy/synthetic-4-64-64-1.hwp"
);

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

/// The next `AccelCommand` frame the ECU sends, and how many plain `\r`
/// replies came before it.
fn next_accel_command(ecu: &mut QemuEcu) -> (CanFrame, usize) {
    let mut acks = 0;
    loop {
        let line = ecu
            .read_line(T)
            .unwrap()
            .expect("AccelCommand before timeout");
        if line == b"\r" {
            acks += 1;
        }
        if let Some(f) = frame_of(&line).filter(|f| f.raw_id() == MessageKind::AccelCommand.id()) {
            return (f, acks);
        }
    }
}

/// Cycle `k` of the scenario: a leader closing in and then pulling away,
/// the driver engaged throughout.
fn scenario(k: u32) -> [Message; 2] {
    let t = k as f32;
    let radar = Message::RadarTarget(RadarTargetRepr {
        gap: Some(40.0 - 0.25 * t + 0.002 * t * t),
        rel_speed: -2.5 + 0.04 * t,
        status: TargetStatus::Tracked,
    });
    let ego = Message::EgoMotion(EgoMotionRepr {
        ego_speed: 15.0 + 0.02 * t,
        ego_accel: 0.0,
        time_gap: 1.5,
        engage: true,
    });
    [radar, ego]
}

/// Cycles of the closed-loop test.
const CYCLES: u32 = 100;

/// What the ECU did, in order, as its UART stream shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Event {
    /// The controller received this frame (the ECU acknowledged the line).
    Received(CanFrame),
    /// A cycle ran and sent this `AccelCommand`.
    Cycle(CanFrame),
}

/// One engaged run of [`CYCLES`] cycles: after each `AccelCommand` the host
/// sends the next `RadarTarget` and `EgoMotion`. The ECU acknowledges each
/// `t` line with `\r` right after handing the frame to the controller and
/// before any later cycle's output, so the UART stream gives the exact order
/// of receive and cycle events on the target, even when a frame is late for
/// its cycle. Returns the events and the longest gap between two cycles'
/// outputs as seen by the host.
fn closed_loop_run(ecu: &mut QemuEcu) -> (CanFrame, Vec<Event>, Duration) {
    ecu.send(b"C\rS6\rO\r").unwrap();
    let sync = next_accel_command(ecu).0;
    let mut pending = std::collections::VecDeque::new();
    let send_cycle =
        |ecu: &mut QemuEcu, pending: &mut std::collections::VecDeque<CanFrame>, k: u32| {
            for m in scenario(k) {
                let frame = m.emit((k % 16) as u8);
                ecu.send(&encode(&frame).unwrap()).unwrap();
                pending.push_back(frame);
            }
        };
    send_cycle(ecu, &mut pending, 0);
    let mut events = Vec::new();
    let mut cycles = 0;
    let mut last = Instant::now();
    let mut longest = Duration::ZERO;
    while cycles < CYCLES {
        let line = ecu
            .read_line(T)
            .unwrap()
            .expect("ECU output before timeout");
        if line == b"\r" {
            let frame = pending
                .pop_front()
                .expect("an acknowledgement for a sent frame");
            events.push(Event::Received(frame));
        } else if let Some(f) =
            frame_of(&line).filter(|f| f.raw_id() == MessageKind::AccelCommand.id())
        {
            events.push(Event::Cycle(f));
            cycles += 1;
            longest = longest.max(last.elapsed());
            last = Instant::now();
            if cycles < CYCLES {
                send_cycle(ecu, &mut pending, cycles);
            }
        } else {
            assert!(line != b"\x07", "the ECU refused a frame");
        }
    }
    (sync, events, longest)
}

/// The same events replayed through the in-process controller: idle polls
/// until its alive counter is where the ECU's was at `sync`, then each
/// received frame 1 ms after the previous cycle and one cycle per 100 ms.
/// Returns the ECU's `AccelCommand` frames and the replay's.
fn replay(blob: &[u8], sync: CanFrame, events: &[Event]) -> (Vec<CanFrame>, Vec<CanFrame>) {
    let mut reference = Controller::new(ControllerConfig::default(), blob);
    let sync_counter = Frame::new_unchecked(sync.data()).counter();
    let mut now = 0u64;
    loop {
        let frames = reference.poll(now);
        now += 100;
        if Frame::new_unchecked(frames[0].data()).counter() == sync_counter {
            break;
        }
    }
    let (mut got, mut want) = (Vec::new(), Vec::new());
    for e in events {
        match *e {
            Event::Received(f) => reference.receive(now - 99, &f),
            Event::Cycle(f) => {
                got.push(f);
                want.push(reference.poll(now)[0]);
                now += 100;
            }
        }
    }
    (got, want)
}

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
    let early = ecu
        .read_until(Duration::from_millis(300), |l| l.starts_with(b"t"))
        .unwrap();
    assert_eq!(early, None, "no frames before the channel is opened");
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
fn engaged_closed_loop_matches_the_in_process_controller() {
    let bytes = std::fs::read(BLOB_PATH).expect("read the embedded blob");
    let mut buf = AlignedBuf([0u8; 16384]);
    buf.0[..bytes.len()].copy_from_slice(&bytes);
    let blob = &buf.0[..bytes.len()];
    let policy_id = Policy::load(blob).expect("blob loads on the host").id();

    // Frame times in the replay are within a cycle of the ECU's, so the E2E
    // freshness verdicts (timeout 250 ms) agree unless the host or QEMU
    // stalled for more than ~150 ms; such a run is repeated (up to 3 runs). A
    // mismatch in a run without a stall fails at once.
    for attempt in 1..=3 {
        let Some(mut ecu) = boot() else { return };
        let (sync, events, longest) = closed_loop_run(&mut ecu);
        let (got, want) = replay(blob, sync, &events);
        let late = events
            .windows(3)
            .filter(|w| matches!(w, [Event::Cycle(_), Event::Received(_), Event::Cycle(_)]))
            .count();
        eprintln!("attempt {attempt}: longest gap {longest:?}, {late} cycles with a frame late");
        if got == want {
            let modes: Vec<Mode> = got
                .iter()
                .map(|f| match Message::parse(f) {
                    Ok(Message::AccelCommand(c)) => c.mode,
                    other => panic!("not an AccelCommand: {other:?}"),
                })
                .collect();
            assert!(modes.contains(&Mode::Active), "the ECU engaged: {modes:?}");
            let accels: std::collections::BTreeSet<i64> = got
                .iter()
                .map(|f| Frame::new_unchecked(f.data()).get(&accel_command::ACCEL_CMD))
                .collect();
            assert!(
                accels.len() > 10,
                "the command follows the scenario: {accels:?}"
            );
            // EcuStatus reports the embedded blob's id.
            let status = ecu
                .read_until(T, |l| {
                    frame_of(l).is_some_and(|f| f.raw_id() == MessageKind::EcuStatus.id())
                })
                .unwrap()
                .and_then(|l| frame_of(&l))
                .expect("EcuStatus within 5 s");
            match Message::parse(&status) {
                Ok(Message::EcuStatus(s)) => assert_eq!(s.policy_id, policy_id),
                other => panic!("not an EcuStatus: {other:?}"),
            }
            return;
        }
        let first = got.iter().zip(&want).position(|(g, w)| g != w);
        assert!(
            longest > Duration::from_millis(250),
            "ECU and in-process controller differ at cycle {first:?} without a stall:\nECU  {got:?}\nhost {want:?}"
        );
        eprintln!("attempt {attempt}: a {longest:?} stall, differing at {first:?}; repeating");
    }
    panic!("three runs with stalls over 250 ms: the machine is too loaded to compare");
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

#[test]
fn python_can_slcan_talks_to_the_ecu() {
    let Some(qemu) = require_env("HEADWAY_QEMU") else {
        return;
    };
    let Some(elf) = require_env("HEADWAY_ECU_ELF") else {
        return;
    };
    let Some(python) = require_env("HEADWAY_PYTHON") else {
        return;
    };
    let ecu = QemuEcu::start_unconnected(&qemu, &elf).expect("start QEMU");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/py/slcan_ecu.py");
    let out = std::process::Command::new(&python)
        .arg(script)
        .arg(ecu.port.to_string())
        .arg("12")
        .stdin(std::process::Stdio::null())
        .output()
        .expect("run slcan_ecu.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "slcan_ecu.py failed ({}): {stdout}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    // python-can parses the V and N replies: hw 10, sw 01, serial HW01.
    assert_eq!(lines[0]["version"], serde_json::json!([10, 1]));
    assert_eq!(lines[0]["serial"], "HW01");
    let frames: Vec<CanFrame> = lines[1..]
        .iter()
        .map(|l| {
            assert_eq!(l["extended"], false);
            let data: Vec<u8> = (0..l["dlc"].as_u64().unwrap() as usize)
                .map(|i| {
                    u8::from_str_radix(&l["data"].as_str().unwrap()[2 * i..2 * i + 2], 16).unwrap()
                })
                .collect();
            CanFrame::try_new(l["id"].as_u64().unwrap() as u16, &data).unwrap()
        })
        .collect();
    assert_eq!(frames.len(), 12);
    // Every frame python-can decoded is a well-formed headway message with a
    // valid E2E CRC; AccelCommand comes every cycle (Standby: no inputs).
    for f in &frames {
        let kind = MessageKind::from_id(f.raw_id()).expect("a headway message id");
        assert!(
            Frame::new_unchecked(f.data()).verify_crc(kind.data_id()),
            "CRC of {f:?}"
        );
        assert!(Message::parse(f).is_ok(), "{f:?}");
    }
    let commands: Vec<u8> = frames
        .iter()
        .filter(|f| f.raw_id() == MessageKind::AccelCommand.id())
        .map(|f| Frame::new_unchecked(f.data()).counter())
        .collect();
    assert!(commands.len() >= 10, "{frames:?}");
    assert!(
        commands.windows(2).all(|w| w[1] == (w[0] + 1) % 16),
        "alive counter steps by one per cycle: {commands:?}"
    );
}

#[test]
fn a_corrupt_embedded_blob_puts_the_ecu_in_fault() {
    let Some(qemu) = require_env("HEADWAY_QEMU") else {
        return;
    };
    let Some(elf) = require_env("HEADWAY_ECU_ELF") else {
        return;
    };
    // The same ELF with one weight byte of the embedded blob flipped: the
    // boot check (CRC-32) must fail.
    let mut image = std::fs::read(&elf).expect("read the ECU ELF");
    let blob = std::fs::read(BLOB_PATH).expect("read the embedded blob");
    let at = image
        .windows(blob.len())
        .position(|w| w == blob.as_slice())
        .expect("the blob is embedded in the ELF");
    image[at + blob.len() / 2] ^= 0x01;
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("headway-ecu-bad-blob");
    std::fs::write(&bad, &image).unwrap();

    let mut ecu = QemuEcu::start(&qemu, &bad).expect("start QEMU");
    ecu.send(b"O\r").unwrap();
    for k in 0..15 {
        // Engage with fresh, valid inputs: a Fault ECU must not engage.
        for m in scenario(k) {
            ecu.send(&encode(&m.emit((k % 16) as u8)).unwrap()).unwrap();
        }
        let (f, _) = next_accel_command(&mut ecu);
        match Message::parse(&f) {
            Ok(Message::AccelCommand(c)) => {
                assert_eq!(c.mode, Mode::Fault, "cycle {k}");
                assert!(Faults::from_bits(c.faults).contains(Faults::BLOB_INVALID));
                assert_eq!(c.accel_cmd, 0.0, "no command from a Fault ECU");
            }
            other => panic!("not an AccelCommand: {other:?}"),
        }
    }
    let status = ecu
        .read_until(T, |l| {
            frame_of(l).is_some_and(|f| f.raw_id() == MessageKind::EcuStatus.id())
        })
        .unwrap()
        .and_then(|l| frame_of(&l))
        .expect("EcuStatus within 5 s");
    match Message::parse(&status) {
        Ok(Message::EcuStatus(s)) => assert_eq!(s.policy_id, 0, "no valid policy"),
        other => panic!("not an EcuStatus: {other:?}"),
    }
}
