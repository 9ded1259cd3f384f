//! The byte layout of every live payload, as data: what rig programs in other languages mirror.
//!
//! [`layouts`] lists each payload of [`crate::live`] with its iceoryx2 type name (which ends in the
//! layout version, e.g. `nullstiff::WrenchSample/1`), its size and alignment, and every field with
//! its element type, array shape, unit and byte offset. The offsets are taken from the Rust types
//! with `offset_of!`, so this table cannot drift from them; the compile-time asserts in `live.rs` pin
//! the same numbers, so a layout change breaks the build until the version is bumped on purpose.
//!
//! Two files are generated from it and committed under `include/nullstiff/`: `layout.json`
//! ([`layout_json`], read by the Python package's layout test) and `payloads.h` ([`c_header`], for C
//! and C++ rig programs). Tests in this module fail when the committed files differ from a fresh
//! generation; `NULLSTIFF_BLESS=1 cargo test --workspace --release --lib layout` rewrites them.
//!
//! # Sequence numbers and stamps (every language)
//!
//! * `stamp_ns`: when the measurement was taken, in ns since the Unix epoch, on the rig's clock (the
//!   clock the recorder's host keeps in sync). The recorder writes it as the MCAP `publish_time`.
//! * `sequence`: the publisher numbers its samples on each service, +1 per sample, starting anywhere
//!   (usually 0). A jump is a lost sample: the recorder counts it in `sequence_gaps`. A sample the
//!   publisher could not deliver still used its number, so the gap shows in the file.

use std::mem::{align_of, offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::live::{
    FRAME_ID_BYTES, FixedString, JOINT_NAME_BYTES, JointStateSample, LOAD_STEP_BYTES, LivePayload,
    MAX_JOINTS, NOTE_BYTES, TcpDisplacementSample, TcpPoseSample, TrialEventSample, WrenchSample,
};

/// The iceoryx2 release the payload contract is tested with; foreign bindings must use the same.
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// The element type of a field, as C and Python's `ctypes` spell it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scalar {
    /// `uint8_t`; in arrays of strings, UTF-8 bytes padded with NUL.
    U8,
    /// `uint32_t`.
    U32,
    /// `int32_t`.
    I32,
    /// `uint64_t`.
    U64,
    /// `double` (IEEE 754 binary64).
    F64,
}

impl Scalar {
    /// The C type name.
    pub const fn c_type(self) -> &'static str {
        match self {
            Scalar::U8 => "uint8_t",
            Scalar::U32 => "uint32_t",
            Scalar::I32 => "int32_t",
            Scalar::U64 => "uint64_t",
            Scalar::F64 => "double",
        }
    }

    /// Size in bytes.
    pub const fn size_bytes(self) -> usize {
        match self {
            Scalar::U8 => 1,
            Scalar::U32 | Scalar::I32 => 4,
            Scalar::U64 | Scalar::F64 => 8,
        }
    }
}

/// One field of a payload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FieldLayout {
    /// The Rust (and C, and Python) field name.
    pub name: String,
    /// Element type.
    pub scalar: Scalar,
    /// Array dimensions, outermost first; empty for a single value. A fixed string of `N` bytes is
    /// a `u8` array `[N]` (joint names: `[16, 32]`).
    pub shape: Vec<usize>,
    /// Unit of the values, `""` for counts, flags and text.
    pub unit: String,
    /// Offset from the start of the payload.
    pub offset_bytes: usize,
    /// Size of the whole field.
    pub size_bytes: usize,
    /// What the field holds.
    pub doc: String,
}

/// One payload: the type a role's service carries.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PayloadLayout {
    /// Struct name, in Rust and in Python; C prefixes it with `nullstiff_`.
    pub name: String,
    /// The iceoryx2 type name, `nullstiff::<name>/<layout_version>`.
    pub type_name: String,
    /// Layout version: the number after `/` in the type name, bumped on any layout change.
    pub layout_version: u32,
    /// The role (service `nullstiff/<rig>/<role>`).
    pub role: String,
    /// Size of the payload.
    pub size_bytes: usize,
    /// Alignment of the payload.
    pub align_bytes: usize,
    /// Fields in memory order; they cover the payload without padding.
    pub fields: Vec<FieldLayout>,
}

