//! `headway fuel`: under construction.

/// Flags of `headway fuel`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `headway fuel`.
pub fn run(_args: &Args) -> anyhow::Result<()> {
    anyhow::bail!("headway fuel is not implemented yet")
}
