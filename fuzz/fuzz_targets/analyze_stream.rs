//! The posture-by-posture reader on a file of fuzzed bytes: its summary, its chunk index, the chunks
//! it reads at their offsets and the cutting into postures, then the whole-file reader it falls back
//! to, as `analyze fit` does.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_analyze::analysis::{AnalysisOptions, fit_file};

fuzz_target!(|bytes: &[u8]| {
    let path = std::env::temp_dir().join(format!("nullstiff-fuzz-{}.mcap", std::process::id()));
    if std::fs::write(&path, bytes).is_err() {
        return;
    }
    let _ = fit_file(&path, &AnalysisOptions::default());
});
