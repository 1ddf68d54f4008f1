//! Controller tests on the bus: frames in, frames out, through the E2E
//! receivers and a real policy blob.

extern crate std;

use std::vec::Vec as StdVec;

use super::node::command_frame;
use super::*;
use crate::e2e::{E2eReceiver, E2eState};
use crate::envelope::{Envelope, EnvelopeConfig, GuardInputs, Interventions, Mode};
use crate::policy::reference::TestNet;
use crate::policy::{AlignedBuf, Policy};
use crate::wire::signals::accel_command::ACCEL_CMD;
use crate::wire::{
    AccelCommandRepr, CanFrame, EcuStatusRepr, EgoMotionRepr, Frame, Message, MessageKind,
    RadarTargetRepr, TargetStatus,
};

/// The other end of the bus: radar and vehicle, each with its own alive counter.
struct Bus {
    now: u64,
    radar: RadarTargetRepr,
    ego: EgoMotionRepr,
    radar_counter: u8,
    ego_counter: u8,
}

impl Bus {
    fn new() -> Self {
        Self {
            now: 0,
            radar: RadarTargetRepr {
                gap: Some(30.0),
                rel_speed: 0.0,
                status: TargetStatus::Tracked,
            },
            ego: EgoMotionRepr {
                ego_speed: 15.0,
                ego_accel: 0.0,
                time_gap: 1.5,
                engage: true,
            },
            radar_counter: 0,
            ego_counter: 0,
        }
    }

    fn radar_frame(&mut self) -> CanFrame {
        let f = Message::RadarTarget(self.radar).emit(self.radar_counter);
        self.radar_counter = (self.radar_counter + 1) & 0x0f;
        f
    }

    fn ego_frame(&mut self) -> CanFrame {
        let f = Message::EgoMotion(self.ego).emit(self.ego_counter);
        self.ego_counter = (self.ego_counter + 1) & 0x0f;
        f
    }

    /// One 100 ms cycle: the chosen frames arrive, then the controller polls.
    fn cycle<P: AccelPolicy>(&mut self, c: &mut Controller<P>, radar: bool, ego: bool) -> Cmd {
        if radar {
            let f = self.radar_frame();
            c.receive(self.now, &f);
        }
        if ego {
            let f = self.ego_frame();
            c.receive(self.now + 1, &f);
        }
        let frames = c.poll(self.now + 10);
        self.now += 100;
        Cmd::of(&frames)
    }

    fn good<P: AccelPolicy>(&mut self, c: &mut Controller<P>) -> Cmd {
        self.cycle(c, true, true)
    }

    /// Deliver an arbitrary frame at the current time.
    fn deliver<P: AccelPolicy>(&mut self, c: &mut Controller<P>, f: &CanFrame) {
        c.receive(self.now, f);
    }
}

/// One decoded `AccelCommand` (plus the raw `AccelCmd` and the frame count).
#[derive(Debug, Clone, PartialEq)]
struct Cmd {
    milli: i64,
    repr: AccelCommandRepr,
    all: TxFrames,
}

impl Cmd {
    fn of(frames: &TxFrames) -> Self {
        let f = frames[0];
        assert_eq!(f.raw_id(), MessageKind::AccelCommand.id());
        let Ok(Message::AccelCommand(repr)) = Message::parse(&f) else {
            panic!("not a command: {f:?}")
        };
        let milli = Frame::new_unchecked(f.data()).get(&ACCEL_CMD);
        Cmd {
            milli,
            repr,
            all: frames.clone(),
        }
    }

    fn mode(&self) -> Mode {
        self.repr.mode
    }

    fn faults(&self) -> Faults {
        Faults::from_bits(self.repr.faults)
    }
}

/// A policy asking for a fixed command, recording the states it saw.
#[derive(Default)]
struct Spy {
    a: i32,
    seen: StdVec<PolicyState>,
}

impl AccelPolicy for Spy {
    fn accel_milli(&mut self, s: &PolicyState) -> Option<i32> {
        self.seen.push(*s);
        Some(self.a)
    }
}

fn spy_controller(a: i32) -> Controller<Spy> {
    Controller::with_policy(
        ControllerConfig::default(),
        Spy {
            a,
            seen: StdVec::new(),
        },
        0xabcd,
    )
}

fn engaged(a: i32) -> (Controller<Spy>, Bus) {
    let mut c = spy_controller(a);
    let mut bus = Bus::new();
    assert_eq!(bus.good(&mut c).mode(), Mode::Active);
    (c, bus)
}

