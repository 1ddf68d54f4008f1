//! Adam (Kingma & Ba 2015), the optimiser of the TD3 reference (`docs/science.md` §2b).

use serde::{Deserialize, Serialize};

/// Adam's constants. `Default` is PyTorch's (and the TD3 reference's):
/// learning rate 3e-4, β1 = 0.9, β2 = 0.999, ε = 1e-8.
///
/// ```
/// let c = headway_rl::adam::AdamConfig::default();
/// assert_eq!((c.lr, c.beta1, c.beta2, c.eps), (3e-4, 0.9, 0.999, 1e-8));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay β1.
    pub beta1: f32,
    /// Second-moment decay β2.
    pub beta2: f32,
    /// ε added to the root of the second moment.
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Adam's state for one parameter vector: moments and step count.
///
/// ```
/// use headway_rl::adam::{Adam, AdamConfig};
/// let mut p = vec![1.0f32];
/// let mut opt = Adam::new(1);
/// // First step moves each parameter by lr against the sign of its gradient.
/// opt.step(&AdamConfig::default(), &mut p, &[5.0]);
/// assert!((p[0] - (1.0 - 3e-4)).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// First moment m.
    pub m: Vec<f32>,
    /// Second moment v.
    pub v: Vec<f32>,
    /// Steps taken t.
    pub t: u64,
}

impl Adam {
    /// Zero state for `n` parameters.
    pub fn new(n: usize) -> Self {
        Self {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// One Adam step (bias-corrected, as PyTorch):
    /// `m ← β1 m + (1-β1) g`, `v ← β2 v + (1-β2) g²`,
    /// `θ ← θ - lr · (m/(1-β1ᵗ)) / (√(v/(1-β2ᵗ)) + ε)`.
    pub fn step(&mut self, cfg: &AdamConfig, params: &mut [f32], grad: &[f32]) {
        assert!(
            params.len() == self.m.len() && grad.len() == self.m.len(),
            "adam shapes"
        );
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - cfg.beta1.powi(t);
        let bc2 = 1.0 - cfg.beta2.powi(t);
        let step = cfg.lr / bc1;
        let inv_sqrt_bc2 = 1.0 / bc2.sqrt();
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grad)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = cfg.beta1 * *m + (1.0 - cfg.beta1) * g;
            *v = cfg.beta2 * *v + (1.0 - cfg.beta2) * g * g;
            *p -= step * *m / (v.sqrt() * inv_sqrt_bc2 + cfg.eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_hand_computed_two_steps() {
        let cfg = AdamConfig {
            lr: 0.1,
            ..AdamConfig::default()
        };
        let mut p = vec![0.0f32];
        let mut a = Adam::new(1);
        a.step(&cfg, &mut p, &[2.0]);
        // m̂ = 2, v̂ = 4: step 0.1 · 2 / (2 + 1e-8) = 0.1.
        assert!((p[0] + 0.1).abs() < 1e-6);
        a.step(&cfg, &mut p, &[1.0]);
        // m = 0.9·0.2 + 0.1 = 0.28, m̂ = 0.28/0.19; v = 0.999·0.004 + 0.001 = 0.004996, v̂ = v/0.001999.
        let mh = 0.28f64 / 0.19;
        let vh = 0.004996f64 / (1.0 - 0.999f64 * 0.999);
        let expect = -0.1 - 0.1 * mh / (vh.sqrt() + 1e-8);
        assert!(
            (f64::from(p[0]) - expect).abs() < 1e-5,
            "{} vs {expect}",
            p[0]
        );
    }

    #[test]
    fn minimises_a_quadratic() {
        let cfg = AdamConfig {
            lr: 0.05,
            ..AdamConfig::default()
        };
        let mut p = vec![3.0f32, -2.0];
        let mut a = Adam::new(2);
        for _ in 0..2000 {
            let g = [2.0 * (p[0] - 1.0), 2.0 * (p[1] + 0.5)];
            a.step(&cfg, &mut p, &g);
        }
        assert!(
            (p[0] - 1.0).abs() < 1e-2 && (p[1] + 0.5).abs() < 1e-2,
            "{p:?}"
        );
    }
}
