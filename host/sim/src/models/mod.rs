//! Car-following models that step a whole platoon at once.
//!
//! A model is asked for the accelerations of a *batch* of vehicles in one
//! call (structure of arrays), so a neural policy can later be evaluated as
//! one matrix product over the platoon instead of vehicle by vehicle.

pub mod command_lag;
pub mod cth;
pub mod firmware;
pub mod idm;

use serde::{Deserialize, Serialize};

/// One step's inputs for a batch of vehicles, state of docs/science.md §1:
/// `(v, Δv, S, T)` per vehicle, all slices of equal length.
#[derive(Debug, Clone, Copy)]
pub struct BatchInputs<'a> {
    /// Ego speed v, m/s.
    pub speed_mps: &'a [f64],
    /// Relative speed Δv = v_leader - v, m/s.
    pub rel_speed_mps: &'a [f64],
    /// Bumper-to-bumper gap S, m.
    pub gap_m: &'a [f64],
    /// Desired time gap T, s.
    pub time_gap_s: &'a [f64],
}

impl BatchInputs<'_> {
    /// Number of vehicles in the batch.
    pub fn len(&self) -> usize {
        self.speed_mps.len()
    }

    /// True for an empty batch.
    pub fn is_empty(&self) -> bool {
        self.speed_mps.is_empty()
    }
}

/// A longitudinal controller for a batch of vehicles.
pub trait CarFollowingModel: Send {
    /// Short name used in outputs (`idm`, `td3`, `firmware`).
    fn name(&self) -> &str;

    /// Write the commanded acceleration (m/s²) of each vehicle of `input`
    /// into `out` (same length). Models with memory (jerk limits, filters)
    /// keep it per batch position.
    fn accelerations(&mut self, input: &BatchInputs<'_>, out: &mut [f64]);
}

/// What a policy is, for the JSON outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyInfo {
    /// `idm`, `td3` or `firmware`.
    pub kind: String,
    /// The file (absent for IDM).
    pub path: Option<String>,
    /// Parameters: the IDM set, the network sizes, or the blob's `PolicyId`.
    pub detail: serde_json::Value,
}