/// The whole contract: what `include/nullstiff/layout.json` holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layouts {
    /// The iceoryx2 release, [`ICEORYX2_VERSION`].
    pub iceoryx2_version: String,
    /// Service names: `nullstiff/<rig>/<role>`.
    pub service_pattern: String,
    /// Most joints a joint state holds, [`MAX_JOINTS`].
    pub max_joints: usize,
    /// Every live payload.
    pub payloads: Vec<PayloadLayout>,
}

/// A field of `$ty`, typed `$scalar` with `$shape`, measured from the Rust type.
macro_rules! field {
    ($ty:ty, $name:ident, $scalar:ident, [$($dim:expr),*], $unit:expr, $doc:expr) => {{
        let shape: Vec<usize> = vec![$($dim),*];
        FieldLayout {
            name: stringify!($name).to_owned(),
            scalar: Scalar::$scalar,
            size_bytes: Scalar::$scalar.size_bytes() * shape.iter().product::<usize>(),
            shape,
            unit: $unit.to_owned(),
            offset_bytes: offset_of!($ty, $name),
            doc: $doc.to_owned(),
        }
    }};
}

fn payload<T: LivePayload + ZeroCopySend>(name: &str, fields: Vec<FieldLayout>) -> PayloadLayout {
    // SAFETY: calling `type_name` is always sound; it is `unsafe` only to implement.
    let type_name = unsafe { <T as ZeroCopySend>::type_name() }.to_owned();
    let layout_version = type_name
        .rsplit_once('/')
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    PayloadLayout {
        name: name.to_owned(),
        type_name,
        layout_version,
        role: T::ROLE.name().to_owned(),
        size_bytes: size_of::<T>(),
        align_bytes: align_of::<T>(),
        fields,
    }
}

const STAMP_DOC: &str = "Source stamp, ns since the Unix epoch on the rig's clock";
const SEQUENCE_DOC: &str = "Per-publisher sequence number, +1 per sample";

/// Every live payload's layout, in [`crate::Role`] order.
pub fn layouts() -> Layouts {
    type J = JointStateSample;
    type W = WrenchSample;
    type P = TcpPoseSample;
    type D = TcpDisplacementSample;
    type E = TrialEventSample;
    // A FixedString is its byte array, nothing else: the layouts below count on it.
    const _: () = assert!(size_of::<FixedString<FRAME_ID_BYTES>>() == FRAME_ID_BYTES);
    let payloads = vec![
        payload::<J>(
            "JointStateSample",
            vec![
                field!(J, stamp_ns, U64, [], "ns", STAMP_DOC),
                field!(J, sequence, U64, [], "", SEQUENCE_DOC),
                field!(J, count, U32, [], "", "Number of valid joints, 0 to 16"),
                field!(J, position_side, U8, [], "", "0 link side, 1 motor side"),
                field!(
                    J,
                    has_velocity,
                    U8,
                    [],
                    "",
                    "1 if velocity_rad_per_s holds measurements"
                ),
                field!(J, has_effort, U8, [], "", "1 if effort_nm holds measurements"),
                field!(J, reserved, U8, [], "", "Zero"),
                field!(
                    J,
                    names,
                    U8,
                    [MAX_JOINTS, JOINT_NAME_BYTES],
                    "",
                    "Joint names, UTF-8, NUL-padded"
                ),
                field!(J, position_rad, F64, [MAX_JOINTS], "rad", "Joint positions"),
                field!(
                    J,
                    velocity_rad_per_s,
                    F64,
                    [MAX_JOINTS],
                    "rad/s",
                    "Joint velocities"
                ),
                field!(J, effort_nm, F64, [MAX_JOINTS], "N·m", "Joint efforts"),
            ],
        ),
        payload::<W>(
            "WrenchSample",
            vec![
                field!(W, stamp_ns, U64, [], "ns", STAMP_DOC),
                field!(W, sequence, U64, [], "", SEQUENCE_DOC),
                field!(W, force_n, F64, [3], "N", "Force x y z in frame_id"),
                field!(W, torque_nm, F64, [3], "N·m", "Torque x y z in frame_id"),
                field!(
                    W,
                    status,
                    U32,
                    [],
                    "",
                    "0 ok; non-zero: the sensor flagged this sample"
                ),
                field!(W, reserved, U32, [], "", "Zero"),
                field!(
                    W,
                    frame_id,
                    U8,
                    [FRAME_ID_BYTES],
                    "",
                    "Frame of the wrench, UTF-8, NUL-padded"
                ),
            ],
        ),
        payload::<P>(
            "TcpPoseSample",
            vec![
                field!(P, stamp_ns, U64, [], "ns", STAMP_DOC),
                field!(P, sequence, U64, [], "", SEQUENCE_DOC),
                field!(P, position_m, F64, [3], "m", "TCP position x y z in frame_id"),
                field!(P, orientation_xyzw, F64, [4], "", "Unit quaternion x y z w"),
                field!(
                    P,
                    frame_id,
                    U8,
                    [FRAME_ID_BYTES],
                    "",
                    "Parent frame, UTF-8, NUL-padded"
                ),
            ],
        ),
        payload::<D>(
            "TcpDisplacementSample",
            vec![
                field!(D, stamp_ns, U64, [], "ns", STAMP_DOC),
                field!(D, sequence, U64, [], "", SEQUENCE_DOC),
                field!(
                    D,
                    displacement_m,
                    F64,
                    [3],
                    "m",
                    "Displacement x y z from the posture's reference"
                ),
                field!(D, frame_id, U8, [FRAME_ID_BYTES], "", "Frame, UTF-8, NUL-padded"),
            ],
        ),
        payload::<E>(
            "TrialEventSample",
            vec![
                field!(E, stamp_ns, U64, [], "ns", STAMP_DOC),
                field!(E, sequence, U64, [], "", SEQUENCE_DOC),
                field!(
                    E,
                    posture_index,
                    I32,
                    [],
                    "",
                    "Null-space posture index; -1 for none"
                ),
                field!(E, reserved, U32, [], "", "Zero"),
                field!(
                    E,
                    commanded_force_n,
                    F64,
                    [3],
                    "N",
                    "Commanded TCP force x y z in frame_id"
                ),
                field!(
                    E,
                    frame_id,
                    U8,
                    [FRAME_ID_BYTES],
                    "",
                    "Frame of commanded_force_n"
                ),
                field!(
                    E,
                    load_step,
                    U8,
                    [LOAD_STEP_BYTES],
                    "",
                    "Load-step label; empty if none"
                ),
                field!(E, note, U8, [NOTE_BYTES], "", "Free text"),
            ],
        ),
    ];
    Layouts {
        iceoryx2_version: ICEORYX2_VERSION.to_owned(),
        service_pattern: format!("{}/<rig>/<role>", crate::SERVICE_PREFIX),
        max_joints: MAX_JOINTS,
        payloads,
    }
}

