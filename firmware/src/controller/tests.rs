//! Controller tests: every transition of the mode machine and the fallback
//! manoeuvre, at the supervisor level (frames come in `frame_tests`).

use super::*;
use crate::envelope::{Interventions, Mode};
use crate::policy::CommandLag;

const RADAR: RadarInput = RadarInput {
    gap_cm: Some(3_000),
    rel_speed_cms: 0,
};
const EGO: EgoInput = EgoInput {
    accel_milli: 0,
    speed_cms: 1_500,
    time_gap_ds: 15,
    engage: true,
};

fn good() -> CycleInputs {
    CycleInputs {
        radar: Some(RADAR),
        ego: Some(EGO),
    }
}

fn no_radar() -> CycleInputs {
    CycleInputs {
        radar: None,
        ..good()
    }
}

fn no_ego() -> CycleInputs {
    CycleInputs {
        ego: None,
        ..good()
    }
}

fn disengaged() -> CycleInputs {
    CycleInputs {
        ego: Some(EgoInput {
            accel_milli: 0,
            engage: false,
            ..EGO
        }),
        ..good()
    }
}

/// A policy that always asks for `a` and records the last state it saw.
struct Fixed {
    a: Option<i32>,
    calls: u32,
    last: Option<PolicyState>,
}

impl Fixed {
    fn new(a: i32) -> Self {
        Self {
            a: Some(a),
            calls: 0,
            last: None,
        }
    }
}

impl AccelPolicy for Fixed {
    fn accel_milli(&mut self, state: &PolicyState) -> Option<i32> {
        self.calls += 1;
        self.last = Some(*state);
        self.a
    }
}

fn active() -> (Supervisor, Fixed) {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Fixed::new(100);
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Active);
    (sup, p)
}

#[test]
fn standby_to_active_needs_engage_and_both_inputs() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Fixed::new(100);
    for inputs in [
        disengaged(),
        no_radar(),
        no_ego(),
        CycleInputs {
            radar: None,
            ego: None,
        },
    ] {
        let out = sup.step(&inputs, &mut p);
        assert_eq!((out.mode, out.command_milli), (Mode::Standby, 0));
    }
    assert_eq!(p.calls, 0, "the policy never runs in standby");
    let out = sup.step(&good(), &mut p);
    assert_eq!(
        (out.mode, out.command_milli, out.raw_milli),
        (Mode::Active, 100, 100)
    );
    assert_eq!(out.faults, Faults::NONE);
    assert_eq!(p.calls, 1);
}

#[test]
fn standby_reports_missing_inputs() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Fixed::new(0);
    let out = sup.step(
        &CycleInputs {
            radar: None,
            ego: None,
        },
        &mut p,
    );
    assert!(out.faults.contains(Faults::RADAR_LOST) && out.faults.contains(Faults::EGO_LOST));
    let out = sup.step(&no_radar(), &mut p);
    assert!(out.faults.contains(Faults::RADAR_LOST) && !out.faults.contains(Faults::EGO_LOST));
    let out = sup.step(&no_ego(), &mut p);
    assert!(!out.faults.contains(Faults::RADAR_LOST) && out.faults.contains(Faults::EGO_LOST));
}

#[test]
fn active_to_fallback_on_lost_radar() {
    let (mut sup, mut p) = active();
    let out = sup.step(&no_radar(), &mut p);
    assert_eq!(out.mode, Mode::Fallback);
    assert_eq!(out.raw_milli, -2_000);
    assert!(out.faults.contains(Faults::RADAR_LOST));
    assert_eq!(p.calls, 1, "the policy does not run in fallback");
}

#[test]
fn active_to_fallback_on_lost_ego() {
    let (mut sup, mut p) = active();
    let out = sup.step(&no_ego(), &mut p);
    assert_eq!(out.mode, Mode::Fallback);
    assert!(out.faults.contains(Faults::EGO_LOST));
}

