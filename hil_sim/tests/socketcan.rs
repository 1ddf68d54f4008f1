//! The SocketCAN backend (`socketcan:vcan0`) on a kernel that has the CAN
//! protocol family and a `vcan0` interface up: frames between two sockets,
//! the receive timeout, kernel acceptance filters, remote, extended and error
//! frames kept out, and a closed-loop session on vcan0 that gives the same
//! commands as on the socketcand bus.
//!
//! `cargo xtask vcan` runs this binary inside a small Linux guest under QEMU
//! (with `HEADWAY_VCAN_REQUIRED=1`: nothing may skip there). On a host with
//! `AF_CAN` it runs directly; on a kernel without `AF_CAN` (the development
//! machine) it says so and returns, under `CI=true` too, since that is a
//! kernel limit. Where `AF_CAN` exists but `vcan0` does not, it fails under
//! CI (create it with `ip link add dev vcan0 type vcan && ip link set up vcan0`).
//!
//! The tests share vcan0, so they run one at a time (a lock).

use std::sync::Mutex;
use std::time::{Duration, Instant};

use headway_firmware::wire::CanFrame;
use headway_hil::bus::socketcan_bus::{is_af_can_unsupported, SocketCanBus};
use headway_hil::bus::CanBus;
use socketcan::{
    CanErrorFrame, CanSocket, EmbeddedFrame, ExtendedId, Socket, SocketOptions, StandardId,
};

const IFACE: &str = "vcan0";
const T: Duration = Duration::from_secs(3);
static VCAN: Mutex<()> = Mutex::new(());

fn frame(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::try_new(id, data).unwrap()
}

fn flag(name: &str) -> bool {
    matches!(
        std::env::var(name).ok().as_deref().map(str::trim),
        Some("1" | "true" | "TRUE" | "True")
    )
}

/// Two sockets on vcan0, or `None` (after saying why) where this kernel
/// cannot have them.
fn pair() -> Option<(SocketCanBus, SocketCanBus)> {
    let required = flag("HEADWAY_VCAN_REQUIRED");
    match SocketCanBus::open(IFACE) {
        Ok(a) => Some((a, SocketCanBus::open(IFACE).unwrap())),
        Err(e) if is_af_can_unsupported(&e) && !required => {
            // A kernel limit, not a missing tool: allowed to skip under CI too.
            eprintln!(
                "not run: {e:#}: this kernel has no AF_CAN, so no SocketCAN socket can exist here \
                 (`cargo xtask vcan` runs these tests in a Linux guest that has it)"
            );
            None
        }
        Err(e) => {
            let why = format!(
                "SocketCAN {IFACE} not available ({e:#}); create it with \
                 `ip link add dev {IFACE} type vcan && ip link set up {IFACE}`"
            );
            if required || flag("CI") {
                panic!("{why}");
            }
            eprintln!("skipped: {why}");
            None
        }
    }
}

fn lock() -> std::sync::MutexGuard<'static, ()> {
    VCAN.lock().unwrap_or_else(|p| p.into_inner())
}

/// Read what is queued until nothing came for 50 ms.
fn drain(b: &mut SocketCanBus) {
    while b.recv(Duration::from_millis(50)).unwrap().is_some() {}
}

#[test]
fn frames_go_from_one_socket_to_the_other_and_not_back() {
    let _g = lock();
    let Some((mut a, mut b)) = pair() else {
        return;
    };
    drain(&mut b);
    let frames = [
        frame(0x110, &[1, 2, 3]),
        frame(0x111, &[]),
        frame(0x100, &[0xff; 8]),
    ];
    for f in &frames {
        a.send(f).unwrap();
    }
    for f in &frames {
        assert_eq!(b.recv(T).unwrap().as_ref(), Some(f), "in order, unchanged");
    }
    // A raw socket does not receive its own frames.
    assert_eq!(a.recv(Duration::from_millis(100)).unwrap(), None);
    b.send(&frames[0]).unwrap();
    assert_eq!(a.recv(T).unwrap(), Some(frames[0]));
    assert_eq!(a.iface(), IFACE);
}

#[test]
fn recv_waits_its_timeout_and_returns_none() {
    let _g = lock();
    let Some((_a, mut b)) = pair() else {
        return;
    };
    drain(&mut b);
    for wait in [Duration::ZERO, Duration::from_millis(150)] {
        let t0 = Instant::now();
        assert_eq!(b.recv(wait).unwrap(), None);
        let took = t0.elapsed();
        assert!(took >= wait, "returned after {took:?}, before {wait:?}");
        assert!(
            took < wait + Duration::from_secs(1),
            "{took:?} for {wait:?}"
        );
    }
}

