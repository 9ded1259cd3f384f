//! A plan file, as `acquire run` and `datasets --plan` read it: parsed and checked by `Plan::parse`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = nullstiff_schemas::plan::Plan::parse(text);
    }
});
