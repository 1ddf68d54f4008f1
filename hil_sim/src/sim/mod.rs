//! The closed loop (`hil-sim run`): the simulator plays the leader (an
//! NGSIM event) and the ego vehicle with the dynamics of spec §1, sends
//! `RadarTarget` and `EgoMotion` on the bus every cycle, applies the
//! `AccelCommand` the ECU sends back, and checks the ECU against the
//! in-process replay of the same firmware on the same inputs.
//!
//! - [`plant`]: vehicle and radar, one event at a time, and the frames of a cycle;
//! - [`faults`]: what the fault injector does to the frames on their way;
//! - [`run`]: the loop over a bus (lockstep or realtime) and its record;
//! - [`replay`]: the in-process replay of a record;
//! - [`report`]: metrics and the `hil.json` layout.

pub mod faults;
pub mod output;
pub mod plant;
pub mod replay;
pub mod report;
pub mod run;
pub mod session;
