//! The baseline of the recorder benchmark: the raw `mcap` writer, in-process, writing the same mix of
//! messages (CDR encoded beforehand) with the recorder's settings (zstd, 1 MiB chunks, a flush per
//! second of data) into a file.
//!
//! `raw_writer OUT.mcap MESSAGES [ZSTD_THREADS]` prints `messages N seconds S rate R` on stdout.
//! `ZSTD_THREADS` (default 0) is mcap's `compression_threads`, zstd's own multithreading: its jobs
//! at the default level are larger than a 1 MiB chunk, so it overlaps nothing (bench/README.md).

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::time::Instant;

use mcap::records::MessageHeader;
use nullstiff_schemas::Role;
use nullstiff_schemas::live::{JointStateSample, PositionSide, TcpPoseSample, WrenchSample};
use nullstiff_schemas::ros::{ToRos, encode};
use nullstiff_schemas::schema::{MESSAGE_ENCODING, SCHEMA_ENCODING};
use nullstiff_schemas::schema_text;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        (3..=4).contains(&args.len()),
        "usage: raw_writer OUT.mcap MESSAGES [ZSTD_THREADS]"
    );
    let n: u64 = args[2].parse()?;
    let zstd_threads: u32 = args.get(3).map_or(Ok(0), |t| t.parse())?;
    // The lab mix: 7 wrenches, 1 joint state, 1 pose.
    let names = ["j1", "j2", "j3", "j4", "j5", "j6", "j7"];
    let mut messages = Vec::with_capacity(n as usize);
    for i in 0..n {
        let x = i as f64 * 1e-3;
        let stamp = 1_700_000_000_000_000_000 + i * 111_111;
        let (role, cdr) = match i % 9 {
            7 => {
                let q = [x, -x, 0.5, 1.0, -0.5, 0.2, 0.1];
                let s = JointStateSample::new(stamp, i, PositionSide::Link, &names, &q, Some(&q), None)?;
                (Role::JointState, encode(&s.to_ros()?)?)
            }
            8 => {
                let s = TcpPoseSample::new(stamp, i, "base_link", [0.5, x, 0.3], [0.0, 0.0, 0.0, 1.0])?;
                (Role::TcpPose, encode(&s.to_ros()?)?)
            }
            _ => {
                let s = WrenchSample::new(stamp, i, "ft", [x, 2.0 * x, 40.0], [0.1, 0.2, 0.3])?;
                (Role::Wrench, encode(&s.to_ros()?)?)
            }
        };
        messages.push((role, stamp, cdr));
    }
    let file = BufWriter::with_capacity(1 << 18, std::fs::File::create(&args[1])?);
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 20))
        // The baseline compresses on the thread that writes, as the mcap crate's writer does.
        .compression_threads(zstd_threads)
        .create(file)?;
    let mut channels = BTreeMap::new();
    for role in [Role::JointState, Role::Wrench, Role::TcpPose] {
        let schema = writer.add_schema(role.ros_type(), SCHEMA_ENCODING, schema_text(role).as_bytes())?;
        let channel = writer.add_channel(schema, role.default_topic(), MESSAGE_ENCODING, &BTreeMap::new())?;
        channels.insert(role, channel);
    }
    let t0 = Instant::now();
    let mut last_flush = t0;
    for (i, (role, stamp, cdr)) in messages.iter().enumerate() {
        let header = MessageHeader {
            channel_id: channels[role],
            sequence: i as u32,
            log_time: *stamp,
            publish_time: *stamp,
        };
        writer.write_to_known_channel(&header, cdr)?;
        if last_flush.elapsed().as_secs_f64() >= 1.0 {
            writer.flush()?;
            last_flush = Instant::now();
        }
    }
    writer.finish()?;
    drop(writer);
    let seconds = t0.elapsed().as_secs_f64();
    println!("messages {n} seconds {seconds:.3} rate {:.0}", n as f64 / seconds);
    Ok(())
}
