//! The 10 Hz sans-IO controller: the policy behind the safety envelope,
//! driven by a mode state machine.
//!
//! - [`Controller`]: the node on the bus: received frames in, frames to
//!   send out, the E2E receivers and the policy blob inside.
//! - [`Supervisor`]: the pure mode logic (Standby, Active, Fallback, Fault)
//!   fed the inputs that passed their checks, once per cycle.
//!
//! Everything is integer arithmetic on the wire resolutions (plus the
//! policy's IEEE-754 input scaling), so the same inputs give the same output
//! bytes on the host, in a native ECU process and on the Cortex-M4F.

mod node;
mod supervisor;

pub use node::{BlobPolicy, Controller, TxFrames, MAX_TX_FRAMES};

pub use supervisor::{
    policy_state, AccelPolicy, ControllerConfig, CycleInputs, CycleOutput, EgoInput, Faults,
    PolicyState, RadarInput, Supervisor,
};

#[cfg(test)]
mod frame_tests;
#[cfg(test)]
mod tests;
