//! Plausibility checks of the input signals, after the E2E checks: a frame
//! with a valid counter and CRC may still carry values no vehicle or radar
//! can produce (a sensor bug, a stuck sensor). Such a frame is not used, so
//! the controller sees the input as lost and goes to Fallback at once.
//!
//! One table of rules, opendbc style ([`RULES`]), each with a test that
//! breaks it on purpose. Limits live in [`PlausibilityConfig`]; values are the
//! raw wire integers (cm, cm/s, milli-m/s²), so the checks are exact and
//! identical on every platform.
//!
//! | rule | message | a frame is implausible when |
//! |---|---|---|
//! | [`Rule::EgoSpeedHigh`] | `EgoMotion` | `EgoSpeed` > 70 m/s |
//! | [`Rule::EgoAccelRange`] | `EgoMotion` | \|`EgoAccel`\| > 15 m/s² |
//! | [`Rule::EgoSpeedStuck`] | `EgoMotion` | `EgoSpeed` unchanged over the last 2 frames while \|`EgoAccel`\| ≥ 1 m/s² (and not braking at standstill) |
//! | [`Rule::GapFar`] | `RadarTarget` | `Gap` > 250 m (beyond the radar's range; `no target` is not a gap) |
//! | [`Rule::RelSpeedRange`] | `RadarTarget` | \|`RelSpeed`\| > 70 m/s |
//! | [`Rule::GapStuck`] | `RadarTarget` | `Gap` unchanged over the last 2 frames while \|`RelSpeed`\| ≥ 1 m/s |
//!
//! Domain rules: the policy blob (format 4 and later) carries the domain its policy
//! was validated on ([`crate::policy::InputDomain`]), and the controller
//! checks the state `(v, Δv, S, T)` it would give the policy against it
//! ([`crate::controller::domain_check`]; tests that break each:
//! `firmware/tests/domain_rules.rs`):
//!
//! | rule | inputs | when | then |
//! |---|---|---|---|
//! | time gap | `EgoMotion.TimeGap` | outside the blob's time-gap range (the training config's T, 1-2 s for the shipped policy) | clamped to the nearest 0.1 s step inside it; `Faults` bit 9 `TIME_GAP_CLAMPED` |
//! | far gap | `RadarTarget.Gap` | beyond the domain's largest gap (200 m) | taken as that gap: the leader seen nearer, so no less cautious |
//! | domain | the state | any input beyond its range after the two above (v 0-30 m/s, Δv −10..25 m/s, S from 0.072 m) | the policy is not run: no engagement, Fallback when engaged, Active again after `recovery_cycles` inside; `Faults` bit 10 `OUT_OF_DOMAIN` |
//!
//! The stuck rules are cheap derivative checks: a gap closing or opening at
//! 1 m/s moves 10 cm (10 counts) per 100 ms cycle, a speed under 1 m/s²
//! 10 cm/s, so an unchanged value over three frames means the value is not
//! live. A sensor stuck while the signal it would be checked against is
//! small (steady following, `RelSpeed` near 0; cruising, `EgoAccel` near 0)
//! is not detected: no derivative check can tell it from a steady state.
//!
//! ```
//! use headway_firmware::plausibility::{Plausibility, PlausibilityConfig, Rule};
//! let mut p = Plausibility::new(PlausibilityConfig::default());
//! assert_eq!(p.check_ego(1_500, 0, true), Ok(()));
//! assert_eq!(p.check_ego(65_535, 0, true), Err(Rule::EgoSpeedHigh)); // 655.35 m/s
//! assert_eq!(p.check_radar(Some(3_000), -100, true), Ok(()));
//! assert_eq!(p.check_radar(Some(60_000), 0, false), Err(Rule::GapFar));
//! ```

use serde::{Deserialize, Serialize};

use crate::wire::MessageKind;

