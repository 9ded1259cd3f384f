#!/usr/bin/env bash
# ROS 2 bridge benchmark: the bridge's CPU and its added latency at lab rates.
#
#   acquire/benches/ros2.sh            (from the workspace root; about 2 minutes)
#
# A simulated ROS 2 rig (`datasets publish --ros2`, real DDS on loopback) publishes a sia10f-planar
# trial in real time at lab rates -- joint states 1 kHz, wrench 7 kHz, TCP pose 250 Hz (8.25 kHz in
# all) -- best effort as sensor drivers do; `acquire ros2` bridges it onto iceoryx2 and `acquire record`
# records it, as at a rig. Each of RUNS runs reports:
#   cpu      the bridge's CPU (user+sys from /proc/<pid>/stat, % of one core) over WINDOW s of steady
#            streaming, starting 3 s after the publisher began;
#   latency  the bridge's median time from RustDDS's receive of a sample to the end of its
#            iceoryx2 publish (the report's latency_median_us, over each topic's last 8192 samples;
#            the highest of the three topics);
#   lost     gaps the bridge and the recorder counted (0 expected on loopback).
# and the medians over the runs.
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nullstiff-target}"
RUNS="${RUNS:-3}"
WINDOW="${WINDOW:-10}"
# Knobs: RUNS, WINDOW, NO_BUILD=1 (the binaries in $CARGO_TARGET_DIR/release as they are), PERF=DIR
# (a `perf record -g` of the bridge over each run's window, into DIR/bridge<run>.data).
[ "${NO_BUILD:-0}" = 1 ] || cargo build --release -q --workspace --bins
T="$CARGO_TARGET_DIR/release"
TMP="$(mktemp -d)"
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill -INT "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$TMP"
}
trap cleanup EXIT
TCK="$(getconf CLK_TCK)"
cat > "$TMP/lab.toml" <<'TOML'
postures = 2
[rates]
wrench_hz = 7000.0
joint_state_hz = 1000.0
tracker_hz = 250.0
TOML
export ROS_LOCALHOST_ONLY=1
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }

for run in $(seq "$RUNS"); do
  rig="bench$$r$run"
  domain=$((90 + run))
  "$T/acquire" record --out "$TMP/r$run.mcap" --rig "$rig" --status off --json > "$TMP/record$run.json" 2>/dev/null &
  recorder=$!
  pids=("$recorder")
  "$T/acquire" ros2 --rig "$rig" --domain-id "$domain" --peer 127.0.0.1 --status off --json \
    > "$TMP/bridge$run.json" 2> "$TMP/bridge$run.err" &
  bridge=$!
  pids+=("$bridge")
  "$T/datasets" publish --ros2 --robot sia10f-planar --config "$TMP/lab.toml" --qos best-effort \
    --domain-id "$domain" --peer 127.0.0.1 --speed 1 --wait-for-subscribers 30 > /dev/null 2> "$TMP/pub$run.err" &
  publisher=$!
  pids+=("$publisher")
  # Streaming has begun once the publisher says so; then skip discovery and start-up.
  until grep -q "publishing" "$TMP/pub$run.err" 2>/dev/null; do
    if ! kill -0 "$publisher" 2>/dev/null; then
      echo "the publisher exited before publishing:" >&2; cat "$TMP/pub$run.err" "$TMP/bridge$run.err" >&2; exit 1
    fi
    sleep 0.1
  done
  sleep 3
  t0=$(ticks "$bridge"); s0=$(date +%s.%N)
  if [ -n "${PERF:-}" ]; then
    mkdir -p "$PERF"
    perf record -q -g -p "$bridge" -o "$PERF/bridge$run.data" -- sleep "$WINDOW" 2>/dev/null
  else
    sleep "$WINDOW"
  fi
  t1=$(ticks "$bridge"); s1=$(date +%s.%N)
  cpu=$(awk -v a="$t0" -v b="$t1" -v s="$s0" -v e="$s1" -v hz="$TCK" 'BEGIN {printf "%.2f", 100 * (b - a) / hz / (e - s)}')
  wait "$publisher"
  sleep 1
  kill -INT "$bridge"; wait "$bridge"
  kill -INT "$recorder"; wait "$recorder"
  pids=()
  read -r latency gaps < <(python3 -c '
import json, sys
t = json.load(open(sys.argv[1]))["stats"]["topics"]
lat = max(x["latency_median_us"] or 0 for x in t)
print(f"{lat:.1f}", sum(x["sequence_gaps"] + x["bad_samples"] for x in t))' "$TMP/bridge$run.json")
  rgaps=$(python3 -c 'import json,sys; t=json.load(open(sys.argv[1]))["summary"]["topics"]; print(sum(x["sequence_gaps"] + x["dropped"] for x in t))' "$TMP/record$run.json")
  echo "run $run: bridge CPU $cpu % of one core, median latency $latency µs, bridge gaps $gaps, recorder gaps+dropped $rgaps"
  echo "$cpu" >> "$TMP/cpu"; echo "$latency" >> "$TMP/lat"
done
echo
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "bridge added latency median: $(median < "$TMP/lat") µs over $RUNS runs (target < 1000 µs)"
echo "bridge CPU at lab median:    $(median < "$TMP/cpu") % of one core over $RUNS runs (target < 8 %)"
