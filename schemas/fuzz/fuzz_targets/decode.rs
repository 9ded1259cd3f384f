//! Fuzzes the decoders: CDR by schema name, then the live conversions of whatever decoded.
//!
//! The first byte picks the schema, the rest is the message (with encapsulation header).
//!
//!     cd schemas/fuzz && cargo +nightly fuzz run decode -- -max_total_time=600
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_schemas::Role;
use nullstiff_schemas::ros::{AnyMessage, ToRos, decode_any};

fuzz_target!(|data: &[u8]| {
    let Some((&selector, message)) = data.split_first() else {
        return;
    };
    let role = Role::ALL[usize::from(selector) % Role::ALL.len()];
    exercise(role, message);
});

fn exercise(role: Role, message: &[u8]) {
    let Ok(decoded) = decode_any(role.ros_type(), message) else {
        return;
    };
    // Whatever decodes must convert to a live sample and back, or fail cleanly.
    match decoded {
        AnyMessage::JointState(m) => {
            if let Ok(live) = m.to_live(0) {
                let _ = live.to_ros();
            }
        }
        AnyMessage::Wrench(m) => {
            if let Ok(live) = m.to_live(0) {
                let _ = live.to_ros();
            }
        }
        AnyMessage::TcpPose(m) => {
            if let Ok(live) = m.to_live(0) {
                let _ = live.to_ros();
            }
        }
        AnyMessage::TcpDisplacement(m) => {
            if let Ok(live) = m.to_live(0) {
                let _ = live.to_ros();
            }
        }
        AnyMessage::Event(m) => {
            if let Ok(live) = m.to_live(0) {
                let _ = live.to_ros();
            }
        }
        AnyMessage::RecorderStats(m) => {
            let _ = m.to_topics();
        }
        _ => {}
    }
}