/// A copy of `f` with one payload bit flipped.
fn corrupt(f: &CanFrame) -> CanFrame {
    let mut d = [0u8; 8];
    d.copy_from_slice(f.data());
    d[1] ^= 0x10;
    CanFrame::try_new(f.raw_id(), &d).unwrap()
}

#[test]
fn standby_until_engaged_with_fresh_inputs() {
    let mut c = spy_controller(100);
    let mut bus = Bus::new();
    assert_eq!(Cmd::of(&c.poll(0)).mode(), Mode::Standby, "no data yet");
    bus.ego.engage = false;
    let cmd = bus.cycle(&mut c, false, true);
    assert_eq!((cmd.mode(), cmd.milli), (Mode::Standby, 0));
    bus.ego.engage = true;
    assert_eq!(
        bus.cycle(&mut c, false, true).mode(),
        Mode::Standby,
        "radar never seen"
    );
    bus.ego.engage = false;
    assert_eq!(bus.good(&mut c).mode(), Mode::Standby, "not engaged");
    bus.ego.engage = true;
    let cmd = bus.good(&mut c);
    assert_eq!((cmd.mode(), cmd.milli), (Mode::Active, 100));
    assert_eq!(cmd.faults(), Faults::NONE);
}

#[test]
fn state_comes_from_the_signals_of_spec_section_1() {
    let (mut c, mut bus) = engaged(0);
    bus.radar = RadarTargetRepr {
        gap: Some(42.37),
        rel_speed: -2.05,
        status: TargetStatus::Coasting,
    };
    bus.ego = EgoMotionRepr {
        ego_speed: 21.5,
        ego_accel: 0.3,
        time_gap: 2.0,
        engage: true,
    };
    bus.good(&mut c);
    let seen = *c.policy().seen.last().unwrap();
    assert_eq!(
        seen,
        PolicyState {
            v_cms: 2_150,
            dv_cms: -205,
            gap_cm: 4_237,
            t_ds: 20
        }
    );
}

#[test]
fn no_target_is_a_virtual_leader_at_the_speed_limit() {
    let (mut c, mut bus) = engaged(0);
    bus.radar = RadarTargetRepr {
        gap: None,
        rel_speed: 3.0,
        status: TargetStatus::NoTarget,
    };
    assert_eq!(bus.good(&mut c).mode(), Mode::Active);
    let seen = *c.policy().seen.last().unwrap();
    assert_eq!(
        seen,
        PolicyState {
            v_cms: 1_500,
            dv_cms: 1_000,
            gap_cm: 20_000,
            t_ds: 15
        }
    );
    // status no_target with a gap value, or the reserved gap with another status: both no target
    bus.radar = RadarTargetRepr {
        gap: Some(10.0),
        rel_speed: -9.0,
        status: TargetStatus::NoTarget,
    };
    bus.good(&mut c);
    assert_eq!(c.policy().seen.last().unwrap().gap_cm, 20_000);
    bus.radar = RadarTargetRepr {
        gap: None,
        rel_speed: -9.0,
        status: TargetStatus::Tracked,
    };
    let cmd = bus.good(&mut c);
    assert_eq!(c.policy().seen.last().unwrap().gap_cm, 20_000);
    assert!(!cmd
        .faults()
        .contains(Faults::from_interventions(Interventions::TTC_GUARD)));
}

#[test]
fn stale_radar_falls_back_after_the_allowed_lateness_only() {
    let (mut c, mut bus) = engaged(0);
    // The last radar frame came at 0 ms; the polls at 110 and 210 ms are
    // within period + lateness (250 ms), the poll at 310 ms is not.
    assert_eq!(bus.cycle(&mut c, false, true).mode(), Mode::Active);
    assert_eq!(bus.cycle(&mut c, false, true).mode(), Mode::Active);
    let cmd = bus.cycle(&mut c, false, true);
    assert_eq!(cmd.mode(), Mode::Fallback);
    assert!(cmd.faults().contains(Faults::RADAR_LOST));
    assert!(!cmd.faults().contains(Faults::EGO_LOST));
}

