//! The constant-time-gap reference law (`docs/science.md` §2c): the linear
//! ACC law that holds `S* = S0 + vT`, cruises at a set speed just above `v_lim` on a free road and
//! is string stable at every T it is tuned for. It is the behaviour prior of
//! the training recipe's actor loss (`headway_rl::td3::ReferenceConfig`), and
//! a controller of its own for the characterisation and the ablation.
//!
//! ```text
//! a_follow = k_S (S − S*) max(1, S*/S) + (k_V / T) Δv,    S* = S0 + vT
//! a_cruise = k_C (v_set − v)
//! a        = clamp(min(a_follow, a_cruise), a_min, a_max)
//! ```
//!
//! Options, all off by default, that `headway law-search` explores
//! (`docs/science.md` §9.10): a second relative-speed gain for closing in
//! (Δv < 0), a leader-speed prefilter with a dead band, and a first-order
//! lag on the command. The last two give the law a memory, so the
//! training prior refuses them.
//!
//! Why `max(1, S*/S)`: a gap far inside S* (2 m at 4.6 m/s behind a
//! braking leader, a validation event) needs a hard brake, and the linear
//! term alone gives −0.7 m/s² there. The factor grows the response as the
//! gap closes, and is 1 at S* with a slope that leaves the law's
//! linearisation at its equilibrium, hence its string stability, unchanged.
//!
//! Why `k_V / T`: a law whose equilibrium is `S0 + vT` is string stable at
//! low frequency when `k_S T² + 2 k_ΔV T ≥ 2` (Wilson and Ward 2011, with
//! `f_v = −k_S T`), so the relative-speed gain a short T needs is larger,
//! and a long T can make do with a gentler one (less jerk behind a noisy
//! leader). With `k_ΔV = k_V / T` the condition reads `k_S T² + 2 k_V ≥ 2`:
//! `k_V = 1.0` with `k_S = 0.1` meets it at every T and keeps the speed's
//! step response free of undershoot, so the peak deviation shrinks along
//! the platoon too (§9.6).

use serde::{Deserialize, Serialize};

use super::command_lag::lagged_command;
use super::{BatchInputs, CarFollowingModel};

/// The reference law's gains and limits. `Default`: `docs/science.md` §2c.
///
/// ```
/// let p = headway_sim::models::cth::CthParams::default();
/// assert_eq!((p.gap_gain_per_s2, p.rel_speed_gain, p.set_speed_mps), (0.1, 1.0, 25.8));
/// assert!(p.string_stability_margin(1.0) > 0.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CthParams {
    /// S0 of `S* = S0 + vT`, m (2, as the reward's).
    pub min_gap_m: f64,
    /// k_S, acceleration per metre of gap error, 1/s² (0.1).
    pub gap_gain_per_s2: f64,
    /// k_V, dimensionless: the relative-speed gain is `k_V / T`, 1/s (1.0).
    pub rel_speed_gain: f64,
    /// v_set, the set speed on a free road, m/s (25.8: the reward's v_lim
    /// of 25 plus 0.8, so that a vehicle behind a leader at v_lim can still
    /// close a gap, and stays within §9.7's 1 m/s of v_lim).
    pub set_speed_mps: f64,
    /// k_C, acceleration per m/s below v_set, 1/s (0.5).
    pub cruise_gain_per_s: f64,
    /// a_min, m/s² (−4, the action range's floor).
    pub accel_min_mps2: f64,
    /// a_max, m/s² (2, the action range's top).
    pub accel_max_mps2: f64,
    /// α, the share of the step from the previous command to the law's
    /// acceleration taken each step (1: memoryless; below 1 a first-order
    /// lag, `a_t = a_{t−1} + α (a_law − a_{t−1})`).
    pub smoothing: f64,
    /// k_V while closing in (Δv < 0), dimensionless; `None`: k_V both ways.
    pub closing_rel_speed_gain: Option<f64>,
    /// τ of the leader-speed prefilter, s (0: off): a first-order low-pass
    /// `v̄_L` of the leader's speed `v + Δv` ([`leader_speed_prefilter`]).
    pub leader_filter_s: f64,
    /// δ of the prefilter, m/s: the law reads the leader's speed as `v̄_L`
    /// plus its deviation from `v̄_L` shrunk by δ (0: no filtering; wider
    /// than any deviation: the low-pass alone).
    pub leader_deadband_mps: f64,
}