#[test]
fn active_to_fallback_on_policy_error() {
    let (mut sup, mut p) = active();
    p.a = None;
    let out = sup.step(&good(), &mut p);
    assert_eq!(out.mode, Mode::Fallback);
    assert_eq!(out.raw_milli, -2_000);
    assert!(out.faults.contains(Faults::POLICY_ERROR));
    // recovery needs the full count again once the policy works
    p.a = Some(100);
    for _ in 0..9 {
        assert_eq!(sup.step(&good(), &mut p).mode, Mode::Fallback);
    }
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Active);
}

#[test]
fn fallback_to_active_after_n_good_cycles_and_not_before() {
    for n in [1u16, 3, 10] {
        let cfg = ControllerConfig {
            recovery_cycles: n,
            ..Default::default()
        };
        let mut sup = Supervisor::new(cfg, true);
        let mut p = Fixed::new(100);
        sup.step(&good(), &mut p);
        assert_eq!(sup.step(&no_radar(), &mut p).mode, Mode::Fallback);
        for _ in 1..n {
            let out = sup.step(&good(), &mut p);
            assert_eq!(out.mode, Mode::Fallback, "n = {n}");
            assert_eq!(out.raw_milli, -2_000);
        }
        let calls = p.calls;
        let out = sup.step(&good(), &mut p);
        assert_eq!(out.mode, Mode::Active, "n = {n}");
        assert_eq!(out.raw_milli, 100);
        assert_eq!(p.calls, calls + 1);
    }
}

#[test]
fn a_failing_policy_never_engages() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Fixed {
        a: None,
        calls: 0,
        last: None,
    };
    for _ in 0..5 {
        let out = sup.step(&good(), &mut p);
        assert_eq!((out.mode, out.command_milli), (Mode::Standby, 0));
        assert!(out.faults.contains(Faults::POLICY_ERROR));
    }
    assert_eq!(p.calls, 5);
    p.a = Some(100);
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Active);
}

#[test]
fn a_bad_cycle_restarts_the_recovery_count() {
    let (mut sup, mut p) = active();
    sup.step(&no_ego(), &mut p);
    for _ in 0..9 {
        assert_eq!(sup.step(&good(), &mut p).mode, Mode::Fallback);
    }
    assert_eq!(sup.step(&no_radar(), &mut p).mode, Mode::Fallback);
    for _ in 0..9 {
        assert_eq!(sup.step(&good(), &mut p).mode, Mode::Fallback);
    }
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Active);
}

#[test]
fn a_new_fallback_restarts_the_recovery_count() {
    let cfg = ControllerConfig {
        recovery_cycles: 3,
        ..Default::default()
    };
    let mut sup = Supervisor::new(cfg, true);
    let mut p = Fixed::new(100);
    sup.step(&good(), &mut p);
    sup.step(&no_radar(), &mut p);
    for _ in 0..3 {
        sup.step(&good(), &mut p);
    }
    assert_eq!(sup.mode(), Mode::Active);
    // Good cycles while active must not count towards the next recovery.
    for _ in 0..5 {
        sup.step(&good(), &mut p);
    }
    assert_eq!(sup.step(&no_radar(), &mut p).mode, Mode::Fallback);
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Fallback);
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Fallback);
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Active);
}

#[test]
fn engage_off_goes_to_standby_from_active_and_fallback() {
    let (mut sup, mut p) = active();
    let out = sup.step(&disengaged(), &mut p);
    assert_eq!((out.mode, out.command_milli), (Mode::Standby, 0));
    let (mut sup, mut p) = active();
    sup.step(&no_radar(), &mut p);
    let out = sup.step(
        &CycleInputs {
            radar: None,
            ..disengaged()
        },
        &mut p,
    );
    assert_eq!((out.mode, out.command_milli), (Mode::Standby, 0));
    // and engaging again needs nothing more than engage + inputs
    assert_eq!(sup.step(&good(), &mut p).mode, Mode::Active);
}

#[test]
fn unknown_engage_keeps_fallback() {
    let (mut sup, mut p) = active();
    sup.step(&no_ego(), &mut p);
    for _ in 0..20 {
        assert_eq!(sup.step(&no_ego(), &mut p).mode, Mode::Fallback);
    }
}

#[test]
fn disengage_releases_a_braking_command_at_once() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Fixed::new(-4_000);
    for _ in 0..10 {
        sup.step(&good(), &mut p);
    }
    assert_eq!(sup.step(&good(), &mut p).command_milli, -4_000);
    assert_eq!(sup.step(&disengaged(), &mut p).command_milli, 0);
}

