//! `formica-host`: see `formica-host --help`.
use formica_host::cli::{exit::main_with, run, Cli};

fn main() -> std::process::ExitCode {
    main_with::<Cli>(run)
}