/// `include/nullstiff/layout.json`: [`layouts`] as pretty JSON with a final newline.
pub fn layout_json() -> String {
    // Serialising plain structs of strings and integers cannot fail.
    let mut json = serde_json::to_string_pretty(&layouts()).unwrap_or_default();
    json.push('\n');
    json
}

/// `include/nullstiff/payloads.h`: C structs of every payload, with static asserts on size,
/// alignment and every offset.
///
/// Generated from [`layouts`] rather than by cbindgen: cbindgen cannot see through the derive that
/// gives each type its iceoryx2 type name, nor name the units, and the asserts come from the same
/// numbers the Python package checks.
pub fn c_header() -> String {
    use std::fmt::Write as _;
    let all = layouts();
    let mut h = String::new();
    let mut line = |s: &str| {
        h.push_str(s);
        h.push('\n');
    };
    line("/* nullstiff live payloads for iceoryx2: generated by nullstiff_schemas::layout::c_header.");
    line(" * Do not edit; regenerate with NULLSTIFF_BLESS=1 cargo test --workspace --release --lib layout.");
    line(" *");
    line(" * Services: nullstiff/<rig>/<role>. Every sample starts with stamp_ns (ns since the Unix epoch");
    line(" * on the rig's clock) and sequence (+1 per sample per publisher; a jump is a lost sample).");
    line(
        " * Open services with exactly the settings of the Rust side (see README, \"Your own rig program\").",
    );
    line(&format!(" * iceoryx2 {}. */", all.iceoryx2_version));
    line("#ifndef NULLSTIFF_PAYLOADS_H");
    line("#define NULLSTIFF_PAYLOADS_H");
    line("");
    line("#include <stddef.h>");
    line("#include <stdint.h>");
    line("");
    line("#ifdef __cplusplus");
    line("#define NULLSTIFF_STATIC_ASSERT static_assert");
    line("#define NULLSTIFF_ALIGNOF alignof");
    line("#else");
    line("#define NULLSTIFF_STATIC_ASSERT _Static_assert");
    line("#define NULLSTIFF_ALIGNOF _Alignof");
    line("#endif");
    line("");
    line(&format!("#define NULLSTIFF_MAX_JOINTS {}", all.max_joints));
    for p in &all.payloads {
        let upper = p.name.to_uppercase();
        let mut s = String::new();
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "/* {}: service nullstiff/<rig>/{}. {} bytes. */",
            p.name, p.role, p.size_bytes
        );
        let _ = writeln!(s, "#define NULLSTIFF_{upper}_TYPE_NAME \"{}\"", p.type_name);
        let _ = writeln!(s, "#define NULLSTIFF_{upper}_LAYOUT_VERSION {}", p.layout_version);
        let _ = writeln!(s, "typedef struct nullstiff_{} {{", p.name);
        for f in &p.fields {
            let dims: String = f.shape.iter().map(|d| format!("[{d}]")).collect();
            let unit = if f.unit.is_empty() {
                String::new()
            } else {
                format!(" ({})", f.unit)
            };
            let _ = writeln!(
                s,
                "    {} {}{dims}; /* @{}: {}{unit} */",
                f.scalar.c_type(),
                f.name,
                f.offset_bytes,
                f.doc
            );
        }
        let _ = writeln!(s, "}} nullstiff_{};", p.name);
        let _ = writeln!(
            s,
            "NULLSTIFF_STATIC_ASSERT(sizeof(nullstiff_{0}) == {1}, \"nullstiff_{0} size\");",
            p.name, p.size_bytes
        );
        let _ = writeln!(
            s,
            "NULLSTIFF_STATIC_ASSERT(NULLSTIFF_ALIGNOF(nullstiff_{0}) == {1}, \"nullstiff_{0} alignment\");",
            p.name, p.align_bytes
        );
        for f in &p.fields {
            let _ = writeln!(
                s,
                "NULLSTIFF_STATIC_ASSERT(offsetof(nullstiff_{0}, {1}) == {2}, \"nullstiff_{0}.{1} offset\");",
                p.name, f.name, f.offset_bytes
            );
        }
        h.push_str(&s);
    }
    h.push_str("\n#endif /* NULLSTIFF_PAYLOADS_H */\n");
    h
}

