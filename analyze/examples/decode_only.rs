//! The bare bound of `analyze fit`: read a recording and decode every message with the mcap crate and
//! the schemas decoders, nothing else. Used by `bench/analyze.sh`.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

fn main() {
    let path = std::env::args().nth(1).expect("usage: decode_only FILE.mcap");
    let start = Instant::now();
    let bytes = std::fs::read(&path).unwrap();
    let mut count = 0u64;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("");
        std::hint::black_box(nullstiff_schemas::ros::decode_any(schema, &message.data).unwrap());
        count += 1;
    }
    println!(
        "decoded {count} messages in {:.2} s",
        start.elapsed().as_secs_f64()
    );
}
