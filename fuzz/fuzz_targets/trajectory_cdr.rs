//! What a FollowJointTrajectory peer sends, as CDR: a goal or a `--topic-only` trajectory (the simulated
//! controller's input) and a result, feedback and MotoROS2's `start_traj_mode` answer (`acquire run`'s),
//! in either byte order.
#![no_main]

use byteorder::{BigEndian, LittleEndian};
use libfuzzer_sys::fuzz_target;
use nullstiff_schemas::trajectory::{
    FollowJointTrajectoryFeedback, FollowJointTrajectoryGoal, FollowJointTrajectoryResult,
    JointTrajectory, StartTrajModeResponse,
};

fuzz_target!(|bytes: &[u8]| {
    let _ = cdr_encoding::from_bytes::<FollowJointTrajectoryGoal, LittleEndian>(bytes);
    let _ = cdr_encoding::from_bytes::<FollowJointTrajectoryGoal, BigEndian>(bytes);
    let _ = cdr_encoding::from_bytes::<JointTrajectory, LittleEndian>(bytes);
    let _ = cdr_encoding::from_bytes::<JointTrajectory, BigEndian>(bytes);
    let _ = cdr_encoding::from_bytes::<FollowJointTrajectoryResult, LittleEndian>(bytes);
    let _ = cdr_encoding::from_bytes::<FollowJointTrajectoryFeedback, LittleEndian>(bytes);
    let _ = cdr_encoding::from_bytes::<StartTrajModeResponse, LittleEndian>(bytes);
});
