#!/usr/bin/env python3
"""Coverage of the printed 95 % intervals through the whole pipeline: `datasets generate` writes trials
with ground truth, `analyze fit --json` fits them, and this counts how often the interval of each Kx
element holds the truth. The truth is what a noise-free fit of the same protocol returns
(`kx_secant_n_per_m` of the ground truth when the file has it, else `kx_n_per_m`).

    bench/coverage.py --config trial.toml --seeds 20 [--robot sia10f-planar] [--bin DIR]

Prints one line per noise model and exits 1 when the coverage is below --min (default 0.90).
Standard library only; the binaries come from $CARGO_TARGET_DIR/release unless --bin says otherwise.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="trial TOML for datasets generate")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--robot", default="sia10f-planar")
    ap.add_argument("--min", type=float, default=0.90, help="least coverage accepted")
    target = os.environ.get("CARGO_TARGET_DIR", os.path.expanduser("~/.cache/nullstiff-target"))
    ap.add_argument("--bin", default=os.path.join(target, "release"))
    args = ap.parse_args()
    hits = total = 0
    sq = half = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(1, args.seeds + 1):
            mcap = os.path.join(tmp, f"trial-{seed}.mcap")
            subprocess.run(
                [os.path.join(args.bin, "datasets"), "generate", "--robot", args.robot, "--config", args.config,
                 "--seed", str(seed), "--out", mcap],
                check=True, stdout=subprocess.DEVNULL)
            out = subprocess.run([os.path.join(args.bin, "analyze"), "fit", mcap, "--json"],
                                 check=True, capture_output=True, text=True).stdout
            fit = json.loads(out)
            truth = fit["files"][0]["ground_truth"]["postures"]
            for p in fit["postures"]:
                t = min(truth, key=lambda g: sum((a - b) ** 2 for a, b in zip(g["q_rad"], p["q"])))
                kx_true = t.get("kx_secant_n_per_m") or t["kx_n_per_m"]
                m = len(kx_true)
                for i in range(m):
                    for j in range(i, m):
                        lo, hi, k = p["kx_ci95_low"][i][j], p["kx_ci95_high"][i][j], p["kx"][i][j]
                        hits += lo <= kx_true[i][j] <= hi
                        total += 1
                        sq += (k - kx_true[i][j]) ** 2
                        half += (hi - lo) / 2
            os.remove(mcap)
    coverage = hits / total
    ratio = (half / total) / math.sqrt(sq / total)
    print(f"{args.config}: {args.seeds} trials, {total} Kx elements: coverage {100 * coverage:.1f} %, "
          f"95 % half-width {ratio:.2f}x the RMS error")
    return 0 if coverage >= args.min else 1


if __name__ == "__main__":
    sys.exit(main())