#[test]
fn kernel_filters_pass_only_the_accepted_identifiers() {
    let _g = lock();
    let Some((mut a, mut b)) = pair() else {
        return;
    };
    assert!(
        b.set_acceptance_filter(&[0x100, 0x101]).unwrap(),
        "SocketCAN filters"
    );
    drain(&mut b);
    for id in [0x110, 0x100, 0x111, 0x101, 0x001] {
        a.send(&frame(id, &[id as u8])).unwrap();
    }
    assert_eq!(b.recv(T).unwrap(), Some(frame(0x100, &[0x00])));
    assert_eq!(b.recv(T).unwrap(), Some(frame(0x101, &[0x01])));
    assert_eq!(b.recv(Duration::from_millis(100)).unwrap(), None);
    // Nothing accepted: nothing received.
    assert!(b.set_acceptance_filter(&[]).unwrap());
    a.send(&frame(0x100, &[7])).unwrap();
    assert_eq!(b.recv(Duration::from_millis(100)).unwrap(), None);
}

#[test]
fn remote_extended_and_error_frames_are_kept_out() {
    let _g = lock();
    let Some((_a, mut b)) = pair() else {
        return;
    };
    drain(&mut b);
    let raw = CanSocket::open(IFACE).unwrap();
    // A second raw socket that asks for error frames: proof that the error
    // frame was on the bus.
    let errors = CanSocket::open(IFACE).unwrap();
    errors.set_error_filter_accept_all().unwrap();
    let id = StandardId::new(0x110).unwrap();
    let rtr = socketcan::CanFrame::new_remote(id, 8).unwrap();
    let ext = socketcan::CanFrame::new(ExtendedId::new(0x0123_4567).unwrap(), &[1, 2]).unwrap();
    let err = CanErrorFrame::new_error(0x004, &[0; 8]).unwrap();
    raw.write_frame(&rtr).unwrap();
    raw.write_frame(&ext).unwrap();
    raw.write_frame(&err).unwrap();
    raw.write_frame(&socketcan::CanFrame::new(StandardId::new(0x111).unwrap(), &[9]).unwrap())
        .unwrap();
    // recv skips the remote and the extended frame and waits on for the data frame.
    let t0 = Instant::now();
    assert_eq!(b.recv(T).unwrap(), Some(frame(0x111, &[9])));
    assert!(t0.elapsed() < T);
    assert_eq!(b.skipped(), 2, "the remote and the extended frame");
    assert_eq!(b.recv(Duration::from_millis(100)).unwrap(), None);
    let mut saw_error = false;
    let deadline = Instant::now() + T;
    while Instant::now() < deadline {
        match errors.read_frame_timeout(Duration::from_millis(100)) {
            Ok(socketcan::CanFrame::Error(_)) => {
                saw_error = true;
                break;
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    assert!(
        saw_error,
        "the error frame was on the bus, for a socket that asks for it"
    );
}

#[test]
fn a_closed_loop_on_vcan0_gives_the_commands_of_the_socketcand_bus() {
    use headway_hil::ecu::native::Blob;
    use headway_hil::sim::faults::FaultSpec;
    use headway_hil::sim::session::{run_session, EcuKind, SessionConfig};
    let _g = lock();
    let Some(_pair) = pair() else {
        return;
    };
    drop(_pair);
    let data = headway_io::data_dir::resolve(None).unwrap();
    let all = headway_io::events::read_events(&headway_io::data_dir::test_events(&data)).unwrap();
    let events = headway_hil::fault_matrix::sample(&all, 2);
    let blob = Blob::embedded();
    let own = SessionConfig::new(EcuKind::Native);
    let mut vcan = own.clone();
    vcan.bus = Some(format!("socketcan:{IFACE}"));
    vcan.channel = IFACE.into();
    let a = run_session(&events, &blob, &vcan, &FaultSpec::none(), |_| {
        panic!("no listen address on SocketCAN")
    })
    .unwrap();
    let b = run_session(&events, &blob, &own, &FaultSpec::none(), |_| ()).unwrap();
    assert!(a.replay.identical, "{:?}", a.replay);
    assert_eq!(a.metrics.collisions, 0);
    assert_eq!(
        a.out.rows, b.out.rows,
        "same rows on vcan0 and on socketcand"
    );
    let cmds = |r: &headway_hil::sim::session::SessionResult| {
        r.out.cycles.iter().map(|c| c.command).collect::<Vec<_>>()
    };
    assert_eq!(cmds(&a), cmds(&b));
    // The logger socket saw every frame: inputs and commands of every cycle.
    let count = |id: u16| a.bus_log.iter().filter(|l| l.frame.raw_id() == id).count();
    assert_eq!(
        count(0x100),
        a.out.cycles.len(),
        "one AccelCommand per cycle"
    );
    assert_eq!(
        a.bus_stats.frames, b.bus_stats.frames,
        "as many frames as on socketcand"
    );
    // Parallel sessions cannot share one SocketCAN bus.
    let err = headway_hil::sim::output::run_parallel(
        &events,
        &blob,
        &vcan,
        &FaultSpec::none(),
        2,
        &|_| (),
    )
    .err()
    .expect("--jobs 2 on one bus");
    assert!(format!("{err:#}").contains("--jobs 2"), "{err:#}");
}
