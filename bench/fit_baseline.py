#!/usr/bin/env python3
"""The plain Python baseline of `analyze fit`: what a lab would write with mcap, mcap-ros2-support and
numpy. Reads the trial, segments it by its trial events, takes the hold of each load (force within 3 %
of its level), references the displacement to the zero plateau before it, and fits Δx = C F + offset by
least squares per posture; Kx = C⁻¹.

    pip install mcap mcap-ros2-support numpy
    python3 bench/fit_baseline.py TRIAL.mcap
"""

import sys
import time

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def main(path):
    t0 = time.perf_counter()
    wt, wf, pt, pp, events = [], [], [], [], []
    with open(path, "rb") as f:
        for schema, channel, message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if channel.topic == "/wrench":
                wt.append(stamp(msg.header))
                wf.append((msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z))
            elif channel.topic == "/tcp_pose":
                pt.append(stamp(msg.header))
                p = msg.pose.position
                pp.append((p.x, p.y, p.z))
            elif channel.topic == "/trial/events":
                events.append((stamp(msg.header), msg.posture_index, msg.load_step))
    wt, wf, pt, pp = np.array(wt), np.array(wf), np.array(pt), np.array(pp)
    t_read = time.perf_counter() - t0
    # Nearest tracker sample for every wrench sample.
    idx = np.clip(np.searchsorted(pt, wt), 1, len(pt) - 1)
    idx -= (wt - pt[idx - 1]) < (pt[idx] - wt)
    xp = pp[idx]
    events.sort()
    ends = [e[0] for e in events[1:]] + [wt[-1] + 1]
    by_posture = {}
    zero = None
    for (t, posture, label), end in zip(events, ends):
        sel = (wt >= t) & (wt < end)
        if label in ("zero", ""):
            zero = (xp[sel].mean(axis=0), wf[sel].mean(axis=0))
            continue
        if label == "move" or zero is None:
            continue
        mag = np.linalg.norm(wf[sel], axis=1)
        hold = mag >= 0.97 * np.percentile(mag, 90)
        dx = xp[sel][hold] - zero[0]
        f = wf[sel][hold] - zero[1]
        by_posture.setdefault(posture, []).append((f, dx))
    results = []
    for posture, loads in sorted(by_posture.items()):
        f = np.vstack([l[0] for l in loads])
        dx = np.vstack([l[1] for l in loads])
        a = np.hstack([f, np.ones((len(f), 1))])
        coef, *_ = np.linalg.lstsq(a, dx, rcond=None)
        c = coef[:3].T
        c = 0.5 * (c + c.T)
        results.append((posture, np.linalg.inv(c)))
    total = time.perf_counter() - t0
    for posture, kx in results:
        print(f"posture {posture}: Kx diag {np.diag(kx).round(1)}")
    print(f"python baseline: read+decode {t_read:.2f} s, total {total:.2f} s, {len(wt) + len(pt)} samples")


if __name__ == "__main__":
    main(sys.argv[1])
