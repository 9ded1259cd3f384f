//! `acquire`: records a rig's iceoryx2 services into MCAP files, marks trial events, recovers files.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = nullstiff_acquire::cli::Cli::parse();
    match nullstiff_acquire::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