#[test]
fn bad_blob_faults_and_never_engages() {
    let mut sup = Supervisor::new(ControllerConfig::default(), false);
    let mut p = Fixed::new(1_000);
    for _ in 0..50 {
        let out = sup.step(&good(), &mut p);
        assert_eq!((out.mode, out.command_milli), (Mode::Fault, 0));
        assert!(out.faults.contains(Faults::BLOB_INVALID));
        assert!(!out.faults.contains(Faults::CONFIG_INVALID));
    }
    assert_eq!(sup.step(&disengaged(), &mut p).mode, Mode::Fault);
    assert_eq!(p.calls, 0);
}

#[test]
fn bad_config_faults() {
    let mut cfg = ControllerConfig::default();
    cfg.envelope.limits.active.a_min_milli = 5_000;
    let mut sup = Supervisor::new(cfg, true);
    let out = sup.step(&good(), &mut Fixed::new(0));
    assert_eq!(out.mode, Mode::Fault);
    assert_eq!(out.faults, Faults::CONFIG_INVALID);
    let sup = Supervisor::new(cfg, false);
    assert_eq!(sup.mode(), Mode::Fault);
}

#[test]
fn state_mapping_follows_spec_section_1() {
    let (mut sup, mut p) = active();
    let radar = RadarInput {
        gap_cm: Some(4_321),
        rel_speed_cms: -123,
    };
    let ego = EgoInput {
        accel_milli: 0,
        speed_cms: 2_222,
        time_gap_ds: 20,
        engage: true,
    };
    sup.step(
        &CycleInputs {
            radar: Some(radar),
            ego: Some(ego),
        },
        &mut p,
    );
    assert_eq!(
        p.last,
        Some(PolicyState {
            v_cms: 2_222,
            dv_cms: -123,
            gap_cm: 4_321,
            t_ds: 20
        })
    );
}

#[test]
fn no_target_becomes_a_virtual_leader() {
    let (mut sup, mut p) = active();
    let radar = RadarInput {
        gap_cm: None,
        rel_speed_cms: 777,
    };
    let ego = EgoInput {
        accel_milli: 0,
        speed_cms: 1_000,
        time_gap_ds: 10,
        engage: true,
    };
    let out = sup.step(
        &CycleInputs {
            radar: Some(radar),
            ego: Some(ego),
        },
        &mut p,
    );
    assert_eq!(out.mode, Mode::Active);
    assert_eq!(
        p.last,
        Some(PolicyState {
            v_cms: 1_000,
            dv_cms: 1_500,
            gap_cm: 20_000,
            t_ds: 10
        })
    );
    let cfg = ControllerConfig {
        no_target_gap_cm: 12_345,
        speed_limit_cms: 3_000,
        ..Default::default()
    };
    let s = policy_state(
        &cfg,
        &radar,
        &EgoInput {
            accel_milli: 0,
            speed_cms: 3_500,
            ..ego
        },
    );
    assert_eq!((s.gap_cm, s.dv_cms, s.v_cms), (12_345, -500, 3_500));
}

#[test]
fn policy_state_saturates_instead_of_wrapping() {
    let cfg = ControllerConfig {
        no_target_gap_cm: u32::MAX,
        speed_limit_cms: u32::MAX,
        ..Default::default()
    };
    let ego = EgoInput {
        accel_milli: 0,
        speed_cms: u32::MAX,
        time_gap_ds: u32::MAX,
        engage: true,
    };
    let s = policy_state(
        &cfg,
        &RadarInput {
            gap_cm: None,
            rel_speed_cms: 0,
        },
        &ego,
    );
    assert_eq!(
        s,
        PolicyState {
            v_cms: i32::MAX,
            dv_cms: 0,
            gap_cm: i32::MAX,
            t_ds: i32::MAX
        }
    );
    let s = policy_state(
        &cfg,
        &RadarInput {
            gap_cm: Some(u32::MAX),
            rel_speed_cms: -5,
        },
        &ego,
    );
    assert_eq!((s.gap_cm, s.dv_cms), (i32::MAX, -5));
}

