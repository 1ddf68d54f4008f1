//! `headway command-lag --policy P [--alphas A,...] --out DIR`: the command
//! lag after a float policy, α per desired time gap, selected on
//! `characterize` alone (see [`headway_report::commands::command_lag`]).

use std::path::PathBuf;

use anyhow::Result;

use headway_report::commands::command_lag::{
    command_lag_to, default_alphas, summary_text, FILE_NAME,
};
use headway_report::commands::policy_file::load_network;

/// Flags of `headway command-lag`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The float policy: an actor.json or .onnx (a command_lag.toml beside it is not read).
    #[arg(long, value_name = "PATH")]
    pub policy: String,
    /// The α tried at each time gap, ascending to 1 (default 0.10, 0.15, ..., 1.00).
    #[arg(long, value_name = "A,...", value_delimiter = ',')]
    pub alphas: Option<Vec<f64>>,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Run `headway command-lag`.
pub fn run(args: &Args) -> Result<()> {
    let policy = load_network(&args.policy)?;
    let alphas = args.alphas.clone().unwrap_or_else(default_alphas);
    let report = command_lag_to(&policy, &alphas, &args.out)?;
    print!("{}", summary_text(&report));
    println!(
        "wrote {} (put it beside the actor; `headway export` writes it into the blob)",
        args.out.join(FILE_NAME).display()
    );
    Ok(())
}
