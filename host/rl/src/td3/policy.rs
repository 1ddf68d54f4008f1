//! The exported policy ([`Policy`]): observation normalisation, the actor
//! MLP and the output map.

use anyhow::{ensure, Result};
use headway_sim::models::PolicyInfo;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::config::Td3Config;
use super::OBS_DIM;
use crate::nn::{Head, Mlp, MlpWork};

/// Observation normalisation `(s - offset) / scale` in float32, as the
/// policy and the environment's users see it (`docs/science.md` §2b).
///
/// ```
/// let x = headway_rl::td3::normalise_obs(&[0.0; 4], &[25.0, 10.0, 100.0, 2.0], &[25.0, -5.0, 50.0, 1.0]);
/// assert_eq!(x, [1.0, -0.5, 0.5, 0.5]);
/// ```
pub fn normalise_obs(
    offset: &[f32; OBS_DIM],
    scale: &[f32; OBS_DIM],
    obs: &[f64; OBS_DIM],
) -> [f32; OBS_DIM] {
    let mut o = [0.0; OBS_DIM];
    for i in 0..OBS_DIM {
        o[i] = (obs[i] as f32 - offset[i]) / scale[i];
    }
    o
}

/// The exported policy: observation normalisation, the actor MLP (tanh
/// head) and the output map `a = centre + half_range · tanh(z)`
/// (`-1 + 3 tanh z` on [-4, 2], `docs/science.md` §2b). This whole struct travels into
/// `actor.json` (and later ONNX and the blob).
///
/// ```
/// use headway_rl::td3::{Policy, Td3Config};
/// use rand::SeedableRng;
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
/// let p = Policy::new(&Td3Config::default(), &mut rng).unwrap();
/// assert_eq!(p.normalise(&[25.0, 10.0, 100.0, 2.0]), [1.0; 4]);
/// let a = p.act(&[10.0, 0.0, 20.0, 1.5]);
/// assert!((-4.0..=2.0).contains(&a));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    /// Subtracted from `(v, Δv, S, T)` before scaling.
    pub obs_offset: [f32; OBS_DIM],
    /// Divides `(v, Δv, S, T)` after the offset.
    pub obs_scale: [f32; OBS_DIM],
    /// Centre of the action range, m/s² (-1).
    pub action_centre: f32,
    /// Half of the action range, m/s² (3).
    pub action_half_range: f32,
    /// The MLP from normalised state to `tanh z ∈ [-1, 1]`.
    pub net: Mlp,
}

impl Policy {
    /// A freshly initialised policy for `cfg`.
    pub fn new(cfg: &Td3Config, rng: &mut impl Rng) -> Result<Self> {
        let mut sizes = vec![OBS_DIM];
        sizes.extend(&cfg.actor_hidden);
        sizes.push(1);
        let r = &cfg.env.reward;
        Ok(Self {
            obs_offset: cfg.obs_offset,
            obs_scale: cfg.obs_scale,
            action_centre: (0.5 * (r.accel_max_mps2 + r.accel_min_mps2)) as f32,
            action_half_range: (0.5 * (r.accel_max_mps2 - r.accel_min_mps2)) as f32,
            net: Mlp::new(&sizes, Head::Tanh, rng)?,
        })
    }

    /// Observation normalisation `(s - offset) / scale` (`docs/science.md` §2b).
    pub fn normalise(&self, obs: &[f64; OBS_DIM]) -> [f32; OBS_DIM] {
        normalise_obs(&self.obs_offset, &self.obs_scale, obs)
    }

    /// Output map `a = centre + half_range · ã` from `ã ∈ [-1, 1]` (`docs/science.md` §2b).
    pub fn to_accel(&self, a_norm: f32) -> f64 {
        f64::from(self.action_centre + self.action_half_range * a_norm)
    }

    /// The normalisation and output map, for the behaviour prior.
    pub fn units(&self) -> crate::reference::Units {
        crate::reference::Units {
            obs_offset: self.obs_offset,
            obs_scale: self.obs_scale,
            action_centre: self.action_centre,
            action_half_range: self.action_half_range,
        }
    }

    /// Inverse of [`Self::to_accel`].
    pub fn to_norm(&self, accel_mps2: f64) -> f32 {
        (accel_mps2 as f32 - self.action_centre) / self.action_half_range
    }

    /// The deterministic action for one state, m/s².
    pub fn act(&self, obs: &[f64; OBS_DIM]) -> f64 {
        let mut w = MlpWork::default();
        self.act_with(obs, &mut w)
    }

    /// [`Self::act`] reusing `work`.
    pub fn act_with(&self, obs: &[f64; OBS_DIM], work: &mut MlpWork) -> f64 {
        let x = self.normalise(obs);
        let y = self.net.forward(&x, 1, work)[0];
        self.to_accel(y)
    }

    /// The policy's provenance in evaluation outputs: kind `td3`, the
    /// file it came from (if any), its sizes, normalisation and output map.
    ///
    /// ```
    /// use headway_rl::td3::{Policy, Td3Config};
    /// use rand::SeedableRng;
    /// let p = Policy::new(&Td3Config::default(), &mut rand_chacha::ChaCha8Rng::seed_from_u64(1)).unwrap();
    /// let info = p.info(None);
    /// assert_eq!((info.kind.as_str(), info.detail["sizes"][1].as_u64()), ("td3", Some(64)));
    /// ```
    pub fn info(&self, path: Option<String>) -> PolicyInfo {
        PolicyInfo {
            kind: "td3".into(),
            path,
            detail: serde_json::json!({
                "sizes": self.net.sizes,
                "obs_offset": self.obs_offset,
                "obs_scale": self.obs_scale,
                "action_centre": self.action_centre,
                "action_half_range": self.action_half_range,
            }),
        }
    }

    /// Check a loaded policy.
    pub fn validate(&self) -> Result<()> {
        self.net.validate()?;
        ensure!(
            self.net.n_in() == OBS_DIM && self.net.n_out() == 1,
            "policy must map 4 inputs to 1 output, has sizes {:?}",
            self.net.sizes
        );
        ensure!(self.net.head == Head::Tanh, "policy head must be tanh");
        ensure!(
            self.obs_scale.iter().all(|s| *s > 0.0 && s.is_finite()),
            "obs_scale must be positive"
        );
        ensure!(
            self.action_half_range > 0.0,
            "action_half_range must be positive"
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn policy_output_map_covers_the_range() {
        let p = Policy::new(&Td3Config::default(), &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert_eq!(p.to_accel(1.0), 2.0);
        assert_eq!(p.to_accel(-1.0), -4.0);
        assert_eq!(p.to_norm(-1.0), 0.0);
    }
}
