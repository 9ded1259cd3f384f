//! Postures of a few hundred samples for segmentation's tests and the reader's.

use nalgebra::Vector3;

use super::{Aligned, Span};

/// Samples of each zero plateau of [`posture_forces`].
pub(crate) const ZERO: usize = 40;
/// Samples of each ramp.
pub(crate) const RAMP: usize = 4;
/// Samples of each hold.
pub(crate) const HOLD: usize = 60;

/// One posture's force: zero, then per load a ramp up, a hold, a ramp down and zero again; with a
/// ripple of ±1 % on the holds. Returns the forces and the hold spans.
pub(crate) fn posture_forces(start: usize, loads: &[Vector3<f64>]) -> (Vec<Vector3<f64>>, Vec<Span>) {
    let mut f = vec![Vector3::zeros(); ZERO];
    let mut holds = Vec::new();
    for load in loads {
        f.extend((1..=RAMP).map(|k| load * (k as f64 / (RAMP + 1) as f64)));
        let from = start + f.len();
        f.extend((0..HOLD).map(|k| load * (1.0 + 0.01 * (k as f64).sin())));
        holds.push(Span {
            start: from,
            end: from + HOLD,
        });
        f.extend((1..=RAMP).rev().map(|k| load * (k as f64 / (RAMP + 1) as f64)));
        f.extend(vec![Vector3::zeros(); ZERO]);
    }
    (f, holds)
}

pub(crate) fn aligned(force_n: Vec<Vector3<f64>>, q_rad: Vec<Vec<f64>>) -> Aligned {
    let t_ns: Vec<i64> = (0..force_n.len() as i64).map(|k| k * 1_000_000).collect();
    Aligned {
        position_m: vec![Vector3::zeros(); force_n.len()],
        tracker_t_ns: t_ns.clone(),
        t_ns,
        force_n,
        q_rad,
    }
}

/// The settled part of the zero plateau `k` of a posture starting at `start` (10 % trimmed).
pub(crate) fn zero_span(start: usize, k: usize) -> Span {
    let from = start + k * (ZERO + 2 * RAMP + HOLD);
    Span {
        start: from + ZERO / 10,
        end: from + ZERO - ZERO / 10,
    }
}
