//! # headway-sim
//!
//! The traffic science of headway (`docs/science.md`), with no learning,
//! plotting or ONNX in it:
//!
//! - [`leaders`]: who is followed: NGSIM events (the training set built
//!   from the TeRyZh pairs or the raw NGSIM files), leader noise, the
//!   Ornstein-Uhlenbeck leader;
//! - [`models`]: car-following models on a batch of vehicles: IDM and the
//!   firmware controller replayed in process;
//! - [`vehicle`]: the vehicle update of §1, the one every simulation uses;
//! - [`platoon`]: a leader and N followers, and single followers over events;
//! - [`trajectory`]: `(t, x, v, a)` per vehicle, the input of the measures below;
//! - [`fd`]: Edie's fundamental diagram on parallelograms;
//! - [`fuel`]: VT-CPFM-1 and the per-speed-bin fuel comparison;
//! - [`reward`]: the reward terms of §2;
//! - [`eval`]: the metrics of followed events (collisions, gaps, TTC, jerk, time gap);
//! - [`sensor`]: the radar a controller sees: no target beyond its range;
//! - [`characterize`]: the controller in closed loop on synthetic leaders:
//!   steady state, approach, a leader above v_lim, string stability
//!   (`docs/science.md` §9);
//! - [`jerk_floor`]: the lowest jerk a string-stable follower can have
//!   behind given leaders, against the reference law's (§9.8);
//! - [`jerk_bound`]: the lowest mean |jerk| of a linear follower without
//!   overshoot behind given leaders (§9.9);
//! - [`law_search`]: the smoothest law of a wider, nonlinear family that
//!   meets every line of [`characterize`] (§9.10).
//!
//! Dependency order inside the crate (no module reaches up):
//! `leaders` → `models`, `vehicle` → `sensor`, `platoon`, `trajectory` →
//! `fd`, `fuel`, `reward` → `eval`, `characterize`, `jerk_floor` → `jerk_bound`,
//! `law_search`.

pub mod characterize;
pub mod eval;
pub mod fd;
pub mod fuel;
pub mod jerk_bound;
pub mod jerk_floor;
pub mod law_search;
pub mod leaders;
pub mod models;
pub mod platoon;
pub mod reward;
pub mod sensor;
pub mod trajectory;
pub mod vehicle;
