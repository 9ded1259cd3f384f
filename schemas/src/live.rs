//! Live payloads: `#[repr(C)]`, fixed-size, [`ZeroCopySend`] samples for iceoryx2.
//!
//! Every sample starts with `stamp_ns: u64` (source stamp, ns since the Unix epoch) and
//! `sequence: u64` (per publisher, +1 per sample, so a subscriber can count gaps).
//!
//! The layouts are part of the interface (Python, C and C++ rig programs publish them too), so their
//! sizes, alignments and offsets are pinned at compile time, fields are ordered so that no implicit
//! padding exists, and the type names end in a layout version (`nullstiff::WrenchSample/1`) that a
//! layout change must bump. [`crate::layout`] exports the same numbers for other languages. Fields that could
//! hold invalid values when written by a foreign process (enums, booleans, counts, strings) are stored
//! as plain integers and bytes and checked by the accessors, which return [`SchemaError`] rather than
//! trusting shared memory.

use std::fmt;
use std::mem::offset_of;
use std::time::{SystemTime, UNIX_EPOCH};

use iceoryx2::prelude::ZeroCopySend;

use crate::{Result, Role, SchemaError};

/// Nanoseconds since the Unix epoch: the host's receive time of a sample (a recorder's `log_time`).
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Most joints a [`JointStateSample`] holds.
pub const MAX_JOINTS: usize = 16;
/// Size of a joint-name field in bytes (at most 31 bytes of UTF-8 plus NUL).
pub const JOINT_NAME_BYTES: usize = 32;
/// Size of a frame-id field in bytes (at most 63 bytes of UTF-8 plus NUL).
pub const FRAME_ID_BYTES: usize = 64;
/// Size of a load-step label in bytes (at most 31 bytes of UTF-8 plus NUL).
pub const LOAD_STEP_BYTES: usize = 32;
/// Size of an event note in bytes (at most 127 bytes of UTF-8 plus NUL).
pub const NOTE_BYTES: usize = 128;

/// A UTF-8 string in a fixed `N`-byte field, NUL-padded.
///
/// It holds at most `N - 1` bytes, so C readers always find a terminator. Readers accept a field
/// without NUL (all `N` bytes used) from foreign writers.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
pub struct FixedString<const N: usize> {
    bytes: [u8; N],
}

impl<const N: usize> FixedString<N> {
    /// The empty string.
    pub const EMPTY: Self = Self { bytes: [0; N] };

    /// Bytes of UTF-8 the field holds at most.
    pub const CAPACITY: usize = N.saturating_sub(1);

    /// Copies `s`, or fails with [`SchemaError::StringTooLong`] if it does not fit.
    pub fn new(s: &str) -> Result<Self> {
        if s.len() > Self::CAPACITY {
            return Err(SchemaError::StringTooLong {
                len: s.len(),
                max: Self::CAPACITY,
            });
        }
        let mut out = Self::EMPTY;
        out.bytes[..s.len()].copy_from_slice(s.as_bytes());
        Ok(out)
    }

    /// Copies as much of `s` as fits, cutting at a character boundary.
    pub fn truncated(s: &str) -> Self {
        let mut end = s.len().min(Self::CAPACITY);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        let mut out = Self::EMPTY;
        out.bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
        out
    }

    /// A copy of the string, up to the first NUL.
    ///
    /// The field may sit in shared memory that its publisher can still write, so the bytes are
    /// copied out first and the copy is what is validated and returned: a concurrent writer cannot
    /// make the UTF-8 check and the use see different bytes.
    pub fn copy_str(&self) -> Result<String> {
        self.as_str().map(str::to_owned)
    }

    /// The text up to the first NUL, borrowed; fails as [`Self::copy_str`] does.
    pub fn as_str(&self) -> Result<&str> {
        let len = self.bytes.iter().position(|&b| b == 0).unwrap_or(N);
        std::str::from_utf8(&self.bytes[..len]).map_err(|e| SchemaError::InvalidUtf8 {
            valid_up_to: e.valid_up_to(),
        })
    }

    /// A copy of the raw field.
    pub fn to_bytes(&self) -> [u8; N] {
        self.bytes
    }
}

impl<const N: usize> Default for FixedString<N> {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl<const N: usize> fmt::Debug for FixedString<N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let bytes = self.to_bytes();
        match (Self { bytes }).copy_str() {
            Ok(s) => fmt::Debug::fmt(&s, f),
            Err(_) => write!(f, "<invalid UTF-8 {:?}>", &bytes[..]),
        }
    }
}

