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

/// mimalloc's `mi_option_purge_delay` (its option enum in v3's `mimalloc.h`; the crate does not
/// name it): how long freed memory is kept before it is handed back to the kernel.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Freed memory is never handed back: the next posture's buffers would fault it in again, zeroed
/// page by page (on a virtual machine, from the host), which cost a tenth of a fit's time. What is
/// kept is the largest posture's working set, which is what peak memory is anyway.
fn keep_freed_memory() {
    // SAFETY: sets one of mimalloc's option values, with no pointer involved; called first thing
    // in main, before any other thread exists (the call is not thread-safe).
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
}

fn main() -> ExitCode {
    keep_freed_memory();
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_purge_delay_option_is_the_one_set() {
        // SAFETY: reads an option value; no other test touches mimalloc's options.
        let get = || unsafe { libmimalloc_sys::mi_option_get(MI_OPTION_PURGE_DELAY) };
        // v3's default purge delay (ms), unless the environment sets it: the index is that option's.
        if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
            assert_eq!(get(), 1000);
        }
        keep_freed_memory();
        assert_eq!(get(), -1);
    }
}
