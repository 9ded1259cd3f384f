//! `analyze`: offline analysis of nullstiff stiffness trials.
//!
//! Exit status: 0 on success, 1 on a data or runtime error, 2 on a usage error (clap's own exit).

mod cli;

use std::process::ExitCode;

use clap::Parser;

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
