//! The relay's cutting of the Foxglove server's byte stream into WebSocket frames, on any bytes: a
//! frame is whole, inside the buffer, and the cut always advances.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_acquire::record::foxglove::frame_at;

fuzz_target!(|bytes: &[u8]| {
    let mut start = 0;
    while let Some((len, _message)) = bytes.get(start..).and_then(frame_at) {
        assert!(len >= 2 && start + len <= bytes.len());
        start += len;
    }
});
