//! # headway-rl
//!
//! Reinforcement learning for headway: the car-following environment of
//! `docs/science.md` §1-§2 and the TD3 learner of §2b on hand-written `f32`
//! MLPs, and the training run of `headway train`.
//!
//! - [`gemm`]: the one matrix product (AVX2/FMA kernel; the only `unsafe` code of the host side);
//! - [`nn`]: dense layers, ReLU, tanh head, MSE, forward and backward;
//! - [`adam`]: the Adam optimiser;
//! - [`caps`]: the CAPS smoothness terms of the actor loss;
//! - [`reference`]: the behaviour prior of the actor loss (the constant-time-gap reference law);
//! - [`critic`]: one of the twin critics (Q, Q', Adam);
//! - [`actor_rows`]: the Q term of the actor update over a block of batch rows;
//! - [`worker`]: the second thread of an update (Q2, the CAPS terms, the actor's second row blocks);
//! - [`env`](mod@env): the car-following environment (state, update, reward, episodes);
//! - [`td3`]: TD3 itself, one file per part: the config, the policy
//!   (normalisation, MLP, output map), the replay buffer, the learner
//!   (`Td3::update`, exploration, episodes) and its second thread,
//!   checkpoints, evaluation;
//! - [`model`]: a policy as a batched [`headway_sim::models::CarFollowingModel`];
//! - [`trainer`]: the training run (loop, validation, best actor, checkpoints
//!   and resume, the IDM baseline, its output files; ONNX and plots come
//!   from the caller through [`trainer::TrainingOutputs`]);
//! - [`departures`]: a training config's departures from the printed reward and the TD3 reference.
//!
//! Dependency order inside the crate: `gemm` → `nn` → `adam`, `caps`, `reference`,
//! `critic` → `actor_rows`, `worker` → `env` → `td3` → `model` →
//! `trainer`; `departures` beside them. Nothing here reads ONNX or draws
//! plots (no `policy_export`, tract or plotters): that is `headway-report`.

#![deny(unsafe_code)]

pub mod actor_rows;
pub mod adam;
pub mod caps;
pub mod critic;
pub mod departures;
pub mod env;
pub mod gemm;
pub mod model;
pub mod nn;
pub mod reference;
pub mod td3;
pub mod trainer;
pub mod worker;
