//! The `formica-host` command line: one file per subcommand, each turning its clap arguments
//! into a plain config for the library.

use clap::{Parser, Subcommand};

pub mod train;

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
pub enum Command {
    /// Train the density model (paper Algorithm 1): Phase 1 supervised, Phase 2 decision-focused.
    Train(train::TrainArgs),
}

/// Runs a parsed command line.
///
/// # Errors
/// Whatever the subcommand reports.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Train(args) => train::run_train(args),
    }
}
