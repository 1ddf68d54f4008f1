//! The TD3 learner ([`Td3`]): the update, exploration and training episodes.

use anyhow::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::config::Td3Config;
use super::policy::Policy;
use super::replay::{Batch, ReplayBuffer};
use super::second_thread::{LocalWork, SecondThread};
use super::OBS_DIM;
use crate::actor_rows::ActorRows;
use crate::adam::Adam;
use crate::caps::perturbed_states;
use crate::critic::Critic;
use crate::env::{CarFollowingEnv, EpisodeStats, Obs};
use crate::nn::{Mlp, MlpWork};
use crate::reference::{prior_term, reference_actions};
use crate::worker::{start_worker, UpdateWorker};

/// Multiply-adds of the actor at one batch from which half the rows of
/// `π'(s')` go to the update's second thread: below it (the 64-64 actor
/// at batch 256 has 1.1 M) the round trip costs about what the half
/// saves (measured with the 256-256 actor, 17 M: `docs/benchmarks.md`,
/// "TD3 update").
pub const ROW_SPLIT_MIN_MACS: usize = 1 << 22;

/// Losses of one [`Td3::update`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Losses {
    /// MSE of Q1.
    pub q1: f32,
    /// MSE of Q2.
    pub q2: f32,
    /// `-mean Q1(s, π(s))` when the actor was updated.
    pub actor: Option<f32>,
    /// The CAPS terms `λ_T mean|π(s) - π(s')| + λ_S mean|π(s) - π(s̃)|`
    /// when the actor was updated ([`SmoothnessConfig`](crate::caps::SmoothnessConfig)).
    pub smoothness: Option<f32>,
    /// The behaviour prior `w · mean|Q1| · mean (π(s) − ã_ref(s))²` when
    /// the actor was updated ([`ReferenceConfig`](crate::reference::ReferenceConfig)).
    pub reference: Option<f32>,
}

/// Scratch buffers of an update and of exploration (never serialised).
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    batch: Batch,
    /// `π'(s')`, then `a'` with the smoothing noise.
    next_actions: Vec<f32>,
    /// The critics' input rows `(s', a')`.
    next_state_actions: Vec<f32>,
    /// The critics' input rows `(s, a)`.
    state_actions: Vec<f32>,
    /// `y`.
    q_target: Vec<f32>,
    /// `s̃` of the CAPS spatial term.
    perturbed_obs: Vec<f32>,
    /// The actor's Q term over its (first) row block.
    actor_rows: ActorRows,
    actor_grad: Vec<f32>,
    /// The second row block's actor gradient (`actor_half_batches`).
    second_actor_grad: Vec<f32>,
    actor_target_work: MlpWork,
    explore_work: MlpWork,
    /// The buffers of [`SecondThread::Local`].
    local: LocalWork,
    /// `ã_ref(s)` of the behaviour prior.
    reference_out: Vec<f32>,
}

/// The TD3 learner: actor, twin critics, their targets and optimisers, the
/// replay buffer and the random streams.
#[derive(Debug)]
pub struct Td3 {
    /// Hyperparameters.
    pub cfg: Td3Config,
    /// The policy π.
    pub actor: Policy,
    /// Target policy π'.
    pub actor_target: Mlp,
    /// Critic Q1 with its target and Adam (input: normalised state and
    /// normalised action).
    pub q1: Critic,
    /// Critic Q2 with its target and Adam (a placeholder while Q2 is on its
    /// thread, inside [`Td3::with_parallel_critics`]).
    pub q2: Critic,
    /// Adam of π.
    pub actor_opt: Adam,
    /// Replay buffer.
    pub buffer: ReplayBuffer,
    /// Critic updates done.
    pub updates: u64,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Agent stream: weights, noise, replay sampling, warm-up actions.
    pub(super) rng: ChaCha8Rng,
    /// Environment stream: which event and which T.
    pub(super) env_rng: ChaCha8Rng,
    pub(super) scratch: Scratch,
    /// Q2's thread, inside [`Td3::with_parallel_critics`].
    pub(super) worker: Option<UpdateWorker>,
}

/// What [`Td3::run_episode`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLog {
    /// Episode number (1-based).
    pub episode: u64,
    /// Environment steps after the episode.
    pub env_steps: u64,
    /// Event index drawn.
    pub event: usize,
    /// T drawn, s.
    pub time_gap_s: f64,
    /// Per-term sums.
    pub stats: EpisodeStats,
    /// Mean of (Q1 + Q2)/2 MSE over the episode's updates (NaN when none).
    pub critic_loss: f64,
    /// Mean actor loss over the episode's actor updates (NaN when none).
    pub actor_loss: f64,
}

