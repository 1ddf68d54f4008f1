//! The reward of docs/science.md §2 (training only), one named function per term.
//!
//! `r = w1 f_TTC + w2 f_Eff + w3 f_Jerk + w4 f_Speed + w5 f_Fuel` while
//! `S > 0`, else `w6 · P_collision` (and the episode ends). All constants
//! live in [`RewardConfig`].

use serde::{Deserialize, Serialize};

use crate::fuel::vtcpfm::{fuel_rate, VtCpfmParams};

/// The exponent of the jerk term as the paper prints it (docs/science.md §2: ¼).
///
/// ```
/// assert_eq!(headway_sim::reward::PRINTED_JERK_EXPONENT, 0.25);
/// ```
pub const PRINTED_JERK_EXPONENT: f64 = 0.25;

/// Weights and constants of the reward (docs/science.md §2). `Default` is the paper's
/// set with one departure, the jerk term's exponent
/// ([`Self::jerk_exponent`]); [`RewardConfig::as_printed`] is the reward
/// exactly as printed.
///
/// ```
/// let c = headway_sim::reward::RewardConfig::default();
/// assert_eq!((c.collision_penalty, c.ttc_threshold_s, c.jerk_exponent), (-50.0, 4.0, 1.0));
/// assert_eq!(c.w_jerk, 1.0);
/// assert_eq!(headway_sim::reward::RewardConfig::as_printed().jerk_exponent, 0.25);
/// assert_eq!(headway_sim::reward::jerk_normaliser(&c), 60.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// w1, weight of f_TTC (1).
    pub w_ttc: f64,
    /// w2, weight of f_Eff (1).
    pub w_eff: f64,
    /// w3, weight of f_Jerk (1). Smoothness comes from the CAPS terms of
    /// the actor loss (`rl::td3::SmoothnessConfig`), not from a larger
    /// weight: 5 held the jerk down but the time gap stopped growing with T.
    pub w_jerk: f64,
    /// w4, weight of f_Speed (1).
    pub w_speed: f64,
    /// w5, weight of f_Fuel (1).
    pub w_fuel: f64,
    /// w6, weight of the collision penalty (1).
    pub w_collision: f64,
    /// P_collision (-50).
    pub collision_penalty: f64,
    /// TTC_th, s (4).
    pub ttc_threshold_s: f64,
    /// σ of the efficiency term (1).
    pub eff_sigma: f64,
    /// S0 of the efficiency term's `S* = S0 + vT`, m (2).
    pub eff_min_gap_m: f64,
    /// v_lim, m/s (25).
    pub speed_limit_mps: f64,
    /// Exponent of the jerk term: 1 [choice]; the paper prints ¼
    /// ([`PRINTED_JERK_EXPONENT`]). Under the ¼ power any jerk at all costs
    /// most of the penalty (|j| = 0.1 m/s³ already costs 0.20 of the 1.0 that
    /// |j| = 60 costs), so the term barely separates smooth control from
    /// chattering: trained with it, validation mean |jerk| climbed from
    /// 0.3 to 1.2-2.2 m/s³ within 450 episodes; with exponent 1 it stayed
    /// at 0.26 (policies/td3-i80/README.md).
    pub jerk_exponent: f64,
    /// a_min of the action range, m/s² (-4).
    pub accel_min_mps2: f64,
    /// a_max of the action range, m/s² (2).
    pub accel_max_mps2: f64,
    /// ΔT, s (0.1).
    pub dt_s: f64,
    /// Exponent of the fuel term (5).
    pub fuel_exponent: f64,
    /// The fuel model behind f_Fuel (docs/science.md §3).
    pub fuel: VtCpfmParams,
    /// Weight of a narrow core inside f_Eff \[choice] ([`f_eff_with_core`]):
    /// `(1 - w) f_Eff(σ) + w f_Eff(σ_core)`. 0 (absent from a config: 0) is
    /// the printed term. With σ = 1 alone the term is flat near S* (0.966 at
    /// 1.3·S*), so a 30 % gap error costs next to nothing.
    #[serde(default)]
    pub eff_core_weight: f64,
    /// σ_core of that core (absent from a config: 0.2).
    #[serde(default = "default_eff_core_sigma")]
    pub eff_core_sigma: f64,
    /// Weight of the gap-error-rate term f_Cth \[choice] ([`f_cth`]; absent
    /// from a config: 0, the printed reward has no such term).
    #[serde(default)]
    pub w_cth: f64,
    /// λ of f_Cth: the gap error `e = S − S*` should decay as `ė = −λ e`, 1/s
    /// (absent from a config: 0.2).
    #[serde(default = "default_cth_rate")]
    pub cth_rate_per_s: f64,
    /// f_Cth's desired rate is clipped to ± this, m/s (absent from a config: 5).
    #[serde(default = "default_cth_max_rate")]
    pub cth_max_rate_mps: f64,
    /// f_Cth's scale: a rate error of this costs `w_cth (1 − e^{−1/2})`, m/s
    /// (absent from a config: 1).
    #[serde(default = "default_cth_scale")]
    pub cth_scale_mps: f64,
    /// Weight of the log gap-error term f_Gap \[choice] ([`f_gap`]; absent
    /// from a config: 0, the printed reward has no such term).
    #[serde(default)]
    pub w_gap: f64,
    /// f_Gap reaches its floor −1 at `|ln(S/S*)| = gap_log_cap` (absent from
    /// a config: ln 10, i.e. S = 10·S* or S*/10).
    #[serde(default = "default_gap_log_cap")]
    pub gap_log_cap: f64,
}

