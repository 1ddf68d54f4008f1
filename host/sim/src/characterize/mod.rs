//! Closed-loop characterisation of a car-following controller
//! (`docs/science.md` §9): what a driver who selects a time gap T expects
//! from an ACC, measured on synthetic leaders with the update of
//! `docs/science.md` §1 ([`crate::vehicle`], through [`crate::platoon`]).
//!
//! - [`steady`]: a leader at constant speed (`docs/science.md` §9.2); the
//!   gap the controller settles at against `S* = S0 + vT` (§9.1), its
//!   settling time and whether it keeps oscillating (a limit cycle);
//! - [`approach`]: a far or faster leader (`docs/science.md` §9.4); how long
//!   the controller takes to reach S*, how hard it brakes and its smallest
//!   TTC; and a leader faster than v_lim that then slows (§9.5,
//!   [`approach::overspeed`]);
//! - [`string`]: a homogeneous platoon (`docs/science.md` §9.6); whether a
//!   disturbance grows from vehicle to vehicle (peak and L2 ratios of a
//!   braking manoeuvre, gain against frequency), with IDM's analytic
//!   criterion beside it ([`string::string_stability_margin`]).
//!
//! The radar both the float and the firmware controller see is
//! [`crate::sensor`]. Every measure is one named function; every constant
//! is a field of [`CharacterizeConfig`]; [`Requirements`] holds the
//! project's bounds (`docs/science.md` §9.7). The module depends on
//! `models`, `platoon` and `reward::ttc` only; plots and files are
//! `headway_report::commands::characterize`'s.
//!
//! A controller is given as a [`ModelFactory`]: each simulation builds a
//! fresh model, so controllers with memory (the firmware's jerk limiter and
//! alive counters) start every run from their initial state.
//!
//! ```
//! use headway_sim::characterize::{characterize, CharacterizeConfig};
//! use headway_sim::models::{CarFollowingModel, idm::{Idm, IdmParams}};
//! let mut cfg = CharacterizeConfig::quick();
//! cfg.steady.speeds_mps = vec![10.0];
//! cfg.steady.time_gaps_s = vec![1.5];
//! cfg.approach.time_gaps_s = vec![1.5];
//! cfg.overspeed.time_gaps_s = vec![1.5];
//! cfg.string.speeds_mps = vec![10.0];
//! cfg.string.time_gaps_s = vec![1.5];
//! cfg.string.followers = 3;
//! cfg.string.frequencies_rad_s = vec![0.5];
//! let idm = || -> anyhow::Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Idm::new(IdmParams::spec())?)) };
//! let c = characterize(&idm, &cfg).unwrap();
//! assert_eq!((c.steady.len(), c.approach.len(), c.string.len()), (2, 3, 1));
//! assert!(c.checks.collisions.holds);
//! ```

pub mod approach;
pub mod steady;
pub mod string;

use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};

use crate::leaders::Event;
use crate::models::CarFollowingModel;

pub use crate::sensor::RadarConfig;
pub use approach::{ApproachConfig, ApproachRow, OverspeedConfig, OverspeedRow, Trace};
pub use steady::{SteadyConfig, SteadyRow};
pub use string::{FrequencyRow, StringConfig, StringRow};

/// Builds a fresh controller for one simulation (see the module doc).
///
/// ```
/// use headway_sim::characterize::ModelFactory;
/// use headway_sim::models::{CarFollowingModel, idm::{Idm, IdmParams}};
/// let f = || -> anyhow::Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Idm::new(IdmParams::spec())?)) };
/// let f: &ModelFactory<'_> = &f;
/// assert_eq!(f().unwrap().name(), "idm");
/// ```
pub type ModelFactory<'a> = dyn Fn() -> Result<Box<dyn CarFollowingModel + 'a>> + Sync + 'a;

