//! The fields the analysis reads, straight from a message's CDR bytes: no allocation, no serde.
//!
//! Each reader walks the whole message as [`crate::ros::decode`] does, with the same bounds, padding,
//! string and trailing-byte rules, but keeps only what the analysis uses (stamp, frame, the values)
//! and borrows the rest. It answers `None` for anything it does not take on itself: big-endian
//! payloads, and every message the general decoder would refuse. The caller then asks the general
//! decoder, which decides. So where a reader answers, its answer is the general decoder's; the
//! tests and the `fast_cdr` fuzz target hold the two to that.

use crate::ros::{MAX_MESSAGE_BYTES, MAX_TRAILING_PADDING, Time};

/// A cursor over a little-endian CDR body (after the 4-byte encapsulation header); alignment is
/// relative to the body's start, as in CDR.
struct Body<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Body<'a> {
    /// The body of a little-endian message within the general decoder's size limit.
    #[inline]
    fn of(data: &'a [u8]) -> Option<Self> {
        if data.len() > MAX_MESSAGE_BYTES {
            return None;
        }
        match data.split_first_chunk::<4>() {
            Some(([0x00, 0x01, _, _], bytes)) => Some(Self { bytes, at: 0 }),
            _ => None,
        }
    }

    #[inline]
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let out = self.bytes.get(self.at..end)?;
        self.at = end;
        Some(out)
    }

    /// Skips to the next multiple of `N` (a power of two, as every CDR alignment is).
    #[inline]
    fn align<const N: usize>(&mut self) -> Option<()> {
        let pad = self.at.wrapping_neg() & (N - 1);
        self.take(pad).map(|_| ())
    }

    #[inline]
    fn u32(&mut self) -> Option<u32> {
        self.align::<4>()?;
        Some(u32::from_le_bytes(*self.take(4)?.first_chunk()?))
    }

    /// `N` doubles in a row: once the first is aligned so are the others, so one alignment and one
    /// bounds check serve them all.
    #[inline]
    fn f64s<const N: usize>(&mut self) -> Option<[f64; N]> {
        self.align::<8>()?;
        let (values, _) = self.take(8 * N)?.as_chunks::<8>();
        let mut out = [0.0; N];
        for (v, bytes) in out.iter_mut().zip(values) {
            *v = f64::from_le_bytes(*bytes);
        }
        Some(out)
    }

    /// A string's bytes without its terminator, unchecked: the length counts the terminator, whose
    /// value the general decoder does not check, and an empty string may lack it.
    #[inline]
    fn raw_str(&mut self) -> Option<&'a [u8]> {
        let len = self.u32()? as usize;
        let bytes = self.take(len)?;
        Some(bytes.split_last().map_or(bytes, |(_, contents)| contents))
    }

    #[inline]
    fn str(&mut self) -> Option<&'a str> {
        std::str::from_utf8(self.raw_str()?).ok()
    }

    /// A `sequence<double>` as its raw little-endian bytes.
    #[inline]
    fn f64_seq(&mut self) -> Option<F64s<'a>> {
        let count = self.u32()? as usize;
        if count > 0 {
            self.align::<8>()?;
        }
        Some(F64s(self.take(count.checked_mul(8)?)?))
    }

    /// The header: stamp and frame, whose bytes are checked for UTF-8 unless they are `known`
    /// (bytes checked before: a stream's frame is the same message after message).
    #[inline]
    fn header(&mut self, known: Option<&[u8]>) -> Option<(Time, &'a [u8])> {
        // The stamp's two fields in one read (the header opens the body, so they are aligned): read
        // apart, they were stored apart, and the caller's 8-byte load of the stamp stalled on them.
        let stamp = u64::from_le_bytes(*self.take(8)?.first_chunk()?);
        let (sec, nanosec) = (stamp as u32 as i32, (stamp >> 32) as u32);
        let frame = self.raw_str()?;
        if !known.is_some_and(|known| same_bytes(known, frame)) {
            std::str::from_utf8(frame).ok()?;
        }
        Some((Time { sec, nanosec }, frame))
    }

    /// Ends the message: what is left is at most the padding the general decoder allows.
    #[inline]
    fn end(self) -> Option<()> {
        (self.bytes.len() - self.at <= MAX_TRAILING_PADDING).then_some(())
    }
}

