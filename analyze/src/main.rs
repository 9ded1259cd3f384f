//! `analyze`: offline analysis of nullstiff stiffness trials.
//!
//! Exit status: 0 on success, 1 on a data or runtime error, 2 on a usage error (clap's own exit).

mod cli;

use std::process::ExitCode;

use clap::Parser;

// The stream allocates and frees a posture's buffers over and over; glibc hands them back to the
// kernel and faults them in again, which cost a quarter of a fit's time. mimalloc keeps them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // A usage error exits here with status 2, before anything runs.
    let cli = cli::Cli::parse();
    // main is the single place that turns an outcome into an exit code.
    match cli::run(cli, &mut std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
