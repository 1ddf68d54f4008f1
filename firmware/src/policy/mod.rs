//! `policy`: the `.hwp` policy blob and the fixed-point MLP forward pass.
//!
//! The trained TD3 actor (docs/science.md §2b: inputs `(v, Δv, S, T)`, ReLU hidden
//! layers, a tanh head `a = centre + half_range · tanh(z)` on
//! `[a_min, a_max] = [-4, 2]` m/s²) travels to the ECU as a *policy blob*
//! (see [`blob`] for the byte layout). [`Policy::load`] validates a blob that
//! lives in flash and borrows its weights **in place**; [`Policy::forward`]
//! runs the network in integer fixed point and returns the command in the
//! `AccelCmd` resolution (0.001 m/s²).
//!
//! Submodules, each with one job:
//! - [`blob`]: the byte format, its limits, the loader and [`BlobError`].
//! - [`kernel`]: the dot-product kernels (portable, SMLAL DSP, and the host
//!   semantic model of the DSP kernel) and the [`Kernel`] selection.
//! - [`mlp`]: the fixed-point forward pass and the fixed-point tanh head.
//! - [`domain`]: the validated domain the blob carries ([`InputDomain`]).
//! - [`command_lag`]: the lag between the network and the envelope the blob
//!   carries ([`CommandLag`]).
//! - [`builder`]: [`BlobBuilder`], which quantises float weights into a blob
//!   (no allocation; writes into the caller's buffer).
//! - `reference` (feature `std` or tests): the float reference forward pass
//!   and a deterministic test-network generator.
//!
//! ```
//! use headway_firmware::policy::{AlignedBuf, BlobBuilder, BlobSpec, LayerParams, Policy};
//!
//! // A 4-2-1 network with hand-picked weights (tests generate them from a seed).
//! let spec = BlobSpec::spec_default(&[2]).unwrap();
//! let w1 = [0.5f32, -0.25, 0.0, 0.125, 0.25, 0.5, -0.5, 0.0];
//! let b1 = [0.0f32, 0.1];
//! let w2 = [0.75f32, -0.5];
//! let b2 = [0.05f32];
//! let layers = [
//!     LayerParams { weights: &w1, biases: &b1 },
//!     LayerParams { weights: &w2, biases: &b2 },
//! ];
//! let mut buf = AlignedBuf([0u8; 512]);
//! let n = BlobBuilder::new(&spec).build(&layers, &mut buf.0).unwrap();
//! let policy = Policy::load(&buf.0[..n]).unwrap();
//! let out = policy.forward(&[20.0, -1.0, 30.0, 1.5]).unwrap();
//! assert!((-4000..=2000).contains(&out.accel_milli));
//! ```

pub mod blob;
pub mod builder;
pub mod command_lag;
pub mod domain;
pub mod kernel;
pub mod mlp;
#[cfg(any(test, feature = "std"))]
pub mod reference;
#[cfg(test)]
mod tests;

pub use blob::{
    AlignedBuf, BlobError, BlobHeader, InputNorm, LayerSpec, OutputRange, Policy, FORMAT_VERSION,
    MAGIC, MAX_HIDDEN, MAX_INPUTS, MAX_LAYERS, MAX_WIDTH,
};
pub use builder::{BlobBuilder, BlobSpec, BuildError, LayerParams};
pub use command_lag::{CommandLag, LagStage};
pub use domain::{InputDomain, InputRange};
pub use kernel::Kernel;
pub use mlp::{ForwardError, PolicyOutput};
