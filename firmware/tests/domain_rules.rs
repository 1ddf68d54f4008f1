//! The domain rules of the controller (`controller::domain_check`, the
//! "Domain rules" rows of the plausibility table), frames in and frames out:
//! each broken on purpose, and a proptest over the whole CAN input space
//! (every raw value of every input signal) that the policy never sees a
//! state beyond the blob's validated domain and that no command leaves its
//! mode's transmit limits.

use std::cell::RefCell;
use std::rc::Rc;

use headway_firmware::controller::{
    AccelPolicy, Controller, ControllerConfig, Faults, PolicyState,
};
use headway_firmware::envelope::{Mode, TX_LIMITS};
use headway_firmware::policy::reference::TestNet;
use headway_firmware::policy::{AlignedBuf, InputDomain, InputRange, Policy};
use headway_firmware::wire::signals::{ego_motion, radar_target};
use headway_firmware::wire::{
    AccelCommandRepr, CanFrame, EgoMotionRepr, Frame, Message, MessageKind, RadarTargetRepr,
    TargetStatus,
};
use proptest::prelude::*;

/// The domain of the shipped policy's export, rounded: v 0-30 m/s,
/// Δv −10..25 m/s, S 0.5-200 m, T 1-2 s.
fn domain() -> InputDomain {
    let mut d = InputDomain::unbounded(4);
    d.inputs[0] = InputRange {
        min: 0.0,
        max: 30.0,
    };
    d.inputs[1] = InputRange {
        min: -10.0,
        max: 25.0,
    };
    d.inputs[2] = InputRange {
        min: 0.5,
        max: 200.0,
    };
    d.inputs[3] = InputRange { min: 1.0, max: 2.0 };
    d.time_gap_s = InputRange { min: 1.0, max: 2.0 };
    d
}

/// A policy that records every state it is asked about and brakes gently.
#[derive(Clone)]
struct Spy {
    domain: InputDomain,
    seen: Rc<RefCell<Vec<PolicyState>>>,
}

impl AccelPolicy for Spy {
    fn accel_milli(&mut self, s: &PolicyState) -> Option<i32> {
        self.seen.borrow_mut().push(*s);
        Some(-300)
    }
    fn domain(&self) -> Option<&InputDomain> {
        Some(&self.domain)
    }
}

fn spy() -> (Controller<Spy>, Rc<RefCell<Vec<PolicyState>>>) {
    let seen = Rc::new(RefCell::new(Vec::new()));
    let p = Spy {
        domain: domain(),
        seen: Rc::clone(&seen),
    };
    (
        Controller::with_policy(ControllerConfig::default(), p, 1),
        seen,
    )
}

fn radar(gap: f32, rel_speed: f32) -> RadarTargetRepr {
    RadarTargetRepr {
        gap: Some(gap),
        rel_speed,
        status: TargetStatus::Tracked,
    }
}

fn ego(speed: f32, time_gap: f32) -> EgoMotionRepr {
    EgoMotionRepr {
        ego_speed: speed,
        ego_accel: 0.0,
        time_gap,
        engage: true,
    }
}

/// One cycle `k`: both frames, then the poll; the command.
fn cycle<P: AccelPolicy>(
    c: &mut Controller<P>,
    k: u32,
    r: RadarTargetRepr,
    e: EgoMotionRepr,
) -> AccelCommandRepr {
    let now = 100 * u64::from(k);
    let counter = (k % 16) as u8;
    c.receive(now + 1, &Message::RadarTarget(r).emit(counter));
    c.receive(now + 1, &Message::EgoMotion(e).emit(counter));
    command(&c.poll(now + 100)[0])
}

fn command(f: &CanFrame) -> AccelCommandRepr {
    match Message::parse(f) {
        Ok(Message::AccelCommand(a)) => a,
        other => panic!("not an AccelCommand: {other:?}"),
    }
}

fn has(a: &AccelCommandRepr, f: Faults) -> bool {
    Faults::from_bits(a.faults).contains(f)
}