fn default_eff_core_sigma() -> f64 {
    0.2
}

fn default_cth_rate() -> f64 {
    0.2
}

fn default_cth_max_rate() -> f64 {
    5.0
}

fn default_cth_scale() -> f64 {
    1.0
}

fn default_gap_log_cap() -> f64 {
    std::f64::consts::LN_10
}

impl RewardConfig {
    /// The reward exactly as the paper prints it (docs/science.md §2): weight 1 and
    /// the ¼ power on the jerk term.
    ///
    /// ```
    /// let p = headway_sim::reward::RewardConfig::as_printed();
    /// let d = headway_sim::reward::RewardConfig::default();
    /// assert_eq!(p, headway_sim::reward::RewardConfig { jerk_exponent: 0.25, ..d });
    /// ```
    pub fn as_printed() -> Self {
        Self {
            jerk_exponent: PRINTED_JERK_EXPONENT,
            ..Self::default()
        }
    }
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            w_ttc: 1.0,
            w_eff: 1.0,
            w_jerk: 1.0,
            w_speed: 1.0,
            w_fuel: 1.0,
            w_collision: 1.0,
            collision_penalty: -50.0,
            ttc_threshold_s: 4.0,
            eff_sigma: 1.0,
            eff_min_gap_m: 2.0,
            speed_limit_mps: 25.0,
            jerk_exponent: 1.0,
            accel_min_mps2: -4.0,
            accel_max_mps2: 2.0,
            dt_s: 0.1,
            fuel_exponent: 5.0,
            fuel: VtCpfmParams::default(),
            eff_core_weight: 0.0,
            eff_core_sigma: default_eff_core_sigma(),
            w_cth: 0.0,
            cth_rate_per_s: default_cth_rate(),
            cth_max_rate_mps: default_cth_max_rate(),
            cth_scale_mps: default_cth_scale(),
            w_gap: 0.0,
            gap_log_cap: default_gap_log_cap(),
        }
    }
}

/// Time to collision (docs/science.md §2): `S / (v - v_leader)` while closing in
/// (`v > v_leader`), else `+∞`.
///
/// ```
/// assert_eq!(headway_sim::reward::ttc(20.0, 15.0, 10.0), 4.0);
/// assert_eq!(headway_sim::reward::ttc(20.0, 10.0, 10.0), f64::INFINITY);
/// ```
pub fn ttc(gap_m: f64, speed_mps: f64, leader_speed_mps: f64) -> f64 {
    if speed_mps > leader_speed_mps {
        gap_m / (speed_mps - leader_speed_mps)
    } else {
        f64::INFINITY
    }
}

/// TTC term (docs/science.md §2): `(TTC/TTC_th)² - 1` if `0 ≤ TTC < TTC_th`, else 0.
///
/// ```
/// assert_eq!(headway_sim::reward::f_ttc(2.0, 4.0), -0.75);
/// assert_eq!(headway_sim::reward::f_ttc(f64::INFINITY, 4.0), 0.0);
/// ```
pub fn f_ttc(ttc_s: f64, threshold_s: f64) -> f64 {
    if (0.0..threshold_s).contains(&ttc_s) {
        let r = ttc_s / threshold_s;
        r * r - 1.0
    } else {
        0.0
    }
}