/// The label of one role's payload, for error messages: type name, size and alignment.
pub(crate) fn describe<T: ZeroCopySend>() -> String {
    // SAFETY: calling `type_name` is always sound; it is `unsafe` only to implement.
    let name = unsafe { <T as ZeroCopySend>::type_name() };
    format!("{name} ({} bytes, alignment {})", size_of::<T>(), align_of::<T>())
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::Role;

    fn include_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../include/nullstiff")
    }

    /// Compares a committed file with a fresh generation, or rewrites it with `NULLSTIFF_BLESS=1`.
    fn check_committed(file: &str, fresh: &str) {
        let path = include_dir().join(file);
        if std::env::var_os("NULLSTIFF_BLESS").is_some() {
            std::fs::write(&path, fresh).unwrap();
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == fresh,
            "{} differs from a fresh generation: the payload layout changed. Bump the layout \
             version in the type names if it did, then regenerate with \
             NULLSTIFF_BLESS=1 cargo test --workspace --release --lib layout",
            path.display()
        );
    }

    #[test]
    fn layout_json_is_committed_as_generated() {
        check_committed("layout.json", &layout_json());
    }

    #[test]
    fn payloads_header_is_committed_as_generated() {
        check_committed("payloads.h", &c_header());
    }

    #[test]
    fn layout_fields_cover_each_payload_without_gaps() {
        let all = layouts();
        let roles = Role::LIVE;
        assert_eq!(all.payloads.len(), roles.len());
        for (p, role) in all.payloads.iter().zip(roles) {
            assert_eq!(p.role, role.name());
            assert_eq!(p.type_name, format!("nullstiff::{}/{}", p.name, p.layout_version));
            assert!(p.layout_version >= 1, "{}", p.type_name);
            let mut end = 0;
            for f in &p.fields {
                assert_eq!(f.offset_bytes, end, "{}.{} leaves a gap", p.name, f.name);
                end += f.size_bytes;
            }
            assert_eq!(end, p.size_bytes, "{} ends in padding", p.name);
        }
        let json: Layouts = serde_json::from_str(&layout_json()).unwrap();
        assert_eq!(json, all);
    }
}
