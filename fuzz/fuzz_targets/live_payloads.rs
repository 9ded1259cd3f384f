//! The accessors of every iceoryx2 payload, on any bytes a publisher may have written into shared
//! memory, and their conversion into ROS 2 messages and CDR.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_schemas::live::{
    JointStateSample, TcpDisplacementSample, TcpPoseSample, TrialEventSample, WrenchSample,
};
use nullstiff_schemas::ros::{ToRos, encode};

/// A payload whose bytes are `bytes` (zero-padded): every payload is plain old data, so any bytes
/// are a value of it, as they are in shared memory.
fn payload<T: Copy + Default>(bytes: &[u8]) -> T {
    let mut value = T::default();
    let n = bytes.len().min(size_of::<T>());
    // SAFETY: T is a #[repr(C)] struct of integers, floats and byte arrays: every bit pattern is valid.
    unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), (&raw mut value).cast::<u8>(), n) };
    value
}

fn check<T: Copy + Default + ToRos>(bytes: &[u8]) {
    let sample: T = payload(bytes);
    if let Ok(message) = sample.to_ros() {
        let _ = encode(&message);
    }
}

fuzz_target!(|bytes: &[u8]| {
    let Some((&kind, rest)) = bytes.split_first() else {
        return;
    };
    match kind % 5 {
        0 => {
            let sample: JointStateSample = payload(rest);
            let _ = sample.joint_names();
            let _ = sample.positions_rad();
            let _ = sample.velocities_rad_per_s();
            let _ = sample.efforts_nm();
            let _ = sample.side();
            check::<JointStateSample>(rest);
        }
        1 => check::<WrenchSample>(rest),
        2 => check::<TcpPoseSample>(rest),
        3 => check::<TcpDisplacementSample>(rest),
        _ => check::<TrialEventSample>(rest),
    }
});
