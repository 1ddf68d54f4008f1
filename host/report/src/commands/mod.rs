//! The work behind each `headway` subcommand, one module per command (the
//! `headway-cli` crate parses the flags and makes one call here). Every
//! function computes before it writes, and returns an error naming the
//! file, line or flag at fault.
//!
//! - [`characterize`]: a controller in closed loop on synthetic leaders (`docs/science.md` §9), `characterize.json` and figures;
//! - [`command_lag`]: the command lag after a float policy (`docs/science.md` §9.11) and its `command_lag.toml`;
//! - [`data`]: build the training and validation sets from the NGSIM data;
//! - [`eval`]: follow events with a policy, `eval.json`;
//! - [`export`]: an ONNX actor to the firmware's policy blob, with its quantisation report;
//! - [`fd`]: a platoon's fundamental diagram, `fd.json` and figures;
//! - [`fuel`]: fuel per speed bin on the test events, `fuel.json` and figures;
//! - [`jerk_floor`]: what string stability costs in jerk behind the test leaders (`docs/science.md` §9.8), `jerk_floor.json` and a figure;
//! - [`law_search`]: the smoothest law of a wider family that meets every line of `characterize` (`docs/science.md` §9.10), `law_search.json`;
//! - [`models`]: the model choices the commands share;
//! - [`policy_file`]: `--policy PATH`, one loader for every kind of policy;
//! - [`reproduce`]: every experiment of the paper as plan, jobs and merge (`reproduce`, `sweep`);
//! - [`seeds`]: a training recipe over several seeds as plan, jobs and merge, and the seeds table;
//! - [`simulate`]: a platoon behind a leader, `trajectories.csv` and figures;
//! - [`train`]: TD3 training with its outputs.

pub mod characterize;
pub mod command_lag;
pub mod data;
pub mod eval;
pub mod export;
pub mod fd;
pub mod fuel;
pub mod jerk_floor;
pub mod law_search;
pub mod models;
pub mod policy_file;
pub mod reproduce;
pub mod seeds;
pub mod simulate;
pub mod train;
