//! The 10 Hz sans-IO controller: the policy behind the safety envelope,
//! driven by a mode state machine.
//!
//! - [`Supervisor`]: the pure mode logic (Standby, Active, Fallback, Fault)
//!   fed the inputs that passed their checks, once per cycle.

mod supervisor;

pub use supervisor::{
    policy_state, AccelPolicy, ControllerConfig, CycleInputs, CycleOutput, EgoInput, Faults,
    PolicyState, RadarInput, Supervisor,
};

#[cfg(test)]
mod tests;