/// Whether joint positions are measured on the link side or the motor side of the joint elasticity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum PositionSide {
    /// Link-side angles (after the elasticity): what stiffness identification needs.
    #[default]
    Link = 0,
    /// Motor-side angles (encoder on the motor, divided by the gear ratio).
    Motor = 1,
}

impl PositionSide {
    /// The `header.frame_id` that marks a `sensor_msgs/msg/JointState` with this side in files.
    ///
    /// Reading, `"motor_side"` means [`PositionSide::Motor`]; anything else, including the empty
    /// frame ROS 2 drivers usually send, means [`PositionSide::Link`].
    pub const fn frame_id(self) -> &'static str {
        match self {
            PositionSide::Link => "link_side",
            PositionSide::Motor => "motor_side",
        }
    }

    /// The side a JointState `header.frame_id` denotes (see [`PositionSide::frame_id`]).
    pub fn from_frame_id(frame_id: &str) -> Self {
        if frame_id == PositionSide::Motor.frame_id() {
            PositionSide::Motor
        } else {
            PositionSide::Link
        }
    }

    /// Decodes the byte stored in [`JointStateSample::position_side`].
    pub fn from_u8(value: u8) -> Result<Self> {
        match value {
            0 => Ok(PositionSide::Link),
            1 => Ok(PositionSide::Motor),
            value => Err(SchemaError::InvalidPositionSide { value }),
        }
    }
}

fn flag(field: &'static str, value: u8) -> Result<bool> {
    match value {
        0 => Ok(false),
        1 => Ok(true),
        value => Err(SchemaError::InvalidFlag { field, value }),
    }
}

/// A live payload: fixed size, `Copy`, with a source stamp and a sequence number.
///
/// Every field of an implementor is an integer, a float or a byte array, so that any bytes a
/// foreign writer leaves are a valid value and only the accessors judge them.
pub trait LivePayload: ZeroCopySend + Copy + fmt::Debug + Send + Sync + 'static {
    /// The role whose service carries this payload.
    const ROLE: Role;
    /// Source stamp, ns since the Unix epoch.
    fn stamp_ns(&self) -> u64;
    /// Per-publisher sequence number.
    fn sequence(&self) -> u64;

    /// A copy of a payload that may sit in shared memory its publisher can still write, read in one
    /// pass: what a subscriber checks and uses afterwards is the copy, so a concurrent writer cannot
    /// make a check and a use see different values.
    fn snapshot(&self) -> Self {
        // SAFETY: `self` is a valid, aligned reference; the read is volatile only so that the
        // compiler, which assumes the memory behind `&self` never changes, cannot replace the copy
        // with later reads of the shared memory. Any bit pattern is a valid value (see the trait).
        unsafe { std::ptr::read_volatile(self) }
    }
}

/// Joint state of up to [`MAX_JOINTS`] joints. 920 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("nullstiff::JointStateSample/1")]
pub struct JointStateSample {
    /// Source stamp, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Per-publisher sequence number.
    pub sequence: u64,
    /// Number of valid joints, 0 to [`MAX_JOINTS`]; entries beyond it are ignored.
    pub count: u32,
    /// [`PositionSide`] as a byte: 0 link, 1 motor.
    pub position_side: u8,
    /// 1 if `velocity_rad_per_s` holds measurements, else 0.
    pub has_velocity: u8,
    /// 1 if `effort_nm` holds measurements, else 0.
    pub has_effort: u8,
    /// Zero.
    pub reserved: u8,
    /// Joint names, as in the robot description.
    pub names: [FixedString<JOINT_NAME_BYTES>; MAX_JOINTS],
    /// Joint positions (rad), on the side `position_side` says.
    pub position_rad: [f64; MAX_JOINTS],
    /// Joint velocities (rad/s), valid if `has_velocity` is 1.
    pub velocity_rad_per_s: [f64; MAX_JOINTS],
    /// Joint efforts (N·m), valid if `has_effort` is 1.
    pub effort_nm: [f64; MAX_JOINTS],
}