#[test]
fn envelope_runs_after_the_policy_and_its_bits_reach_faults() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Fixed::new(3_000);
    let out = sup.step(&good(), &mut p);
    assert_eq!((out.command_milli, out.raw_milli), (500, 3_000));
    assert_eq!(
        out.faults.bits(),
        (Interventions::CLAMP_HIGH.bits() | Interventions::JERK.bits()) as u16
    );
    assert_eq!(sup.interventions().clamp_high, 1);
    assert_eq!(sup.interventions().jerk, 1);
}

#[test]
fn ttc_guard_sees_the_real_radar_not_the_virtual_leader() {
    let (mut sup, mut p) = active();
    let closing = RadarInput {
        gap_cm: Some(1_000),
        rel_speed_cms: -1_000,
    };
    let out = sup.step(
        &CycleInputs {
            radar: Some(closing),
            ..good()
        },
        &mut p,
    );
    assert_eq!(out.command_milli, -4_000);
    assert!(out
        .faults
        .contains(Faults::from_interventions(Interventions::TTC_GUARD)));
    // no target: nothing to guard against, whatever RelSpeed says
    let (mut sup, mut p) = active();
    let none = RadarInput {
        gap_cm: None,
        rel_speed_cms: -1_000,
    };
    let out = sup.step(
        &CycleInputs {
            radar: Some(none),
            ..good()
        },
        &mut p,
    );
    assert_eq!(out.command_milli, 100);
    // and the guard also protects the fallback manoeuvre
    let (mut sup, mut p) = active();
    let out = sup.step(
        &CycleInputs {
            radar: Some(closing),
            ego: None,
        },
        &mut p,
    );
    assert_eq!((out.mode, out.command_milli), (Mode::Fallback, -4_000));
}

/// Spec §1's vehicle update, integer: v' = max(0, v + a ΔT) in cm/s.
fn step_speed(v_cms: i64, a_milli: i32) -> i64 {
    // a [mm/s²] · 0.1 s = a/10 mm/s = a/100 cm/s
    (v_cms + i64::from(a_milli) / 100).max(0)
}

#[test]
fn fallback_reaches_standstill_within_its_jerk_limit() {
    let cfg = ControllerConfig::default();
    let step = 250; // 2.5 m/s³ · 0.1 s
    for start_a in [2_000, 0, -1_000, -4_000] {
        let mut sup = Supervisor::new(cfg, true);
        let mut p = Fixed::new(start_a);
        let mut v: i64 = 2_500;
        let ego = |v: i64| EgoInput {
            accel_milli: 0,
            speed_cms: v as u32,
            ..EGO
        };
        // drive in active until the policy command is reached
        let mut last = 0;
        for _ in 0..30 {
            last = sup
                .step(
                    &CycleInputs {
                        radar: Some(RADAR),
                        ego: Some(ego(v)),
                    },
                    &mut p,
                )
                .command_milli;
        }
        assert_eq!(last, start_a);
        // radar lost for good: the fallback manoeuvre
        let mut stopped_at = None;
        for k in 0..400 {
            let out = sup.step(
                &CycleInputs {
                    radar: None,
                    ego: Some(ego(v)),
                },
                &mut p,
            );
            assert_eq!(out.mode, Mode::Fallback);
            assert!(
                (out.command_milli - last).abs() <= step,
                "jerk at cycle {k}"
            );
            assert!(
                out.command_milli >= start_a.min(-2_000),
                "never harder than needed"
            );
            last = out.command_milli;
            v = step_speed(v, out.command_milli);
            if v == 0 && stopped_at.is_none() {
                stopped_at = Some(k);
            }
        }
        assert_eq!(v, 0);
        assert_eq!(
            last, -2_000,
            "holds the fallback deceleration at standstill"
        );
        // 25 m/s at 2 m/s² is 12.5 s, plus the ramp from start_a (at most 1.6 s)
        let k = stopped_at.unwrap();
        assert!(
            (120..150).contains(&k),
            "stopped after {k} cycles from {start_a}"
        );
    }
}

