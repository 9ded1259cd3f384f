//! One UDP datagram from a Net F/T sensor, in both RDT modes, and a request to it.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_acquire::netft::rdt;

fuzz_target!(|bytes: &[u8]| {
    let _ = rdt::parse_datagram(bytes, false);
    let _ = rdt::parse_datagram(bytes, true);
    let _ = rdt::decode_request(bytes);
});