// Layout version 1 of the type name: changing any of these numbers needs a new version.
const _: () = {
    assert!(size_of::<JointStateSample>() == 920);
    assert!(align_of::<JointStateSample>() == 8);
    assert!(offset_of!(JointStateSample, stamp_ns) == 0);
    assert!(offset_of!(JointStateSample, sequence) == 8);
    assert!(offset_of!(JointStateSample, count) == 16);
    assert!(offset_of!(JointStateSample, position_side) == 20);
    assert!(offset_of!(JointStateSample, has_velocity) == 21);
    assert!(offset_of!(JointStateSample, has_effort) == 22);
    assert!(offset_of!(JointStateSample, reserved) == 23);
    assert!(offset_of!(JointStateSample, names) == 24);
    assert!(offset_of!(JointStateSample, position_rad) == 536);
    assert!(offset_of!(JointStateSample, velocity_rad_per_s) == 664);
    assert!(offset_of!(JointStateSample, effort_nm) == 792);
};

impl JointStateSample {
    /// A sample with no joints.
    pub const fn empty(stamp_ns: u64, sequence: u64, side: PositionSide) -> Self {
        Self {
            stamp_ns,
            sequence,
            count: 0,
            position_side: side as u8,
            has_velocity: 0,
            has_effort: 0,
            reserved: 0,
            names: [FixedString::EMPTY; MAX_JOINTS],
            position_rad: [0.0; MAX_JOINTS],
            velocity_rad_per_s: [0.0; MAX_JOINTS],
            effort_nm: [0.0; MAX_JOINTS],
        }
    }

    /// A sample from per-joint slices, which must all have the length of `names`.
    ///
    /// Fails with [`SchemaError::TooManyJoints`], [`SchemaError::LengthMismatch`] or
    /// [`SchemaError::StringTooLong`] (names over 31 bytes).
    pub fn new(
        stamp_ns: u64,
        sequence: u64,
        side: PositionSide,
        names: &[&str],
        position_rad: &[f64],
        velocity_rad_per_s: Option<&[f64]>,
        effort_nm: Option<&[f64]>,
    ) -> Result<Self> {
        let count = names.len();
        if count > MAX_JOINTS {
            return Err(SchemaError::TooManyJoints {
                count,
                max: MAX_JOINTS,
            });
        }
        let check = |field, len| {
            if len == count {
                Ok(())
            } else {
                Err(SchemaError::LengthMismatch {
                    field,
                    len,
                    expected: count,
                })
            }
        };
        check("position_rad", position_rad.len())?;
        let mut out = Self::empty(stamp_ns, sequence, side);
        out.count = count as u32;
        for (slot, name) in out.names.iter_mut().zip(names) {
            *slot = FixedString::new(name)?;
        }
        out.position_rad[..count].copy_from_slice(position_rad);
        if let Some(v) = velocity_rad_per_s {
            check("velocity_rad_per_s", v.len())?;
            out.velocity_rad_per_s[..count].copy_from_slice(v);
            out.has_velocity = 1;
        }
        if let Some(e) = effort_nm {
            check("effort_nm", e.len())?;
            out.effort_nm[..count].copy_from_slice(e);
            out.has_effort = 1;
        }
        Ok(out)
    }

    /// Number of valid joints, checked against [`MAX_JOINTS`].
    pub fn joint_count(&self) -> Result<usize> {
        let count = self.count as usize;
        if count > MAX_JOINTS {
            Err(SchemaError::TooManyJoints {
                count,
                max: MAX_JOINTS,
            })
        } else {
            Ok(count)
        }
    }

    /// The side the positions are measured on.
    pub fn side(&self) -> Result<PositionSide> {
        PositionSide::from_u8(self.position_side)
    }

    /// A copy of the name of joint `i` (`i` < [`Self::joint_count`]).
    pub fn name(&self, i: usize) -> Result<String> {
        let count = self.joint_count()?;
        match self.names.get(i) {
            Some(name) if i < count => name.copy_str(),
            _ => Err(SchemaError::LengthMismatch {
                field: "names",
                len: count,
                expected: i + 1,
            }),
        }
    }

    /// Copies of the valid joint names.
    pub fn joint_names(&self) -> Result<Vec<String>> {
        let count = self.joint_count()?;
        self.names.iter().take(count).map(FixedString::copy_str).collect()
    }

    /// The valid positions (rad).
    pub fn positions_rad(&self) -> Result<&[f64]> {
        Ok(&self.position_rad[..self.joint_count()?])
    }

    /// The valid velocities (rad/s), if measured.
    pub fn velocities_rad_per_s(&self) -> Result<Option<&[f64]>> {
        let count = self.joint_count()?;
        Ok(flag("has_velocity", self.has_velocity)?.then(|| &self.velocity_rad_per_s[..count]))
    }