#[test]
fn stale_ego_falls_back() {
    let (mut c, mut bus) = engaged(0);
    assert_eq!(bus.cycle(&mut c, true, false).mode(), Mode::Active);
    assert_eq!(bus.cycle(&mut c, true, false).mode(), Mode::Active);
    let cmd = bus.cycle(&mut c, true, false);
    assert_eq!(cmd.mode(), Mode::Fallback);
    assert!(cmd.faults().contains(Faults::EGO_LOST));
}

#[test]
fn crc_error_falls_back() {
    let (mut c, mut bus) = engaged(0);
    let f = bus.radar_frame();
    bus.deliver(&mut c, &corrupt(&f));
    let ego = bus.ego_frame();
    bus.deliver(&mut c, &ego);
    let cmd = Cmd::of(&c.poll(bus.now + 10));
    assert_eq!(cmd.mode(), Mode::Fallback);
    assert!(cmd.faults().contains(Faults::RADAR_LOST));
    assert_eq!(
        c.receivers()
            .receiver(MessageKind::RadarTarget)
            .counters()
            .crc_errors,
        1
    );
    assert_eq!(c.rx_errors(), 1);
}

#[test]
fn corrupt_ego_falls_back() {
    let (mut c, mut bus) = engaged(0);
    let r = bus.radar_frame();
    bus.deliver(&mut c, &r);
    let f = bus.ego_frame();
    bus.deliver(&mut c, &corrupt(&f));
    let cmd = Cmd::of(&c.poll(bus.now + 10));
    assert_eq!(cmd.mode(), Mode::Fallback);
    assert!(cmd.faults().contains(Faults::EGO_LOST));
}

#[test]
fn repeated_counter_falls_back() {
    let (mut c, mut bus) = engaged(0);
    bus.radar_counter = bus.radar_counter.wrapping_sub(1) & 0x0f; // resend the last counter
    let cmd = bus.good(&mut c);
    assert_eq!(cmd.mode(), Mode::Fallback);
    assert_eq!(
        c.receivers()
            .receiver(MessageKind::RadarTarget)
            .counters()
            .repeated,
        1
    );
}

#[test]
fn counter_jump_falls_back() {
    let (mut c, mut bus) = engaged(0);
    bus.ego_counter = (bus.ego_counter + 4) & 0x0f; // three frames lost
    let cmd = bus.good(&mut c);
    assert_eq!(cmd.mode(), Mode::Fallback);
    assert!(cmd.faults().contains(Faults::EGO_LOST));
    assert_eq!(
        c.receivers()
            .receiver(MessageKind::EgoMotion)
            .counters()
            .out_of_sequence,
        1
    );
}

#[test]
fn radar_sensor_fault_falls_back() {
    let (mut c, mut bus) = engaged(0);
    bus.radar.status = TargetStatus::SensorFault;
    let cmd = bus.good(&mut c);
    assert_eq!(cmd.mode(), Mode::Fallback);
    assert!(cmd.faults().contains(Faults::RADAR_LOST));
    // Valid on the wire, so no receive error.
    assert_eq!(c.rx_errors(), 0);
}

#[test]
fn fallback_returns_to_active_after_n_good_cycles_only() {
    let (mut c, mut bus) = engaged(0);
    bus.cycle(&mut c, false, true);
    bus.cycle(&mut c, false, true);
    assert_eq!(bus.cycle(&mut c, false, true).mode(), Mode::Fallback);
    // The first radar frame after the silence is late (it re-synchronises), then 10 good cycles.
    assert_eq!(bus.good(&mut c).mode(), Mode::Fallback);
    for k in 1..10 {
        assert_eq!(bus.good(&mut c).mode(), Mode::Fallback, "good cycle {k}");
    }
    assert_eq!(bus.good(&mut c).mode(), Mode::Active);
}

#[test]
fn engage_off_goes_to_standby() {
    let (mut c, mut bus) = engaged(-1_000);
    bus.ego.engage = false;
    let cmd = bus.good(&mut c);
    assert_eq!((cmd.mode(), cmd.milli), (Mode::Standby, 0));
}

#[test]
fn bad_blob_faults_and_never_engages() {
    let net = TestNet::generate(4, &[8], 3);
    let mut buf = AlignedBuf([0u8; 1024]);
    let n = net.build_blob(&mut buf.0).unwrap();
    buf.0[n / 2] ^= 0x01; // one bit in flash flipped
    let mut c = Controller::new(ControllerConfig::default(), &buf.0[..n]);
    assert!(matches!(
        c.blob_error(),
        Some(crate::policy::BlobError::CrcMismatch { .. })
    ));
    let mut bus = Bus::new();
    for _ in 0..30 {
        let cmd = bus.good(&mut c);
        assert_eq!((cmd.mode(), cmd.milli), (Mode::Fault, 0));
        assert!(cmd.faults().contains(Faults::BLOB_INVALID));
    }
    assert_eq!(c.policy_id(), 0);
}

