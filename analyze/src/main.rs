//! `analyze`: offline analysis of nullstiff stiffness trials.
//!
//! Exit status: 0 on success, 1 on a data or runtime error, 2 on a usage error (clap's own exit).

mod cli;

use std::process::ExitCode;

use clap::Parser;

/// Largest allocation taken from the heap rather than mapped on its own: glibc's ceiling (half its
/// 64 MB heap size on 64-bit). A posture's biggest buffer, one column of its rows, is a few MB.
const MMAP_THRESHOLD_BYTES: libc::c_int = 32 << 20;

/// Free memory at the top of the heap that is kept rather than handed back: 1 GiB, so in practice all.
const TRIM_THRESHOLD_BYTES: libc::c_int = 1 << 30;

/// Extra asked of the kernel each time the heap grows, so that a growing posture grows it seldom.
const TOP_PAD_BYTES: libc::c_int = 16 << 20;

/// glibc's malloc keeps what is freed. The stream allocates and frees a posture's buffers over and
/// over; by default glibc maps each big buffer on its own and unmaps it when freed, and trims the
/// heap, so every posture faulted its buffers in again, zeroed page by page (on a virtual machine,
/// from the host): a quarter of a fit's time. Kept, the memory is the largest posture's working set,
/// which is what peak memory is anyway. (mimalloc, tried instead, asks for transparent huge pages,
/// and on a busy host the kernel compacts memory for them on the fault: it was slower, and its peak
/// memory higher.) Whether each parameter was taken.
fn keep_freed_memory() -> [bool; 3] {
    [
        (libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
        (libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
        (libc::M_TOP_PAD, TOP_PAD_BYTES),
    ]
    // SAFETY: sets a malloc parameter, with no pointer involved; called first thing in main,
    // before any other thread exists.
    .map(|(param, value)| unsafe { libc::mallopt(param, value) } == 1)
}

/// A file command's threads run as batch work (`SCHED_BATCH`). They are more than the cores (the
/// chunk decoders, the posture cutter, the fitter), and a thread woken by another's result preempted
/// a decoder mid-chunk: a context switch and a colder cache each time, 2 % of a fit's time. As batch
/// work a woken thread waits for the running one's turn to end. Nothing else changes: batch work
/// keeps its nice value and share of the CPU. Whether the policy was taken.
fn run_as_batch() -> bool {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` outlives the call, which only reads it; pid 0 is the calling thread, and the
    // threads it starts afterwards inherit its policy.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_BATCH, &param) == 0 }
}

fn main() -> ExitCode {
    let _ = keep_freed_memory();
    // A usage error exits here with status 2, before anything runs.
    let cli = cli::Cli::parse();
    // `analyze live` draws a terminal UI as the trial runs: it stays interactive.
    if !matches!(cli.command, cli::Command::Live(_)) {
        let _ = run_as_batch();
    }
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
    fn a_file_command_runs_as_batch_work_and_its_threads_inherit_it() {
        // On a thread of its own, so that the test harness's threads keep their policy.
        let policies = std::thread::spawn(|| {
            let taken = run_as_batch();
            // SAFETY: no pointer involved; pid 0 is the calling thread.
            let inherited = std::thread::spawn(|| unsafe { libc::sched_getscheduler(0) });
            (
                taken,
                unsafe { libc::sched_getscheduler(0) },
                inherited.join().ok(),
            )
        })
        .join()
        .unwrap();
        assert_eq!(policies, (true, libc::SCHED_BATCH, Some(libc::SCHED_BATCH)));
    }

    #[test]
    fn glibc_takes_every_malloc_parameter() {
        // mallopt refuses a value out of its range, such as a mapping threshold above its ceiling.
        assert_eq!(keep_freed_memory(), [true; 3]);
    }
}