/// Efficiency term, closed form (docs/science.md §2 [fix]):
/// `exp(-(ln(S/S*))² / (2σ²))` with `S* = S0 + vT`. A gap `S ≤ 0` (the
/// collision branch of [`reward`]) gives 0.
///
/// ```
/// // At the desired gap S = S* = 2 + 10 * 1.5 = 17 m the term is 1.
/// assert_eq!(headway_sim::reward::f_eff(17.0, 10.0, 1.5, 2.0, 1.0), 1.0);
/// ```
pub fn f_eff(gap_m: f64, speed_mps: f64, time_gap_s: f64, min_gap_m: f64, sigma: f64) -> f64 {
    if gap_m <= 0.0 {
        return 0.0;
    }
    let s_star = min_gap_m + speed_mps * time_gap_s;
    let l = (gap_m / s_star).ln();
    (-(l * l) / (2.0 * sigma * sigma)).exp()
}

/// Efficiency term with a narrow core (docs/science.md §2, f_Eff \[choice]):
/// `(1 - w) f_Eff(σ) + w f_Eff(σ_core)` ([`f_eff`] twice); `w = 0` is the
/// printed term. The wide part keeps a gradient far from S*, the core makes
/// S* itself worth holding: with σ = 1 alone f_Eff is 0.966 at 1.3·S*.
///
/// ```
/// use headway_sim::reward::{f_eff, f_eff_with_core};
/// // S* = 2 + 10·1.5 = 17 m: 1 at S*, whatever the weight.
/// assert_eq!(f_eff_with_core(17.0, 10.0, 1.5, 2.0, 1.0, 0.2, 0.5), 1.0);
/// assert_eq!(f_eff_with_core(30.0, 10.0, 1.5, 2.0, 1.0, 0.2, 0.0), f_eff(30.0, 10.0, 1.5, 2.0, 1.0));
/// // At 1.3·S*: 0.5 · 0.966 + 0.5 · 0.423 (ln 1.3 = 0.262; e^{-0.262²/0.08} = 0.423).
/// let f = f_eff_with_core(1.3 * 17.0, 10.0, 1.5, 2.0, 1.0, 0.2, 0.5);
/// assert!((f - 0.6945).abs() < 1e-3, "{f}");
/// ```
pub fn f_eff_with_core(
    gap_m: f64,
    speed_mps: f64,
    time_gap_s: f64,
    min_gap_m: f64,
    sigma: f64,
    core_sigma: f64,
    core_weight: f64,
) -> f64 {
    let wide = f_eff(gap_m, speed_mps, time_gap_s, min_gap_m, sigma);
    if core_weight == 0.0 {
        return wide;
    }
    let core = f_eff(gap_m, speed_mps, time_gap_s, min_gap_m, core_sigma);
    (1.0 - core_weight) * wide + core_weight * core
}

/// Gap-error-rate term \[choice] (not in docs/science.md §2's printed
/// reward): with the gap error `e = S − S*` (`S* = S0 + vT`) after the step
/// and its rate `ė = Δv − T a` (`Δv` the new relative speed, `a` the
/// realised acceleration), `f_Cth = exp(−r²/2) − 1` with
/// `r = (ė − ė_d)/scale` and the desired rate `ė_d = clip(−λ e, −max, max)`:
/// 0 on the desired rate, bounded below by −1 like f_TTC and f_Jerk.
///
/// The printed reward scores where the gap is, not how it gets there. The
/// constant-time-gap law `a = (Δv + λ e)/T` makes e decay as `ė = −λ e`
/// (Rajamani, *Vehicle Dynamics and Control*, 2nd ed., §7.6), string
/// stable for every λ > 0 and T > 0; this term rewards that behaviour and
/// the other terms trade it off.
///
/// ```
/// use headway_sim::reward::f_cth;
/// // At S* = 2 + 20·1.5 = 32 m and the leader's speed, holding speed: no error.
/// assert_eq!(f_cth(32.0, 20.0, 20.0, 1.5, 0.0, 2.0, 0.2, 5.0, 1.0), 0.0);
/// // 100 m too far back at the leader's speed: desired rate −5 m/s (clipped), ė = 0.
/// let f = f_cth(132.0, 20.0, 20.0, 1.5, 0.0, 2.0, 0.2, 5.0, 1.0);
/// assert!((f - ((-12.5f64).exp() - 1.0)).abs() < 1e-15);
/// // Closing at 5 m/s there: no error.
/// assert_eq!(f_cth(132.0, 20.0, 15.0, 1.5, 0.0, 2.0, 0.2, 5.0, 1.0), 0.0);
/// ```
#[allow(clippy::too_many_arguments)]
pub fn f_cth(
    gap_m: f64,
    speed_mps: f64,
    leader_speed_mps: f64,
    time_gap_s: f64,
    accel_mps2: f64,
    min_gap_m: f64,
    rate_per_s: f64,
    max_rate_mps: f64,
    scale_mps: f64,
) -> f64 {
    let e = gap_m - (min_gap_m + speed_mps * time_gap_s);
    let rate = (leader_speed_mps - speed_mps) - time_gap_s * accel_mps2;
    let want = (-rate_per_s * e).clamp(-max_rate_mps, max_rate_mps);
    let r = (rate - want) / scale_mps;
    (-0.5 * r * r).exp() - 1.0
}