impl Td3 {
    /// A fresh learner; weights drawn from `cfg.seed` (stream 0), the
    /// environment's draws from stream 1.
    ///
    /// ```
    /// let cfg = headway_rl::td3::Td3Config { actor_hidden: vec![8], critic_hidden: vec![8], ..Default::default() };
    /// let t = headway_rl::td3::Td3::new(cfg).unwrap();
    /// assert_eq!(t.q1.net.sizes, vec![5, 8, 1]);
    /// ```
    pub fn new(cfg: Td3Config) -> Result<Self> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut env_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        env_rng.set_stream(1);
        let actor = Policy::new(&cfg, &mut rng)?;
        let mut qs = vec![OBS_DIM + 1];
        qs.extend(&cfg.critic_hidden);
        qs.push(1);
        let q1 = Critic::new(&qs, &mut rng)?;
        let q2 = Critic::new(&qs, &mut rng)?;
        Ok(Self {
            actor_target: actor.net.clone(),
            actor_opt: Adam::new(actor.net.params.len()),
            buffer: ReplayBuffer::new(cfg.buffer_size),
            actor,
            q1,
            q2,
            updates: 0,
            env_steps: 0,
            episodes: 0,
            rng,
            env_rng,
            scratch: Scratch::default(),
            worker: None,
            cfg,
        })
    }

    /// The action to take in `obs` while training: uniform over the range
    /// during the warm-up, else `π(s) + N(0, σ_explore)` clipped to the
    /// range. Returns `(accel m/s², normalised action stored in the buffer)`.
    pub fn explore(&mut self, obs: &Obs) -> (f64, f32) {
        if self.env_steps < self.cfg.learning_starts {
            let a: f32 = self.rng.random_range(-1.0..=1.0);
            return (self.actor.to_accel(a), a);
        }
        let x = self.actor.normalise(&obs.to_array());
        let y = self
            .actor
            .net
            .forward(&x, 1, &mut self.scratch.explore_work)[0];
        let eps: f32 = self.rng.sample(StandardNormal);
        let a = (y + eps * self.cfg.exploration_noise_mps2 / self.actor.action_half_range)
            .clamp(-1.0, 1.0);
        (self.actor.to_accel(a), a)
    }

    /// One TD3 update on a batch from the replay buffer: the steps of the
    /// module docs, numbered alike, as in CleanRL's `td3_continuous_action.py`.
    /// Q2's share and the CAPS terms go to the second thread (the worker
    /// inside [`Td3::with_parallel_critics`], else this thread).
    ///
    /// # Panics
    /// When the replay buffer is empty.
    pub fn update(&mut self) -> Losses {
        let Self {
            cfg,
            actor,
            actor_target,
            q1,
            q2,
            actor_opt,
            buffer,
            updates,
            rng,
            scratch,
            worker,
            ..
        } = self;
        let Scratch {
            batch,
            next_actions,
            next_state_actions,
            state_actions,
            q_target,
            perturbed_obs,
            actor_rows,
            actor_grad,
            second_actor_grad,
            actor_target_work,
            local,
            reference_out,
            ..
        } = scratch;
        let mut second = SecondThread::new(worker.as_mut(), q2, cfg.critic_adam, local);
        let batch_size = cfg.batch_size;
        // `%` rather than `is_multiple_of`: the workspace's rust-version is 1.85.
        #[allow(clippy::manual_is_multiple_of)]
        let actor_turn = (*updates + 1) % cfg.policy_delay == 0;
        let caps = actor_turn && cfg.smoothness.enabled();

        // 1. Sample a batch (s, a, r, s', done).
        buffer.sample(batch_size, &actor.obs_offset, &actor.obs_scale, rng, batch);

        // 2. Target policy smoothing: a' = clip(π'(s') + clip(ε, -c, c), -1, 1).
        let policy_noise = cfg.policy_noise_mps2 / actor.action_half_range;
        let noise_clip = cfg.noise_clip_mps2 / actor.action_half_range;
        second.target_actions(
            actor_target,
            &batch.next_obs,
            batch_size,
            actor_target_work,
            next_actions,
        );
        for next_action in next_actions.iter_mut() {
            let noise: f32 = rng.sample(StandardNormal);
            let clipped_noise = (noise * policy_noise).clamp(-noise_clip, noise_clip);
            *next_action = (*next_action + clipped_noise).clamp(-1.0, 1.0);
        }
        state_action_rows(&batch.next_obs, next_actions, next_state_actions);
        // The CAPS terms' perturbed states s̃ of step 5, drawn here: the
        // second thread starts on the CAPS terms with step 3.
        if caps {
            perturbed_states(&cfg.smoothness, &batch.obs, rng, perturbed_obs);
        }

        // 3. Clipped double-Q target: y = r + γ (1 - done) min(Q1'(s', a'), Q2'(s', a')).
        second.send_target_q2(next_state_actions, batch_size);
        if caps {
            second.send_caps(&actor.net, &cfg.smoothness, batch, perturbed_obs);
        }
        let target_q1 = q1.target_values(next_state_actions, batch_size);
        let target_q2 = second.target_q2();
        q_target.clear();
        for (((reward, not_done), target_q1), target_q2) in batch
            .rewards
            .iter()
            .zip(&batch.not_dones)
            .zip(target_q1)
            .zip(target_q2)
        {
            q_target.push(reward + cfg.gamma * not_done * target_q1.min(*target_q2));
        }

        // 4. Critic step: Q1 and Q2 regress on y (MSE, Adam).
        state_action_rows(&batch.obs, &batch.actions, state_actions);
        second.send_q2_regression(state_actions, q_target, batch_size);
        let q1_loss = q1.regress(&cfg.critic_adam, state_actions, q_target, batch_size);
        *updates += 1;

        let (mut actor_loss, mut smoothness, mut reference) = (None, None, None);
        if actor_turn {
            // 5. Delayed policy update: the actor descends
            // -mean Q1(s, π(s)) + the CAPS terms, the Q term over one
            // block of rows, or two with `actor_half_batches`.
            let first_rows = if cfg.actor_half_batches {
                batch_size / 2
            } else {
                batch_size
            };
            let (first_obs, second_obs) = batch.obs.split_at(first_rows * OBS_DIM);
            if cfg.actor_half_batches {
                let rows = batch_size - first_rows;
                second.send_actor_rows(
                    &actor.net, &q1.net, second_obs, first_rows, rows, batch_size, caps,
                );
            }
            let mut q1_sum =
                actor_rows.q_term(&actor.net, &q1.net, first_obs, first_rows, batch_size);
            let mut d_pi = if caps {
                let terms = second.caps(
                    &actor.net,
                    &cfg.smoothness,
                    batch,
                    perturbed_obs,
                    actor_rows.actions(),
                );
                smoothness = Some(terms.value);
                *actor_grad = terms.grad;
                terms.d_pi
            } else {
                actor_grad.clear();
                actor_grad.resize(actor.net.params.len(), 0.0);
                Vec::new()
            };
            if cfg.reference.enabled() {
                // The prior over the whole batch (config: no half batches).
                let units = actor.units();
                reference_actions(&cfg.reference.law, &units, &batch.obs, reference_out);
                let (value, d_ref) = prior_term(
                    cfg.reference.weight,
                    actor_rows.q_abs_mean(),
                    actor_rows.actions(),
                    reference_out,
                );
                reference = Some(value);
                d_pi.push(d_ref);
            }
            actor_rows.backward(&actor.net, &d_pi, 0, actor_grad);
            if cfg.actor_half_batches {
                q1_sum += second.actor_rows(&actor.net, &d_pi, second_actor_grad);
                for (grad, second_grad) in actor_grad.iter_mut().zip(second_actor_grad.iter()) {
                    *grad += second_grad;
                }
            }
            actor_loss = Some(-q1_sum / batch_size as f32);
            actor_opt.step(&cfg.actor_adam, &mut actor.net.params, actor_grad);

            // 6. Soft target updates: θ' ← τθ + (1 - τ)θ'.
            actor_target.soft_update_from(&actor.net, cfg.tau);
            q1.soft_update(cfg.tau);
            second.soft_update(cfg.tau, actor_target);
        }
        Losses {
            q1: q1_loss,
            q2: second.q2_loss(),
            actor: actor_loss,
            smoothness,
            reference,
        }
    }

    /// Run `f` with Q2 on a second thread when `cfg.parallel_critics` (else
    /// on this one): every [`Td3::update`] inside hands Q2's half of the
    /// update to that thread ([`crate::worker`]). The weights are the same
    /// bits either way. While `f` runs, `self.q2` is a placeholder (and the
    /// worker holds copies of π', so `f` changes the networks only through
    /// [`Td3::update`]); if `f` panics, Q2 comes back from the worker
    /// before the panic goes on.
    ///
    /// ```
    /// let cfg = headway_rl::td3::Td3Config { actor_hidden: vec![8], critic_hidden: vec![8], learning_starts: 0, ..Default::default() };
    /// let mut t = headway_rl::td3::Td3::new(cfg).unwrap();
    /// let o = headway_rl::env::Obs { speed_mps: 10.0, rel_speed_mps: 0.0, gap_m: 20.0, time_gap_s: 1.5 };
    /// t.buffer.push(&o, 0.0, 1.0, &o, false);
    /// let mut serial = headway_rl::td3::Td3::new(t.cfg.clone()).unwrap();
    /// serial.buffer.push(&o, 0.0, 1.0, &o, false);
    /// let l = t.with_parallel_critics(|t| t.update());
    /// assert_eq!(l, serial.update());
    /// assert_eq!(t.q2.net, serial.q2.net);
    /// ```
    pub fn with_parallel_critics<R>(&mut self, f: impl FnOnce(&mut Self) -> R) -> R {
        if !self.cfg.parallel_critics || self.worker.is_some() {
            return f(self);
        }
        let mut w = start_worker(&mut self.q2, self.cfg.critic_adam);
        if self.splits_actor_rows() {
            w.send_actor_target(&self.actor_target);
        }
        self.worker = Some(w);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(self)));
        if let Some(w) = self.worker.take() {
            self.q2 = w.finish();
        }
        r.unwrap_or_else(|p| std::panic::resume_unwind(p))
    }

    /// Whether `π'(s')` runs in two row blocks, the second on the worker
    /// (decided when the worker starts): when the actor's products at one
    /// batch reach [`ROW_SPLIT_MIN_MACS`].
    /// The values are the same either way; only the time differs.
    pub(super) fn splits_actor_rows(&self) -> bool {
        let sizes = &self.actor_target.sizes;
        let macs: usize = sizes.windows(2).map(|w| w[0] * w[1]).sum();
        self.cfg.batch_size * macs >= ROW_SPLIT_MIN_MACS
    }

    /// Run one training episode on `env`: draw an event and T, act, store
    /// transitions, update after the warm-up (Q2 on a second thread when
    /// `cfg.parallel_critics`).
    pub fn run_episode(&mut self, env: &mut CarFollowingEnv) -> EpisodeLog {
        self.with_parallel_critics(|t| t.episode(env))
    }

    /// [`Td3::run_episode`] on whichever thread Q2 is.
    fn episode(&mut self, env: &mut CarFollowingEnv) -> EpisodeLog {
        let mut obs = env.reset_episode(&self.cfg.leader_noise, &mut self.env_rng);
        let t_gap = obs.time_gap_s;
        let mut stats = EpisodeStats::new();
        let (mut closs, mut nc, mut aloss, mut na) = (0.0f64, 0u64, 0.0f64, 0u64);
        loop {
            let (accel, a_norm) = self.explore(&obs);
            let step = env.step(accel);
            stats.add(&step);
            self.buffer
                .push(&obs, a_norm, step.reward.total, &step.obs, step.terminated);
            self.env_steps += 1;
            if self.env_steps >= self.cfg.learning_starts {
                for _ in 0..self.cfg.updates_per_step {
                    let l = self.update();
                    closs += 0.5 * f64::from(l.q1 + l.q2);
                    nc += 1;
                    if let Some(a) = l.actor {
                        aloss += f64::from(a);
                        na += 1;
                    }
                }
            }
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
        self.episodes += 1;
        EpisodeLog {
            episode: self.episodes,
            env_steps: self.env_steps,
            event: env.event_index(),
            time_gap_s: t_gap,
            stats,
            critic_loss: if nc > 0 { closs / nc as f64 } else { f64::NAN },
            actor_loss: if na > 0 { aloss / na as f64 } else { f64::NAN },
        }
    }
}

/// The critics' input rows `(s, a)`: each state row of `obs` followed by
/// its action.
fn state_action_rows(obs: &[f32], actions: &[f32], out: &mut Vec<f32>) {
    out.clear();
    for (state, &action) in obs.chunks_exact(OBS_DIM).zip(actions) {
        out.extend_from_slice(state);
        out.push(action);
    }
}
