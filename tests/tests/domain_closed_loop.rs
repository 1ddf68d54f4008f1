//! The ECU with the shipped policy in closed loop behind simple leaders
//! (constant speed, then one braking or speeding-up manoeuvre), with any
//! `TimeGap` the wire can carry (0 to 25.5 s): it never collides and never
//! commands outside [-4, 2] m/s², because it clamps T into the time gaps the
//! policy was trained for (the blob's validated domain) and never runs the
//! policy outside that domain. Issue 17: at T = 5 s the unclamped policy
//! collided in `headway eval` and in `hil-sim run`.

use headway_firmware::controller::{ControllerConfig, Faults};
use headway_firmware::envelope::Mode;
use headway_firmware::policy::Policy;
use headway_sim::models::firmware::{CycleDriver, CycleSchedule, EcuInputs};
use headway_sim::vehicle::follow;
use proptest::prelude::*;

fn shipped_blob() -> Vec<u8> {
    std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../policies/td3-i80/policy.hwp"
    ))
    .unwrap()
}

/// One scenario: the leader at `v0` for `t_brake` s, then changing speed
/// at `rate` m/s² (negative: braking) to `v1`; the follower starts at `v0`,
/// `gap0` behind, engaged, with `TimeGap` raw `t_raw` (0.1 s steps).
#[derive(Debug, Clone, Copy)]
struct Scenario {
    v0: f64,
    v1: f64,
    rate: f64,
    t_brake: f64,
    gap0: f64,
    t_raw: u8,
}

/// Runs 60 s; the smallest gap, the commands' range and the cycles in
/// Active with `TIME_GAP_CLAMPED`.
fn run(blob: &[u8], s: Scenario) -> (f64, i32, i32, usize) {
    let dt = 0.1;
    let mut ecu = CycleDriver::new(
        ControllerConfig::default(),
        blob,
        CycleSchedule::frames_then_poll(100, 10),
    );
    let (mut v, mut gap, mut a, mut vl) = (s.v0, s.gap0, 0.0f64, s.v0);
    let t_gap = f64::from(s.t_raw) / 10.0;
    let (mut min_gap, mut lo, mut hi, mut clamped) = (gap, 0, 0, 0);
    for k in 0..600 {
        let t = k as f64 * dt;
        let inputs = EcuInputs::tracked(gap, vl - v, v, a, t_gap);
        let cycle = ecu.step(&inputs);
        let out = cycle.output;
        lo = lo.min(out.command_milli);
        hi = hi.max(out.command_milli);
        if out.mode == Mode::Active && out.faults.contains(Faults::TIME_GAP_CLAMPED) {
            clamped += 1;
        }
        let cmd = match out.mode {
            Mode::Active | Mode::Fallback => f64::from(out.command_milli) / 1000.0,
            _ => 0.0,
        };
        let target = if t < s.t_brake { s.v0 } else { s.v1 };
        let step = s.rate.abs() * dt;
        vl = if vl < target {
            (vl + step).min(target)
        } else {
            (vl - step).max(target)
        };
        let f = follow(v, gap, cmd, vl, dt);
        (v, gap, a) = (f.speed_mps, f.gap_m, f.accel_mps2);
        min_gap = min_gap.min(gap);
        if gap <= 0.0 {
            break;
        }
    }
    (min_gap, lo, hi, clamped)
}

fn scenario() -> impl Strategy<Value = Scenario> {
    (
        2.0f64..25.0,
        0.0f64..1.0,
        0.3f64..2.0,
        2.0f64..20.0,
        0.0f64..1.0,
        any::<u8>(),
        any::<bool>(),
    )
        .prop_map(|(v0, f1, rate, t_brake, g, t_raw, brake)| {
            // Braking to any lower speed (to a stop included), or speeding
            // up to at most 25 m/s; a start gap between T = 1 s and
            // T = 2 s at v0 (plus the 2 m standstill gap) and 20 m more.
            let v1 = if brake {
                v0 * f1
            } else {
                v0 + (25.0 - v0) * f1
            };
            let gap0 = 2.0 + v0 * (1.0 + g) + 20.0 * g;
            Scenario {
                v0,
                v1,
                rate,
                t_brake,
                gap0,
                t_raw,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]

    #[test]
    fn behind_simple_leaders_the_ecu_never_collides_whatever_the_time_gap(s in scenario()) {
        let blob = shipped_blob();
        let (min_gap, lo, hi, clamped) = run(&blob, s);
        prop_assert!(min_gap > 0.0, "collision: {s:?}, min gap {min_gap}");
        prop_assert!((-4_000..=2_000).contains(&lo) && (-4_000..=2_000).contains(&hi), "{s:?}: {lo}..{hi}");
        let (t_lo, t_hi) = Policy::load(&blob).unwrap().header().domain.time_gap_limits_ds().unwrap();
        if u32::from(s.t_raw) < t_lo || u32::from(s.t_raw) > t_hi {
            prop_assert!(clamped > 0, "{s:?}: T outside the domain and never clamped");
        } else {
            prop_assert_eq!(clamped, 0, "{:?}", s);
        }
    }
}

#[test]
fn the_issue_scenario_t_5_s_is_clamped_to_the_trained_range() {
    // A leader braking at 2 m/s² from 20 to 5 m/s, the follower at T = 5 s
    // on the wire: the ECU drives it as T = 2 s.
    let blob = shipped_blob();
    let s = Scenario {
        v0: 20.0,
        v1: 5.0,
        rate: 2.0,
        t_brake: 10.0,
        gap0: 42.0,
        t_raw: 50,
    };
    let (min_gap, _, _, clamped) = run(&blob, s);
    let as_2 = run(&blob, Scenario { t_raw: 20, ..s });
    assert!(min_gap > 0.0 && clamped > 0);
    assert_eq!(min_gap, as_2.0, "T = 5 s drives as T = 2 s");
}
