//! `datasets`: synthetic stiffness trials with ground truth, as files or live on iceoryx2.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Parser;

fn main() -> ExitCode {
    let cli = nullstiff_datasets::cli::Cli::parse();
    // SIGINT and SIGTERM end a live publication between two samples instead of killing it.
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(signal, Arc::clone(&stop)) {
            eprintln!("error: install signal handler for signal {signal}: {e}");
            return ExitCode::FAILURE;
        }
    }
    match nullstiff_datasets::cli::run(cli, &stop) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
