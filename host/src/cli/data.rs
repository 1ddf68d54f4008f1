//! `headway data`: under construction.

/// Flags of `headway data`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `headway data`.
pub fn run(_args: &Args) -> anyhow::Result<()> {
    anyhow::bail!("headway data is not implemented yet")
}
