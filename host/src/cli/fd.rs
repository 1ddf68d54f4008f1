//! `headway fd`: under construction.

/// Flags of `headway fd`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `headway fd`.
pub fn run(_args: &Args) -> anyhow::Result<()> {
    anyhow::bail!("headway fd is not implemented yet")
}
