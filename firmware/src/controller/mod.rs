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
//!
//! # Each cycle
//!
//! 1. [`Controller::receive`] runs every frame through its E2E receiver
//!    ([`crate::e2e`]); a used `RadarTarget` / `EgoMotion` replaces the last
//!    one (read at the raw signal resolution, no float round trip).
//! 2. [`Controller::poll`] ages the receivers; an input counts only while its
//!    receiver is `Valid` (a `RadarTarget` with `TargetStatus = sensor_fault`
//!    does not count either).
//! 3. The [`Supervisor`] updates the mode and picks the raw command: the
//!    policy on `s = (v, Δv, S, T)` (docs/science.md §1) in Active, the fallback
//!    deceleration in Fallback, 0 otherwise; the [`crate::envelope`] limits it.
//! 4. Out go `AccelCommand` (every cycle) and `EcuStatus` (every
//!    `status_period_cycles`), each with its alive counter and CRC.
//!
//! # `Faults` (16 bits of `AccelCommand`)
//!
//! | bit | meaning |
//! |---|---|
//! | 0 | envelope: command above the mode's a_max (clamped) |
//! | 1 | envelope: command below the mode's a_min (clamped) |
//! | 2 | envelope: jerk limit applied |
//! | 3 | envelope: TTC guard braked |
//! | 4 | `RadarTarget` not fresh, valid and plausible this cycle ([`crate::plausibility`]) |
//! | 5 | `EgoMotion` not fresh, valid and plausible this cycle |
//! | 6 | the policy's forward pass failed |
//! | 7 | the policy blob failed its checks (Fault) |
//! | 8 | the configuration failed its checks (Fault) |
//! | 9 | `TimeGap` outside the blob's validated range, clamped into it |
//! | 10 | a policy input beyond the blob's validated domain: the policy not run (no engagement; Fallback) |
//!
//! The bits are per cycle; the running count of each envelope rule is
//! [`Controller::interventions`] (the `EcuStatus` layout of `headway.dbc` has
//! no room left for it), the receive errors go out as `RxErrors`.

mod node;
mod supervisor;

pub use node::{BlobPolicy, Controller, TxFrames, MAX_TX_FRAMES};

pub use supervisor::{
    domain_check, policy_state, AccelPolicy, ControllerConfig, CycleInputs, CycleOutput,
    DomainVerdict, EgoInput, Faults, PolicyState, RadarInput, Supervisor,
};

#[cfg(test)]
mod frame_tests;
#[cfg(test)]
mod tests;