/// Whether `a` and `b` are the same bytes. Frame ids are short: one of 8 to 16 bytes is compared
/// inline as two words (overlapping where it is shorter than 16), where a call to `memcmp` for every
/// message cost more than the compare.
#[inline]
fn same_bytes(a: &[u8], b: &[u8]) -> bool {
    let n = a.len();
    if n != b.len() {
        return false;
    }
    let words = |s: &[u8]| -> Option<(u64, u64)> {
        let first = u64::from_le_bytes(*s.first_chunk::<8>()?);
        let last = u64::from_le_bytes(*s.last_chunk::<8>()?);
        Some((first, last))
    };
    match (n, words(a), words(b)) {
        (8..=16, Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// A `sequence<double>` in place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct F64s<'a>(&'a [u8]);

impl F64s<'_> {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.0.len() / 8
    }

    /// Whether it holds no value.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The values in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.0.as_chunks::<8>().0.iter().map(|&c| f64::from_le_bytes(c))
    }
}

/// A stamped message's stamp, frame and values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<'a, const N: usize> {
    /// `header.stamp`.
    pub stamp: Time,
    /// `header.frame_id`, as its bytes (valid UTF-8).
    pub frame_id: &'a [u8],
    /// The values in the message's order.
    pub values: [f64; N],
}

/// A header followed by `N` doubles: the layout of every stamped type below.
#[inline]
fn stamped<'a, const N: usize>(data: &'a [u8], known_frame: Option<&[u8]>) -> Option<Stamped<'a, N>> {
    let mut b = Body::of(data)?;
    let (stamp, frame_id) = b.header(known_frame)?;
    let values = b.f64s::<N>()?;
    b.end()?;
    Some(Stamped {
        stamp,
        frame_id,
        values,
    })
}

/// `geometry_msgs/msg/WrenchStamped`: force x, y, z then torque x, y, z.
#[inline]
pub fn wrench<'a>(data: &'a [u8], known_frame: Option<&[u8]>) -> Option<Stamped<'a, 6>> {
    stamped(data, known_frame)
}

/// `geometry_msgs/msg/PoseStamped`: position x, y, z then orientation x, y, z, w.
#[inline]
pub fn pose<'a>(data: &'a [u8], known_frame: Option<&[u8]>) -> Option<Stamped<'a, 7>> {
    stamped(data, known_frame)
}

/// `geometry_msgs/msg/Vector3Stamped`: x, y, z.
#[inline]
pub fn vector3<'a>(data: &'a [u8], known_frame: Option<&[u8]>) -> Option<Stamped<'a, 3>> {
    stamped(data, known_frame)
}

/// A `sensor_msgs/msg/JointState` in place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joints<'a> {
    /// `header.stamp`.
    pub stamp: Time,
    /// `header.frame_id`, as its bytes (valid UTF-8).
    pub frame_id: &'a [u8],
    /// The name list as it is encoded (count, then each string), to compare with another message's.
    pub names: &'a [u8],
    /// Positions (rad).
    pub position: F64s<'a>,
}

/// `sensor_msgs/msg/JointState`. The names are checked for UTF-8 unless their encoding equals
/// `known_names`, the encoding of a name list already decoded, so an unchanged list costs a compare
/// (and the frame unless it is `known_frame`, as for the stamped types).
#[inline]
pub fn joint_state<'a>(
    data: &'a [u8],
    known_frame: Option<&[u8]>,
    known_names: Option<&[u8]>,
) -> Option<Joints<'a>> {
    joint_state_of(data, known_frame, known_names, false)
}

/// [`joint_state`] of a message whose name list is encoded as `known_names` exactly; `None` for any
/// other list (reordered, renamed, longer), which the caller leaves to the general decoder. The
/// list is compared once, where [`joint_state`] and a compare of its answer's names would compare
/// it twice.
#[inline]
pub fn joint_state_named<'a>(
    data: &'a [u8],
    known_frame: Option<&[u8]>,
    known_names: &[u8],
) -> Option<Joints<'a>> {
    joint_state_of(data, known_frame, Some(known_names), true)
}