impl Default for CthParams {
    fn default() -> Self {
        Self {
            min_gap_m: 2.0,
            gap_gain_per_s2: 0.1,
            rel_speed_gain: 1.0,
            set_speed_mps: 25.8,
            cruise_gain_per_s: 0.5,
            accel_min_mps2: -4.0,
            accel_max_mps2: 2.0,
            smoothing: 1.0,
            closing_rel_speed_gain: None,
            leader_filter_s: 0.0,
            leader_deadband_mps: 0.0,
        }
    }
}

impl CthParams {
    /// Check every parameter; the error names the field.
    ///
    /// ```
    /// let p = headway_sim::models::cth::CthParams { gap_gain_per_s2: 0.0, ..Default::default() };
    /// assert!(p.validate().unwrap_err().to_string().contains("gap_gain_per_s2"));
    /// ```
    pub fn validate(&self) -> anyhow::Result<()> {
        let positive = [
            ("min_gap_m", self.min_gap_m),
            ("gap_gain_per_s2", self.gap_gain_per_s2),
            ("rel_speed_gain", self.rel_speed_gain),
            ("set_speed_mps", self.set_speed_mps),
            ("cruise_gain_per_s", self.cruise_gain_per_s),
            ("accel_max_mps2", self.accel_max_mps2),
        ];
        for (name, v) in positive {
            anyhow::ensure!(
                v.is_finite() && v > 0.0,
                "reference law parameter {name} must be a positive number, got {v}"
            );
        }
        anyhow::ensure!(
            self.accel_min_mps2.is_finite() && self.accel_min_mps2 < 0.0,
            "reference law parameter accel_min_mps2 must be a negative number, got {}",
            self.accel_min_mps2
        );
        anyhow::ensure!(
            self.smoothing > 0.0 && self.smoothing <= 1.0,
            "reference law parameter smoothing must be in (0, 1], got {}",
            self.smoothing
        );
        if let Some(k) = self.closing_rel_speed_gain {
            anyhow::ensure!(
                k.is_finite() && k > 0.0,
                "reference law parameter closing_rel_speed_gain must be a positive number, got {k}"
            );
        }
        anyhow::ensure!(
            self.leader_filter_s.is_finite() && self.leader_filter_s >= 0.0,
            "reference law parameter leader_filter_s must be a number ≥ 0, got {}",
            self.leader_filter_s
        );
        anyhow::ensure!(
            self.leader_deadband_mps.is_finite() && self.leader_deadband_mps >= 0.0,
            "reference law parameter leader_deadband_mps must be a number ≥ 0, got {}",
            self.leader_deadband_mps
        );
        Ok(())
    }

    /// Whether the law remembers anything between steps (the command lag
    /// or the leader prefilter), so that it is not a function of the state.
    ///
    /// ```
    /// use headway_sim::models::cth::CthParams;
    /// assert!(!CthParams::default().has_memory());
    /// assert!(CthParams { smoothing: 0.5, ..Default::default() }.has_memory());
    /// assert!(CthParams { leader_filter_s: 1.0, leader_deadband_mps: 0.2, ..Default::default() }.has_memory());
    /// ```
    pub fn has_memory(&self) -> bool {
        self.smoothing < 1.0 || self.has_prefilter()
    }

    /// Whether the leader-speed prefilter acts (τ > 0 and δ > 0;
    /// [`leader_speed_prefilter`]).
    ///
    /// ```
    /// use headway_sim::models::cth::CthParams;
    /// assert!(!CthParams { leader_filter_s: 1.0, ..Default::default() }.has_prefilter());
    /// assert!(CthParams { leader_filter_s: 1.0, leader_deadband_mps: 0.2, ..Default::default() }.has_prefilter());
    /// ```
    pub fn has_prefilter(&self) -> bool {
        self.leader_filter_s > 0.0 && self.leader_deadband_mps > 0.0
    }

