//! The behaviour-prior term of TD3's actor loss \[choice] (`docs/science.md`
//! §2c): the actor is pulled toward the constant-time-gap reference law
//! ([`headway_sim::models::cth`]) as TD3+BC pulls it toward a dataset's
//! actions (Fujimoto and Gu 2021, "A minimalist approach to offline
//! reinforcement learning"):
//!
//! ```text
//! L = −mean Q1(s, π(s)) + w · mean|Q1(s, π(s))| · mean (π(s) − ã_ref(s))²
//! ```
//!
//! with `ã_ref` the law's acceleration in the actor's normalised action
//! units and `mean|Q1|` held constant (no gradient). Scaling by `mean|Q1|`
//! is TD3+BC's normalisation: the balance of the two terms does not drift
//! as the critic's values grow, and `w = 1/α` (TD3+BC's `α = 2.5` is
//! `w = 0.4`). The critic still decides where the actor departs from the
//! law; the law supplies what the reward alone did not teach over 15
//! trainings (`docs/decisions/0006-recipe-trials.md`): a gap that settles
//! at S*, a far leader closed in on, string stability.

use headway_sim::models::cth::{cth_accel, CthParams};
use serde::{Deserialize, Serialize};

use super::td3::OBS_DIM;

/// The behaviour prior \[choice]. `Default`: off (`weight = 0`), the law of
/// [`CthParams::default`].
///
/// ```
/// let c = headway_rl::reference::ReferenceConfig::default();
/// assert!(!c.enabled());
/// assert_eq!(c.law, headway_sim::models::cth::CthParams::default());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceConfig {
    /// w, the weight of the prior relative to the Q term (module docs; 0: off).
    pub weight: f32,
    /// The reference law.
    pub law: CthParams,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            weight: 0.0,
            law: CthParams::default(),
        }
    }
}

impl ReferenceConfig {
    /// Whether the term is on.
    ///
    /// ```
    /// let c = headway_rl::reference::ReferenceConfig { weight: 0.4, ..Default::default() };
    /// assert!(c.enabled());
    /// ```
    pub fn enabled(&self) -> bool {
        self.weight != 0.0
    }
}

/// How the actor's inputs and output map to physical units: the
/// normalisation and output map of [`crate::td3::Policy`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    /// Subtracted from `(v, Δv, S, T)` before scaling.
    pub obs_offset: [f32; OBS_DIM],
    /// Divides `(v, Δv, S, T)` after the offset.
    pub obs_scale: [f32; OBS_DIM],
    /// Centre of the action range, m/s².
    pub action_centre: f32,
    /// Half of the action range, m/s².
    pub action_half_range: f32,
}

/// The reference law's action for each row of `obs` (normalised states, as
/// the actor sees them), in normalised action units, written to `out`.
///
/// ```
/// use headway_rl::reference::{reference_actions, Units};
/// use headway_sim::models::cth::CthParams;
/// let u = Units { obs_offset: [0.0; 4], obs_scale: [25.0, 10.0, 100.0, 2.0], action_centre: -1.0, action_half_range: 3.0 };
/// // v = 10 m/s, Δv = 0, S = 17 m = S* at T = 1.5 s: a = 0, i.e. 1/3 in normalised units.
/// let mut out = Vec::new();
/// reference_actions(&CthParams::default(), &u, &[0.4, 0.0, 0.17, 0.75], &mut out);
/// assert!((out[0] - 1.0 / 3.0).abs() < 1e-5);
/// ```
pub fn reference_actions(law: &CthParams, units: &Units, obs: &[f32], out: &mut Vec<f32>) {
    out.clear();
    for row in obs.chunks_exact(OBS_DIM) {
        let x = |i: usize| f64::from(row[i] * units.obs_scale[i] + units.obs_offset[i]);
        let a = cth_accel(law, x(0), x(1), x(2), x(3)) as f32;
        out.push((a - units.action_centre) / units.action_half_range);
    }
}

/// The prior's value `w · m · mean (π − ã_ref)²` and its gradient with
/// respect to each row's `π(s)` (added to the Q term's, as the CAPS terms'
/// are), for a batch of `a_pi.len()` rows, with `m = mean|Q1(s, π(s))|`.
///
/// ```
/// use headway_rl::reference::prior_term;
/// let (value, d_pi) = prior_term(0.5, 2.0, &[0.5, 0.0], &[0.0, 0.0]);
/// assert!((value - 0.5 * 2.0 * 0.125).abs() < 1e-7);
/// assert_eq!(d_pi, vec![0.5 * 2.0 * 2.0 * 0.5 / 2.0, 0.0]);
/// ```
pub fn prior_term(weight: f32, q_abs_mean: f32, a_pi: &[f32], a_ref: &[f32]) -> (f32, Vec<f32>) {
    let b = a_pi.len() as f32;
    let k = weight * q_abs_mean;
    let mut value = 0.0;
    let d_pi = a_pi
        .iter()
        .zip(a_ref)
        .map(|(&a, &r)| {
            let d = a - r;
            value += k * d * d / b;
            2.0 * k * d / b
        })
        .collect();
    (value, d_pi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prior_gradient_matches_finite_differences() {
        let (a_ref, q) = ([0.2f32, -0.4, 0.9], 3.0);
        let a = [0.1f32, 0.3, -0.2];
        let (_, d) = prior_term(0.4, q, &a, &a_ref);
        for i in 0..3 {
            let h = 1e-3;
            let mut up = a;
            up[i] += h;
            let mut down = a;
            down[i] -= h;
            let fd = (prior_term(0.4, q, &up, &a_ref).0 - prior_term(0.4, q, &down, &a_ref).0)
                / (2.0 * h);
            assert!((fd - d[i]).abs() < 1e-3, "row {i}: {fd} against {}", d[i]);
        }
    }

    #[test]
    fn the_reference_action_is_the_law_in_normalised_units() {
        let u = Units {
            obs_offset: [0.0; 4],
            obs_scale: [25.0, 10.0, 100.0, 2.0],
            action_centre: -1.0,
            action_half_range: 3.0,
        };
        let law = CthParams::default();
        let mut out = Vec::new();
        // 20 m/s, closing at 2 m/s, 30 m back, T = 1 s.
        reference_actions(&law, &u, &[0.8, -0.2, 0.3, 0.5], &mut out);
        let a = cth_accel(&law, 20.0, -2.0, 30.0, 1.0) as f32;
        assert!((out[0] * 3.0 - 1.0 - a).abs() < 1e-5);
    }
}