/// Log gap-error term \[choice] (not in docs/science.md §2's printed
/// reward): `f_Gap = −min(|ln(S/S*)| / cap, 1)` with `S* = S0 + vT`; a gap
/// `S ≤ 0` gives −1. f_Eff (σ = 1) is flat near S* and saturates far from
/// it (its slope in `l = ln(S/S*)` is `−l e^{−l²/2}`: 0.60 at 3·S*, 0.16
/// at 10·S*, 0.034 at 20·S*); this term's slope is `1/cap` everywhere up
/// to the cap, so falling back keeps costing more as far as the cap.
///
/// ```
/// use headway_sim::reward::f_gap;
/// let cap = std::f64::consts::LN_10;
/// // S* = 2 + 10·1.5 = 17 m.
/// assert_eq!(f_gap(17.0, 10.0, 1.5, 2.0, cap), 0.0);
/// // Twice S* and half S* cost the same: ln 2 / ln 10 = 0.30103.
/// assert!((f_gap(34.0, 10.0, 1.5, 2.0, cap) + 2f64.log10()).abs() < 1e-12);
/// assert!((f_gap(8.5, 10.0, 1.5, 2.0, cap) + 2f64.log10()).abs() < 1e-12);
/// // Beyond 10·S* the floor.
/// assert_eq!(f_gap(500.0, 10.0, 1.5, 2.0, cap), -1.0);
/// ```
pub fn f_gap(gap_m: f64, speed_mps: f64, time_gap_s: f64, min_gap_m: f64, cap: f64) -> f64 {
    if gap_m <= 0.0 {
        return -1.0;
    }
    let l = (gap_m / (min_gap_m + speed_mps * time_gap_s)).ln().abs();
    -(l / cap).min(1.0)
}

/// Jerk normaliser `(a_max - a_min)/ΔT` (docs/science.md §2; 60 m/s³ by default).
///
/// ```
/// assert_eq!(headway_sim::reward::jerk_normaliser(&Default::default()), 60.0);
/// ```
pub fn jerk_normaliser(cfg: &RewardConfig) -> f64 {
    (cfg.accel_max_mps2 - cfg.accel_min_mps2) / cfg.dt_s
}

/// Jerk term (docs/science.md §2): `-(|j| / normaliser)^exponent` with
/// `j = (a_t - a_{t-1})/ΔT`.
///
/// ```
/// // j = (1 - (-0.5)) / 0.1 = 15; (15/60)^(1/4) = 0.7071
/// let f = headway_sim::reward::f_jerk(1.0, -0.5, 0.1, 60.0, 0.25);
/// assert!((f + 0.5f64.sqrt()).abs() < 1e-12);
/// ```
pub fn f_jerk(
    accel_mps2: f64,
    prev_accel_mps2: f64,
    dt_s: f64,
    normaliser: f64,
    exponent: f64,
) -> f64 {
    let j = (accel_mps2 - prev_accel_mps2) / dt_s;
    -(j.abs() / normaliser).powf(exponent)
}

/// Speed term (docs/science.md §2): `-((v - v_lim)/v_lim)²` above v_lim, else 0.
///
/// ```
/// assert!((headway_sim::reward::f_speed(30.0, 25.0) + 0.04).abs() < 1e-15);
/// assert_eq!(headway_sim::reward::f_speed(20.0, 25.0), 0.0);
/// ```
pub fn f_speed(speed_mps: f64, limit_mps: f64) -> f64 {
    if speed_mps > limit_mps {
        let r = (speed_mps - limit_mps) / limit_mps;
        -(r * r)
    } else {
        0.0
    }
}