    /// The low-frequency string-stability margin `k_S T² + 2 k_V − 2` at
    /// time gap `T` (stable when ≥ 0; module docs).
    ///
    /// ```
    /// let p = headway_sim::models::cth::CthParams { rel_speed_gain: 0.5, ..Default::default() };
    /// assert!(p.string_stability_margin(1.0) < 0.0);
    /// ```
    pub fn string_stability_margin(&self, time_gap_s: f64) -> f64 {
        self.gap_gain_per_s2 * time_gap_s * time_gap_s + 2.0 * self.rel_speed_gain - 2.0
    }
}

/// The reference law's acceleration for one vehicle (module docs). A time
/// gap `T ≤ 0` is read as the smallest the law is defined for, 0.1 s.
///
/// ```
/// use headway_sim::models::cth::{cth_accel, CthParams};
/// let p = CthParams::default();
/// // At S* behind a leader at the same speed: no acceleration.
/// assert_eq!(cth_accel(&p, 15.0, 0.0, 2.0 + 15.0 * 1.5, 1.5), 0.0);
/// // Free road at v_set: cruise.
/// assert_eq!(cth_accel(&p, 25.8, 0.0, 1e9, 1.5), 0.0);
/// // Far behind: full acceleration.
/// assert_eq!(cth_accel(&p, 10.0, 0.0, 200.0, 1.5), 2.0);
/// ```
pub fn cth_accel(
    p: &CthParams,
    speed_mps: f64,
    rel_speed_mps: f64,
    gap_m: f64,
    time_gap_s: f64,
) -> f64 {
    let t = time_gap_s.max(0.1);
    let s_star = p.min_gap_m + speed_mps * t;
    let closeness = (s_star / gap_m.max(0.01)).max(1.0);
    let k_v = match p.closing_rel_speed_gain {
        Some(k) if rel_speed_mps < 0.0 => k,
        _ => p.rel_speed_gain,
    };
    let follow = p.gap_gain_per_s2 * (gap_m - s_star) * closeness + k_v / t * rel_speed_mps;
    let cruise = p.cruise_gain_per_s * (p.set_speed_mps - speed_mps);
    follow.min(cruise).clamp(p.accel_min_mps2, p.accel_max_mps2)
}

/// The control period the law's memories are stepped at, s (`docs/science.md` §1).
pub const STEP_S: f64 = 0.1;

/// One step of the leader-speed prefilter (`docs/science.md` §9.10):
/// the low-pass `v̄_L ← v̄_L + (ΔT/τ)(v_L − v̄_L)` moves toward the leader's
/// speed, and the law reads `v̄_L + shrink(v_L − v̄_L, δ)`, where `shrink`
/// drops δ from the deviation's size. Small, fast leader motion is smoothed;
/// large motion passes with an offset of at most δ. With `τ = 0` or `δ = 0`
/// the law reads `v_L` itself.
///
/// ```
/// use headway_sim::models::cth::{leader_speed_prefilter, CthParams};
/// let p = CthParams { leader_filter_s: 1.0, leader_deadband_mps: 0.5, ..Default::default() };
/// let mut low_pass = 10.0;
/// // A 0.3 m/s jump is inside the dead band: the law reads the low-pass.
/// let read = leader_speed_prefilter(&p, &mut low_pass, 10.3);
/// assert!((low_pass - 10.03).abs() < 1e-12 && (read - low_pass).abs() < 1e-12);
/// // A 3 m/s jump passes but for δ.
/// let mut low_pass = 10.0;
/// assert!((leader_speed_prefilter(&p, &mut low_pass, 13.0) - 12.5).abs() < 1e-12);
/// ```
pub fn leader_speed_prefilter(p: &CthParams, low_pass_mps: &mut f64, leader_speed_mps: f64) -> f64 {
    if !p.has_prefilter() {
        *low_pass_mps = leader_speed_mps;
        return leader_speed_mps;
    }
    *low_pass_mps += (STEP_S / p.leader_filter_s).min(1.0) * (leader_speed_mps - *low_pass_mps);
    let deviation = leader_speed_mps - *low_pass_mps;
    let shrunk = deviation.signum() * (deviation.abs() - p.leader_deadband_mps).max(0.0);
    *low_pass_mps + shrunk
}

