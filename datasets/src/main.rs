//! `datasets`: synthetic stiffness trials with ground truth, as files or live on iceoryx2.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use clap::Parser;

fn main() -> ExitCode {
    let cli = nullstiff_datasets::cli::Cli::parse();
    let stop = AtomicBool::new(false);
    match nullstiff_datasets::cli::run(cli, &stop) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
