//! The `formica-host` command line: one file per subcommand, each turning its clap arguments
//! into a plain config for the library.

use clap::{Parser, Subcommand};

pub mod bench;
pub mod eval;
pub mod exit;
pub mod export;
pub mod firmware_inputs;
pub mod golden;
pub mod method_args;
pub mod net_args;
pub mod network;
pub mod parse;
pub mod scenario_args;
pub mod seeds;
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
    /// Evaluate methods on seeded scenarios (Table 1 / Table 2 of the paper).
    Eval(eval::EvalArgs),
    /// Time each method per scenario at both scales.
    Bench(bench::BenchArgs),
    /// Quantise a float checkpoint into the robot's int8 weight blob.
    Export(export::ExportArgs),
    /// Write the scenario inputs a firmware build embeds (firmware/inputs, docs/firmware.md).
    FirmwareInputs(firmware_inputs::FirmwareInputsArgs),
    /// Sweep loss, range and round budget for the protocols over a radio (docs/network.md).
    Network(network::NetworkArgs),
    /// Regenerate the committed golden vectors of the quantised core (tests/golden).
    Golden(golden::GoldenArgs),
    /// Train the density model (paper Algorithm 1): Phase 1 supervised, Phase 2 decision-focused.
    Train(train::TrainArgs),
    /// Train one model per seed and evaluate each at two scales: the distribution over seeds.
    Seeds(seeds::SeedsArgs),
}

/// Runs a parsed command line.
///
/// # Errors
/// Whatever the subcommand reports.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Eval(args) => eval::run_eval(args),
        Command::Bench(args) => bench::run_bench(args),
        Command::Export(args) => export::run_export(args),
        Command::FirmwareInputs(args) => firmware_inputs::run_firmware_inputs(args),
        Command::Golden(args) => golden::run_golden(args),
        Command::Network(args) => network::run_network(args),
        Command::Train(args) => train::run_train(args),
        Command::Seeds(args) => seeds::run_seeds(args),
    }
}