/// A plausibility rule (one row of [`RULES`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Rule {
    /// `EgoSpeed` above [`PlausibilityConfig::ego_speed_max_cms`].
    EgoSpeedHigh,
    /// `|EgoAccel|` above [`PlausibilityConfig::ego_accel_abs_max_milli`].
    EgoAccelRange,
    /// `EgoSpeed` stuck while `EgoAccel` says it must change.
    EgoSpeedStuck,
    /// `Gap` above [`PlausibilityConfig::gap_max_cm`].
    GapFar,
    /// `|RelSpeed|` above [`PlausibilityConfig::rel_speed_abs_max_cms`].
    RelSpeedRange,
    /// `Gap` stuck while `RelSpeed` says it must change.
    GapStuck,
}

/// One row of the rule table: the rule and the message it checks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RuleRow {
    /// The rule.
    pub rule: Rule,
    /// The message whose frames it checks.
    pub message: MessageKind,
    /// What breaks it, in words.
    pub what: &'static str,
}

/// The rule table, in the order the checks run per message.
///
/// ```
/// use headway_firmware::plausibility::RULES;
/// use headway_firmware::wire::MessageKind;
/// assert_eq!(RULES.len(), 6);
/// assert_eq!(RULES.iter().filter(|r| r.message == MessageKind::RadarTarget).count(), 3);
/// ```
pub const RULES: [RuleRow; 6] = [
    RuleRow {
        rule: Rule::EgoSpeedHigh,
        message: MessageKind::EgoMotion,
        what: "EgoSpeed above ego_speed_max_cms",
    },
    RuleRow {
        rule: Rule::EgoAccelRange,
        message: MessageKind::EgoMotion,
        what: "|EgoAccel| above ego_accel_abs_max_milli",
    },
    RuleRow {
        rule: Rule::EgoSpeedStuck,
        message: MessageKind::EgoMotion,
        what:
            "EgoSpeed unchanged over stuck_repeats frames while |EgoAccel| >= stuck_accel_min_milli",
    },
    RuleRow {
        rule: Rule::GapFar,
        message: MessageKind::RadarTarget,
        what: "Gap above gap_max_cm",
    },
    RuleRow {
        rule: Rule::RelSpeedRange,
        message: MessageKind::RadarTarget,
        what: "|RelSpeed| above rel_speed_abs_max_cms",
    },
    RuleRow {
        rule: Rule::GapStuck,
        message: MessageKind::RadarTarget,
        what: "Gap unchanged over stuck_repeats frames while |RelSpeed| >= stuck_rel_speed_min_cms",
    },
];

/// Limits of the plausibility rules; `Default` is the documented set.
///
/// ```
/// let c = headway_firmware::plausibility::PlausibilityConfig::default();
/// assert_eq!((c.ego_speed_max_cms, c.gap_max_cm, c.stuck_repeats), (7_000, 25_000, 2));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlausibilityConfig {
    /// Checks on (off: every frame that passed E2E is used, as before).
    pub enabled: bool,
    /// Highest plausible `EgoSpeed`, cm/s. Default 70 m/s (252 km/h): far
    /// above any road vehicle this controller drives (v_lim = 25 m/s, docs/science.md §2).
    pub ego_speed_max_cms: u32,
    /// Largest plausible `|EgoAccel|`, milli-m/s². Default 15 m/s²: above
    /// the 1 g or so tyres can transmit.
    pub ego_accel_abs_max_milli: u32,
    /// Farthest plausible `Gap`, cm. Default 250 m: the range of a long-range
    /// automotive radar (77 GHz ACC radars: 200-250 m).
    pub gap_max_cm: u32,
    /// Largest plausible `|RelSpeed|`, cm/s. Default 70 m/s: two vehicles at
    /// the plausible ego speed limit, in the same direction.
    pub rel_speed_abs_max_cms: u32,
    /// Stuck rules: a value unchanged over this many consecutive frames
    /// (after the first) is stuck. Default 2 (three equal frames: 200 ms).
    pub stuck_repeats: u8,
    /// [`Rule::GapStuck`] applies from this `|RelSpeed|`, cm/s. Default
    /// 1 m/s: 10 counts of `Gap` per cycle.
    pub stuck_rel_speed_min_cms: u32,
    /// [`Rule::EgoSpeedStuck`] applies from this `|EgoAccel|`, milli-m/s².
    /// Default 1 m/s²: 10 counts of `EgoSpeed` per cycle.
    pub stuck_accel_min_milli: u32,
}