    /// The valid efforts (N·m), if measured.
    pub fn efforts_nm(&self) -> Result<Option<&[f64]>> {
        let count = self.joint_count()?;
        Ok(flag("has_effort", self.has_effort)?.then(|| &self.effort_nm[..count]))
    }
}

impl Default for JointStateSample {
    fn default() -> Self {
        Self::empty(0, 0, PositionSide::Link)
    }
}

/// Force and torque applied at the TCP, in a named frame. 136 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("nullstiff::WrenchSample/1")]
pub struct WrenchSample {
    /// Source stamp, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Per-publisher sequence number.
    pub sequence: u64,
    /// Force (N), x y z in `frame_id`.
    pub force_n: [f64; 3],
    /// Torque (N·m), x y z in `frame_id`.
    pub torque_nm: [f64; 3],
    /// Sensor status word: 0 = ok; non-zero = the sensor flagged this sample (saturation, bias
    /// pending, ...). `geometry_msgs/WrenchStamped` has no such field: the recorder counts flagged
    /// samples per topic in `RecorderStats.flagged`.
    pub status: u32,
    /// Zero.
    pub reserved: u32,
    /// Frame the wrench is expressed in.
    pub frame_id: FixedString<FRAME_ID_BYTES>,
}

// Layout version 1 of the type name: changing any of these numbers needs a new version.
const _: () = {
    assert!(size_of::<WrenchSample>() == 136);
    assert!(align_of::<WrenchSample>() == 8);
    assert!(offset_of!(WrenchSample, stamp_ns) == 0);
    assert!(offset_of!(WrenchSample, sequence) == 8);
    assert!(offset_of!(WrenchSample, force_n) == 16);
    assert!(offset_of!(WrenchSample, torque_nm) == 40);
    assert!(offset_of!(WrenchSample, status) == 64);
    assert!(offset_of!(WrenchSample, reserved) == 68);
    assert!(offset_of!(WrenchSample, frame_id) == 72);
};

impl WrenchSample {
    /// A sample; fails if `frame_id` is longer than 63 bytes.
    pub fn new(
        stamp_ns: u64,
        sequence: u64,
        frame_id: &str,
        force_n: [f64; 3],
        torque_nm: [f64; 3],
    ) -> Result<Self> {
        Ok(Self {
            stamp_ns,
            sequence,
            force_n,
            torque_nm,
            status: 0,
            reserved: 0,
            frame_id: FixedString::new(frame_id)?,
        })
    }

    /// Whether the sensor flagged this sample.
    pub const fn is_flagged(&self) -> bool {
        self.status != 0
    }
}

/// TCP pose: position (m) and unit quaternion, in a named frame. 136 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("nullstiff::TcpPoseSample/1")]
pub struct TcpPoseSample {
    /// Source stamp, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Per-publisher sequence number.
    pub sequence: u64,
    /// TCP position (m) in `frame_id`.
    pub position_m: [f64; 3],
    /// TCP orientation as a unit quaternion, x y z w (ROS order), relative to `frame_id`.
    pub orientation_xyzw: [f64; 4],
    /// Frame the pose is expressed in (the parent frame).
    pub frame_id: FixedString<FRAME_ID_BYTES>,
}

// Layout version 1 of the type name: changing any of these numbers needs a new version.
const _: () = {
    assert!(size_of::<TcpPoseSample>() == 136);
    assert!(align_of::<TcpPoseSample>() == 8);
    assert!(offset_of!(TcpPoseSample, stamp_ns) == 0);
    assert!(offset_of!(TcpPoseSample, sequence) == 8);
    assert!(offset_of!(TcpPoseSample, position_m) == 16);
    assert!(offset_of!(TcpPoseSample, orientation_xyzw) == 40);
    assert!(offset_of!(TcpPoseSample, frame_id) == 72);
};

impl TcpPoseSample {
    /// A sample; fails if `frame_id` is longer than 63 bytes.
    pub fn new(
        stamp_ns: u64,
        sequence: u64,
        frame_id: &str,
        position_m: [f64; 3],
        orientation_xyzw: [f64; 4],
    ) -> Result<Self> {
        Ok(Self {
            stamp_ns,
            sequence,
            position_m,
            orientation_xyzw,
            frame_id: FixedString::new(frame_id)?,
        })
    }
}

