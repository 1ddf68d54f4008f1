//! Reinforcement learning: the car-following environment of spec §1-§2 and
//! the TD3 trainer of spec §2b, on hand-written `f32` MLPs.
//!
//! - [`nn`]: dense layers, ReLU, tanh head, MSE, forward and backward on its own AVX2/FMA GEMM;
//! - [`adam`]: the Adam optimiser;
//! - [`caps`]: the CAPS smoothness terms of the actor loss;
//! - [`critic`]: one of the twin critics (Q, Q', Adam);
//! - [`actor_rows`]: the Q term of the actor update over a block of batch rows;
//! - [`worker`]: the second thread of an update (Q2, the CAPS terms, the actor's second row blocks);
//! - [`departures`]: a training config's departures from the printed reward and the TD3 reference;
//! - [`env`]: the car-following environment (state, update, reward, episodes);
//! - [`model`]: a policy as a batched [`crate::models::CarFollowingModel`];
//! - [`td3`]: the policy (normalisation, MLP, output map), TD3 learner, checkpoints, evaluation;
//! - [`actor_onnx`]: the policy as a `policy_export::FloatActor` and as ONNX, and back.

pub mod actor_onnx;
pub mod actor_rows;
pub mod adam;
pub mod caps;
pub mod critic;
pub mod departures;
pub mod env;
pub mod model;
pub mod nn;
pub mod td3;
pub mod worker;