#[test]
fn a_time_gap_outside_the_blob_range_is_clamped_into_it_and_reported() {
    for (sent, used, clamped) in [
        (1.5, 15, false),
        (5.0, 20, true),
        (0.0, 10, true),
        (0.4, 10, true),
        (25.5, 20, true),
        (1.0, 10, false),
    ] {
        let (mut c, seen) = spy();
        let a = cycle(&mut c, 0, radar(30.0, 0.0), ego(15.0, sent));
        assert_eq!(a.mode, Mode::Active, "T = {sent}");
        assert_eq!(has(&a, Faults::TIME_GAP_CLAMPED), clamped, "T = {sent}");
        assert!(!has(&a, Faults::OUT_OF_DOMAIN), "T = {sent}");
        assert_eq!(
            seen.borrow().last().map(|s| s.t_ds),
            Some(used),
            "T = {sent}"
        );
    }
}

#[test]
fn a_state_beyond_the_domain_never_engages_and_sends_an_engaged_ecu_to_fallback() {
    // Each input beyond its range in turn (all plausible per RULES).
    let beyond = [
        (radar(30.0, 0.0), ego(31.0, 1.5)),   // v above 30 m/s
        (radar(29.0, -11.0), ego(15.0, 1.5)), // Δv below −10 m/s (a gap that moves: not stuck)
        (radar(0.3, 0.0), ego(15.0, 1.5)),    // S below 0.5 m
    ];
    for (i, (r, e)) in beyond.into_iter().enumerate() {
        let (mut c, seen) = spy();
        let a = cycle(&mut c, 0, r, e);
        assert_eq!(
            a.mode,
            Mode::Standby,
            "case {i}: engaged outside the domain"
        );
        assert!(has(&a, Faults::OUT_OF_DOMAIN), "case {i}");
        assert!(
            seen.borrow().is_empty(),
            "case {i}: the policy ran outside its domain"
        );
        // Engaged inside, then beyond: Fallback at once, the policy not run.
        let (mut c, seen) = spy();
        for k in 0..5 {
            assert_eq!(
                cycle(&mut c, k, radar(30.0, 0.0), ego(15.0, 1.5)).mode,
                Mode::Active
            );
        }
        let runs = seen.borrow().len();
        let a = cycle(&mut c, 5, r, e);
        assert_eq!(a.mode, Mode::Fallback, "case {i}");
        assert!(has(&a, Faults::OUT_OF_DOMAIN), "case {i}");
        assert_eq!(
            seen.borrow().len(),
            runs,
            "case {i}: the policy ran outside its domain"
        );
        // Back inside: Active after the recovery cycles, not before.
        let recovery = u32::from(ControllerConfig::default().recovery_cycles);
        for k in 6..6 + recovery - 1 {
            assert_eq!(
                cycle(&mut c, k, radar(30.0, 0.0), ego(15.0, 1.5)).mode,
                Mode::Fallback
            );
        }
        let a = cycle(&mut c, 6 + recovery - 1, radar(30.0, 0.0), ego(15.0, 1.5));
        assert_eq!(a.mode, Mode::Active, "case {i}");
    }
}

#[test]
fn a_gap_beyond_the_domain_is_taken_as_its_largest_gap() {
    let (mut c, seen) = spy();
    for (k, (sent, used)) in [
        (240.0, 20_000),
        (200.0, 20_000),
        (199.99, 19_999),
        (30.0, 3_000),
    ]
    .into_iter()
    .enumerate()
    {
        let a = cycle(&mut c, k as u32, radar(sent, -1.0), ego(15.0, 1.5));
        assert_eq!(a.mode, Mode::Active, "S = {sent}");
        assert!(!has(&a, Faults::OUT_OF_DOMAIN), "S = {sent}");
        assert_eq!(
            seen.borrow().last().map(|s| s.gap_cm),
            Some(used),
            "S = {sent}"
        );
    }
}