impl Default for TcpPoseSample {
    fn default() -> Self {
        Self {
            stamp_ns: 0,
            sequence: 0,
            position_m: [0.0; 3],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            frame_id: FixedString::EMPTY,
        }
    }
}

/// TCP displacement (m) from the reference position of the current posture, in a named frame.
/// 104 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("nullstiff::TcpDisplacementSample/1")]
pub struct TcpDisplacementSample {
    /// Source stamp, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Per-publisher sequence number.
    pub sequence: u64,
    /// Displacement (m), x y z in `frame_id`.
    pub displacement_m: [f64; 3],
    /// Frame the displacement is expressed in.
    pub frame_id: FixedString<FRAME_ID_BYTES>,
}

// Layout version 1 of the type name: changing any of these numbers needs a new version.
const _: () = {
    assert!(size_of::<TcpDisplacementSample>() == 104);
    assert!(align_of::<TcpDisplacementSample>() == 8);
    assert!(offset_of!(TcpDisplacementSample, stamp_ns) == 0);
    assert!(offset_of!(TcpDisplacementSample, sequence) == 8);
    assert!(offset_of!(TcpDisplacementSample, displacement_m) == 16);
    assert!(offset_of!(TcpDisplacementSample, frame_id) == 40);
};

impl TcpDisplacementSample {
    /// A sample; fails if `frame_id` is longer than 63 bytes.
    pub fn new(stamp_ns: u64, sequence: u64, frame_id: &str, displacement_m: [f64; 3]) -> Result<Self> {
        Ok(Self {
            stamp_ns,
            sequence,
            displacement_m,
            frame_id: FixedString::new(frame_id)?,
        })
    }
}

/// A trial event: a new posture, a new load step, or a note. 272 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("nullstiff::TrialEventSample/1")]
pub struct TrialEventSample {
    /// Source stamp, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Per-publisher sequence number.
    pub sequence: u64,
    /// Index of the null-space posture; -1 if the event belongs to none.
    pub posture_index: i32,
    /// Zero.
    pub reserved: u32,
    /// Commanded TCP force (N), x y z in `frame_id`.
    pub commanded_force_n: [f64; 3],
    /// Frame of `commanded_force_n`.
    pub frame_id: FixedString<FRAME_ID_BYTES>,
    /// Load-step label, e.g. `step_3`, `unload`; empty if none.
    pub load_step: FixedString<LOAD_STEP_BYTES>,
    /// Free text.
    pub note: FixedString<NOTE_BYTES>,
}

// Layout version 1 of the type name: changing any of these numbers needs a new version.
const _: () = {
    assert!(size_of::<TrialEventSample>() == 272);
    assert!(align_of::<TrialEventSample>() == 8);
    assert!(offset_of!(TrialEventSample, stamp_ns) == 0);
    assert!(offset_of!(TrialEventSample, sequence) == 8);
    assert!(offset_of!(TrialEventSample, posture_index) == 16);
    assert!(offset_of!(TrialEventSample, reserved) == 20);
    assert!(offset_of!(TrialEventSample, commanded_force_n) == 24);
    assert!(offset_of!(TrialEventSample, frame_id) == 48);
    assert!(offset_of!(TrialEventSample, load_step) == 112);
    assert!(offset_of!(TrialEventSample, note) == 144);
};

impl TrialEventSample {
    /// An event; fails if a string does not fit its field. Use [`FixedString::truncated`] on the fields
    /// to cut long notes instead.
    pub fn new(
        stamp_ns: u64,
        sequence: u64,
        posture_index: i32,
        load_step: &str,
        commanded_force_n: [f64; 3],
        frame_id: &str,
        note: &str,
    ) -> Result<Self> {
        Ok(Self {
            stamp_ns,
            sequence,
            posture_index,
            reserved: 0,
            commanded_force_n,
            frame_id: FixedString::new(frame_id)?,
            load_step: FixedString::new(load_step)?,
            note: FixedString::new(note)?,
        })
    }
}

macro_rules! impl_live {
    ($($ty:ty => $role:expr),* $(,)?) => {$(
        impl LivePayload for $ty {
            const ROLE: Role = $role;
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
            fn sequence(&self) -> u64 {
                self.sequence
            }
        }
    )*};
}

