//! The plateaus of a posture: its samples split into zero and load windows by the force magnitude (or
//! by the trial events), each load's hold, and the zero plateaus it is referenced to.

use nalgebra::Vector3;

use super::align::mean_q;
use super::postures::EventWindow;
use super::settle::{Load, PlateauSettling, Settler, Settling};
use super::{Aligned, MeanJoints, Plateau, PostureSegment, Span};
use crate::error::Result;

/// The samples in `[from, to)`; empty, never inverted, when a foreign file's events run backwards.
pub(super) fn span_of(t: &[i64], from: i64, to: i64) -> Span {
    let start = t.partition_point(|&x| x < from);
    Span {
        start,
        end: t.partition_point(|&x| x < to).max(start),
    }
}

/// Posture `index` of an event segmentation: its windows on the samples of `a`, which must hold them.
pub fn posture_of_events(
    index: usize,
    windows: &[EventWindow],
    a: &Aligned,
    joints: MeanJoints<'_>,
) -> Result<PostureSegment> {
    let spans: Vec<(String, Span)> = windows
        .iter()
        .map(|w| (w.label.clone(), span_of(&a.t_ns, w.from_ns, w.to_ns)))
        .collect();
    posture_from_windows(index, &spans, a, joints)
}

fn is_zero_label(label: &str) -> bool {
    label.is_empty() || label == "zero"
}

/// A zero window loses this fraction of its samples at each end ([`settled`]).
pub(crate) const ZERO_TRIM_DIVISOR: usize = 10;

/// Trims a zero window to its settled part (drops the first and last 10 %).
pub(super) fn settled(span: Span) -> Span {
    let trim = span.len() / ZERO_TRIM_DIVISOR;
    Span {
        start: span.start + trim,
        end: span.end - trim,
    }
}

/// The hold of a load window: samples at ≥ 97 % of the window's 90th-percentile force magnitude.
fn hold_of(window: Span, a: &Aligned) -> Option<Span> {
    let mags: Vec<f64> = (window.start..window.end).map(|i| a.force_n[i].norm()).collect();
    if mags.len() < 3 {
        return None;
    }
    let mut sorted = mags.clone();
    let level = *sorted
        .select_nth_unstable_by((mags.len() * 9) / 10, f64::total_cmp)
        .1;
    let first = mags.iter().position(|&m| m >= 0.97 * level)?;
    let last = mags.iter().rposition(|&m| m >= 0.97 * level)?;
    (last > first).then_some(Span {
        start: window.start + first,
        end: window.start + last + 1,
    })
}

/// A posture from its windows: each load's hold and the zero plateaus around it, their starts moved
/// past any transient ([`Settler`]).
pub(super) fn posture_from_windows(
    index: usize,
    windows: &[(String, Span)],
    a: &Aligned,
    joints: MeanJoints<'_>,
) -> Result<PostureSegment> {
    posture_settled_or_not(index, windows, a, joints, true)
}

/// [`posture_of_samples`] as it was without the settling test: holds from 97 % of their force, zero
/// plateaus 10 % into their windows. What the tests measure the settling test against.
#[cfg(test)]
pub(crate) fn unsettled_posture_of_samples(a: &Aligned, span: Span) -> Result<Option<PostureSegment>> {
    let windows = force_windows(a, span);
    let segment = posture_settled_or_not(0, &windows, a, MeanJoints::Aligned, false)?;
    Ok((!segment.plateaus.is_empty()).then_some(segment))
}

/// [`posture_of_events`] as it was without the settling test.
#[cfg(test)]
pub(crate) fn unsettled_posture_of_events(
    index: usize,
    windows: &[EventWindow],
    a: &Aligned,
) -> Result<PostureSegment> {
    let spans: Vec<(String, Span)> = windows
        .iter()
        .map(|w| (w.label.clone(), span_of(&a.t_ns, w.from_ns, w.to_ns)))
        .collect();
    posture_settled_or_not(index, &spans, a, MeanJoints::Aligned, false)
}