#[test]
fn command_stream_is_e2e_protected() {
    let (mut c, mut bus) = engaged(0);
    let mut rx = E2eReceiver::for_kind(MessageKind::AccelCommand);
    for _ in 0..40 {
        let now = bus.now;
        let f = bus.radar_frame();
        c.receive(now, &f);
        let f = bus.ego_frame();
        c.receive(now, &f);
        let frames = c.poll(now);
        bus.now += 100;
        assert!(
            rx.on_frame(now as u32, &frames[0]).is_ok(),
            "cycle at {now}"
        );
    }
    assert_eq!(rx.state(), E2eState::Valid);
    assert_eq!(rx.counters().total(), 0);
}

#[test]
fn ecu_status_at_its_period_with_id_cycles_and_rx_errors() {
    let mut c = spy_controller(0);
    let mut bus = Bus::new();
    let mut status = StdVec::new();
    for k in 0..25u32 {
        if k == 3 {
            let f = bus.radar_frame();
            bus.deliver(&mut c, &corrupt(&f));
        }
        bus.deliver(&mut c, &CanFrame::try_new(0x7ff, &[1, 2]).unwrap()); // not ours: ignored
        let all = bus.cycle(&mut c, true, true).all;
        if let Some(f) = all.get(1) {
            let Ok(Message::EcuStatus(s)) = Message::parse(f) else {
                panic!()
            };
            status.push((k, s));
        }
    }
    let ks: StdVec<u32> = status.iter().map(|(k, _)| *k).collect();
    assert_eq!(ks, [0, 10, 20]);
    assert_eq!(
        status[0].1,
        EcuStatusRepr {
            policy_id: 0xabcd,
            cycle_count: 0,
            rx_errors: 0,
            interventions: 0,
        }
    );
    assert_eq!(
        status[1].1,
        EcuStatusRepr {
            policy_id: 0xabcd,
            cycle_count: 10,
            rx_errors: 1,
            interventions: 0,
        }
    );
    assert_eq!(status[2].1.cycle_count, 20);
    assert_eq!(c.cycles(), 25);
}

#[test]
fn status_period_is_configurable() {
    let cfg = ControllerConfig {
        status_period_cycles: 1,
        ..Default::default()
    };
    let mut c = Controller::with_policy(cfg, |_: &PolicyState| Some(0), 1);
    for k in 0..3 {
        assert_eq!(c.poll(k * 100).len(), 2);
    }
    let cfg = ControllerConfig {
        status_period_cycles: 0,
        ..Default::default()
    };
    let mut c = Controller::with_policy(cfg, |_: &PolicyState| Some(0), 1);
    for k in 0..30 {
        assert_eq!(c.poll(k * 100).len(), 1);
    }
}

#[test]
fn status_counters_wrap_and_saturate() {
    let cfg = ControllerConfig {
        status_period_cycles: 1,
        ..Default::default()
    };
    let mut c = Controller::with_policy(cfg, |_: &PolicyState| Some(0), 1);
    let bad = CanFrame::try_new(MessageKind::EgoMotion.id(), &[0; 8]).unwrap();
    for _ in 0..300 {
        c.receive(0, &bad);
    }
    assert_eq!(c.rx_errors(), 300);
    let mut last_counter = None;
    for k in 0..4_100u64 {
        let frames = c.poll(k * 100);
        let Ok(Message::EcuStatus(s)) = Message::parse(&frames[1]) else {
            panic!()
        };
        assert_eq!(s.rx_errors, 63);
        assert_eq!(u64::from(s.cycle_count), k % 64);
        let counter = Frame::new_unchecked(frames[1].data()).counter();
        assert_eq!(u64::from(counter), k % 16);
        if let Some(prev) = last_counter {
            assert_eq!(counter, (prev + 1) % 16);
        }
        last_counter = Some(counter);
    }
}