#[test]
fn fallback_rate_is_configurable() {
    let cfg = ControllerConfig {
        fallback_decel_milli: 3_000,
        ..Default::default()
    };
    let mut sup = Supervisor::new(cfg, true);
    let mut p = Fixed::new(0);
    sup.step(&good(), &mut p);
    let mut last = 0;
    for _ in 0..20 {
        last = sup.step(&no_radar(), &mut p).command_milli;
    }
    assert_eq!(last, -3_000);
}

#[test]
fn closures_are_policies() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let out = sup.step(&good(), &mut |s: &PolicyState| Some(s.dv_cms - 10));
    assert_eq!(out.command_milli, -10);
}

#[test]
fn faults_bits_are_distinct_and_above_the_interventions() {
    let all = [
        Faults::RADAR_LOST,
        Faults::EGO_LOST,
        Faults::POLICY_ERROR,
        Faults::BLOB_INVALID,
        Faults::CONFIG_INVALID,
    ];
    let mut seen = 0u16;
    for f in all {
        assert_eq!(f.bits().count_ones(), 1);
        assert_eq!(seen & f.bits(), 0);
        assert!(f.bits() > 0x0f);
        seen |= f.bits();
    }
    let mut f = Faults::NONE;
    f.insert(Faults::EGO_LOST);
    f.insert(Faults::from_interventions(Interventions::TTC_GUARD));
    assert_eq!(f.bits(), 0x28);
    assert!(f.contains(Faults::EGO_LOST) && !f.contains(Faults::RADAR_LOST));
    assert_eq!(Faults::from_bits(0x28), f);
}

#[test]
fn physical_state_uses_the_wire_resolutions() {
    let s = PolicyState {
        v_cms: 2_537,
        dv_cms: -1_234,
        gap_cm: 20_000,
        t_ds: 15,
    };
    assert_eq!(s.physical(), [25.37, -12.34, 200.0, 1.5]);
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// One cycle's inputs: radar/ego present, engage, policy success.
    fn cycle() -> impl Strategy<Value = (bool, bool, bool, bool)> {
        (
            prop::bool::weighted(0.8),
            prop::bool::weighted(0.8),
            prop::bool::weighted(0.9),
            prop::bool::weighted(0.95),
        )
    }

    proptest! {
        #[test]
        fn mode_rules_hold_on_any_sequence(
            seq in prop::collection::vec(cycle(), 1..120),
            n in 1u16..6,
            blob_ok in prop::bool::weighted(0.9),
        ) {
            let cfg = ControllerConfig { recovery_cycles: n, ..Default::default() };
            let mut sup = Supervisor::new(cfg, blob_ok);
            let mut good_run = 0u16;
            let mut prev = sup.mode();
            for (radar, ego, engage, ok) in seq {
                let inputs = CycleInputs {
                    radar: radar.then_some(RADAR),
                    ego: ego.then_some(EgoInput { engage, ..EGO }),
                };
                let mut p = Fixed::new(-300);
                if !ok {
                    p.a = None;
                }
                let out = sup.step(&inputs, &mut p);
                let good = radar && ego && engage;
                good_run = if good { good_run.saturating_add(1) } else { 0 };
                prop_assert_eq!(out.faults.contains(Faults::RADAR_LOST), !radar);
                prop_assert_eq!(out.faults.contains(Faults::EGO_LOST), !ego);
                if !blob_ok {
                    prop_assert_eq!(out.mode, Mode::Fault);
                }
                match out.mode {
                    Mode::Fault => {
                        prop_assert!(!blob_ok);
                        prop_assert_eq!(out.command_milli, 0);
                        prop_assert_eq!(p.calls, 0);
                    }
                    Mode::Standby => {
                        prop_assert_eq!(out.command_milli, 0);
                        let stays = prev == Mode::Standby && (!good || !ok);
                        prop_assert_eq!(p.calls, u32::from(prev == Mode::Standby && good));
                        let leaves = prev != Mode::Standby && ego && !engage;
                        prop_assert!(stays || leaves);
                    }
                    Mode::Active => {
                        prop_assert!(good && ok);
                        prop_assert_eq!(p.calls, 1);
                        prop_assert_eq!(out.raw_milli, -300);
                        if prev == Mode::Fallback {
                            prop_assert!(good_run >= n, "recovered after {} < {} cycles", good_run, n);
                        }
                    }
                    Mode::Fallback => {
                        prop_assert!(prev == Mode::Active || prev == Mode::Fallback);
                        prop_assert!(!ego || engage);
                        prop_assert_eq!(out.raw_milli, -2_000);
                        if prev == Mode::Active {
                            prop_assert!(!good || !ok);
                        }
                    }
                }
                prev = out.mode;
            }
        }
    }
}

