//! The decompression bound of `analyze fit` (`bench/analyze.sh`): every chunk of a recording
//! decompressed with the zstd library the analysis uses, on as many threads as it uses, and nothing
//! else. The file is read into memory before the clock starts.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use mcap::records::{Record, op};
use nullstiff_schemas::records::{RECORD_PREFIX_LEN, parse_record};

fn main() {
    let path = std::env::args().nth(1).expect("usage: decompress_only FILE.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("an indexed file");
    let chunks: Vec<&[u8]> = summary
        .chunk_indexes
        .iter()
        .map(|c| {
            let at = c.chunk_start_offset as usize;
            &bytes[at + RECORD_PREFIX_LEN..at + c.chunk_length as usize]
        })
        .collect();
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 8);
    let next = AtomicUsize::new(0);
    let start = Instant::now();
    let total: usize = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut zstd = zstd::bulk::Decompressor::new().unwrap();
                    let (mut out, mut total) = (Vec::new(), 0);
                    while let Some(body) = chunks.get(next.fetch_add(1, Ordering::Relaxed)) {
                        let Ok(Record::Chunk { header, data }) = parse_record(op::CHUNK, body) else {
                            panic!("a chunk record");
                        };
                        out.clear();
                        out.reserve(header.uncompressed_size as usize);
                        total += zstd.decompress_to_buffer(&data[..], &mut out).unwrap();
                    }
                    total
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).sum()
    });
    let s = start.elapsed().as_secs_f64();
    println!(
        "decompressed {} chunks, {:.2} GB, on {threads} threads in {s:.3} s",
        chunks.len(),
        total as f64 / 1e9
    );
}
