//! `formica-host`: see `formica-host --help`.
use clap::Parser;

fn main() -> anyhow::Result<()> {
    formica_host::cli::run(formica_host::cli::Cli::parse())
}