/// Every constant of the characterisation (`docs/science.md` §9). `Default`
/// is the grid of §9.2-§9.6;
/// [`CharacterizeConfig::quick`] is the reduced grid of `--quick`.
///
/// ```
/// let c = headway_sim::characterize::CharacterizeConfig::default();
/// assert_eq!((c.dt_s, c.min_gap_m), (0.1, 2.0));
/// assert_eq!(c.steady.speeds_mps.len(), 10);
/// c.validate().unwrap();
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CharacterizeConfig {
    /// Time step ΔT, s (docs/science.md §1: 0.1).
    pub dt_s: f64,
    /// S0 of the desired gap `S* = S0 + vT`, m (docs/science.md §2: 2).
    pub min_gap_m: f64,
    /// Vehicle length L in platoons, m (docs/science.md §1: 5).
    pub vehicle_length_m: f64,
    /// Constant-speed leaders.
    pub steady: SteadyConfig,
    /// Far and faster leaders.
    pub approach: ApproachConfig,
    /// A leader above v_lim that then slows.
    pub overspeed: OverspeedConfig,
    /// Platoons.
    pub string: StringConfig,
    /// What the project requires of the results (`docs/science.md` §9.7).
    pub requirements: Requirements,
    /// The radar of the float and firmware controllers (IDM, the human
    /// driver, sees the leader at any distance); a huge `range_m` turns it off.
    pub radar: RadarConfig,
}

impl Default for CharacterizeConfig {
    fn default() -> Self {
        Self {
            dt_s: 0.1,
            min_gap_m: 2.0,
            vehicle_length_m: 5.0,
            steady: SteadyConfig::default(),
            approach: ApproachConfig::default(),
            overspeed: OverspeedConfig::default(),
            string: StringConfig::default(),
            requirements: Requirements::default(),
            radar: RadarConfig::default(),
        }
    }
}

impl CharacterizeConfig {
    /// The `--quick` grid: steady speeds 5, 10, ..., 25 m/s and T = 1.0,
    /// 1.5, 2.0 s (the points `docs/science.md` §9.7 checks), the frequency response
    /// at 0.1 and 0.5 rad/s; approach, overspeed and the braking platoons
    /// as in full.
    ///
    /// ```
    /// let q = headway_sim::characterize::CharacterizeConfig::quick();
    /// assert_eq!(q.steady.speeds_mps, vec![5.0, 10.0, 15.0, 20.0, 25.0]);
    /// assert_eq!(q.steady.time_gaps_s, vec![1.0, 1.5, 2.0]);
    /// ```
    pub fn quick() -> Self {
        let mut c = Self::default();
        c.steady.speeds_mps = vec![5.0, 10.0, 15.0, 20.0, 25.0];
        c.steady.time_gaps_s = vec![1.0, 1.5, 2.0];
        c.approach.time_gaps_s = vec![1.0, 1.5, 2.0];
        c.string.frequencies_rad_s = vec![0.1, 0.5];
        c
    }

    /// Check every value; the error names the field.
    ///
    /// ```
    /// let mut c = headway_sim::characterize::CharacterizeConfig::default();
    /// c.steady.window_s = 500.0;
    /// assert!(c.validate().unwrap_err().to_string().contains("steady.window_s"));
    /// ```
    pub fn validate(&self) -> Result<()> {
        positive("dt_s", self.dt_s)?;
        ensure!(
            self.min_gap_m.is_finite() && self.min_gap_m >= 0.0,
            "min_gap_m must be a number >= 0, got {}",
            self.min_gap_m
        );
        ensure!(
            self.vehicle_length_m.is_finite() && self.vehicle_length_m >= 0.0,
            "vehicle_length_m must be a number >= 0, got {}",
            self.vehicle_length_m
        );
        self.steady.validate()?;
        self.approach.validate()?;
        self.overspeed.validate()?;
        self.string.validate()?;
        self.radar.validate()?;
        self.requirements.validate()
    }
}

