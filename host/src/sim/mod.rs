//! Platoon simulation (spec sections 1 and 5) and the trajectories it keeps.
//!
//! - [`trajectory`]: `(t, x, v, a)` per vehicle, the input of the FD and fuel measures;
//! - [`platoon`]: leader + N followers, seeded gaps, mixed model/time-gap assignment.

pub mod platoon;
pub mod trajectory;
