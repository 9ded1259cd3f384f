//! The calibration page a Net F/T sensor's web server answers with.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = nullstiff_acquire::netft::parse_netftapi2(text);
    }
});
