//! Shared samples and a small deterministic mutator.
#![allow(dead_code)]

use nullstiff_schemas::live::{
    JointStateSample, PositionSide, TcpDisplacementSample, TcpPoseSample, TrialEventSample, WrenchSample,
};

/// One sample of every live payload, with values that exercise padding and optional fields.
pub(crate) fn samples() -> (
    JointStateSample,
    WrenchSample,
    TcpPoseSample,
    TcpDisplacementSample,
    TrialEventSample,
) {
    let t = 1_700_000_000_123_456_789;
    (
        JointStateSample::new(
            t,
            41,
            PositionSide::Motor,
            &["joint_1", "joint_2", "joint_3"],
            &[0.1, -0.2, 1.5],
            Some(&[0.01, 0.0, -0.03]),
            None,
        )
        .unwrap(),
        WrenchSample::new(t + 1, 7, "ft_sensor", [1.0, -2.0, 30.5], [0.1, 0.2, -0.3]).unwrap(),
        TcpPoseSample::new(
            t + 2,
            8,
            "base_link",
            [0.4, 0.1, 0.9],
            [0.0, 0.0, 0.38268343, 0.92387953],
        )
        .unwrap(),
        TcpDisplacementSample::new(t + 3, 9, "base_link", [1e-4, -2e-5, 0.0]).unwrap(),
        TrialEventSample::new(
            t + 4,
            3,
            2,
            "step_3",
            [0.0, 10.0, 0.0],
            "tool0",
            "posture 2, load 10 N",
        )
        .unwrap(),
    )
}

/// xorshift64: reproducible and dependency free.
pub(crate) struct XorShift(pub(crate) u64);

impl XorShift {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    pub(crate) fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Flips, overwrites, inserts or cuts bytes.
pub(crate) fn mutate(rng: &mut XorShift, input: &mut Vec<u8>) {
    for _ in 0..1 + rng.below(4) {
        match rng.below(5) {
            0 if !input.is_empty() => {
                let i = rng.below(input.len());
                input[i] ^= 1 << rng.below(8);
            }
            1 if !input.is_empty() => {
                let i = rng.below(input.len());
                input[i] = [0x00, 0xff, 0x7f, 0x80, 0x01][rng.below(5)];
            }
            2 => {
                let i = rng.below(input.len() + 1);
                input.insert(i, rng.next() as u8);
            }
            3 => {
                let len = rng.below(input.len() + 1);
                input.truncate(len);
            }
            _ if input.len() >= 4 => {
                let i = rng.below(input.len() - 3);
                input[i..i + 4].copy_from_slice(&(rng.next() as u32).to_le_bytes());
            }
            _ => {}
        }
    }
}
