//! ONNX actor → tract float reference → fixed-point `.hwp` policy blob (issue 4).
//!
//! The export path reads like tract's own layering, one module per job:
//!
//! - [`actor`]: [`FloatActor`], the neutral float description of the actor
//!   (normalisation, dense layers, tanh head and output map of spec §2b);
//! - [`onnx`]: [`onnx::write`] and [`onnx::read`] (tract's ONNX protobuf
//!   types and `prost`), the supported node set and its errors;
//! - [`reference`]: the tract float reference runner (an optimised tract plan
//!   of the ONNX file itself) used to cross-check the reading;
//! - [`quant`]: per-layer fixed-point scales from the weights and from
//!   calibration states, the `.hwp` blob (firmware's `BlobBuilder`), and the
//!   open-loop error report;
//! - [`calib`]: the calibration states (NGSIM test states and a grid over the
//!   operating envelope);
//! - [`attrib`]: where the open-loop error comes from (each rounding stage
//!   alone, and the float policy's gain per wire LSB of each input);
//! - [`report`]: `quant_report.json` / `.md`.
//!
//! ```
//! use policy_export::{onnx, FloatActor};
//! let actor = FloatActor::zeros(4, &[8, 8]);
//! let bytes = onnx::write(&actor).unwrap();
//! assert_eq!(onnx::read_bytes(&bytes, "actor.onnx").unwrap(), actor);
//! ```

pub mod actor;
pub mod attrib;
pub mod calib;
pub mod export;
pub mod onnx;
pub mod quant;
pub mod reference;
pub mod report;

pub use actor::{Activation, ActorError, Dense, FloatActor, OutputMap};
