//! `acquire recover` on a whole file, into memory.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let _ = nullstiff_acquire::recover::recover_bytes(bytes, std::io::Cursor::new(Vec::new()));
});
