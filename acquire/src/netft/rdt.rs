//! The ATI Net F/T Raw Data Transfer (RDT) protocol: requests, records, datagrams.
//!
//! The gateway sends an 8-byte request to UDP port 49152 of the sensor (uint16 header 0x1234,
//! uint16 command, uint32 sample count, big-endian); the sensor answers with 36-byte big-endian
//! records (uint32 rdt_sequence, uint32 ft_sequence, uint32 status, int32 Fx Fy Fz Tx Ty Tz in counts).
//! In buffered mode one datagram holds several records.

/// The sensor's RDT port.
pub const RDT_PORT: u16 = 49152;
/// Header of every RDT request.
pub const RDT_HEADER: u16 = 0x1234;
/// Bytes of one RDT request.
pub const REQUEST_BYTES: usize = 8;
/// Bytes of one RDT record.
pub const RECORD_BYTES: usize = 36;

/// An RDT command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Stop streaming (0x0000).
    Stop,
    /// Start real-time streaming, one record per datagram (0x0002).
    StartRealtime,
    /// Start buffered streaming, several records per datagram (0x0003).
    StartBuffered,
}

impl Command {
    /// The command's code.
    pub const fn code(self) -> u16 {
        match self {
            Self::Stop => 0x0000,
            Self::StartRealtime => 0x0002,
            Self::StartBuffered => 0x0003,
        }
    }

    /// The command of a code.
    pub const fn from_code(code: u16) -> Option<Self> {
        match code {
            0x0000 => Some(Self::Stop),
            0x0002 => Some(Self::StartRealtime),
            0x0003 => Some(Self::StartBuffered),
            _ => None,
        }
    }
}

/// The 8-byte request: header, command, sample count (0 = infinite), big-endian.
pub fn encode_request(command: Command, sample_count: u32) -> [u8; REQUEST_BYTES] {
    let mut out = [0; REQUEST_BYTES];
    out[0..2].copy_from_slice(&RDT_HEADER.to_be_bytes());
    out[2..4].copy_from_slice(&command.code().to_be_bytes());
    out[4..8].copy_from_slice(&sample_count.to_be_bytes());
    out
}

/// A request parsed back (what a simulated sensor does); `None` if it is not one.
pub fn decode_request(bytes: &[u8]) -> Option<(Command, u32)> {
    let bytes: &[u8; REQUEST_BYTES] = bytes.try_into().ok()?;
    if u16::from_be_bytes([bytes[0], bytes[1]]) != RDT_HEADER {
        return None;
    }
    let command = Command::from_code(u16::from_be_bytes([bytes[2], bytes[3]]))?;
    Some((
        command,
        u32::from_be_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]),
    ))
}

/// One RDT record, in counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RdtRecord {
    /// Sequence number of the RDT record (one per record sent).
    pub rdt_sequence: u32,
    /// Sequence number of the sensor's internal sample.
    pub ft_sequence: u32,
    /// Status word; 0 = ok.
    pub status: u32,
    /// Fx Fy Fz Tx Ty Tz, counts.
    pub counts: [i32; 6],
}

