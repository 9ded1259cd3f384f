#!/usr/bin/env bash
# Analysis benchmark (issue 6): a one-hour 7-DOF trial; `analyze fit` wall time and peak memory, the
# plain Python baseline, and the bare read+decode bound. Run from the repo root; not part of the tests.
set -euo pipefail
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nullstiff-target}"
bin="$CARGO_TARGET_DIR/release"
trial="${TRIAL:-$CARGO_TARGET_DIR/bench-one-hour-7dof.mcap}"
cargo build --release -q -p nullstiff-datasets -p nullstiff-analyze --bins --examples
[ -f "$trial" ] || "$bin/datasets" generate --robot sia10f --config bench/one_hour_7dof.toml --out "$trial"
runs="${RUNS:-3}"
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
timed() { /usr/bin/time -f "%e %M" "$@" 2>&1 >/dev/null | tail -1; }
echo "trial: $trial ($(du -h "$trial" | cut -f1))"
fit=(); mem=(); dec=(); py=()
for _ in $(seq "$runs"); do
  read -r s kb < <(timed "$bin/analyze" fit "$trial" --json)
  fit+=("$s"); mem+=("$kb")
  read -r s _ < <(timed "$bin/examples/decode_only" "$trial")
  dec+=("$s")
done
read -r s _ < <(timed python3 bench/fit_baseline.py "$trial")
py+=("$s")
f=$(printf '%s\n' "${fit[@]}" | median); d=$(printf '%s\n' "${dec[@]}" | median); p=${py[0]}
m=$(printf '%s\n' "${mem[@]}" | median)
echo "analyze fit: median ${f} s, peak RSS $((m / 1024)) MB"
echo "bare decode: median ${d} s  → fit/decode = $(awk -v a="$f" -v b="$d" 'BEGIN{printf "%.2f", a/b}')"
echo "python:      ${p} s (one run) → python/fit = $(awk -v a="$p" -v b="$f" 'BEGIN{printf "%.1f", a/b}')"
