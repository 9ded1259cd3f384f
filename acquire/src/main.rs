//! `acquire`: records a rig's iceoryx2 services into MCAP files, marks trial events, recovers files.
//!
//! Exit status: 0 success, 1 a data or runtime error, 2 a usage error (clap's own, or a flag value or
//! config file the library rejects).

use std::process::ExitCode;

use clap::Parser;

mod cli;

fn main() -> ExitCode {
    // Exits with status 2 on a usage error clap finds.
    let cli = cli::Cli::parse();
    // main is the single place that turns an outcome into an exit code.
    match cli::run(cli, &mut std::io::stdout().lock()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = if e.is_usage() { 2 } else { 1 };
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::from(code)
        }
    }
}