fn posture_settled_or_not(
    index: usize,
    windows: &[(String, Span)],
    a: &Aligned,
    joints: MeanJoints<'_>,
    settle: bool,
) -> Result<PostureSegment> {
    // The candidates: each zero window without its first and last 10 % (the ramps' edges), each hold
    // from 97 % of its force. The settling test only moves their starts later, so a trial without
    // transients keeps them.
    let zero_windows: Vec<Span> = windows
        .iter()
        .filter(|(l, s)| is_zero_label(l) && !s.is_empty())
        .map(|(_, s)| *s)
        .collect();
    let mut loads = Vec::new();
    for (k, (label, span)) in windows.iter().enumerate() {
        if span.is_empty() || is_zero_label(label) {
            continue;
        }
        let before = windows[..k]
            .iter()
            .rev()
            .find(|(l, s)| is_zero_label(l) && !s.is_empty())
            .map(|(_, s)| *s);
        let after = windows[k + 1..]
            .iter()
            .find(|(l, s)| is_zero_label(l) && !s.is_empty())
            .map(|(_, s)| *s);
        let (Some(zero_before), Some(hold)) = (before.or(after), hold_of(*span, a)) else {
            continue;
        };
        loads.push((
            label.clone(),
            *span,
            hold,
            zero_before,
            after.filter(|_| before.is_some()),
        ));
    }
    let candidates: Vec<Load> = loads
        .iter()
        .map(|&(_, _, hold, before, after)| Load {
            hold,
            zero_before: settled(before),
            zero_after: after.map(settled),
        })
        .collect();
    let spans: Vec<Span> = zero_windows
        .iter()
        .map(|&w| settled(w))
        .chain(candidates.iter().map(|l| l.hold))
        .collect();
    let settler = Settler::new(a, &candidates, &spans);
    let settle = |span: Span, from: usize, load: Option<usize>| match settle {
        true => settler.settle(span, from, load),
        false => (span, Settling::untested(a, from, span.start)),
    };
    let zeros: Vec<(Span, Span, Settling)> = zero_windows
        .iter()
        .map(|&w| {
            let (span, settling) = settle(settled(w), w.start, None);
            (w, span, settling)
        })
        .collect();
    let zero_of = |window: Span| {
        zeros
            .iter()
            .find(|(w, _, _)| *w == window)
            .map_or((settled(window), Settling::default()), |&(_, s, settling)| {
                (s, settling)
            })
    };
    let mut warnings = Vec::new();
    let mut plateaus = Vec::new();
    for (k, (label, window, hold, before, after)) in loads.into_iter().enumerate() {
        let (span, hold_settling) = settle(hold, hold.start, Some(k));
        let (zero_before, before_settling) = zero_of(before);
        let after = after.map(zero_of);
        if !hold_settling.settled {
            warnings.push(format!(
                "posture {index} {label}: the TCP was still settling halfway through the hold; its \
                 second half is used"
            ));
        }
        if after.is_some_and(|(_, s)| !s.settled) {
            warnings.push(format!(
                "posture {index}: the TCP was still settling halfway through the zero plateau after \
                 {label}; its second half is used"
            ));
        }
        plateaus.push(Plateau {
            label,
            span,
            window,
            zero_before,
            zero_after: after.map(|(s, _)| s),
            settling: PlateauSettling {
                hold: hold_settling,
                zero_before: before_settling,
                zero_after: after.map(|(_, s)| s).unwrap_or_default(),
            },
        });
    }
    let zero_spans: Vec<Span> = zeros.iter().map(|&(_, s, _)| s).collect();
    Ok(PostureSegment {
        index,
        q_rad: match joints {
            MeanJoints::Aligned => mean_q(a, &zero_spans),
            MeanJoints::Streams(rows, streams) => rows.mean(streams, &zero_spans),
        },
        plateaus,
        warnings,
    })
}

/// Posture `index` of automatic segmentation over the samples `span` of `a`: its load and zero
/// plateaus found by the force magnitude; `None` if it has no load plateau.
pub fn posture_of_samples(
    index: usize,
    a: &Aligned,
    span: Span,
    joints: MeanJoints<'_>,
) -> Result<Option<PostureSegment>> {
    let windows = force_windows(a, span);
    let segment = posture_from_windows(index, &windows, a, joints)?;
    Ok((!segment.plateaus.is_empty()).then_some(segment))
}

/// Splits a posture's samples into zero and load windows by the force magnitude. A slow ramp crosses
/// any one threshold many times in the sensor's noise, and each crossing would open a window of its
/// own; so the magnitude must rise above 15 % of the peak to start a load and fall below 5 % to end it.
/// A zero window then keeps only the samples between its first and last below 3 % of the peak, so
/// the tails of slow ramps stay out of the zero plateaus.
pub(super) fn force_windows(a: &Aligned, span: Span) -> Vec<(String, Span)> {
    let mags: Vec<f64> = (span.start..span.end).map(|i| a.force_n[i].norm()).collect();
    if mags.is_empty() {
        return Vec::new();
    }
    let mut sorted = mags.clone();
    let peak = *sorted
        .select_nth_unstable_by((mags.len() * 99) / 100, f64::total_cmp)
        .1;
    let (enter, leave, rest) = (0.15 * peak, 0.05 * peak, 0.03 * peak);
    let mut loaded = Vec::with_capacity(mags.len());
    let mut state = mags[0] > enter;
    for &m in &mags {
        state = if state { m >= leave } else { m > enter };
        loaded.push(state);
    }
    let mut windows: Vec<(String, Span)> = Vec::new();
    let mut k = 0;
    while k < mags.len() {
        let state = loaded[k];
        let mut j = k;
        while j < mags.len() && loaded[j] == state {
            j += 1;
        }
        let (mut from, mut to) = (k, j);
        if !state {
            from = (k..j).find(|&i| mags[i] < rest).unwrap_or(j);
            to = (from..j)
                .rposition(|i| mags[i] < rest)
                .map_or(from, |r| from + r + 1);
        }
        let s = Span {
            start: span.start + from,
            end: span.start + to,
        };
        if s.len() >= 5 {
            let label = if state {
                direction_label(a, s)
            } else {
                "zero".to_string()
            };
            windows.push((label, s));
        }
        k = j;
    }
    windows
}

/// `x+`, `y-`, … from the dominant component of the mean force.
fn direction_label(a: &Aligned, s: Span) -> String {
    let mean: Vector3<f64> = (s.start..s.end).map(|i| a.force_n[i]).sum::<Vector3<f64>>() / s.len() as f64;
    let (axis, value) = mean
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
        .map(|(i, v)| (i, *v))
        .unwrap_or((0, 0.0));
    format!(
        "{}{}",
        ["x", "y", "z"][axis],
        if value >= 0.0 { "+" } else { "-" }
    )
}
