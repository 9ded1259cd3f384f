//! The timing of a posture's loads and the tracker's rate, as the data show them: what `analyze plan
//! --like` plans the next trial with. Each ramp is timed by the force along its load, taken as linear:
//! from 10 % to 90 % of the hold's force is 0.8 of it, and its half-force crossing is its middle, so
//! the hold and the zero plateaus are the time between those crossings less half a ramp at each end.

use nalgebra::Vector3;
use nullstiff_schemas::results::LoadTiming;

use crate::segment::{Aligned, Plateau, Span};

/// The shares of the hold's force a ramp is timed between, and its middle.
const LOW: f64 = 0.1;
const HIGH: f64 = 0.9;
const HALF: f64 = 0.5;

/// Where one ramp crosses `LOW`, `HALF` and `HIGH` of the hold's force (s since the first sample).
#[derive(Debug, Clone, Copy)]
struct Ramp {
    low_s: f64,
    half_s: f64,
    high_s: f64,
}

impl Ramp {
    fn duration_s(&self) -> f64 {
        (self.high_s - self.low_s).abs() / (HIGH - LOW)
    }
}

/// The ramps around one hold.
#[derive(Debug, Clone, Copy)]
struct Ramps {
    up: Ramp,
    down: Ramp,
}

/// The force along the load at each sample of `[from, to)`, over the hold's mean force along it.
fn shares(a: &Aligned, hold: Span, from: usize, to: usize) -> Option<Vec<f64>> {
    let n = hold.len();
    if n == 0 || hold.end > a.force_n.len() {
        return None;
    }
    let mean: Vector3<f64> = a.force_n[hold.start..hold.end].iter().sum::<Vector3<f64>>() / n as f64;
    let level = mean.norm();
    if !(level.is_finite() && level > 0.0) {
        return None;
    }
    let along = mean / (level * level);
    Some(a.force_n[from..to].iter().map(|f| f.dot(&along)).collect())
}

/// The time (s since `origin_ns`) at which the share crosses `level` between samples `i` and `i + 1`
/// of `[from, …)`, interpolated linearly.
fn crossing(a: &Aligned, origin_ns: i64, from: usize, shares: &[f64], i: usize, level: f64) -> f64 {
    let t = |k: usize| (a.t_ns[from + k] - origin_ns) as f64 * 1e-9;
    let (s0, s1) = (shares[i], shares[i + 1]);
    let w = if s1 != s0 {
        ((level - s0) / (s1 - s0)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    t(i) + w * (t(i + 1) - t(i))
}

/// The ramps of the hold `hold`, searched no further back than `lower` and no further on than
/// `upper`; `None` where the force does not fall to 10 % within them.
fn ramps(a: &Aligned, origin_ns: i64, hold: Span, lower: usize, upper: usize) -> Option<Ramps> {
    let upper = upper.min(a.force_n.len()).min(a.t_ns.len());
    if !(lower < hold.start && hold.end < upper) {
        return None;
    }
    let before = shares(a, hold, lower, hold.start + 1)?;
    let after = shares(a, hold, hold.end - 1, upper)?;
    // Walking back from the hold: the last sample below each share, then the crossing after it.
    let up = |level: f64| {
        let i = before.iter().rposition(|&s| s < level)?;
        (i + 1 < before.len()).then(|| crossing(a, origin_ns, lower, &before, i, level))
    };
    // Walking on from the hold: the first sample below each share, and the crossing before it.
    let down = |level: f64| {
        let i = after.iter().position(|&s| s < level)?;
        (i > 0).then(|| crossing(a, origin_ns, hold.end - 1, &after, i - 1, level))
    };
    Some(Ramps {
        up: Ramp {
            low_s: up(LOW)?,
            half_s: up(HALF)?,
            high_s: up(HIGH)?,
        },
        down: Ramp {
            low_s: down(LOW)?,
            half_s: down(HALF)?,
            high_s: down(HIGH)?,
        },
    })
}

/// The timing of each of a posture's loads, in order; `None` for a load whose ramps the force does
/// not show. Each ramp is searched for between the neighbouring holds, or the posture's outer zero
/// plateaus, so that a posture gives the same whether its samples are the file's or its own, and the
/// times are taken from `origin_ns` (the posture's first sample used).
pub(super) fn load_timings(a: &Aligned, plateaus: &[Plateau], origin_ns: i64) -> Vec<Option<LoadTiming>> {
    let found: Vec<Option<Ramps>> = (0..plateaus.len())
        .map(|k| {
            let p = &plateaus[k];
            let lower = match k.checked_sub(1) {
                Some(before) => plateaus[before].span.end,
                None => p.zero_before.start,
            };
            let upper = match plateaus.get(k + 1) {
                Some(next) => next.span.start,
                None => p.zero_after.map_or(a.t_ns.len(), |z| z.end),
            };
            ramps(a, origin_ns, p.span, lower, upper)
        })
        .collect();
    found
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let r = r.as_ref()?;
            let (up, down) = (r.up.duration_s(), r.down.duration_s());
            let zero_after_s = found.get(k + 1).copied().flatten().and_then(|next| {
                let zero = next.up.half_s - r.down.half_s - 0.5 * (down + next.up.duration_s());
                (zero > 0.0).then_some(zero)
            });
            Some(LoadTiming {
                ramp_up_s: up,
                hold_s: (r.down.half_s - r.up.half_s - 0.5 * (up + down)).max(0.0),
                ramp_down_s: down,
                zero_after_s,
            })
        })
        .collect()
}

/// Distinct tracker samples per second over `spans` (Hz); `None` without two of them.
pub(super) fn tracker_rate_hz(a: &Aligned, spans: &[Span]) -> Option<f64> {
    let (mut intervals, mut ns) = (0usize, 0i64);
    for s in spans {
        let end = s.end.min(a.tracker_t_ns.len());
        let stamps = &a.tracker_t_ns[s.start.min(end)..end];
        let distinct = stamps.windows(2).filter(|w| w[0] != w[1]).count();
        if let (Some(first), Some(last)) = (stamps.first(), stamps.last())
            && last > first
        {
            intervals += distinct;
            ns += last - first;
        }
    }
    (intervals > 0 && ns > 0).then(|| intervals as f64 / (ns as f64 * 1e-9))
}