/// The project's bounds of `docs/science.md` §9.7 as numbers.
///
/// ```
/// let r = headway_sim::characterize::Requirements::default();
/// assert_eq!((r.gap_error_abs_m, r.gap_error_rel), (1.0, 0.05));
/// assert_eq!((r.accel_std_max_mps2, r.decel_limit_mps2, r.min_ttc_s), (0.05, -3.0, 3.0));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Requirements {
    /// Steady state: |settled gap − S*| ≤ max(this, `gap_error_rel`·S*), m (1).
    pub gap_error_abs_m: f64,
    /// See `gap_error_abs_m` (0.05).
    pub gap_error_rel: f64,
    /// The speeds checked, m/s: those of `steady.speeds_mps` in [min, max] ([5, 25]).
    pub speed_range_mps: [f64; 2],
    /// The time gaps checked, s (1.0, 1.5, 2.0: those trained; 1.25 and
    /// 1.75 are reported only).
    pub time_gaps_s: Vec<f64>,
    /// No limit cycle: acceleration standard deviation over the last window at most this, m/s² (0.05).
    pub accel_std_max_mps2: f64,
    /// Approach: no acceleration below this, m/s² (-3).
    pub decel_limit_mps2: f64,
    /// Approach: smallest TTC at least this, s (3).
    pub min_ttc_s: f64,
    /// Behind a leader faster than v_lim: the mean speed within this of v_lim, m/s (1).
    pub overspeed_band_mps: f64,
    /// v_lim, m/s (docs/science.md §2: 25).
    pub speed_limit_mps: f64,
}

impl Default for Requirements {
    fn default() -> Self {
        Self {
            gap_error_abs_m: 1.0,
            gap_error_rel: 0.05,
            speed_range_mps: [5.0, 25.0],
            time_gaps_s: vec![1.0, 1.5, 2.0],
            accel_std_max_mps2: 0.05,
            decel_limit_mps2: -3.0,
            min_ttc_s: 3.0,
            overspeed_band_mps: 1.0,
            speed_limit_mps: 25.0,
        }
    }
}

impl Requirements {
    fn validate(&self) -> Result<()> {
        positive("requirements.gap_error_abs_m", self.gap_error_abs_m)?;
        positive("requirements.gap_error_rel", self.gap_error_rel)?;
        positive("requirements.accel_std_max_mps2", self.accel_std_max_mps2)?;
        positive("requirements.min_ttc_s", self.min_ttc_s)?;
        positive("requirements.overspeed_band_mps", self.overspeed_band_mps)?;
        positive("requirements.speed_limit_mps", self.speed_limit_mps)?;
        ensure!(
            self.decel_limit_mps2 < 0.0,
            "requirements.decel_limit_mps2 must be negative, got {}",
            self.decel_limit_mps2
        );
        ensure!(
            self.speed_range_mps[0] <= self.speed_range_mps[1],
            "requirements.speed_range_mps must be [min, max], got {:?}",
            self.speed_range_mps
        );
        Ok(())
    }

    /// The steady-state tolerance `max(abs, rel·S*)` at `s_star_m`, m.
    ///
    /// ```
    /// let r = headway_sim::characterize::Requirements::default();
    /// assert_eq!(r.gap_tolerance(12.0), 1.0);
    /// assert!((r.gap_tolerance(52.0) - 2.6).abs() < 1e-12);
    /// ```
    pub fn gap_tolerance(&self, s_star_m: f64) -> f64 {
        self.gap_error_abs_m.max(self.gap_error_rel * s_star_m)
    }

    /// Whether the bounds apply at time gap `t` (1.25 and 1.75 s are reported only).
    ///
    /// ```
    /// let r = headway_sim::characterize::Requirements::default();
    /// assert!(r.checks_time_gap(1.5) && !r.checks_time_gap(1.25));
    /// ```
    pub fn checks_time_gap(&self, t: f64) -> bool {
        self.time_gaps_s.iter().any(|x| (x - t).abs() < 1e-9)
    }

    /// Whether the steady-state bounds apply at speed `v`.
    ///
    /// ```
    /// let r = headway_sim::characterize::Requirements::default();
    /// assert!(r.checks_speed(25.0) && !r.checks_speed(2.5));
    /// ```
    pub fn checks_speed(&self, v: f64) -> bool {
        v >= self.speed_range_mps[0] - 1e-9 && v <= self.speed_range_mps[1] + 1e-9
    }
}

