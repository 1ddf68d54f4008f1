//! The CAN buses of `hil_sim`: the socketcand-compatible server with our
//! client, raw TCP and python-can's `socketcand` interface; SLCAN over TCP
//! against the native ECU. SocketCAN: `hil_sim/tests/socketcan.rs`.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use headway_firmware::wire::{CanFrame, Message, MessageKind, Mode};
use headway_hil::bus::socketcand::server::{BusServer, ServerConfig};
use headway_hil::bus::socketcand::Client;
use headway_hil::bus::CanBus;
use headway_hil::ecu::native::{Blob, NativeEcu, NativeEcuConfig};

const T: Duration = Duration::from_secs(3);

fn frame(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::try_new(id, data).unwrap()
}

/// One read of whatever has arrived (waits up to `t` for the first byte).
fn read_once(s: &mut TcpStream, t: Duration) -> String {
    s.set_read_timeout(Some(t)).unwrap();
    let mut buf = [0u8; 4096];
    match s.read(&mut buf) {
        Ok(n) => String::from_utf8_lossy(&buf[..n]).into_owned(),
        Err(_) => String::new(),
    }
}

/// Read until `pred` holds for the accumulated text or `t` passes.
fn read_until(s: &mut TcpStream, t: Duration, pred: impl Fn(&str) -> bool) -> String {
    let deadline = Instant::now() + t;
    let mut acc = String::new();
    while !pred(&acc) && Instant::now() < deadline {
        acc.push_str(&read_once(s, Duration::from_millis(50)));
    }
    acc
}

fn raw_handshake(addr: &str) -> TcpStream {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_nodelay(true).unwrap();
    assert_eq!(read_once(&mut s, T), "< hi >");
    s.write_all(b"< open vcan0 >").unwrap();
    assert_eq!(read_once(&mut s, T), "< ok >");
    s.write_all(b"< rawmode >").unwrap();
    assert_eq!(read_once(&mut s, T), "< ok >");
    s
}

#[test]
fn clients_share_frames_in_the_socketcand_format_and_bad_input_gets_an_error() {
    let server = BusServer::spawn("127.0.0.1:0", ServerConfig::default()).unwrap();
    let addr = server.addr().to_string();
    assert!(server.addr().ip().is_loopback());
    let mut a = Client::connect(&addr, "vcan0", T).unwrap();
    let mut raw = raw_handshake(&addr);
    server.wait_ready(2, T).unwrap();

    // Our client -> raw socket: `< frame ID SEC.USEC HEXDATA >`, 3-digit id.
    a.send(&frame(0x110, &[0x01, 0xab])).unwrap();
    a.send(&frame(0x7, &[])).unwrap();
    let text = read_until(&mut raw, T, |s| s.matches('>').count() >= 2);
    let msgs: Vec<&str> = text.split_inclusive('>').collect();
    assert_eq!(msgs.len(), 2, "{text:?}");
    let parts: Vec<&str> = msgs[0].split(' ').collect();
    assert_eq!(
        (parts[0], parts[1], parts[2], parts[4], parts[5]),
        ("<", "frame", "110", "01AB", ">"),
        "{text:?}"
    );
    let (sec, usec) = parts[3].split_once('.').unwrap();
    assert!(sec.parse::<u64>().is_ok() && usec.len() == 6, "{text:?}");
    assert!(
        msgs[1].starts_with("< frame 007 ") && msgs[1].ends_with("  >"),
        "empty frame: {text:?}"
    );

    // Raw socket -> our client: python-can's spelling, several per write.
    raw.write_all(b"< send 111 2 a b >< send 100 0 >").unwrap();
    assert_eq!(a.recv(T).unwrap(), Some(frame(0x111, &[0x0a, 0x0b])));
    assert_eq!(a.recv(T).unwrap(), Some(frame(0x100, &[])));

    // Malformed input: an error reply each time, the connection survives.
    for bad in [
        &b"< send 110 9 1 >"[..],
        b"< send 110 2 1 >",
        b"< send 1FFFFFFF 1 0 >",
        b"< bogus >",
        b"garbage< send 110 1 zz >",
    ] {
        raw.write_all(bad).unwrap();
        let reply = read_until(&mut raw, T, |s| s.contains('>'));
        assert!(
            reply.starts_with("< error ") && reply.ends_with(" >"),
            "{:?} -> {reply:?}",
            String::from_utf8_lossy(bad)
        );
    }
    raw.write_all(&[b'x'; 600]).unwrap();
    raw.write_all(b"<").unwrap();
    raw.write_all(&[b'y'; 600]).unwrap();
    let reply = read_until(&mut raw, T, |s| s.contains("longer"));
    assert!(reply.contains("< error "), "{reply:?}");
    raw.write_all(b">< send 112 1 5 >").unwrap();
    let got = a.recv(T).unwrap();
    assert_eq!(
        got,
        Some(frame(0x112, &[5])),
        "still a working bus after junk"
    );
    assert!(server.stats().errors >= 6);
    assert_eq!(
        server
            .log()
            .iter()
            .map(|l| l.frame.raw_id())
            .collect::<Vec<_>>(),
        [0x110, 0x007, 0x111, 0x100, 0x112]
    );
}

