//! `analyze`: offline analysis of nullstiff stiffness trials.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = nullstiff_analyze::cli::Cli::parse();
    // main is the single place that turns an outcome into an exit code.
    match nullstiff_analyze::run(cli, &mut std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