/// The target of the characterisation, the desired gap of `docs/science.md`
/// §2 and §9.1, `S* = S0 + vT`, m.
///
/// ```
/// assert_eq!(headway_sim::characterize::s_star(2.0, 25.0, 1.0), 27.0);
/// ```
pub fn s_star(min_gap_m: f64, speed_mps: f64, time_gap_s: f64) -> f64 {
    min_gap_m + speed_mps * time_gap_s
}

/// A synthetic event (`docs/science.md` §9) for one follower behind the leader speeds `leader_mps`,
/// starting with gap `gap0_m` and speed `speed0_mps` (only the first
/// sample of the follower's columns is used by the simulation).
///
/// ```
/// let e = headway_sim::characterize::follow_event("x", 0.1, vec![10.0; 5], 20.0, 8.0);
/// assert_eq!((e.len(), e.gap_m[0], e.follower_speed_mps[0]), (5, 20.0, 8.0));
/// assert_eq!(e.relative_speed_mps[0], 2.0);
/// ```
pub fn follow_event(
    id: &str,
    dt_s: f64,
    leader_mps: Vec<f64>,
    gap0_m: f64,
    speed0_mps: f64,
) -> Event {
    let n = leader_mps.len();
    Event {
        id: id.into(),
        dt: dt_s,
        gap_m: vec![gap0_m; n],
        follower_speed_mps: vec![speed0_mps; n],
        relative_speed_mps: leader_mps.iter().map(|v| v - speed0_mps).collect(),
        leader_speed_mps: leader_mps,
    }
}

/// Number of samples of a run of `duration_s` at `dt_s`, the initial one included.
pub(crate) fn samples(duration_s: f64, dt_s: f64) -> usize {
    (duration_s / dt_s).round() as usize + 1
}

/// Index of the first sample of the last `window_s` of `n` samples.
pub(crate) fn window_start(n: usize, window_s: f64, dt_s: f64) -> usize {
    n.saturating_sub((window_s / dt_s).round() as usize)
}

/// Mean of `x`, 0 for an empty slice.
pub(crate) fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Population standard deviation of `x`, 0 for an empty slice.
pub(crate) fn std_dev(x: &[f64]) -> f64 {
    let m = mean(x);
    mean(&x.iter().map(|v| (v - m) * (v - m)).collect::<Vec<_>>()).sqrt()
}

/// `x` with `digits` decimals and `unit` (a figure of a check's text).
fn fig(x: f64, digits: usize, unit: &str) -> String {
    format!("{x:.digits$}{unit}")
}

/// The text of a figure that is missing.
fn dash() -> String {
    "-".into()
}

/// `x <= limit`, and false when either is NaN (a NaN figure fails its check).
pub(crate) fn at_most(x: f64, limit: f64) -> bool {
    x <= limit
}

pub(crate) fn positive(name: &str, v: f64) -> Result<()> {
    ensure!(
        v.is_finite() && v > 0.0,
        "{name} must be a positive number, got {v}"
    );
    Ok(())
}

pub(crate) fn positive_list(name: &str, v: &[f64]) -> Result<()> {
    ensure!(!v.is_empty(), "{name} must not be empty");
    for x in v {
        positive(name, *x)?;
    }
    Ok(())
}

/// Everything [`characterize`] measures (the module doc runs it and reads
/// its rows).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Characterization {
    /// Constant-speed leaders.
    pub steady: Vec<SteadyRow>,
    /// Far and faster leaders.
    pub approach: Vec<ApproachRow>,
    /// The leader above v_lim that then slows.
    pub overspeed: Vec<OverspeedRow>,
    /// The approaches' gap and speed every second, in the order of `approach`.
    pub approach_traces: Vec<Trace>,
    /// The same for `overspeed`.
    pub overspeed_traces: Vec<Trace>,
    /// Braking platoons.
    pub string: Vec<StringRow>,
    /// Frequency response of the platoons.
    pub frequency: Vec<FrequencyRow>,
    /// The verdicts of `docs/science.md` §9.7.
    pub checks: Checks,
}