#[test]
fn accel_cmd_carries_the_exact_milli_value() {
    for milli in -32_768..=32_767 {
        let out = CycleOutput {
            mode: Mode::Active,
            command_milli: milli,
            faults: Faults::NONE,
            raw_milli: 0,
        };
        let f = command_frame(&out, 0);
        assert_eq!(
            Frame::new_unchecked(f.data()).get(&ACCEL_CMD),
            i64::from(milli)
        );
    }
    // beyond the signal: saturates, never wraps
    let out = CycleOutput {
        mode: Mode::Active,
        command_milli: 40_000,
        faults: Faults::NONE,
        raw_milli: 0,
    };
    assert_eq!(
        Frame::new_unchecked(command_frame(&out, 0).data()).get(&ACCEL_CMD),
        32_767
    );
    let out = CycleOutput {
        command_milli: i32::MIN,
        ..out
    };
    assert_eq!(
        Frame::new_unchecked(command_frame(&out, 0).data()).get(&ACCEL_CMD),
        -32_768
    );
}

#[test]
fn frames_for_other_nodes_change_nothing() {
    let (mut c, mut bus) = engaged(0);
    let echo = Message::AccelCommand(AccelCommandRepr {
        accel_cmd: 1.0,
        mode: Mode::Active,
        faults: 0,
    })
    .emit(0);
    bus.deliver(&mut c, &echo);
    let status = Message::EcuStatus(EcuStatusRepr {
        policy_id: 1,
        cycle_count: 0,
        rx_errors: 0,
        interventions: 0,
    })
    .emit(0);
    bus.deliver(&mut c, &status);
    assert_eq!(bus.good(&mut c).mode(), Mode::Active);
    assert_eq!(c.rx_errors(), 0);
}

#[test]
fn the_millisecond_clock_may_wrap() {
    let mut c = spy_controller(0);
    let mut bus = Bus::new();
    bus.now = u64::from(u32::MAX) - 250;
    for _ in 0..6 {
        assert_eq!(bus.good(&mut c).mode(), Mode::Active);
    }
    assert!(bus.now > u64::from(u32::MAX));
}

/// Spec §1's update for the ego and a leader at constant speed, in the wire units.
struct World {
    v_cms: i64,
    leader_cms: i64,
    gap_cm: i64,
}

impl World {
    fn step(&mut self, a_milli: i64) {
        self.v_cms = (self.v_cms + a_milli / 100).max(0);
        self.gap_cm += (self.leader_cms - self.v_cms) / 10;
    }

    fn frames(&self, bus: &mut Bus) {
        bus.radar = RadarTargetRepr {
            gap: Some(self.gap_cm as f32 / 100.0),
            rel_speed: (self.leader_cms - self.v_cms) as f32 / 100.0,
            status: TargetStatus::Tracked,
        };
        bus.ego.ego_speed = self.v_cms as f32 / 100.0;
    }
}

/// Runs a blob-driven controller in closed loop, with the input streams
/// dropping out in the middle; returns every frame it sent.
fn closed_loop(blob: &[u8], cycles: u32) -> StdVec<CanFrame> {
    let mut c = Controller::new(ControllerConfig::default(), blob);
    let mut bus = Bus::new();
    let mut world = World {
        v_cms: 2_000,
        leader_cms: 1_500,
        gap_cm: 4_000,
    };
    let mut sent = StdVec::new();
    for k in 0..cycles {
        world.frames(&mut bus);
        let radar_up = !(40..44).contains(&k);
        let cmd = bus.cycle(&mut c, radar_up, k != 70);
        sent.extend_from_slice(&cmd.all);
        world.step(cmd.milli);
    }
    sent
}

