//! Project tasks, run as `cargo xtask TASK` (an alias in `.cargo/config.toml`):
//!
//! - `qemu`: the estimator core on the Cortex-M7 instruction set under QEMU,
//!   against the host's results, with instruction, stack, flash and RAM
//!   budgets; `qemu --check-regression` tests that the step budget catches
//!   a deliberate regression.
//! - `bench`: the whole speed table, host and device.
//! - `fuzz --seconds N`: every fuzz target for N seconds, failing on a crash.
//! - `soak --simulated-s S`: the rig and the host in one process on a
//!   simulated clock, with faults, checked for loss, memory and reports.

mod bench;
mod budget;
mod elf;
mod emulator;
mod firmware;
mod fuzz;
mod m7;
mod prereq;
mod proof;
mod soak;
mod whole_process;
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
    /// Run every fuzz target (`cargo fuzz list`) for a while; fail on any crash.
    Fuzz {
        /// Seconds per target.
        #[arg(long, default_value_t = 60)]
        seconds: u64,
        /// Only this target.
        #[arg(long)]
        target: Option<String>,
    },
    /// Soak the device loop, the virtual rig and the host's loggers on a simulated clock.
    Soak {
        /// Simulated seconds to run.
        #[arg(long, default_value_t = 3600)]
        simulated_s: u64,
        /// The fault schedule's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Build without optimisations (quicker to build, slower to run).
        #[arg(long)]
        dev: bool,
    },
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
        Task::Fuzz { seconds, target } => fuzz::run(&ws, seconds, target.as_deref()),
        Task::Soak {
            simulated_s,
            seed,
            dev,
        } => soak::run(&ws, simulated_s, seed, dev),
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