/// The reference law over a batch of vehicles ([`CarFollowingModel`]).
///
/// ```
/// use headway_sim::models::{BatchInputs, CarFollowingModel, cth::{Cth, CthParams}};
/// let mut m = Cth::new(CthParams::default()).unwrap();
/// let mut out = [1.0; 1];
/// let input = BatchInputs {
///     speed_mps: &[10.0], rel_speed_mps: &[0.0], gap_m: &[17.0], time_gap_s: &[1.5],
/// };
/// m.accelerations(&input, &mut out);
/// assert_eq!(out, [0.0]);
/// ```
#[derive(Debug, Clone)]
pub struct Cth {
    params: CthParams,
    /// Each batch position's previous command (0 before the first step).
    previous_mps2: Vec<f64>,
    /// Each batch position's leader-speed low-pass (`None` before its first step).
    leader_low_pass_mps: Vec<Option<f64>>,
}

impl Cth {
    /// A model with validated parameters.
    pub fn new(params: CthParams) -> anyhow::Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            previous_mps2: Vec::new(),
            leader_low_pass_mps: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &CthParams {
        &self.params
    }
}

impl CarFollowingModel for Cth {
    fn name(&self) -> &str {
        "cth"
    }

    fn accelerations(&mut self, input: &BatchInputs<'_>, out: &mut [f64]) {
        self.previous_mps2.resize(out.len(), 0.0);
        self.leader_low_pass_mps.resize(out.len(), None);
        for (i, a) in out.iter_mut().enumerate() {
            let v = input.speed_mps[i];
            let leader = v + input.rel_speed_mps[i];
            let low_pass = self.leader_low_pass_mps[i].get_or_insert(leader);
            let leader_read = leader_speed_prefilter(&self.params, low_pass, leader);
            let law = cth_accel(
                &self.params,
                v,
                leader_read - v,
                input.gap_m[i],
                input.time_gap_s[i],
            );
            let prev = self.previous_mps2[i];
            *a = lagged_command(prev, law, self.params.smoothing);
            self.previous_mps2[i] = *a;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characterize::{characterize, CharacterizeConfig};

    fn law(p: CthParams) -> impl Fn() -> anyhow::Result<Box<dyn CarFollowingModel>> + Sync {
        move || Ok(Box::new(Cth::new(p)?))
    }

    /// The reference law meets every bound of `docs/science.md` §9.7 on the
    /// full grid (the radar does not matter here: no run has the leader
    /// beyond 250 m while it counts).
    #[test]
    fn the_default_law_meets_every_bound() {
        let cfg = CharacterizeConfig::default();
        let c = characterize(&law(CthParams::default()), &cfg).unwrap();
        for check in c.checks.all() {
            assert!(
                check.holds,
                "{}: {} {:?}",
                check.what, check.measured, check.failures
            );
        }
    }

    /// Below the criterion `k_S T² + 2 k_V ≥ 2` the braking platoon grows
    /// its disturbance, and the characterisation says so; the margin's sign
    /// agrees at every T checked.
    #[test]
    fn a_law_below_the_string_criterion_is_reported_unstable() {
        let weak = CthParams {
            rel_speed_gain: 0.6,
            ..CthParams::default()
        };
        let mut cfg = CharacterizeConfig::quick();
        cfg.string.speeds_mps = vec![10.0];
        let c = characterize(&law(weak), &cfg).unwrap();
        assert!(!c.checks.string.holds);
        for row in &c.string {
            let margin = weak.string_stability_margin(row.time_gap_s);
            assert_eq!(
                row.stable,
                margin >= 0.0,
                "T {} s: margin {margin}",
                row.time_gap_s
            );
        }
    }

    /// With α < 1 the command moves a share α of the way from the previous
    /// one to the law's each step (from 0 at the start), per batch position.
    #[test]
    fn smoothing_is_a_first_order_lag_per_vehicle() {
        let p = CthParams {
            smoothing: 0.25,
            ..CthParams::default()
        };
        let mut m = Cth::new(p).unwrap();
        let (v, dv, s, t) = ([20.0, 10.0], [-1.0, 0.5], [30.0, 40.0], [1.0, 1.5]);
        let input = BatchInputs {
            speed_mps: &v,
            rel_speed_mps: &dv,
            gap_m: &s,
            time_gap_s: &t,
        };
        let law: Vec<f64> = (0..2)
            .map(|i| cth_accel(&p, v[i], dv[i], s[i], t[i]))
            .collect();
        let mut out = [0.0; 2];
        m.accelerations(&input, &mut out);
        for i in 0..2 {
            assert!((out[i] - 0.25 * law[i]).abs() < 1e-12);
        }
        let first = out;
        m.accelerations(&input, &mut out);
        for i in 0..2 {
            assert!((out[i] - (first[i] + 0.25 * (law[i] - first[i]))).abs() < 1e-12);
        }
        for bad in [0.0, -0.5, 1.5, f64::NAN] {
            let q = CthParams {
                smoothing: bad,
                ..CthParams::default()
            };
            assert!(Cth::new(q).is_err(), "smoothing {bad}");
        }
    }

    /// The closing gain acts only while closing in; the prefilter starts at
    /// each vehicle's leader, so the first command is the memoryless law's,
    /// and then smooths a small leader jump per vehicle.
    #[test]
    fn closing_gain_and_prefilter_act_where_they_should() {
        let base = CthParams::default();
        let closing = CthParams {
            closing_rel_speed_gain: Some(1.5),
            ..base
        };
        assert_eq!(
            cth_accel(&closing, 15.0, 0.5, 32.0, 2.0),
            cth_accel(&base, 15.0, 0.5, 32.0, 2.0)
        );
        let (slow, fast) = (
            cth_accel(&base, 15.0, -0.5, 32.0, 2.0),
            cth_accel(&closing, 15.0, -0.5, 32.0, 2.0),
        );
        assert!(
            (fast - slow + 0.5 * 0.5 / 2.0).abs() < 1e-12,
            "{fast} {slow}"
        );

        let p = CthParams {
            leader_filter_s: 1.0,
            leader_deadband_mps: 0.5,
            ..base
        };
        let mut m = Cth::new(p).unwrap();
        let mut out = [0.0; 2];
        let step = |m: &mut Cth, dv: [f64; 2], out: &mut [f64; 2]| {
            let input = BatchInputs {
                speed_mps: &[10.0, 20.0],
                rel_speed_mps: &dv,
                gap_m: &[17.0, 32.0],
                time_gap_s: &[1.5, 1.5],
            };
            m.accelerations(&input, out);
        };
        step(&mut m, [0.0, 1.0], &mut out);
        assert_eq!(out, [0.0, cth_accel(&base, 20.0, 1.0, 32.0, 1.5)]);
        // The first vehicle's leader jumps by 0.3 m/s, inside the dead band:
        // the law reads the low-pass, 0.03 m/s up; the second's holds.
        let second = out[1];
        step(&mut m, [0.3, 1.0], &mut out);
        assert!(
            (out[0] - cth_accel(&base, 10.0, 0.03, 17.0, 1.5)).abs() < 1e-12,
            "{}",
            out[0]
        );
        assert!((out[1] - second).abs() < 1e-12);
        for bad in [
            CthParams {
                closing_rel_speed_gain: Some(0.0),
                ..base
            },
            CthParams {
                leader_filter_s: -1.0,
                ..base
            },
            CthParams {
                leader_deadband_mps: f64::INFINITY,
                ..base
            },
        ] {
            assert!(Cth::new(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_law_brakes_hard_when_closing_fast_and_never_leaves_its_range() {
        let p = CthParams::default();
        assert_eq!(cth_accel(&p, 20.0, -15.0, 10.0, 1.0), -4.0);
        for v in [0.0, 10.0, 30.0] {
            for dv in [-20.0, 0.0, 20.0] {
                for s in [0.5, 30.0, 300.0] {
                    let a = cth_accel(&p, v, dv, s, 1.5);
                    assert!((-4.0..=2.0).contains(&a), "{v} {dv} {s}: {a}");
                }
            }
        }
    }
}