impl RdtRecord {
    /// The 36 big-endian bytes.
    pub fn encode(&self) -> [u8; RECORD_BYTES] {
        let mut out = [0; RECORD_BYTES];
        out[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        out[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        out[8..12].copy_from_slice(&self.status.to_be_bytes());
        for (i, c) in self.counts.iter().enumerate() {
            out[12 + 4 * i..16 + 4 * i].copy_from_slice(&c.to_be_bytes());
        }
        out
    }

    fn decode(bytes: &[u8; RECORD_BYTES]) -> Self {
        let word = |i: usize| [bytes[4 * i], bytes[4 * i + 1], bytes[4 * i + 2], bytes[4 * i + 3]];
        let mut counts = [0; 6];
        for (i, c) in counts.iter_mut().enumerate() {
            *c = i32::from_be_bytes(word(3 + i));
        }
        Self {
            rdt_sequence: u32::from_be_bytes(word(0)),
            ft_sequence: u32::from_be_bytes(word(1)),
            status: u32::from_be_bytes(word(2)),
            counts,
        }
    }
}

/// Why a datagram was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DatagramError {
    /// Fewer bytes than one record.
    #[error("short datagram: {len} bytes, a record has {RECORD_BYTES}")]
    Short {
        /// Its length.
        len: usize,
    },
    /// More bytes than one record in real-time mode.
    #[error("long datagram: {len} bytes, a real-time record has {RECORD_BYTES}")]
    Long {
        /// Its length.
        len: usize,
    },
    /// Not a whole number of records in buffered mode.
    #[error("datagram of {len} bytes is not a whole number of {RECORD_BYTES}-byte records")]
    Misaligned {
        /// Its length.
        len: usize,
    },
}

/// How far RDT sequence `a` is ahead of `b`, in serial-number arithmetic (RFC 1982) on 32 bits:
/// positive if `a` comes after `b` within half the number space, negative if before, so that
/// `0xffff_fffe` → `1` is 3 records forward, not 4 billion back. A step of exactly 2³¹ (which RFC 1982
/// leaves undefined) counts as backwards.
pub fn serial_step(a: u32, b: u32) -> i64 {
    i64::from(a.wrapping_sub(b) as i32)
}

/// The records of one datagram: exactly one in real-time mode, one or more in buffered mode.
pub fn parse_datagram(bytes: &[u8], buffered: bool) -> Result<Vec<RdtRecord>, DatagramError> {
    let len = bytes.len();
    if len < RECORD_BYTES {
        return Err(DatagramError::Short { len });
    }
    if !buffered && len != RECORD_BYTES {
        return Err(DatagramError::Long { len });
    }
    if !len.is_multiple_of(RECORD_BYTES) {
        return Err(DatagramError::Misaligned { len });
    }
    Ok(bytes
        .chunks_exact(RECORD_BYTES)
        .filter_map(|c| <&[u8; RECORD_BYTES]>::try_from(c).ok())
        .map(RdtRecord::decode)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::netft::Calibration;

    #[test]
    fn requests_are_eight_big_endian_bytes() {
        assert_eq!(
            encode_request(Command::StartRealtime, 0),
            [0x12, 0x34, 0, 2, 0, 0, 0, 0]
        );
        assert_eq!(
            encode_request(Command::StartBuffered, 10),
            [0x12, 0x34, 0, 3, 0, 0, 0, 10]
        );
        assert_eq!(encode_request(Command::Stop, 0), [0x12, 0x34, 0, 0, 0, 0, 0, 0]);
        assert_eq!(
            decode_request(&encode_request(Command::StartBuffered, 7)),
            Some((Command::StartBuffered, 7))
        );
        assert_eq!(decode_request(&[0x43, 0x21, 0, 2, 0, 0, 0, 0]), None);
        assert_eq!(decode_request(&[0x12, 0x34, 0, 2]), None);
    }

    #[test]
    fn serial_steps_go_forward_across_the_wrap() {
        assert_eq!(serial_step(5, 2), 3);
        assert_eq!(serial_step(2, 5), -3);
        assert_eq!(serial_step(1, u32::MAX - 1), 3, "2^32-2 → 1 is 3 forward");
        assert_eq!(serial_step(u32::MAX - 1, 1), -3);
        assert_eq!(serial_step(0, u32::MAX), 1);
        assert_eq!(serial_step(7, 7), 0);
        assert_eq!(serial_step(1 << 31, 0), -(1 << 31));
        assert_eq!(serial_step((1 << 31) - 1, 0), (1 << 31) - 1);
    }

    #[test]
    fn stray_datagram_sizes_are_errors_not_records() {
        let record = RdtRecord::default().encode();
        for len in [0, 1, 8, 35] {
            assert_eq!(
                parse_datagram(&vec![0x5a; len], false),
                Err(DatagramError::Short { len })
            );
            assert_eq!(
                parse_datagram(&vec![0x5a; len], true),
                Err(DatagramError::Short { len })
            );
        }
        for len in [37, 71, 72, 1500, 65_507] {
            assert_eq!(
                parse_datagram(&vec![0x5a; len], false),
                Err(DatagramError::Long { len })
            );
        }
        for len in [37, 71, 1500, 65_507] {
            assert_eq!(
                parse_datagram(&vec![0x5a; len], true),
                Err(DatagramError::Misaligned { len })
            );
        }
        assert_eq!(parse_datagram(&record, true).map(|r| r.len()), Ok(1));
    }

    #[test]
    fn records_parse_and_bad_datagrams_are_errors() {
        let record = RdtRecord {
            rdt_sequence: 7,
            ft_sequence: 70,
            status: 0x8000_0000,
            counts: [1_000_000, -2_000_000, 3, -4, 5, i32::MIN],
        };
        let bytes = record.encode();
        assert_eq!(&bytes[0..4], &[0, 0, 0, 7]);
        assert_eq!(&bytes[8..12], &[0x80, 0, 0, 0]);
        assert_eq!(parse_datagram(&bytes, false).unwrap(), [record]);
        assert_eq!(
            parse_datagram(&bytes[..35], false),
            Err(DatagramError::Short { len: 35 })
        );
        assert_eq!(
            parse_datagram(b"garbage", false),
            Err(DatagramError::Short { len: 7 })
        );
        let two = [bytes, bytes].concat();
        assert_eq!(parse_datagram(&two, false), Err(DatagramError::Long { len: 72 }));
        assert_eq!(parse_datagram(&two, true).unwrap(), [record, record]);
        assert_eq!(
            parse_datagram(&two[..40], true),
            Err(DatagramError::Misaligned { len: 40 })
        );
        let cal = Calibration::new(1e6, 1e6).unwrap();
        let (f, t) = cal.convert(&record);
        assert_eq!(f, [1.0, -2.0, 3e-6]);
        assert_eq!(t[0], -4e-6);
        assert!(Calibration::new(0.0, 1.0).is_err());
    }
}