impl Default for PlausibilityConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            ego_speed_max_cms: 7_000,
            ego_accel_abs_max_milli: 15_000,
            gap_max_cm: 25_000,
            rel_speed_abs_max_cms: 7_000,
            stuck_repeats: 2,
            stuck_rel_speed_min_cms: 100,
            stuck_accel_min_milli: 1_000,
        }
    }
}

/// A stuck detector for one signal: how often it has repeated in a row.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Repeats {
    last: Option<u32>,
    count: u8,
}

impl Repeats {
    /// Note `value`; returns the repeats in a row so far.
    fn note(&mut self, value: Option<u32>) -> u8 {
        self.count = match (self.last, value) {
            (Some(a), Some(b)) if a == b => self.count.saturating_add(1),
            _ => 0,
        };
        self.last = value;
        self.count
    }
}

/// The plausibility checker of the two input messages (state: the stuck
/// detectors).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plausibility {
    config: PlausibilityConfig,
    gap: Repeats,
    speed: Repeats,
    /// Frames found implausible so far, per message (`RadarTarget`, `EgoMotion`).
    rejected: [u32; 2],
}

impl Plausibility {
    /// A checker with no history.
    pub fn new(config: PlausibilityConfig) -> Self {
        Self {
            config,
            gap: Repeats::default(),
            speed: Repeats::default(),
            rejected: [0; 2],
        }
    }

    /// Check an `EgoMotion` frame's raw `EgoSpeed` (cm/s) and `EgoAccel`
    /// (milli-m/s²): the first rule it breaks, in [`RULES`] order (the stuck
    /// rule only while `engaged`).
    ///
    /// ```
    /// use headway_firmware::plausibility::{Plausibility, Rule};
    /// let mut p = Plausibility::new(Default::default());
    /// assert_eq!(p.check_ego(1_000, 20_000, false), Err(Rule::EgoAccelRange));
    /// ```
    pub fn check_ego(
        &mut self,
        speed_cms: u32,
        accel_milli: i32,
        engaged: bool,
    ) -> Result<(), Rule> {
        let repeats = self.speed.note(Some(speed_cms));
        if !self.config.enabled {
            return Ok(());
        }
        let c = &self.config;
        let verdict = if speed_cms > c.ego_speed_max_cms {
            Err(Rule::EgoSpeedHigh)
        } else if accel_milli.unsigned_abs() > c.ego_accel_abs_max_milli {
            Err(Rule::EgoAccelRange)
        } else if engaged
            && repeats >= c.stuck_repeats
            && accel_milli.unsigned_abs() >= c.stuck_accel_min_milli
            // Braking at standstill: the speed stays 0, legitimately.
            && !(speed_cms == 0 && accel_milli < 0)
        {
            Err(Rule::EgoSpeedStuck)
        } else {
            Ok(())
        };
        if verdict.is_err() {
            self.rejected[1] = self.rejected[1].saturating_add(1);
        }
        verdict
    }