/// Base of the fuel term's logarithm, `m_base = v_lim/α0 + 1` (docs/science.md §2
/// [choice]; ≈ 73,315 with the defaults), so that f_Fuel ∈ [0, 1] up to v_lim.
///
/// ```
/// let m = headway_sim::reward::fuel_log_base(&Default::default());
/// assert!((m - 73_314.78).abs() < 0.01);
/// ```
pub fn fuel_log_base(cfg: &RewardConfig) -> f64 {
    cfg.speed_limit_mps / cfg.fuel.alpha0 + 1.0
}

/// Fuel term (docs/science.md §2): `(ln(v/r_fuel + 1) / ln m_base)^exponent`, with
/// `v/r_fuel` in metres per litre.
///
/// ```
/// // At rest: ln(1) = 0.
/// assert_eq!(headway_sim::reward::f_fuel(0.0, 3.41e-4, 73_314.78, 5.0), 0.0);
/// ```
pub fn f_fuel(speed_mps: f64, fuel_rate_l_per_s: f64, log_base: f64, exponent: f64) -> f64 {
    (((speed_mps / fuel_rate_l_per_s) + 1.0).ln() / log_base.ln()).powf(exponent)
}

/// The state a step's reward is computed from (docs/science.md §2): the new speed, the
/// realised acceleration and the previous one, the new gap and leader speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RewardInputs {
    /// Gap S after the step, m.
    pub gap_m: f64,
    /// Ego speed after the step, m/s.
    pub speed_mps: f64,
    /// Leader speed after the step, m/s.
    pub leader_speed_mps: f64,
    /// Desired time gap T, s.
    pub time_gap_s: f64,
    /// Realised acceleration of the step, m/s².
    pub accel_mps2: f64,
    /// Acceleration of the previous step, m/s² (the event's initial
    /// acceleration, 0 where the data has none, for the first step).
    pub prev_accel_mps2: f64,
}

/// Every term of one step's reward and the weighted total.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RewardTerms {
    /// TTC, s (`+∞` when not closing in).
    pub ttc_s: f64,
    /// f_TTC.
    pub f_ttc: f64,
    /// f_Eff.
    pub f_eff: f64,
    /// f_Jerk.
    pub f_jerk: f64,
    /// f_Speed.
    pub f_speed: f64,
    /// f_Fuel.
    pub f_fuel: f64,
    /// f_Cth (0 unless `w_cth` is set).
    pub f_cth: f64,
    /// f_Gap (0 unless `w_gap` is set).
    pub f_gap: f64,
    /// True when `S ≤ 0`: the total is `w6 · P_collision` and the episode ends.
    pub collision: bool,
    /// The reward r.
    pub total: f64,
}

