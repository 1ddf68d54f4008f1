//! # headway-cli
//!
//! The `headway` command line: the flags of every subcommand (clap) and
//! one call per command into `headway-report`, which does the work.
//! Each module holds one subcommand's `Args` and its `run`, which prints
//! what the user reads; every error names the file, line or flag at fault.

pub mod characterize;
pub mod command_lag;
pub mod data;
pub mod eval;
pub mod export;
pub mod fd;
pub mod flags;
pub mod fuel;
pub mod jerk_floor;
pub mod law_search;
pub mod reproduce;
pub mod seeds;
pub mod simulate;
pub mod sweep;
pub mod train;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// headway: a TD3 car-following controller from paper to ECU (host side).
#[derive(Debug, Parser)]
#[command(name = "headway", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build the training/validation sets from the NGSIM data.
    Data(data::Args),
    /// Simulate a platoon behind a leader and export its trajectories.
    Simulate(simulate::Args),
    /// Fundamental diagram of a platoon by Edie's method on parallelograms.
    Fd(fd::Args),
    /// Fuel use per speed bin on NGSIM test events (VT-CPFM-1).
    Fuel(fuel::Args),
    /// Every experiment of the paper, side by side with its numbers.
    Reproduce(reproduce::Args),
    /// Train the TD3 car-following policy on the NGSIM training events.
    Train(train::Args),
    /// Run a policy (actor.json, .hwp or idm) over events: collisions, gaps, TTC, jerk.
    Eval(eval::Args),
    /// Reproduce's experiments as jobs for a cluster: plan, run a shard, merge.
    Sweep(sweep::Args),
    /// A training recipe over several seeds as jobs for a cluster, and the seeds table.
    Seeds(seeds::Args),
    /// Quantise an ONNX actor into the firmware's policy blob, with its quantisation report.
    Export(export::Args),
    /// A controller's steady state, approach and string stability on synthetic leaders (docs/science.md §9).
    Characterize(characterize::Args),
    /// The lowest jerk a string-stable follower can have behind the events' leaders (docs/science.md §9.8).
    JerkFloor(jerk_floor::Args),
    /// The smoothest law of a wider, nonlinear family that meets every line of characterize (docs/science.md §9.10).
    LawSearch(law_search::Args),
    /// The command lag after a float policy, α per time gap, selected on characterize (docs/science.md §9.11).
    CommandLag(command_lag::Args),
}

impl Command {
    /// Run the subcommand.
    pub fn run(&self) -> anyhow::Result<()> {
        match self {
            Command::Data(a) => data::run(a),
            Command::Simulate(a) => simulate::run(a),
            Command::Fd(a) => fd::run(a),
            Command::Fuel(a) => fuel::run(a),
            Command::Reproduce(a) => reproduce::run(a),
            Command::Train(a) => train::run(a),
            Command::Eval(a) => eval::run(a),
            Command::Sweep(a) => sweep::run(a),
            Command::Seeds(a) => seeds::run(a),
            Command::Export(a) => export::run(a),
            Command::Characterize(a) => characterize::run(a),
            Command::JerkFloor(a) => jerk_floor::run(a),
            Command::LawSearch(a) => law_search::run(a),
            Command::CommandLag(a) => command_lag::run(a),
        }
    }
}

/// Parse the process arguments and run; errors print their whole chain.
pub fn main() -> ExitCode {
    match Cli::parse().command.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