    /// Check a `RadarTarget` frame's raw `Gap` (cm; `None`: no target) and
    /// `RelSpeed` (cm/s), the stuck rule only while `engaged`. Without a
    /// target only the stuck history is reset.
    ///
    /// ```
    /// use headway_firmware::plausibility::{Plausibility, Rule};
    /// let mut p = Plausibility::new(Default::default());
    /// assert_eq!(p.check_radar(Some(2_000), -9_000, true), Err(Rule::RelSpeedRange));
    /// assert_eq!(p.check_radar(None, 0, true), Ok(()));
    /// ```
    pub fn check_radar(
        &mut self,
        gap_cm: Option<u32>,
        rel_speed_cms: i32,
        engaged: bool,
    ) -> Result<(), Rule> {
        let repeats = self.gap.note(gap_cm);
        let Some(gap) = gap_cm else {
            return Ok(());
        };
        if !self.config.enabled {
            return Ok(());
        }
        let c = &self.config;
        let verdict = if gap > c.gap_max_cm {
            Err(Rule::GapFar)
        } else if rel_speed_cms.unsigned_abs() > c.rel_speed_abs_max_cms {
            Err(Rule::RelSpeedRange)
        } else if engaged
            && repeats >= c.stuck_repeats
            && rel_speed_cms.unsigned_abs() >= c.stuck_rel_speed_min_cms
        {
            Err(Rule::GapStuck)
        } else {
            Ok(())
        };
        if verdict.is_err() {
            self.rejected[0] = self.rejected[0].saturating_add(1);
        }
        verdict
    }

