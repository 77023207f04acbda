//! `cargo xtask generate` (placeholder until its issue lands; owned by that work).

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`generate` is not built yet")
}
