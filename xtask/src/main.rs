//! Project tasks, run as `cargo xtask TASK` (an alias in `.cargo/config.toml`):
//!
//! - `qemu`: the estimator core on the Cortex-M7 instruction set under QEMU,
//!   against the host's results, with instruction, stack, flash and RAM
//!   budgets; `qemu --check-regression` tests that the step budget catches
//!   a deliberate regression.
//! - `bench`: the whole speed table, host and device.

mod bench;
mod budget;
mod elf;
mod emulator;
mod firmware;
mod m7;
mod prereq;
mod proof;
mod workspace;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(about = "otosense project tasks")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Run the core on the Cortex-M7 under QEMU and check the budgets.
    Qemu {
        /// Instead, build the deliberate regression and check that the step budget catches it.
        #[arg(long)]
        check_regression: bool,
    },
    /// Print the speed table: host benchmarks, the numpy peer, M7 counts, flash and RAM.
    Bench,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = workspace::Workspace::locate().and_then(|ws| match cli.task {
        Task::Qemu {
            check_regression: false,
        } => proof::run(&ws),
        Task::Qemu {
            check_regression: true,
        } => proof::check_regression(&ws),
        Task::Bench => bench::run(&ws),
    });
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
