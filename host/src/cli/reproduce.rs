//! `headway reproduce`: under construction.

/// Flags of `headway reproduce`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `headway reproduce`.
pub fn run(_args: &Args) -> anyhow::Result<()> {
    anyhow::bail!("headway reproduce is not implemented yet")
}