/// Run every measure on the controller of `factory`: [`steady::steady_state`],
/// [`approach::approach`], [`approach::overspeed`],
/// [`string::string_stability`], then [`Checks::of`] (the module doc has an
/// example). The config is checked first; an error names its field.
///
/// ```
/// use headway_sim::characterize::{characterize, CharacterizeConfig};
/// use headway_sim::models::{CarFollowingModel, idm::{Idm, IdmParams}};
/// let mut cfg = CharacterizeConfig::quick();
/// cfg.dt_s = 0.0;
/// let idm = || -> anyhow::Result<Box<dyn CarFollowingModel>> { Ok(Box::new(Idm::new(IdmParams::spec())?)) };
/// assert!(characterize(&idm, &cfg).unwrap_err().to_string().contains("dt_s"));
/// ```
pub fn characterize(
    factory: &ModelFactory<'_>,
    cfg: &CharacterizeConfig,
) -> Result<Characterization> {
    cfg.validate()?;
    let steady = steady::steady_state(factory, cfg)?;
    let (approach, approach_traces): (Vec<_>, Vec<_>) =
        approach::approach(factory, cfg)?.into_iter().unzip();
    let (overspeed, overspeed_traces): (Vec<_>, Vec<_>) =
        approach::overspeed(factory, cfg)?.into_iter().unzip();
    let (string, frequency) = string::string_stability(factory, cfg)?;
    let checks = Checks::of(cfg, &steady, &approach, &overspeed, &string);
    Ok(Characterization {
        steady,
        approach,
        overspeed,
        approach_traces,
        overspeed_traces,
        string,
        frequency,
        checks,
    })
}

/// One requirement of `docs/science.md` §9.7 and the rows that break it.
///
/// ```
/// let c = headway_sim::characterize::Check { what: "no collision".into(), holds: true, rows: 3,
///     measured: "0 of 3 runs with a collision".into(), failures: vec![] };
/// assert!(c.holds && c.failures.is_empty());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// The requirement in words.
    pub what: String,
    /// Whether every row checked meets it.
    pub holds: bool,
    /// Rows checked.
    pub rows: usize,
    /// The measured figure the verdict rests on (the worst row), in words.
    pub measured: String,
    /// The rows that fail, in words.
    pub failures: Vec<String>,
}

impl Check {
    fn new(what: &str, rows: usize, measured: String, failures: Vec<String>) -> Self {
        Self {
            what: what.into(),
            holds: failures.is_empty() && rows > 0,
            rows,
            measured,
            failures,
        }
    }
}

/// The row of `rows` with the largest `key` (NaN counts as largest), if any.
fn worst<'r, T>(rows: &[&'r T], key: impl Fn(&T) -> f64) -> Option<&'r T> {
    let k = |x: &T| {
        let v = key(x);
        if v.is_nan() {
            f64::INFINITY
        } else {
            v
        }
    };
    rows.iter().copied().max_by(|a, b| k(a).total_cmp(&k(b)))
}

/// The verdicts of `docs/science.md` §9.7 on one characterisation
/// ([`Checks::of`]).
///
/// ```
/// use headway_sim::characterize::{Checks, CharacterizeConfig};
/// // No rows: nothing holds (a check needs rows to pass).
/// let c = Checks::of(&CharacterizeConfig::quick(), &[], &[], &[], &[]);
/// assert!(c.all().iter().all(|c| !c.holds && c.rows == 0));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checks {
    /// |settled gap − S*| ≤ max(1 m, 5 % S*) at the checked speeds and T.
    pub steady_gap: Check,
    /// Acceleration std over the last window ≤ 0.05 m/s² (no limit cycle), same rows.
    pub steady_limit_cycle: Check,
    /// Every approach reaches S* within 10 %, no deceleration below -3 m/s², min TTC ≥ 3 s.
    pub approach: Check,
    /// The leader above v_lim: no collision, mean speed within the band of v_lim
    /// without a limit cycle, S* reached once it slows.
    pub overspeed: Check,
    /// String stable in L2 at every (v, T) of the platoons with T checked.
    pub string: Check,
    /// ... and in peak (L∞).
    pub string_peak: Check,
    /// No collision anywhere.
    pub collisions: Check,
}