#[test]
fn a_blob_carries_its_domain_to_the_controller() {
    let mut net = TestNet::generate(4, &[8, 8], 3);
    net.spec = net.spec.clone().with_domain(domain()).unwrap();
    let mut buf = AlignedBuf([0u8; 4096]);
    let n = net.build_blob(&mut buf.0).unwrap();
    let p = Policy::load(&buf.0[..n]).unwrap();
    assert_eq!(p.header().domain, domain());
    let mut c = Controller::new(ControllerConfig::default(), &buf.0[..n]);
    assert_eq!(c.policy().domain(), Some(&domain()));
    let a = cycle(&mut c, 0, radar(30.0, 0.0), ego(35.0, 1.5));
    assert_eq!(
        (a.mode, has(&a, Faults::OUT_OF_DOMAIN)),
        (Mode::Standby, true)
    );
    let a = cycle(&mut c, 1, radar(30.0, 0.0), ego(15.0, 9.0));
    assert_eq!(a.mode, Mode::Active);
    assert!(has(&a, Faults::TIME_GAP_CLAMPED));
}

/// A frame of `kind` with the given raw signal values (every bit pattern
/// the signals can carry) and a valid E2E trailer.
fn raw_frame(
    kind: MessageKind,
    set: &[(&headway_firmware::wire::Signal, i64)],
    counter: u8,
) -> CanFrame {
    // Start from a valid frame of the message, then overwrite the signals
    // and protect it again.
    let base = match kind {
        MessageKind::RadarTarget => Message::RadarTarget(radar(30.0, 0.0)),
        _ => Message::EgoMotion(ego(15.0, 1.5)),
    };
    let mut payload: [u8; 8] = base.emit(counter).data().try_into().unwrap();
    {
        let mut f = Frame::new_unchecked(&mut payload[..]);
        for (sig, raw) in set {
            f.set(sig, *raw);
        }
    }
    headway_firmware::e2e::protect(kind.data_id(), counter, &mut payload).unwrap();
    CanFrame::try_new(kind.id(), &payload).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn over_the_whole_can_input_space_the_policy_never_sees_a_state_beyond_its_domain(
        cycles in proptest::collection::vec(
            (any::<u16>(), any::<i16>(), 0u8..4, any::<u16>(), any::<i16>(), any::<u8>(), any::<bool>(), 0u8..8),
            1..60,
        ),
    ) {
        let (mut c, seen) = spy();
        let d = domain();
        let (lo, hi) = d.time_gap_limits_ds().unwrap();
        for (k, &(gap, rel, status, speed, accel, tgap, engage, near)) in cycles.iter().enumerate() {
            // Half the cycles near a plausible following state, so the
            // controller engages often; the rest anywhere on the wire.
            let (gap, rel, speed) = if near < 4 {
                (i64::from(gap % 20_000), i64::from(rel % 1_500), i64::from(speed % 3_200))
            } else {
                (i64::from(gap), i64::from(rel), i64::from(speed))
            };
            let counter = (k % 16) as u8;
            let now = 100 * k as u64;
            let r = raw_frame(MessageKind::RadarTarget, &[
                (&radar_target::GAP, gap), (&radar_target::REL_SPEED, rel),
                (&radar_target::TARGET_STATUS, i64::from(status)),
            ], counter);
            let e = raw_frame(MessageKind::EgoMotion, &[
                (&ego_motion::EGO_SPEED, speed), (&ego_motion::EGO_ACCEL, i64::from(accel)),
                (&ego_motion::TIME_GAP, i64::from(tgap)), (&ego_motion::ENGAGE, i64::from(engage)),
            ], counter);
            c.receive(now + 1, &r);
            c.receive(now + 1, &e);
            let a = command(&c.poll(now + 100)[0]);
            let limits = TX_LIMITS[a.mode.raw() as usize].1;
            let milli = (a.accel_cmd * 1000.0).round() as i32;
            prop_assert!(
                limits.a_min_milli <= milli && milli <= limits.a_max_milli,
                "cycle {k}: {milli} outside {:?} in {:?}", limits, a.mode
            );
            if has(&a, Faults::OUT_OF_DOMAIN) {
                prop_assert_ne!(a.mode, Mode::Active, "cycle {}", k);
            }
        }
        for s in seen.borrow().iter() {
            prop_assert_eq!(d.first_outside(&s.physical()), None, "state {:?}", s);
            prop_assert!((lo as i32..=hi as i32).contains(&s.t_ds), "state {:?}", s);
        }
    }
}