impl_live!(
    JointStateSample => Role::JointState,
    WrenchSample => Role::Wrench,
    TcpPoseSample => Role::TcpPose,
    TcpDisplacementSample => Role::TcpDisplacement,
    TrialEventSample => Role::Events,
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_strings_reject_or_truncate_at_char_boundaries() {
        let s = FixedString::<4>::new("abc").unwrap();
        assert_eq!(s.copy_str().unwrap(), "abc");
        assert_eq!(s.to_bytes(), *b"abc\0");
        assert!(matches!(
            FixedString::<4>::new("abcd"),
            Err(SchemaError::StringTooLong { len: 4, max: 3 })
        ));
        // "aé" is 3 bytes; cutting "aéb" to 3 keeps it, cutting "éé" to 3 must drop half a char.
        assert_eq!(FixedString::<4>::truncated("aéb").copy_str().unwrap(), "aé");
        assert_eq!(FixedString::<4>::truncated("éé").copy_str().unwrap(), "é");
    }

    #[test]
    fn fixed_strings_with_invalid_utf8_are_errors() {
        let raw = FixedString::<4> {
            bytes: [0xff, b'a', b'b', b'c'],
        };
        assert!(matches!(
            raw.copy_str(),
            Err(SchemaError::InvalidUtf8 { valid_up_to: 0 })
        ));
        // Half a character after valid ones, and a field of all N bytes with no NUL.
        let cut = FixedString::<4> {
            bytes: [b'a', b'b', 0xc3, 0],
        };
        assert!(matches!(
            cut.copy_str(),
            Err(SchemaError::InvalidUtf8 { valid_up_to: 2 })
        ));
        let full = FixedString::<4> { bytes: *b"abcd" };
        assert_eq!(full.copy_str().unwrap(), "abcd");
        // Bytes after the first NUL are not part of the string, valid or not.
        let tail = FixedString::<4> {
            bytes: [b'a', 0, 0xff, 0xfe],
        };
        assert_eq!(tail.copy_str().unwrap(), "a");
        assert_eq!(format!("{raw:?}"), "<invalid UTF-8 [255, 97, 98, 99]>");
        assert_eq!(format!("{full:?}"), "\"abcd\"");

        // Through a sample: the joint's name is an error, its neighbours are not.
        let mut s =
            JointStateSample::new(1, 2, PositionSide::Link, &["j1", "j2"], &[0.1, 0.2], None, None).unwrap();
        let mut bad = [b'x'; JOINT_NAME_BYTES];
        bad[0] = 0xff;
        s.names[1] = FixedString { bytes: bad };
        assert_eq!(s.name(0).unwrap(), "j1");
        assert!(matches!(
            s.name(1),
            Err(SchemaError::InvalidUtf8 { valid_up_to: 0 })
        ));
        assert!(s.joint_names().is_err());
        assert_eq!(s.snapshot(), s);
    }

    #[test]
    fn joint_state_accessors_check_shared_memory_values() {
        let s = JointStateSample::new(
            1,
            2,
            PositionSide::Motor,
            &["j1", "j2"],
            &[0.1, 0.2],
            None,
            Some(&[3.0, 4.0]),
        )
        .unwrap();
        assert_eq!(s.joint_names().unwrap(), ["j1", "j2"]);
        assert_eq!(s.positions_rad().unwrap(), [0.1, 0.2]);
        assert_eq!(s.velocities_rad_per_s().unwrap(), None);
        assert_eq!(s.efforts_nm().unwrap(), Some(&[3.0, 4.0][..]));
        assert_eq!(s.side().unwrap(), PositionSide::Motor);
        assert!(s.name(2).is_err());

        let mut bad = s;
        bad.count = 17;
        assert!(matches!(
            bad.positions_rad(),
            Err(SchemaError::TooManyJoints { count: 17, max: 16 })
        ));
        bad = s;
        bad.position_side = 9;
        assert!(matches!(
            bad.side(),
            Err(SchemaError::InvalidPositionSide { value: 9 })
        ));
        bad = s;
        bad.has_velocity = 2;
        assert!(bad.velocities_rad_per_s().is_err());

        let names = [""; 17];
        assert!(matches!(
            JointStateSample::new(0, 0, PositionSide::Link, &names, &[0.0; 17], None, None),
            Err(SchemaError::TooManyJoints { .. })
        ));
        assert!(matches!(
            JointStateSample::new(0, 0, PositionSide::Link, &["a"], &[0.0; 2], None, None),
            Err(SchemaError::LengthMismatch {
                field: "position_rad",
                ..
            })
        ));
    }
}
