//! The plateaus of a posture: its samples split into zero and load windows by the force magnitude (or
//! by the trial events), each load's hold, and the zero plateaus it is referenced to.

use nalgebra::Vector3;

use super::align::mean_q;
use super::postures::EventWindow;
use super::{Aligned, MeanJoints, Plateau, PostureSegment, Span};
use crate::error::Result;

/// The samples in `[from, to)`; empty, never inverted, when a foreign file's events run backwards.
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

/// Trims a zero window to its settled part (drops the first and last 10 %).
pub(super) fn settled(span: Span) -> Span {
    let trim = span.len() / 10;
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

pub(super) fn posture_from_windows(
    index: usize,
    windows: &[(String, Span)],
    a: &Aligned,
    joints: MeanJoints<'_>,
) -> Result<PostureSegment> {
    let mut plateaus = Vec::new();
    let mut zeros = Vec::new();
    for (k, (label, span)) in windows.iter().enumerate() {
        if span.is_empty() {
            continue;
        }
        if is_zero_label(label) {
            zeros.push(settled(*span));
            continue;
        }
        let before = windows[..k]
            .iter()
            .rev()
            .find(|(l, s)| is_zero_label(l) && !s.is_empty())
            .map(|(_, s)| settled(*s));
        let after = windows[k + 1..]
            .iter()
            .find(|(l, s)| is_zero_label(l) && !s.is_empty())
            .map(|(_, s)| settled(*s));
        let (Some(zero_before), Some(hold)) = (before.or(after), hold_of(*span, a)) else {
            continue;
        };
        plateaus.push(Plateau {
            label: label.clone(),
            span: hold,
            window: *span,
            zero_before,
            zero_after: after.filter(|_| before.is_some()),
        });
    }
    Ok(PostureSegment {
        index,
        q_rad: match joints {
            MeanJoints::Aligned => mean_q(a, &zeros),
            MeanJoints::Streams(rows, streams) => rows.mean(streams, &zeros),
        },
        plateaus,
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
