//! TD3 (Fujimoto, van Hoof & Meger 2018), written to be read side by side
//! with CleanRL's `td3_continuous_action.py` (`docs/science.md` §2b).
//!
//! One training step ([`Td3::update`], its comments numbered alike):
//! 1. sample a batch `(s, a, r, s', done)` from the replay buffer;
//! 2. target policy smoothing: `a' = clip(π'(s') + clip(ε, -c, c), -1, 1)`,
//!    `ε ~ N(0, σ)`;
//! 3. clipped double-Q target: `y = r + γ (1 - done) min(Q1'(s', a'), Q2'(s', a'))`
//!    (`done` is a collision only: the end of an event bootstraps);
//! 4. critic step: both critics regress on `y` (MSE, Adam);
//! 5. every `policy_delay` updates, the delayed policy update: the actor
//!    ascends `Q1(s, π(s))` minus the CAPS smoothness terms
//!    ([`SmoothnessConfig`], a \[choice]; Adam);
//! 6. and then every target moves by `θ' ← τθ + (1-τ)θ'`.
//!
//! Q2's share of steps 3-6, the CAPS terms and, for large actors or
//! `actor_half_batches`, part of the actor's rows can run on a second
//! thread ([`Td3::with_parallel_critics`], [`crate::worker`]); the update
//! reaches them through one interface with a local and a worker side
//! (`second_thread.rs`), and the weights are the same bits either way.
//!
//! Training episodes get leader speed noise
//! ([`LeaderNoiseConfig`](headway_sim::leaders::noise::LeaderNoiseConfig), a \[choice]).
//!
//! The actor and critics see actions in the normalised range `[-1, 1]`
//! (`a = centre + half · ã`); noise levels in [`Td3Config`] are in m/s²
//! and divided by the half-range. The observation normalisation and the
//! output map are part of [`Policy`], which is what gets exported.
//!
//! Files: `config.rs` ([`Td3Config`]), `policy.rs` ([`Policy`]),
//! `replay.rs` ([`ReplayBuffer`], [`Batch`]), `learner.rs` ([`Td3`]:
//! update, exploration, episodes), `second_thread.rs`, `checkpoint.rs`
//! ([`Checkpoint`], resume), `evaluate.rs` ([`evaluate`]).

mod checkpoint;
mod config;
pub mod config_file;
mod evaluate;
mod learner;
mod policy;
mod replay;
mod second_thread;
#[cfg(test)]
mod tests;

pub use super::caps::SmoothnessConfig;
pub use checkpoint::{Checkpoint, RngState};
pub use config::{PlatoonValidationConfig, SelectionConfig, Td3Config};
pub use evaluate::{evaluate, evaluate_with, EvalNoise, EvalSummary};
pub use learner::{EpisodeLog, Losses, Td3, ROW_SPLIT_MIN_MACS};
pub use policy::{normalise_obs, Policy};
pub use replay::{Batch, ReplayBuffer};

/// Width of the state `(v, Δv, S, T)`.
pub const OBS_DIM: usize = 4;
