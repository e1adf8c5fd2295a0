//! The `formica-host` command line: one file per subcommand, each turning its clap arguments
//! into a plain config for the library.

use clap::{Parser, Subcommand};

/// FORMICA: communication-free task allocation for robot swarms.
#[derive(Debug, Parser)]
#[command(name = "formica-host", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {}

/// Runs a parsed command line.
///
/// # Errors
/// Whatever the subcommand reports.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {}
}
