//! # host
//!
//! The science side of headway (see `../shared/spec/paper.md`): leaders
//! (NGSIM events, the Ornstein-Uhlenbeck generator), car-following models
//! (IDM now, neural policies later), platoon simulation, Edie fundamental
//! diagrams on parallelograms, VT-CPFM-1 fuel, the reward terms, and the
//! `headway` command line.
//!
//! Dependency order inside the crate (no module reaches up):
//! `output`, `data_dir` → `leaders` → `models` → `sim` → `fd`, `fuel`,
//! `reward` → `plot` → `cli`.

pub mod cli;
pub mod data_dir;
pub mod fd;
pub mod fuel;
pub mod leaders;
pub mod models;
pub mod output;
pub mod plot;
pub mod report;
pub mod reward;
pub mod rl;
pub mod sim;