impl Checks {
    /// Judge the rows against `cfg.requirements` (see [`Checks`]).
    pub fn of(
        cfg: &CharacterizeConfig,
        steady: &[SteadyRow],
        approach: &[ApproachRow],
        overspeed: &[OverspeedRow],
        string: &[StringRow],
    ) -> Self {
        let r = &cfg.requirements;
        let checked: Vec<&SteadyRow> = steady
            .iter()
            .filter(|s| r.checks_time_gap(s.time_gap_s) && r.checks_speed(s.speed_mps))
            .collect();
        let gap_fail = checked
            .iter()
            .filter(|s| (s.settled_gap_m - s.s_star_m).abs() > r.gap_tolerance(s.s_star_m))
            .map(|s| {
                format!(
                    "T {} s, v {} m/s, start {}·S*: settled {:.2} m against S* {:.2} m",
                    s.time_gap_s, s.speed_mps, s.start_factor, s.settled_gap_m, s.s_star_m
                )
            })
            .collect();
        let cycle_fail = checked
            .iter()
            .filter(|s| !at_most(s.accel_std_mps2, r.accel_std_max_mps2))
            .map(|s| {
                format!(
                    "T {} s, v {} m/s, start {}·S*: acceleration std {:.3} m/s²",
                    s.time_gap_s, s.speed_mps, s.start_factor, s.accel_std_mps2
                )
            })
            .collect();
        let ap: Vec<&ApproachRow> = approach
            .iter()
            .filter(|a| r.checks_time_gap(a.time_gap_s))
            .collect();
        let mut ap_fail = Vec::new();
        for a in &ap {
            let case = format!(
                "T {} s, leader {} m/s, follower {} m/s from {} m",
                a.time_gap_s, a.leader_mps, a.follower_mps, a.gap0_m
            );
            if a.reach_s.is_none() {
                ap_fail.push(format!(
                    "{case}: never within {} % of S* {:.1} m (final gap {:.1} m)",
                    100.0 * cfg.approach.reach_band,
                    a.s_star_m,
                    a.final_gap_m
                ));
            }
            if a.peak_decel_mps2 < r.decel_limit_mps2 {
                ap_fail.push(format!(
                    "{case}: deceleration {:.2} m/s²",
                    a.peak_decel_mps2
                ));
            }
            if a.min_ttc_s.is_some_and(|t| t < r.min_ttc_s) {
                ap_fail.push(format!(
                    "{case}: min TTC {:.2} s",
                    a.min_ttc_s.unwrap_or(0.0)
                ));
            }
        }
        let ov: Vec<&OverspeedRow> = overspeed
            .iter()
            .filter(|o| r.checks_time_gap(o.time_gap_s))
            .collect();
        let mut ov_fail = Vec::new();
        for o in &ov {
            let case = format!("T {} s", o.time_gap_s);
            if o.collided {
                ov_fail.push(format!("{case}: collision"));
            }
            if o.reach_s.is_none() {
                ov_fail.push(format!(
                    "{case}: never within {} % of S* {:.1} m after the leader slowed (final gap {:.1} m)",
                    100.0 * cfg.overspeed.reach_band,
                    o.s_star_m,
                    o.final_gap_m
                ));
            }
            if !at_most(
                (o.fast_mean_speed_mps - r.speed_limit_mps).abs(),
                r.overspeed_band_mps,
            ) {
                ov_fail.push(format!(
                    "{case}: mean speed {:.2} m/s behind the fast leader (v_lim {} m/s)",
                    o.fast_mean_speed_mps, r.speed_limit_mps
                ));
            }
            if !at_most(o.fast_accel_std_mps2, r.accel_std_max_mps2) {
                ov_fail.push(format!(
                    "{case}: acceleration std {:.3} m/s² behind the fast leader",
                    o.fast_accel_std_mps2
                ));
            }
        }
        let st: Vec<&StringRow> = string
            .iter()
            .filter(|s| r.checks_time_gap(s.time_gap_s))
            .collect();
        let describe = |s: &StringRow| {
            let spread = if s.settled_gap_m > cfg.radar.range_m {
                format!(
                    " (settled gap {:.0} m, beyond the radar's {} m: the platoon follows nothing)",
                    s.settled_gap_m, cfg.radar.range_m
                )
            } else {
                String::new()
            };
            format!(
                "T {} s, v {} m/s: L2 ratio {:.4}, max gain {}, peak ratio {:.4}, {} collisions{spread}",
                s.time_gap_s,
                s.speed_mps,
                s.max_l2_ratio,
                s.max_gain.map_or_else(dash, |x| fig(x, 4, "")),
                s.max_peak_ratio,
                s.collisions
            )
        };
        let st_fail = st
            .iter()
            .filter(|s| !s.stable)
            .map(|s| describe(s))
            .collect();
        let peak_fail = st
            .iter()
            .filter(|s| !s.peak_stable)
            .map(|s| describe(s))
            .collect();
        let mut col = Vec::new();
        col.extend(steady.iter().filter(|s| s.collided).map(|s| {
            format!(
                "steady T {} s, v {} m/s, start {}·S*",
                s.time_gap_s, s.speed_mps, s.start_factor
            )
        }));
        col.extend(approach.iter().filter(|a| a.collided).map(|a| {
            format!(
                "approach T {} s, leader {} m/s from {} m",
                a.time_gap_s, a.leader_mps, a.gap0_m
            )
        }));
        col.extend(
            overspeed
                .iter()
                .filter(|o| o.collided)
                .map(|o| format!("overspeed T {} s", o.time_gap_s)),
        );
        col.extend(string.iter().filter(|s| s.collisions > 0).map(|s| {
            format!(
                "platoon T {} s, v {} m/s: {} vehicles",
                s.time_gap_s, s.speed_mps, s.collisions
            )
        }));
        let all_rows = steady.len() + approach.len() + overspeed.len() + string.len();
        let none = || "no rows".to_string();
        let gap_measured = worst(&checked, |s| {
            (s.settled_gap_m - s.s_star_m).abs() / r.gap_tolerance(s.s_star_m)
        })
        .map_or_else(none, |s| {
            format!(
                "worst |settled gap - S*| {:.2} m at T {} s, v {} m/s, start {}·S* (tolerance {:.2} m)",
                s.error_m.abs(),
                s.time_gap_s,
                s.speed_mps,
                s.start_factor,
                r.gap_tolerance(s.s_star_m)
            )
        });
        let cycle_measured = worst(&checked, |s| s.accel_std_mps2).map_or_else(none, |s| {
            format!(
                "largest acceleration std {:.4} m/s² at T {} s, v {} m/s",
                s.accel_std_mps2, s.time_gap_s, s.speed_mps
            )
        });
        let ap_measured = if ap.is_empty() {
            none()
        } else {
            let reached: Vec<f64> = ap.iter().filter_map(|a| a.reach_s).collect();
            format!(
                "{} of {} reach S* (slowest {}), hardest deceleration {:.2} m/s², min TTC {}",
                reached.len(),
                ap.len(),
                reached
                    .iter()
                    .copied()
                    .reduce(f64::max)
                    .map_or_else(dash, |x| fig(x, 1, " s")),
                ap.iter().map(|a| a.peak_decel_mps2).fold(0.0, f64::min),
                ap.iter()
                    .filter_map(|a| a.min_ttc_s)
                    .reduce(f64::min)
                    .map_or_else(dash, |x| fig(x, 2, " s"))
            )
        };
        let ov_measured = if ov.is_empty() {
            none()
        } else {
            ov.iter()
                .map(|o| {
                    format!(
                        "T {} s: {:.2} m/s behind the fast leader, reach {}",
                        o.time_gap_s,
                        o.fast_mean_speed_mps,
                        o.reach_s
                            .map_or_else(|| "never".into(), |x| fig(x, 1, " s"))
                    )
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        let st_measured = if st.is_empty() {
            none()
        } else {
            format!(
                "largest L2 ratio {:.4}, largest gain {}",
                st.iter().map(|s| s.max_l2_ratio).fold(0.0, f64::max),
                st.iter()
                    .filter_map(|s| s.max_gain)
                    .reduce(f64::max)
                    .map_or_else(dash, |x| fig(x, 4, ""))
            )
        };
        let peak_measured = if st.is_empty() {
            none()
        } else {
            format!(
                "largest peak ratio {:.4}",
                st.iter().map(|s| s.max_peak_ratio).fold(0.0, f64::max)
            )
        };
        let col_measured = format!("{} of {} runs with a collision", col.len(), all_rows);
        Self {
            steady_gap: Check::new(
                &format!(
                    "steady state: |settled gap - S*| <= max({} m, {} % S*) for v in [{}, {}] m/s, T in {:?} s",
                    r.gap_error_abs_m,
                    100.0 * r.gap_error_rel,
                    r.speed_range_mps[0],
                    r.speed_range_mps[1],
                    r.time_gaps_s
                ),
                checked.len(),
                gap_measured,
                gap_fail,
            ),
            steady_limit_cycle: Check::new(
                &format!(
                    "steady state: acceleration std over the last {} s <= {} m/s² (no limit cycle)",
                    cfg.steady.window_s, r.accel_std_max_mps2
                ),
                checked.len(),
                cycle_measured,
                cycle_fail,
            ),
            approach: Check::new(
                &format!(
                    "approach: S* reached within {} %, no deceleration below {} m/s², min TTC >= {} s",
                    100.0 * cfg.approach.reach_band,
                    r.decel_limit_mps2,
                    r.min_ttc_s
                ),
                ap.len(),
                ap_measured,
                ap_fail,
            ),
            overspeed: Check::new(
                "leader at 30 m/s then 20 m/s: no collision, about v_lim (±1 m/s) without a limit cycle, S* reached after it slows",
                ov.len(),
                ov_measured,
                ov_fail,
            ),
            string: Check::new(
                &format!(
                    "string stable in L2 (L2 ratio and every frequency gain <= 1) at v in {:?} m/s, T in {:?} s",
                    cfg.string.speeds_mps, r.time_gaps_s
                ),
                st.len(),
                st_measured,
                st_fail,
            ),
            string_peak: Check::new(
                "string stable in peak (L∞) as well: peak speed deviation ratio <= 1 for every vehicle",
                st.len(),
                peak_measured,
                peak_fail,
            ),
            collisions: Check::new("no collision in any run", all_rows, col_measured, col),
        }
    }

    /// The checks in a fixed order: steady gap, limit cycle, approach,
    /// overspeed, string (L2), string (peak), collisions (see [`Checks`]).
    pub fn all(&self) -> [&Check; 7] {
        [
            &self.steady_gap,
            &self.steady_limit_cycle,
            &self.approach,
            &self.overspeed,
            &self.string,
            &self.string_peak,
            &self.collisions,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_checks_name_the_field() {
        let mut c = CharacterizeConfig::default();
        c.string.followers = 0;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("string.followers"));
        let mut c = CharacterizeConfig::default();
        c.approach.cases.clear();
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("approach.cases"));
        let mut c = CharacterizeConfig::default();
        c.requirements.decel_limit_mps2 = 1.0;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("decel_limit"));
        let json = serde_json::to_string(&CharacterizeConfig::quick()).unwrap();
        let back: CharacterizeConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, CharacterizeConfig::quick());
    }

    #[test]
    fn statistics_by_hand() {
        assert_eq!(mean(&[1.0, 2.0, 3.0]), 2.0);
        assert!((std_dev(&[1.0, 3.0]) - 1.0).abs() < 1e-12);
        assert_eq!(samples(180.0, 0.1), 1801);
        assert_eq!(window_start(1801, 30.0, 0.1), 1501);
    }
}