/// A policy that always asks for `a`, followed by `lag`.
struct Lagged {
    a: i32,
    lag: CommandLag,
}

impl AccelPolicy for Lagged {
    fn accel_milli(&mut self, _: &PolicyState) -> Option<i32> {
        Some(self.a)
    }

    fn command_lag(&self) -> Option<&CommandLag> {
        Some(&self.lag)
    }
}

fn lag_of(alpha_milli: u16) -> CommandLag {
    CommandLag::from_stages(&[crate::policy::LagStage {
        up_to_time_gap_ds: 20,
        alpha_milli,
    }])
    .unwrap()
}

#[test]
fn the_command_lag_starts_from_the_measured_acceleration_and_moves_alpha_of_the_way() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Lagged {
        a: 1_000,
        lag: lag_of(250),
    };
    let braking = CycleInputs {
        ego: Some(EgoInput {
            accel_milli: -1_000,
            ..EGO
        }),
        ..good()
    };
    let out = sup.step(&braking, &mut p);
    assert_eq!(out.mode, Mode::Active);
    // From -1 m/s² a quarter of the way to +1 m/s².
    assert_eq!((out.raw_milli, out.command_milli), (-500, -500));
    let out = sup.step(&good(), &mut p);
    assert_eq!(out.command_milli, -500 + 375);
    // Without the lag the same policy is only held back by the jerk limit.
    let mut bare = Supervisor::new(ControllerConfig::default(), true);
    assert_eq!(
        bare.step(&braking, &mut Fixed::new(1_000)).command_milli,
        -500
    );
    assert_eq!(bare.step(&good(), &mut Fixed::new(1_000)).command_milli, 0);
}

#[test]
fn the_ttc_guard_acts_at_once_behind_the_command_lag() {
    // 10 m behind a leader closing at 10 m/s: the guard brakes hard.
    let closing = CycleInputs {
        radar: Some(RadarInput {
            gap_cm: Some(1_000),
            rel_speed_cms: -1_000,
        }),
        ..good()
    };
    let mut lagged = Supervisor::new(ControllerConfig::default(), true);
    let mut bare = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Lagged {
        a: 0,
        lag: lag_of(100),
    };
    let with_lag = lagged.step(&closing, &mut p);
    let without = bare.step(&closing, &mut Fixed::new(0));
    assert!(with_lag
        .faults
        .contains(Faults::from_interventions(Interventions::TTC_GUARD)));
    assert!(with_lag.command_milli < -1_000, "{with_lag:?}");
    assert_eq!(with_lag.command_milli, without.command_milli);
}

#[test]
fn the_command_lag_ramps_out_of_a_fallback() {
    let mut sup = Supervisor::new(ControllerConfig::default(), true);
    let mut p = Lagged {
        a: 0,
        lag: lag_of(200),
    };
    sup.step(&good(), &mut p);
    for _ in 0..20 {
        assert_eq!(sup.step(&no_radar(), &mut p).mode, Mode::Fallback);
    }
    let braking = sup.step(&no_radar(), &mut p).command_milli;
    assert!(braking < -1_000, "{braking}");
    let mut out = sup.step(&good(), &mut p);
    while out.mode == Mode::Fallback {
        out = sup.step(&good(), &mut p);
    }
    // Back in Active the command moves a fifth of the way from the
    // fallback's braking towards the policy's 0, not at once.
    assert_eq!(out.mode, Mode::Active);
    assert!(out.command_milli < -800, "{out:?}");
    let next = sup.step(&good(), &mut p);
    assert_eq!(
        next.command_milli,
        out.command_milli - out.command_milli / 5
    );
}
