//! The column names of the frames in a [`Recording`](crate::read::Recording): the one definition of the
//! contract between the reader that builds the frames and the segmenter that reads them. Values are
//! `f64` in the units named below, times `i64`.

use polars::prelude::DataFrame;

use crate::error::Result;

/// Every frame: the sample's stamp (ns since the Unix epoch), the header stamp, or the log time for a
/// stream without stamps. Frames are sorted by it.
pub const T_NS: &str = "t_ns";

/// Wrench and event frames: force x, y, z (N), in the wrench's frame or, for events, the commanded
/// force.
pub const FORCE_N: [&str; 3] = ["fx", "fy", "fz"];

/// Wrench frame: torque x, y, z (N·m).
pub const TORQUE_NM: [&str; 3] = ["tx", "ty", "tz"];

/// Pose frame: TCP position x, y, z (m).
pub const POSITION_M: [&str; 3] = ["x", "y", "z"];

/// Pose frame: TCP orientation as a unit quaternion x, y, z, w (ROS order).
pub const ORIENTATION_XYZW: [&str; 4] = ["qx", "qy", "qz", "qw"];

/// Displacement frame: TCP displacement x, y, z (m).
pub const DISPLACEMENT_M: [&str; 3] = ["dx", "dy", "dz"];

/// Event frame: posture index (`i32`, negative for events of no posture).
pub const POSTURE: &str = "posture";

/// Event frame: load-step label (string; `zero`, `move`, `x+`, …).
pub const LOAD_STEP: &str = "load_step";

/// Joint frame: position of joint `i` in file order (rad), `q0 … q{n−1}`.
pub fn joint_rad(i: usize) -> String {
    format!("q{i}")
}

/// A column of a frame as a slice of f64.
pub fn f64_column<'a>(df: &'a DataFrame, name: &str) -> Result<&'a [f64]> {
    Ok(df.column(name)?.f64()?.cont_slice()?)
}

/// The [`T_NS`] column.
pub fn time_column(df: &DataFrame) -> Result<&[i64]> {
    Ok(df.column(T_NS)?.i64()?.cont_slice()?)
}
