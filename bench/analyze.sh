#!/usr/bin/env bash
# Analysis benchmark (issues 6 and 18), run from the repo root; not part of the tests.
#
# On the one-hour 7-DOF trial (bench/one_hour_7dof.toml): `analyze fit` wall time and peak memory
# against the decompression bound (every chunk decompressed with the same zstd library on as many
# threads, timed in the same round), and the median of the rounds' ratios of the two. On a trial 3×
# as long (bench/three_hour_7dof.toml): the same, to show that memory does not grow with the trial.
# `analyze batch` over 1, 2, 4 and 8 copies of the one-hour trial. Medians of RUNS rounds (default
# 3). PYTHON=1 adds the plain Python baseline (one run, minutes).
set -euo pipefail
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nullstiff-target}"
bin="$CARGO_TARGET_DIR/release"
trial="${TRIAL:-$CARGO_TARGET_DIR/bench-one-hour-7dof.mcap}"
long="${LONG_TRIAL:-$CARGO_TARGET_DIR/bench-three-hour-7dof.mcap}"
# The whole workspace, as the tests build it: one set of features, so polars is built once.
cargo build --release -q --workspace --bins --examples
[ -f "$trial" ] || "$bin/datasets" generate --robot sia10f --config bench/one_hour_7dof.toml --out "$trial"
[ -f "$long" ] || "$bin/datasets" generate --robot sia10f --config bench/three_hour_7dof.toml --out "$long"
runs="${RUNS:-3}"
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
timed() { /usr/bin/time -f "%e %M" "$@" 2>&1 >/dev/null | tail -1; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN{printf "%.2f", a/b}'; }
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
echo "trial: $trial ($(du -h "$trial" | cut -f1)); 3× trial: $long ($(du -h "$long" | cut -f1))"
# Each round times the fit and the bound back to back, in alternating order, and the ratio is the
# median of the rounds' ratios: on a shared machine the load drifts from round to round, and a ratio
# measured within one round sees less of that drift than a ratio of medians taken rounds apart.
fit=(); mem=(); dec=(); rat=(); long_fit=(); long_mem=(); long_dec=(); long_rat=()
bound() { "$bin/examples/decompress_only" "$1" | awk '{print $(NF-1)}'; }
for round in $(seq "$runs"); do
  for t in "$trial" "$long"; do
    if [ $((round % 2)) = 1 ]; then
      read -r s kb < <(timed "$bin/analyze" fit "$t" --json)
      d=$(bound "$t")
    else
      d=$(bound "$t")
      read -r s kb < <(timed "$bin/analyze" fit "$t" --json)
    fi
    r=$(ratio "$s" "$d")
    if [ "$t" = "$trial" ]; then
      fit+=("$s"); mem+=("$kb"); dec+=("$d"); rat+=("$r")
    else
      long_fit+=("$s"); long_mem+=("$kb"); long_dec+=("$d"); long_rat+=("$r")
    fi
  done
done
m() { printf '%s\n' "$@" | median; }
f=$(m "${fit[@]}"); d=$(m "${dec[@]}"); k=$(m "${mem[@]}"); r=$(m "${rat[@]}")
lf=$(m "${long_fit[@]}"); ld=$(m "${long_dec[@]}"); lk=$(m "${long_mem[@]}"); lr=$(m "${long_rat[@]}")
echo "one hour:    analyze fit ${f} s, decompression bound ${d} s → ratio $r (rounds: ${rat[*]}), peak RSS $((k / 1024)) MB"
echo "three hours: analyze fit ${lf} s, decompression bound ${ld} s → ratio $lr (rounds: ${long_rat[*]}), peak RSS $((lk / 1024)) MB"
copies=$(mktemp -d "$CARGO_TARGET_DIR/bench-batch.XXXX")
trap 'rm -rf "$copies"' EXIT
for i in 1 2 3 4 5 6 7 8; do cp "$trial" "$copies/trial-$i.mcap"; done
# The copies written back to disk first, so that the writeback does not run into the first batch.
sync
one=""
for n in 1 2 4 8; do
  files=(); for i in $(seq "$n"); do files+=("$copies/trial-$i.mcap"); done
  times=(); kbs=()
  for _ in $(seq "$runs"); do
    read -r s kb < <(timed "$bin/analyze" batch "${files[@]}" --out "$copies/batch-$n.parquet")
    rm -f "$copies/batch-$n.parquet"
    times+=("$s"); kbs+=("$kb")
  done
  t=$(m "${times[@]}"); one=${one:-$t}
  echo "batch of $n: ${t} s ($(ratio "$t" "$n") s per file, $(ratio "$t" "$one") × one file), peak RSS $(($(m "${kbs[@]}") / 1024)) MB"
done
if [ "${PYTHON:-0}" = 1 ]; then
  read -r s _ < <(timed python3 bench/fit_baseline.py "$trial")
  echo "python:      ${s} s (one run) → python/fit = $(ratio "$s" "$f")"
fi