#[test]
fn no_frame_reaches_a_client_in_the_read_of_its_last_ok() {
    // A busy bus while a client connects: python-can reads `< ok >` on its
    // own and compares it exactly.
    let server = BusServer::spawn("127.0.0.1:0", ServerConfig::default()).unwrap();
    let addr = server.addr().to_string();
    let mut talker = Client::connect(&addr, "vcan0", T).unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s2 = std::sync::Arc::clone(&stop);
    let spam = std::thread::spawn(move || {
        while !s2.load(std::sync::atomic::Ordering::Relaxed) {
            talker.send(&frame(0x110, &[1; 8])).unwrap();
            std::thread::sleep(Duration::from_micros(200));
        }
    });
    for _ in 0..5 {
        let mut s = TcpStream::connect(&addr).unwrap();
        assert_eq!(read_once(&mut s, T), "< hi >");
        s.write_all(b"< open vcan0 >").unwrap();
        assert_eq!(read_once(&mut s, T), "< ok >");
        s.write_all(b"< rawmode >").unwrap();
        std::thread::sleep(Duration::from_millis(20)); // a slow client
        assert_eq!(read_once(&mut s, T), "< ok >");
        // Then frames flow.
        assert!(read_until(&mut s, T, |t| t.contains("< frame 110 ")).contains("< frame 110 "));
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    spam.join().unwrap();
}

#[test]
fn the_server_bounds_clients_and_queues() {
    let cfg = ServerConfig {
        max_clients: 2,
        queue_frames: 16,
        ..ServerConfig::default()
    };
    let server = BusServer::spawn("127.0.0.1:0", cfg).unwrap();
    let addr = server.addr().to_string();
    let mut a = Client::connect(&addr, "vcan0", T).unwrap();
    // A client that never reads: frames to it are dropped, the bus goes on.
    let _deaf = raw_handshake(&addr);
    let mut third = TcpStream::connect(&addr).unwrap();
    let reply = read_until(&mut third, T, |s| s.contains('>'));
    assert_eq!(reply, "< error too many clients >");
    server.wait_ready(2, T).unwrap();
    let start = Instant::now();
    for i in 0..200_000u32 {
        a.send(&frame(0x110, &i.to_le_bytes())).unwrap();
    }
    assert!(start.elapsed() < Duration::from_secs(30));
    let deadline = Instant::now() + T;
    while server.stats().frames < 200_000 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    let s = server.stats();
    assert_eq!((s.frames, s.refused), (200_000, 1));
    assert!(
        s.dropped > 0,
        "a client that does not read loses frames: {s:?}"
    );
}

#[test]
fn python_can_socketcand_clients_exchange_frames_with_ours() {
    let Some(python) =
        headway_tests::tool_or_skip("HEADWAY_PYTHON", "python-can socketcand interop")
    else {
        return;
    };
    let server = BusServer::spawn("127.0.0.1:0", ServerConfig::default()).unwrap();
    let addr = server.addr().to_string();
    let mut ours = Client::connect(&addr, "vcan0", T).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/py/socketcand_peer.py");
    let mut child = Command::new(&python)
        .args([
            script,
            &server.addr().port().to_string(),
            "110#0102030405060708,7FF#,123#AA",
            "3",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stdout, &mut line).unwrap();
    assert_eq!(
        line.trim(),
        r#"{"ready": true}"#,
        "python-can connected through the handshake"
    );
    server.wait_ready(2, T).unwrap();
    let sent = [
        frame(0x111, &[9; 8]),
        frame(0x100, &[]),
        frame(0x600, &[1, 2, 3]),
    ];
    for f in &sent {
        ours.send(f).unwrap();
    }
    child.stdin.take().unwrap().write_all(b"go\n").unwrap();
    let got: Vec<_> = (0..3)
        .map(|_| ours.recv(T).unwrap().expect("python-can's frame"))
        .collect();
    assert_eq!(
        got,
        [
            frame(0x110, &[1, 2, 3, 4, 5, 6, 7, 8]),
            frame(0x7ff, &[]),
            frame(0x123, &[0xaa])
        ]
    );
    let out = child.wait_with_output().unwrap();
    let mut text = line;
    text.push_str(&String::from_utf8_lossy(&out.stdout));
    std::io::Read::read_to_string(&mut stdout, &mut text).unwrap();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let frames: Vec<serde_json::Value> = text
        .lines()
        .skip(1)
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(frames.len(), 3, "{text}");
    for (f, want) in frames.iter().zip(&sent) {
        assert_eq!(f["id"], u64::from(want.raw_id()));
        assert_eq!(f["extended"], false);
        let hex: String = want.data().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(f["data"], hex);
    }
}

#[test]
fn slcan_over_tcp_drives_the_native_ecu() {
    let ecu =
        NativeEcu::spawn("127.0.0.1:0", Blob::embedded(), NativeEcuConfig::default()).unwrap();
    let url = format!("socket://{}", ecu.addr());
    let mut bus = headway_hil::bus::open(&url).unwrap();
    let mut modes = Vec::new();
    for k in 0..15u8 {
        for frame in headway_tests::closed_loop::scenario_frames(u32::from(k)) {
            bus.send(&frame).unwrap();
        }
        let deadline = Instant::now() + T;
        loop {
            let f = bus
                .recv(deadline.saturating_duration_since(Instant::now()))
                .unwrap()
                .expect("AccelCommand");
            if f.raw_id() == MessageKind::AccelCommand.id() {
                if let Ok(Message::AccelCommand(c)) = Message::parse(&f) {
                    modes.push(c.mode);
                }
                break;
            }
        }
    }
    assert!(modes.contains(&Mode::Active), "{modes:?}");
}

#[test]
fn a_serial_slcan_device_that_is_not_there_is_a_clear_error() {
    let err = headway_hil::bus::open("slcan:/dev/headway-no-such-tty@115200")
        .err()
        .expect("no such device");
    let text = format!("{err:#}");
    assert!(
        text.contains("/dev/headway-no-such-tty") && text.contains("115200"),
        "{text}"
    );
    assert!(headway_hil::bus::open("http://x").is_err());
}

#[test]
fn silent_clients_are_closed_after_the_handshake_timeout_so_others_get_in() {
    let cfg = ServerConfig {
        max_clients: 1,
        handshake_timeout_ms: 300,
        ..ServerConfig::default()
    };
    let server = BusServer::spawn("127.0.0.1:0", cfg).unwrap();
    let addr = server.addr().to_string();
    let mut silent = TcpStream::connect(&addr).unwrap();
    let got = read_until(&mut silent, T, |s| s.contains("closing"));
    assert_eq!(got, "< hi >< error no rawmode within 300 ms, closing >");
    assert_eq!(read_once(&mut silent, T), "", "closed");
    // Its place is free again: a real client opens a channel.
    let start = Instant::now();
    loop {
        let mut c = TcpStream::connect(&addr).unwrap();
        let hello = read_until(&mut c, T, |s| s.contains('>'));
        if hello == "< hi >" {
            break;
        }
        assert!(start.elapsed() < T, "{hello:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn error_replies_keep_quoted_brackets_readable() {
    let server = BusServer::spawn("127.0.0.1:0", ServerConfig::default()).unwrap();
    let mut raw = TcpStream::connect(server.addr()).unwrap();
    read_until(&mut raw, T, |s| s.contains("< hi >"));
    raw.write_all(b"junk").unwrap();
    raw.write_all(b"< echo >").unwrap();
    let reply = read_until(&mut raw, T, |s| s.contains("echo"));
    assert!(reply.contains("< error text outside `[ ]` >"), "{reply:?}");
}
