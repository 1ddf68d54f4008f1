//! The Q term of TD3's actor update over a block of batch rows (`docs/science.md` §2b
//! step 5): `π(s)`, `Q1(s, π(s))`, the gradient of `-Σ Q1 / batch` with
//! respect to each row's action, then the pass back through `π` into the
//! parameter gradient.
//!
//! Two stages, because the CAPS terms' gradients with respect to `π(s)`
//! ([`super::caps`]) join the Q term's between them. The same code runs on
//! either thread of an update: with `Td3Config::actor_half_batches` the
//! batch is two blocks, the second one on the worker ([`super::worker`])
//! when there is one.

use super::nn::{Mlp, MlpWork};

/// Work buffers of one block of rows, kept between the two stages.
///
/// ```
/// use headway_rl::{actor_rows::ActorRows, nn::{Head, Mlp}};
/// use rand::SeedableRng;
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let actor = Mlp::new(&[4, 8, 1], Head::Tanh, &mut rng).unwrap();
/// let q1 = Mlp::new(&[5, 8, 1], Head::Linear, &mut rng).unwrap();
/// let obs = [0.5f32, 0.0, 0.3, 0.75, 0.2, 0.1, 0.4, 0.75];
/// let mut rows = ActorRows::default();
/// let q_sum = rows.q_term(&actor, &q1, &obs, 2, 2);
/// let mut grad = vec![0.0; actor.params.len()];
/// rows.backward(&actor, &[], 0, &mut grad);
/// assert!(q_sum.is_finite() && grad.iter().any(|&g| g != 0.0));
/// ```
#[derive(Debug, Clone, Default)]
pub struct ActorRows {
    actor: MlpWork,
    q: MlpWork,
    x: Vec<f32>,
    d_out: Vec<f32>,
    rows: usize,
}

impl ActorRows {
    /// Stage 1 for the `rows` rows of `obs` (normalised states) of a batch
    /// of `batch`: `π(s)`, `Q1(s, π(s))` and `∂(-Σ Q1 / batch)/∂π(s)` per
    /// row (kept for [`Self::backward`]). Returns `Σ Q1` over these rows.
    pub fn q_term(&mut self, actor: &Mlp, q1: &Mlp, obs: &[f32], rows: usize, batch: usize) -> f32 {
        let n_obs = actor.n_in();
        let width = q1.n_in();
        let a = actor.forward(obs, rows, &mut self.actor);
        self.x.clear();
        for (s, &a) in obs.chunks_exact(n_obs).zip(a) {
            self.x.extend_from_slice(s);
            self.x.push(a);
        }
        let q_sum = q1.forward(&self.x, rows, &mut self.q).iter().sum::<f32>();
        self.d_out.clear();
        self.d_out.resize(rows, -1.0 / batch as f32);
        q1.backward(&self.d_out, rows, &mut self.q, None, true);
        self.d_out.clear();
        self.d_out.extend(
            self.q
                .input_grad
                .chunks_exact(width)
                .map(|row| row[width - 1]),
        );
        self.rows = rows;
        q_sum
    }

    /// `mean |Q1(s, π(s))|` over the rows of the last [`Self::q_term`].
    pub fn q_abs_mean(&self) -> f32 {
        let q = self.q.acts.last().map_or(&[][..], |a| &a[..]);
        q.iter().map(|x| x.abs()).sum::<f32>() / q.len().max(1) as f32
    }

    /// `π(s)` of the rows of the last [`Self::q_term`].
    pub fn actions(&self) -> &[f32] {
        self.actor.acts.last().map_or(&[], |a| &a[..])
    }

    /// Stage 2: add to each row's gradient with respect to `π(s)` the
    /// rows `first_row..` of each of `extra` in order (the CAPS terms'
    /// `d_pi`, over the whole batch), then accumulate the pass back
    /// through `π` into `grad` (added to, not overwritten).
    pub fn backward(
        &mut self,
        actor: &Mlp,
        extra: &[Vec<f32>],
        first_row: usize,
        grad: &mut [f32],
    ) {
        for d_pi in extra {
            debug_assert!(d_pi.len() >= first_row + self.rows, "d_pi rows");
            for (d, g) in self.d_out.iter_mut().zip(&d_pi[first_row..]) {
                *d += g;
            }
        }
        actor.backward(&self.d_out, self.rows, &mut self.actor, Some(grad), false);
    }
}