#[inline(always)]
fn joint_state_of<'a>(
    data: &'a [u8],
    known_frame: Option<&[u8]>,
    known_names: Option<&[u8]>,
    only_known: bool,
) -> Option<Joints<'a>> {
    let mut b = Body::of(data)?;
    let (stamp, frame_id) = b.header(known_frame)?;
    b.align::<4>()?;
    let names_start = b.at;
    let rest = &b.bytes[names_start..];
    let names = match known_names {
        // Walking these bytes from this (4-aligned) offset would read the known list again and end
        // where it ends; the padding between the names is part of what is compared.
        Some(known) if rest.starts_with(known) => {
            b.at += known.len();
            &rest[..known.len()]
        }
        // Another list, whatever it holds: it does not start with the known one, so is not it.
        _ if only_known => return None,
        _ => {
            let count = b.u32()?;
            for _ in 0..count {
                b.str()?;
            }
            b.bytes.get(names_start..b.at)?
        }
    };
    let position = b.f64_seq()?;
    b.f64_seq()?;
    b.f64_seq()?;
    b.end()?;
    Some(Joints {
        stamp,
        frame_id,
        names,
        position,
    })
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::ros::{
        Header, JointState, Point, Pose, PoseStamped, Quaternion, Vector3, Vector3Stamped, Wrench,
        WrenchStamped, decode, encode,
    };

    fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
        Header {
            stamp: Time { sec, nanosec },
            frame_id: frame.into(),
        }
    }

    /// A frame and a name list known from an earlier message.
    type Known<'k> = (Option<&'k [u8]>, Option<&'k [u8]>);

    /// A stamped answer with its values as bits, so that a NaN read is the same NaN.
    fn bits<const N: usize>(s: Option<Stamped<'_, N>>) -> Option<(Time, &[u8], [u64; N])> {
        s.map(|s| (s.stamp, s.frame_id, s.values.map(f64::to_bits)))
    }

    /// Where the fast reader answers, the general decoder decodes the same message.
    fn agree(data: &[u8], known: Known<'_>) {
        // What is known only skips a check: the answer is the same as without it.
        let (frame, names) = known;
        assert_eq!(joint_state(data, frame, names), joint_state(data, None, None));
        if let Some(names) = names {
            // Only the known list, read as without knowing it.
            let unknown = joint_state(data, None, None).filter(|j| j.names == names);
            assert_eq!(joint_state_named(data, frame, names), unknown);
        }
        assert_eq!(bits(wrench(data, frame)), bits(wrench(data, None)));
        assert_eq!(bits(pose(data, frame)), bits(pose(data, None)));
        assert_eq!(bits(vector3(data, frame)), bits(vector3(data, None)));
        if let Some(w) = wrench(data, frame) {
            let g: WrenchStamped = decode(data).expect("the general decoder refuses what the fast one read");
            let (f, t) = (g.wrench.force, g.wrench.torque);
            assert_eq!(
                (w.stamp, w.frame_id),
                (g.header.stamp, g.header.frame_id.as_bytes())
            );
            assert_eq!(
                w.values.map(f64::to_bits),
                [f.x, f.y, f.z, t.x, t.y, t.z].map(f64::to_bits)
            );
        }
        if let Some(p) = pose(data, frame) {
            let g: PoseStamped = decode(data).expect("pose");
            let (x, q) = (g.pose.position, g.pose.orientation);
            assert_eq!(
                (p.stamp, p.frame_id),
                (g.header.stamp, g.header.frame_id.as_bytes())
            );
            assert_eq!(
                p.values.map(f64::to_bits),
                [x.x, x.y, x.z, q.x, q.y, q.z, q.w].map(f64::to_bits)
            );
        }
        if let Some(v) = vector3(data, frame) {
            let g: Vector3Stamped = decode(data).expect("vector3");
            assert_eq!(
                (v.stamp, v.frame_id),
                (g.header.stamp, g.header.frame_id.as_bytes())
            );
            let x = g.vector;
            assert_eq!(v.values.map(f64::to_bits), [x.x, x.y, x.z].map(f64::to_bits));
        }
        if let Some(j) = joint_state(data, frame, names) {
            let g: JointState = decode(data).expect("joint state");
            assert_eq!(
                (j.stamp, j.frame_id),
                (g.header.stamp, g.header.frame_id.as_bytes())
            );
            let position: Vec<u64> = j.position.iter().map(f64::to_bits).collect();
            assert_eq!(
                position,
                g.position.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
        }
    }

    fn samples(sec: i32, nanosec: u32, frame: &str, names: &[String], v: &[f64]) -> Vec<Vec<u8>> {
        let at = |i: usize| v.get(i).copied().unwrap_or(0.5);
        vec![
            encode(&WrenchStamped {
                header: header(sec, nanosec, frame),
                wrench: Wrench {
                    force: Vector3 {
                        x: at(0),
                        y: at(1),
                        z: at(2),
                    },
                    torque: Vector3 {
                        x: at(3),
                        y: at(4),
                        z: at(5),
                    },
                },
            })
            .unwrap(),
            encode(&PoseStamped {
                header: header(sec, nanosec, frame),
                pose: Pose {
                    position: Point {
                        x: at(0),
                        y: at(1),
                        z: at(2),
                    },
                    orientation: Quaternion {
                        x: at(3),
                        y: at(4),
                        z: at(5),
                        w: at(6),
                    },
                },
            })
            .unwrap(),
            encode(&Vector3Stamped {
                header: header(sec, nanosec, frame),
                vector: Vector3 {
                    x: at(0),
                    y: at(1),
                    z: at(2),
                },
            })
            .unwrap(),
            encode(&JointState {
                header: header(sec, nanosec, frame),
                name: names.to_vec(),
                position: v.to_vec(),
                velocity: v.iter().take(names.len() % 3).copied().collect(),
                effort: Vec::new(),
            })
            .unwrap(),
        ]
    }

    #[test]
    fn same_bytes_is_slice_equality_at_every_length_and_every_differing_byte() {
        for n in 0..24u8 {
            let a: Vec<u8> = (0..n).map(|i| i.wrapping_mul(37)).collect();
            assert!(same_bytes(&a, &a.clone()), "{n} bytes");
            assert!(!same_bytes(&a, &a[..a.len().saturating_sub(1)]) || n == 0);
            for at in 0..a.len() {
                let mut b = a.clone();
                b[at] ^= 0x10;
                assert!(!same_bytes(&a, &b), "{n} bytes, byte {at} differs");
            }
        }
    }

    #[test]
    fn every_message_we_write_is_read_by_its_fast_reader() {
        let names: Vec<String> = ["s", "l", "é"].map(String::from).to_vec();
        let m = samples(
            1_767_225_600,
            123,
            "tool0",
            &names,
            &[0.1, -2.5, 3.0, 4.0, 5.0, 6.0, 7.0],
        );
        assert!(wrench(&m[0], None).is_some() && pose(&m[1], None).is_some());
        assert!(vector3(&m[2], None).is_some());
        let j = joint_state(&m[3], None, None).unwrap();
        assert_eq!(j.position.len(), 7);
        // An unchanged name list is compared, not checked again; another one is checked.
        assert_eq!(joint_state(&m[3], Some(j.frame_id), Some(j.names)), Some(j));
        for data in &m {
            agree(data, (Some(j.frame_id), Some(j.names)));
        }
    }

    proptest! {
        #[test]
        fn the_fast_readers_agree_with_the_general_decoder_on_cut_and_flipped_messages(
            sec in any::<i32>(),
            nanosec in any::<u32>(),
            frame in "\\PC{0,12}",
            names in proptest::collection::vec("\\PC{0,6}", 0..4),
            values in proptest::collection::vec(any::<f64>(), 0..8),
            cut in any::<prop::sample::Index>(),
            flip in any::<prop::sample::Index>(),
            bit in 0u8..8,
            pad in 0usize..10,
        ) {
            for data in samples(sec, nanosec, &frame, &names, &values) {
                // The name list of the message as written, as a reader of a stream knows it.
                // The frame and name list of the message as written, as a reader of a stream knows
                // them.
                let j = joint_state(&data, None, None);
                let (frame, names) = (frame.as_bytes(), j.map(|j| j.names.to_vec()));
                for known in [(None, None), (Some(frame), names.as_deref())] {
                    agree(&data, known);
                    agree(&data[..cut.index(data.len() + 1)], known);
                    let mut flipped = data.clone();
                    let at = flip.index(flipped.len());
                    flipped[at] ^= 1 << bit;
                    agree(&flipped, known);
                    let mut padded = data.clone();
                    padded.extend(std::iter::repeat_n(0, pad));
                    agree(&padded, known);
                }
            }
        }
    }
}