/// The reward of one step (docs/science.md §2): the weighted sum of the terms while
/// `S > 0`, else `w6 · P_collision` (the terms are then reported as 0).
///
/// ```
/// use headway_sim::reward::{reward, RewardConfig, RewardInputs};
/// let s = RewardInputs { gap_m: -0.1, speed_mps: 10.0, leader_speed_mps: 5.0,
///     time_gap_s: 1.5, accel_mps2: 0.0, prev_accel_mps2: 0.0 };
/// let r = reward(&RewardConfig::default(), &s);
/// assert!(r.collision);
/// assert_eq!(r.total, -50.0);
/// ```
pub fn reward(cfg: &RewardConfig, s: &RewardInputs) -> RewardTerms {
    if s.gap_m <= 0.0 {
        return RewardTerms {
            ttc_s: 0.0,
            f_ttc: 0.0,
            f_eff: 0.0,
            f_jerk: 0.0,
            f_speed: 0.0,
            f_fuel: 0.0,
            f_cth: 0.0,
            f_gap: 0.0,
            collision: true,
            total: cfg.w_collision * cfg.collision_penalty,
        };
    }
    let ttc_s = ttc(s.gap_m, s.speed_mps, s.leader_speed_mps);
    let ft = f_ttc(ttc_s, cfg.ttc_threshold_s);
    let fe = f_eff_with_core(
        s.gap_m,
        s.speed_mps,
        s.time_gap_s,
        cfg.eff_min_gap_m,
        cfg.eff_sigma,
        cfg.eff_core_sigma,
        cfg.eff_core_weight,
    );
    let fj = f_jerk(
        s.accel_mps2,
        s.prev_accel_mps2,
        cfg.dt_s,
        jerk_normaliser(cfg),
        cfg.jerk_exponent,
    );
    let fs = f_speed(s.speed_mps, cfg.speed_limit_mps);
    let rate = fuel_rate(&cfg.fuel, s.speed_mps, s.accel_mps2);
    let ff = f_fuel(s.speed_mps, rate, fuel_log_base(cfg), cfg.fuel_exponent);
    let mut total =
        cfg.w_ttc * ft + cfg.w_eff * fe + cfg.w_jerk * fj + cfg.w_speed * fs + cfg.w_fuel * ff;
    // The terms off by default are computed and summed only when weighted,
    // so the default reward keeps its bits.
    let optional = |w: f64, term: &dyn Fn() -> f64| if w == 0.0 { 0.0 } else { term() };
    let fc = optional(cfg.w_cth, &|| {
        f_cth(
            s.gap_m,
            s.speed_mps,
            s.leader_speed_mps,
            s.time_gap_s,
            s.accel_mps2,
            cfg.eff_min_gap_m,
            cfg.cth_rate_per_s,
            cfg.cth_max_rate_mps,
            cfg.cth_scale_mps,
        )
    });
    let fg = optional(cfg.w_gap, &|| {
        f_gap(
            s.gap_m,
            s.speed_mps,
            s.time_gap_s,
            cfg.eff_min_gap_m,
            cfg.gap_log_cap,
        )
    });
    for (w, f) in [(cfg.w_cth, fc), (cfg.w_gap, fg)] {
        if w != 0.0 {
            total += w * f;
        }
    }
    RewardTerms {
        ttc_s,
        f_ttc: ft,
        f_eff: fe,
        f_jerk: fj,
        f_speed: fs,
        f_fuel: ff,
        f_cth: fc,
        f_gap: fg,
        collision: false,
        total,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ttc_by_hand() {
        // Closing in at 5 m/s with 20 m: 4 s; with 10 m: 2 s.
        assert_eq!(ttc(20.0, 15.0, 10.0), 4.0);
        assert_eq!(ttc(10.0, 15.0, 10.0), 2.0);
        assert_eq!(ttc(10.0, 9.0, 10.0), f64::INFINITY);
        // TTC = 4 is not below the threshold; 2 s gives (2/4)² - 1 = -0.75; 0 s gives -1.
        assert_eq!(f_ttc(4.0, 4.0), 0.0);
        assert_eq!(f_ttc(2.0, 4.0), -0.75);
        assert_eq!(f_ttc(0.0, 4.0), -1.0);
        assert_eq!(f_ttc(1.0, 4.0), 1.0 / 16.0 - 1.0);
    }

    #[test]
    fn efficiency_by_hand() {
        // v = 10, T = 1.5, S0 = 2: S* = 17.
        assert_eq!(f_eff(17.0, 10.0, 1.5, 2.0, 1.0), 1.0);
        // S = e S*: ln = 1, exp(-1/2) = 0.6065306597.
        let e = std::f64::consts::E;
        assert!((f_eff(17.0 * e, 10.0, 1.5, 2.0, 1.0) - 0.606_530_659_7).abs() < 1e-9);
        // Symmetric in ln: S = S*/e gives the same.
        assert!((f_eff(17.0 / e, 10.0, 1.5, 2.0, 1.0) - 0.606_530_659_7).abs() < 1e-9);
        // σ = 0.5, S = e S*: exp(-1/(2·0.25)) = exp(-2) = 0.1353352832.
        assert!((f_eff(17.0 * e, 10.0, 1.5, 2.0, 0.5) - 0.135_335_283_2).abs() < 1e-9);
        // It equals the corrected lognormal ratio pdf(S)/pdf(S*)·(S/S*)... at μ = ln S* + σ²:
        // pdf(S) S = exp(-(ln S - μ)²/2σ²)/(σ√(2π)); ratio to its value at S*.
        let (s, ss, sig) = (23.0_f64, 17.0_f64, 1.0_f64);
        let mu = ss.ln() + sig * sig;
        let pdf = |x: f64| {
            (-(x.ln() - mu).powi(2) / (2.0 * sig * sig)).exp()
                / (x * sig * (2.0 * std::f64::consts::PI).sqrt())
        };
        let ratio = pdf(s) / pdf(ss);
        assert!(
            (f_eff(s, 10.0, 1.5, 2.0, 1.0) - ratio).abs() < 1e-12,
            "{ratio}"
        );
        assert_eq!(f_eff(0.0, 10.0, 1.5, 2.0, 1.0), 0.0);
    }

    #[test]
    fn jerk_by_hand() {
        // j = (1 - (-0.5))/0.1 = 15 m/s³; (15/60)^(1/4) = 0.25^0.25 = 0.7071067812.
        assert!(
            (f_jerk(1.0, -0.5, 0.1, 60.0, 0.25) + std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12
        );
        // Full swing -4 -> 2: j = 60, term -1.
        assert_eq!(f_jerk(2.0, -4.0, 0.1, 60.0, 0.25), -1.0);
        assert_eq!(f_jerk(0.3, 0.3, 0.1, 60.0, 0.25), 0.0);
        // The exponent is configurable: exponent 1 gives -0.25.
        assert_eq!(f_jerk(1.0, -0.5, 0.1, 60.0, 1.0), -0.25);
    }

    #[test]
    fn speed_by_hand() {
        // ((30 - 25)/25)² = 0.2² = 0.04; ((37.5 - 25)/25)² = 0.25.
        assert!((f_speed(30.0, 25.0) + 0.04).abs() < 1e-15);
        assert_eq!(f_speed(37.5, 25.0), -0.25);
        assert_eq!(f_speed(25.0, 25.0), 0.0);
    }

    #[test]
    fn fuel_by_hand() {
        let cfg = RewardConfig::default();
        // m_base = 25 / 3.41e-4 + 1 = 73314.78299
        let mb = fuel_log_base(&cfg);
        assert!((mb - 73_314.782_99).abs() < 1e-4);
        // 25 m/s cruise: r = 1.2147745e-3 L/s (see fuel::vtcpfm), v/r = 20579.95 m/L,
        // ln(20580.95) = 9.932121, ln(73314.78) = 11.202518, ratio 0.886597, ^5 = 0.547812.
        let r = crate::fuel::vtcpfm::fuel_rate(&cfg.fuel, 25.0, 0.0);
        let f = f_fuel(25.0, r, mb, 5.0);
        assert!((f - 0.547_812_44).abs() < 1e-6, "{f}");
        // Idling at v_lim (r = α0) gives exactly 1.
        assert!((f_fuel(25.0, cfg.fuel.alpha0, mb, 5.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn weighted_total_and_collision_branch() {
        let cfg = RewardConfig::default();
        // S = 10, v = 15, vl = 10 (TTC 2 s), T = 1.5 (S* = 24.5), a = 0 after a = 0.
        let s = RewardInputs {
            gap_m: 10.0,
            speed_mps: 15.0,
            leader_speed_mps: 10.0,
            time_gap_s: 1.5,
            accel_mps2: 0.0,
            prev_accel_mps2: 0.0,
        };
        let r = reward(&cfg, &s);
        assert_eq!(r.f_ttc, -0.75);
        let l = (10.0f64 / 24.5).ln();
        assert!((r.f_eff - (-(l * l) / 2.0).exp()).abs() < 1e-12);
        assert_eq!((r.f_jerk, r.f_speed), (0.0, 0.0));
        assert!(r.f_fuel > 0.0 && r.f_fuel < 1.0);
        assert!((r.total - (r.f_ttc + r.f_eff + r.f_fuel)).abs() < 1e-12);
        // Weights apply.
        let w = RewardConfig {
            w_ttc: 2.0,
            w_fuel: 0.0,
            ..cfg
        };
        let r2 = reward(&w, &s);
        assert!((r2.total - (2.0 * r.f_ttc + r.f_eff)).abs() < 1e-12);
        // Collision: w6 · P.
        let c = reward(
            &RewardConfig {
                w_collision: 2.0,
                ..cfg
            },
            &RewardInputs { gap_m: 0.0, ..s },
        );
        assert!(c.collision);
        assert_eq!(c.total, -100.0);
    }

    #[test]
    fn efficiency_core_by_hand() {
        // S* = 17; S = 2 S*: l = ln 2 = 0.693147; wide (σ 1) e^{-l²/2} = 0.786450,
        // core (σ 0.2) e^{-l²/0.08} = e^{-6.005663} = 0.002465; w 0.5: 0.394457.
        let f = f_eff_with_core(34.0, 10.0, 1.5, 2.0, 1.0, 0.2, 0.5);
        assert!((f - 0.394_457).abs() < 1e-5, "{f}");
        // w = 1: the core alone.
        let c = f_eff_with_core(34.0, 10.0, 1.5, 2.0, 1.0, 0.2, 1.0);
        assert!((c - f_eff(34.0, 10.0, 1.5, 2.0, 0.2)).abs() < 1e-15);
        assert!((c - 0.002_465).abs() < 1e-5, "{c}");
    }

    #[test]
    fn gap_error_rate_by_hand() {
        // S* = 2 + 15·1.0 = 17; S = 27: e = 10, desired ė = -0.2·10 = -2 m/s.
        // Leader 14, ego 15, a = 0.5: ė = -1 - 0.5 = -1.5; r = 0.5/1;
        // f = e^{-0.125} - 1 = -0.117503.
        let f = f_cth(27.0, 15.0, 14.0, 1.0, 0.5, 2.0, 0.2, 5.0, 1.0);
        assert!((f + 0.117_503).abs() < 1e-6, "{f}");
        // Scale 0.5 doubles r: e^{-0.5} - 1.
        let f = f_cth(27.0, 15.0, 14.0, 1.0, 0.5, 2.0, 0.2, 5.0, 0.5);
        assert!((f - ((-0.5f64).exp() - 1.0)).abs() < 1e-12, "{f}");
        // Too close (S = 7, e = -10): it wants the gap to open at 2 m/s;
        // opening at 2 m/s (leader 17, ego 15, a = 0) costs nothing.
        assert_eq!(f_cth(7.0, 15.0, 17.0, 1.0, 0.0, 2.0, 0.2, 5.0, 1.0), 0.0);
        // Never below -1.
        assert!(f_cth(1e4, 30.0, 0.0, 2.0, 2.0, 2.0, 0.2, 5.0, 1.0) >= -1.0);
    }

    #[test]
    fn log_gap_error_by_hand() {
        let cap = std::f64::consts::LN_10;
        // S* = 2 + 20·2 = 42. S = 3 S*: -ln 3 / ln 10 = -0.477121.
        assert!((f_gap(126.0, 20.0, 2.0, 2.0, cap) + 0.477_121).abs() < 1e-6);
        // Monotone and not saturating before the cap: 5 S* costs more than 3 S*.
        assert!(f_gap(210.0, 20.0, 2.0, 2.0, cap) < f_gap(126.0, 20.0, 2.0, 2.0, cap));
        // Cap 1: -1 from S = e·S* on.
        assert_eq!(f_gap(42.0 * 3.0, 20.0, 2.0, 2.0, 1.0), -1.0);
        assert_eq!(f_gap(0.0, 20.0, 2.0, 2.0, cap), -1.0);
    }

    #[test]
    fn added_terms_are_off_by_default_and_weighted_when_on() {
        let s = RewardInputs {
            gap_m: 60.0,
            speed_mps: 15.0,
            leader_speed_mps: 15.0,
            time_gap_s: 1.5,
            accel_mps2: 0.2,
            prev_accel_mps2: 0.1,
        };
        let d = RewardConfig::default();
        let r = reward(&d, &s);
        assert_eq!((r.f_cth, r.f_gap), (0.0, 0.0));
        // The default total is the printed sum, to the bit.
        let printed = d.w_ttc * r.f_ttc
            + d.w_eff * f_eff(60.0, 15.0, 1.5, 2.0, 1.0)
            + d.w_jerk * r.f_jerk
            + d.w_speed * r.f_speed
            + d.w_fuel * r.f_fuel;
        assert_eq!(r.total.to_bits(), printed.to_bits());
        let on = RewardConfig {
            w_cth: 2.0,
            w_gap: 3.0,
            eff_core_weight: 0.5,
            ..d
        };
        let q = reward(&on, &s);
        let fc = f_cth(60.0, 15.0, 15.0, 1.5, 0.2, 2.0, 0.2, 5.0, 1.0);
        let fg = f_gap(60.0, 15.0, 1.5, 2.0, std::f64::consts::LN_10);
        let fe = f_eff_with_core(60.0, 15.0, 1.5, 2.0, 1.0, 0.2, 0.5);
        assert_eq!((q.f_cth, q.f_gap, q.f_eff), (fc, fg, fe));
        assert!(fc < 0.0 && fg < 0.0 && fe < r.f_eff);
        let want = q.f_ttc + fe + q.f_jerk + q.f_speed + q.f_fuel + 2.0 * fc + 3.0 * fg;
        assert!((q.total - want).abs() < 1e-12);
    }
}
