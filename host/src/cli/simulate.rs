//! `headway simulate`: under construction.

/// Flags of `headway simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `headway simulate`.
pub fn run(_args: &Args) -> anyhow::Result<()> {
    anyhow::bail!("headway simulate is not implemented yet")
}