#[test]
fn runs_a_blob_from_the_builder_and_matches_policy_then_envelope() {
    let net = TestNet::generate(4, &[16, 16], 2026);
    let mut buf = AlignedBuf([0u8; 4096]);
    let n = net.build_blob(&mut buf.0).unwrap();
    let blob = &buf.0[..n];
    let policy = Policy::load(blob).unwrap();
    let mut c = Controller::new(ControllerConfig::default(), blob);
    assert!(c.blob_error().is_none());
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&blob[..n - 4]);
    assert_eq!(c.policy_id(), crc);

    // The same policy and envelope, run by hand beside the controller.
    let mut env = Envelope::new(EnvelopeConfig::default());
    let mut bus = Bus::new();
    let mut world = World {
        v_cms: 2_000,
        leader_cms: 1_800,
        gap_cm: 3_500,
    };
    let mut active = 0;
    for _ in 0..100 {
        world.frames(&mut bus);
        let cmd = bus.good(&mut c);
        assert_eq!(cmd.mode(), Mode::Active);
        let state = PolicyState {
            v_cms: world.v_cms as i32,
            dv_cms: (world.leader_cms - world.v_cms) as i32,
            gap_cm: world.gap_cm as i32,
            t_ds: 15,
        };
        let raw = policy.forward(&state.physical()).unwrap().accel_milli;
        let guard = GuardInputs {
            gap_cm: state.gap_cm,
            rel_speed_cms: state.dv_cms,
        };
        let expected = env.apply(Mode::Active, raw, Some(guard));
        assert_eq!(cmd.milli, i64::from(expected.command_milli));
        assert_eq!(
            cmd.repr.faults & 0x0f,
            u16::from(expected.interventions.bits())
        );
        assert_eq!(c.last_output().unwrap().raw_milli, raw);
        world.step(cmd.milli);
        active += 1;
    }
    assert_eq!(active, 100);
    assert_eq!(c.interventions(), env.counters());
}

#[test]
fn same_inputs_same_bytes() {
    let net = TestNet::generate(4, &[32, 32], 77);
    let mut buf = AlignedBuf([0u8; 8192]);
    let n = net.build_blob(&mut buf.0).unwrap();
    let a = closed_loop(&buf.0[..n], 150);
    let b = closed_loop(&buf.0[..n], 150);
    assert_eq!(a.len(), 150 + 15);
    assert_eq!(a, b);
    // and the run visits fallback and comes back
    let modes: StdVec<i64> = a
        .iter()
        .filter(|f| f.raw_id() == MessageKind::AccelCommand.id())
        .map(|f| Frame::new_unchecked(f.data()).get(&crate::wire::signals::accel_command::MODE))
        .collect();
    assert!(modes.contains(&(Mode::Fallback.raw())));
    assert_eq!(modes.last(), Some(&Mode::Active.raw()));
    // a different blob gives different bytes (the test can fail)
    let other = TestNet::generate(4, &[32, 32], 78);
    let mut buf2 = AlignedBuf([0u8; 8192]);
    let n2 = other.build_blob(&mut buf2.0).unwrap();
    assert_ne!(a, closed_loop(&buf2.0[..n2], 150));
}

/// The `EcuStatus` of one cycle's frames (`status_period_cycles` = 1).
fn status_of(cmd: &Cmd) -> EcuStatusRepr {
    match cmd.all.get(1).map(Message::parse) {
        Some(Ok(Message::EcuStatus(s))) => s,
        other => panic!("no EcuStatus: {other:?}"),
    }
}

#[test]
fn ecu_status_counts_every_intervention() {
    let cfg = ControllerConfig {
        status_period_cycles: 1,
        ..Default::default()
    };
    // A policy asking for 9 m/s²: above a_max (clamp) and, from 0, past the
    // jerk limit for the first cycles.
    let mut c = Controller::with_policy(
        cfg,
        Spy {
            a: 9_000,
            seen: StdVec::new(),
        },
        1,
    );
    let mut bus = Bus::new();
    let mut prev = 0u8;
    for k in 0..300u32 {
        let cmd = bus.good(&mut c);
        assert_eq!(cmd.mode(), Mode::Active, "cycle {k}");
        let s = status_of(&cmd);
        let faults = cmd.faults().bits();
        assert_ne!(faults & u16::from(Interventions::CLAMP_HIGH.bits()), 0);
        // Sent = the controller's total, saturating at 255.
        let total = c.interventions().total();
        assert_eq!(u32::from(s.interventions), total.min(255), "cycle {k}");
        // Every cycle intervened at least once (the clamp): the count grows
        // until it saturates, and never wraps.
        if prev < 255 {
            assert!(
                s.interventions > prev,
                "cycle {k}: {} <= {prev}",
                s.interventions
            );
        } else {
            assert_eq!(s.interventions, 255);
        }
        prev = s.interventions;
    }
    assert_eq!(prev, 255);
    assert!(c.interventions().total() > 255);

    // A policy inside every limit: the count stays at 0.
    let mut c = Controller::with_policy(
        cfg,
        Spy {
            a: 100,
            seen: StdVec::new(),
        },
        1,
    );
    let mut bus = Bus::new();
    for _ in 0..20 {
        assert_eq!(status_of(&bus.good(&mut c)).interventions, 0);
    }
}