    /// Frames found implausible so far, `RadarTarget` and `EgoMotion`.
    ///
    /// ```
    /// let mut p = headway_firmware::plausibility::Plausibility::new(Default::default());
    /// let _ = p.check_ego(65_535, 0, true);
    /// assert_eq!(p.rejected(), [0, 1]);
    /// ```
    pub fn rejected(&self) -> [u32; 2] {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    //! Every rule of [`RULES`] broken on purpose, and its boundary passing.
    use super::*;

    fn p() -> Plausibility {
        Plausibility::new(PlausibilityConfig::default())
    }

    #[test]
    fn ego_speed_high() {
        assert_eq!(p().check_ego(7_000, 0, true), Ok(()));
        assert_eq!(p().check_ego(7_001, 0, true), Err(Rule::EgoSpeedHigh));
        assert_eq!(p().check_ego(65_535, 0, true), Err(Rule::EgoSpeedHigh));
    }

    #[test]
    fn ego_accel_range() {
        assert_eq!(p().check_ego(1_000, -15_000, true), Ok(()));
        assert_eq!(p().check_ego(1_000, 15_001, true), Err(Rule::EgoAccelRange));
        assert_eq!(
            p().check_ego(1_000, -15_001, true),
            Err(Rule::EgoAccelRange)
        );
        assert_eq!(
            p().check_ego(1_000, i32::MIN, true),
            Err(Rule::EgoAccelRange)
        );
    }

    #[test]
    fn ego_speed_stuck() {
        let mut c = p();
        // Accelerating at 1 m/s² with a frozen speed: the third equal frame.
        assert_eq!(c.check_ego(1_000, 1_000, true), Ok(()));
        assert_eq!(c.check_ego(1_000, 1_000, true), Ok(()));
        assert_eq!(c.check_ego(1_000, 1_000, true), Err(Rule::EgoSpeedStuck));
        assert_eq!(c.check_ego(1_000, -1_000, true), Err(Rule::EgoSpeedStuck));
        // A live value again: fine at once.
        assert_eq!(c.check_ego(990, -1_000, true), Ok(()));
        // Cruising (|a| below the threshold) or braking at standstill: fine.
        let mut c = p();
        for _ in 0..5 {
            assert_eq!(c.check_ego(1_000, 999, true), Ok(()));
        }
        let mut c = p();
        for _ in 0..5 {
            assert_eq!(c.check_ego(0, -2_000, true), Ok(()));
        }
    }

    #[test]
    fn gap_far() {
        assert_eq!(p().check_radar(Some(25_000), 0, true), Ok(()));
        assert_eq!(p().check_radar(Some(25_001), 0, true), Err(Rule::GapFar));
    }

    #[test]
    fn rel_speed_range() {
        assert_eq!(p().check_radar(Some(1_000), -7_000, true), Ok(()));
        assert_eq!(
            p().check_radar(Some(1_000), 7_001, true),
            Err(Rule::RelSpeedRange)
        );
        assert_eq!(
            p().check_radar(Some(1_000), i32::MIN, true),
            Err(Rule::RelSpeedRange)
        );
        // No target: nothing to judge.
        assert_eq!(p().check_radar(None, i32::MIN, true), Ok(()));
    }

    #[test]
    fn gap_stuck() {
        let mut c = p();
        assert_eq!(c.check_radar(Some(3_000), -100, true), Ok(()));
        assert_eq!(c.check_radar(Some(3_000), -100, true), Ok(()));
        assert_eq!(c.check_radar(Some(3_000), -100, true), Err(Rule::GapStuck));
        assert_eq!(c.check_radar(Some(2_990), -100, true), Ok(()));
        // Steady following (|Δv| below 1 m/s): a constant gap is plausible.
        let mut c = p();
        for _ in 0..5 {
            assert_eq!(c.check_radar(Some(3_000), 99, true), Ok(()));
        }
        // Not engaged: repeats are tracked but not rejected; the first
        // engaged repeat is.
        let mut c = p();
        for _ in 0..4 {
            assert_eq!(c.check_radar(Some(3_000), -100, false), Ok(()));
        }
        assert_eq!(c.check_radar(Some(3_000), -100, true), Err(Rule::GapStuck));
        let mut c = p();
        for _ in 0..4 {
            assert_eq!(c.check_ego(1_000, 1_000, false), Ok(()));
        }
        assert_eq!(c.check_ego(1_000, 1_000, true), Err(Rule::EgoSpeedStuck));
        // Range rules hold whether engaged or not.
        assert_eq!(p().check_radar(Some(30_000), 0, false), Err(Rule::GapFar));
        // A target lost in between restarts the history.
        let mut c = p();
        assert_eq!(c.check_radar(Some(3_000), 200, true), Ok(()));
        assert_eq!(c.check_radar(None, 0, true), Ok(()));
        assert_eq!(c.check_radar(Some(3_000), 200, true), Ok(()));
        assert_eq!(c.check_radar(Some(3_000), 200, true), Ok(()));
    }

    #[test]
    fn every_rule_has_a_row_and_a_breaking_input() {
        // One breaking input per rule, checked against the table.
        type Breaker = dyn Fn(&mut Plausibility) -> Result<(), Rule>;
        let broken: [(Rule, &Breaker); 6] = [
            (Rule::EgoSpeedHigh, &|c| c.check_ego(9_000, 0, true)),
            (Rule::EgoAccelRange, &|c| c.check_ego(100, 20_000, true)),
            (Rule::EgoSpeedStuck, &|c| {
                let _ = c.check_ego(100, 2_000, true);
                let _ = c.check_ego(100, 2_000, true);
                c.check_ego(100, 2_000, true)
            }),
            (Rule::GapFar, &|c| c.check_radar(Some(30_000), 0, true)),
            (Rule::RelSpeedRange, &|c| {
                c.check_radar(Some(100), 8_000, true)
            }),
            (Rule::GapStuck, &|c| {
                let _ = c.check_radar(Some(100), 500, true);
                let _ = c.check_radar(Some(100), 500, true);
                c.check_radar(Some(100), 500, true)
            }),
        ];
        for (row, (rule, f)) in RULES.iter().zip(broken.iter()) {
            assert_eq!(row.rule, *rule);
            let mut c = p();
            assert_eq!(f(&mut c), Err(*rule), "{}", row.what);
            let want = match row.message {
                MessageKind::RadarTarget => [1, 0],
                _ => [0, 1],
            };
            assert_eq!(c.rejected(), want, "{:?}", rule);
            // Disabled: the same input passes.
            let mut off = Plausibility::new(PlausibilityConfig {
                enabled: false,
                ..PlausibilityConfig::default()
            });
            assert_eq!(f(&mut off), Ok(()), "{:?} disabled", rule);
        }
    }
}
