#!/usr/bin/env bash
# Live view benchmark: `analyze live`'s CPU and its time to a posture's result, at lab rates.
#
#   analyze/benches/live.sh            (from the workspace root; about 3 minutes)
#
# A simulated rig (`datasets publish`, iceoryx2) publishes a sia10f-planar trial of POSTURES postures in
# real time at lab rates -- wrench 7 kHz, joint states 1 kHz, TCP pose 250 Hz -- while `acquire
# record` records it and `analyze live --json --once` watches beside it, as at a rig. Each of RUNS runs
# reports:
#   cpu      analyze live's CPU (user+sys from /proc/<pid>/stat, % of one core) from the publisher's
#            first sample to its last: receiving, online segmentation and every posture's fit;
#   latency  per posture, from the arrival of the event that ends its last zero plateau to its result
#            (the posture_fitted event's latency_ms); the run's median and largest;
#   lost     the recorder's gaps and drops, and the live view's gaps (0 expected).
# and the medians over the runs. Targets: CPU < 10 % of one core, every result within 100 ms.
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nullstiff-target}"
RUNS="${RUNS:-3}"
POSTURES="${POSTURES:-3}"
cargo build --release -q --workspace --bins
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
cat > "$TMP/lab.toml" <<TOML
postures = $POSTURES
[rates]
wrench_hz = 7000.0
joint_state_hz = 1000.0
tracker_hz = 250.0
TOML
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }

for run in $(seq "$RUNS"); do
  rig="livebench$$r$run"
  "$T/acquire" record --out "$TMP/r$run.mcap" --rig "$rig" --robot sia10f-planar --status off --json \
    > "$TMP/record$run.json" 2>/dev/null &
  recorder=$!
  pids=("$recorder")
  "$T/analyze" live --rig "$rig" --robot sia10f-planar --json --once > "$TMP/live$run.jsonl" 2> "$TMP/live$run.err" &
  live=$!
  pids+=("$live")
  until grep -q "watching" "$TMP/live$run.err" 2>/dev/null; do sleep 0.1; done
  "$T/datasets" publish --robot sia10f-planar --config "$TMP/lab.toml" --rig "$rig" --speed 1 \
    --wait-for-subscribers 30 > /dev/null 2> "$TMP/pub$run.err" &
  publisher=$!
  pids+=("$publisher")
  until grep -q "publishing" "$TMP/pub$run.err" 2>/dev/null; do sleep 0.05; done
  t0=$(ticks "$live"); s0=$(date +%s.%N)
  wait "$publisher"
  t1=$(ticks "$live"); s1=$(date +%s.%N)
  cpu=$(awk -v a="$t0" -v b="$t1" -v s="$s0" -v e="$s1" -v hz="$TCK" 'BEGIN {printf "%.2f", 100 * (b - a) / hz / (e - s)}')
  wait "$live"
  sleep 0.5
  kill -INT "$recorder"; wait "$recorder"
  pids=()
  read -r lat_median lat_max fitted live_gaps < <(python3 -c '
import json, sys
events = [json.loads(l) for l in open(sys.argv[1])]
lat = sorted(e["latency_ms"] for e in events if e["event"] == "posture_fitted")
gaps = sum(s["gaps"] for s in events[-1]["streams"])
print(f"{lat[(len(lat) - 1) // 2]:.1f} {lat[-1]:.1f} {len(lat)} {gaps}")' "$TMP/live$run.jsonl")
  rgaps=$(python3 -c 'import json,sys; t=json.load(open(sys.argv[1]))["summary"]["topics"]; print(sum(x["sequence_gaps"] + x["dropped"] for x in t))' "$TMP/record$run.json")
  echo "run $run: analyze live CPU $cpu % of one core; $fitted postures, latency median $lat_median ms, max $lat_max ms; live gaps $live_gaps, recorder gaps+dropped $rgaps"
  echo "$cpu" >> "$TMP/cpu"; echo "$lat_median" >> "$TMP/lat"; echo "$lat_max" >> "$TMP/max"
done
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "median over $RUNS runs: analyze live CPU $(median < "$TMP/cpu") % of one core (target < 10 %), latency median $(median < "$TMP/lat") ms, worst posture $(median < "$TMP/max") ms (target < 100 ms)"
