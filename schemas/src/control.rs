//! Request-response payloads that control a running rig gateway: `#[repr(C)]`, fixed-size,
//! [`ZeroCopySend`], like the [`live`](crate::live) samples.
//!
//! The Net F/T gateway (`acquire netft`) serves [`NetFtRequest`] → [`NetFtResponse`] on
//! [`netft_control_service_name`](crate::netft_control_service_name). A tare request gets two
//! responses: [`NetFtState::Accepted`] at once (with the gateway's record rate, so the client can size
//! its deadline), then [`NetFtState::Done`] with the new bias once the samples are averaged; or one
//! [`NetFtState::Rejected`] with the reason. Fields written by another process are plain integers,
//! decoded by [`NetFtCommand::from_code`] and [`NetFtState::from_code`], which never trust them.

use iceoryx2::prelude::ZeroCopySend;

use crate::live::{FixedString, NOTE_BYTES};

/// What a [`NetFtRequest`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetFtCommand {
    /// Average the next `samples` records and subtract the mean from then on (1).
    Tare,
}

impl NetFtCommand {
    /// The command's code in [`NetFtRequest::command`].
    pub const fn code(self) -> u32 {
        match self {
            Self::Tare => 1,
        }
    }

    /// The command of a code; `None` for a code this version does not know.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Tare),
            _ => None,
        }
    }
}

/// Where a request stands, in [`NetFtResponse::state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetFtState {
    /// Taken: the tare averages the next `samples` records (1).
    Accepted,
    /// Finished: `force_n` and `torque_nm` hold the bias now subtracted (2).
    Done,
    /// Refused or abandoned; `message` says why (3).
    Rejected,
}

impl NetFtState {
    /// The state's code in [`NetFtResponse::state`].
    pub const fn code(self) -> u32 {
        match self {
            Self::Accepted => 1,
            Self::Done => 2,
            Self::Rejected => 3,
        }
    }

    /// The state of a code; `None` for a code this version does not know.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Accepted),
            2 => Some(Self::Done),
            3 => Some(Self::Rejected),
            _ => None,
        }
    }
}

/// A command to the Net F/T gateway. 16 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("nullstiff::NetFtRequest/1")]
pub struct NetFtRequest {
    /// When it was sent, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// [`NetFtCommand`] code.
    pub command: u32,
    /// Records the tare averages (at least 1).
    pub samples: u32,
}

const _: () = assert!(size_of::<NetFtRequest>() == 16);

impl NetFtRequest {
    /// A tare from the next `samples` records.
    pub const fn tare(stamp_ns: u64, samples: u32) -> Self {
        Self {
            stamp_ns,
            command: NetFtCommand::Tare.code(),
            samples,
        }
    }
}

/// The gateway's answer to a [`NetFtRequest`]. 200 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("nullstiff::NetFtResponse/1")]
pub struct NetFtResponse {
    /// When the state was reached, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// [`NetFtState`] code.
    pub state: u32,
    /// Records averaged (done) or to be averaged (accepted).
    pub samples: u32,
    /// The gateway's nominal record rate (Hz).
    pub rate_hz: f64,
    /// Force bias (N), x y z in the wrench's frame; valid when done.
    pub force_n: [f64; 3],
    /// Torque bias (N·m), x y z in the wrench's frame; valid when done.
    pub torque_nm: [f64; 3],
    /// Why a request was rejected; empty otherwise.
    pub message: FixedString<NOTE_BYTES>,
}

const _: () = assert!(size_of::<NetFtResponse>() == 200);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_unknown_codes_are_none() {
        for state in [NetFtState::Accepted, NetFtState::Done, NetFtState::Rejected] {
            assert_eq!(NetFtState::from_code(state.code()), Some(state));
        }
        assert_eq!(NetFtState::from_code(0), None);
        assert_eq!(
            NetFtCommand::from_code(NetFtCommand::Tare.code()),
            Some(NetFtCommand::Tare)
        );
        assert_eq!(NetFtCommand::from_code(7), None);
        let request = NetFtRequest::tare(5, 100);
        assert_eq!(NetFtCommand::from_code(request.command), Some(NetFtCommand::Tare));
        assert_eq!(request.samples, 100);
    }
}
