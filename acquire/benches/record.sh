#!/usr/bin/env bash
# Recorder benchmark: sustained loss-free rate and CPU at lab rate, against the raw mcap writer.
#
#   acquire/benches/record.sh            (from the workspace root; about 7 minutes)
#
# Knobs (environment): RUNS (3), LADDER, SECONDS_PUB (10), RAW_MESSAGES (2000000), LAB_SECONDS (8, the
# CPU window), NO_BUILD=1 (use the binaries and examples already in $CARGO_TARGET_DIR/release, as the
# test suite's tiny run does: tests/tests/benches.rs).
#
# What it measures, each as the median of RUNS runs:
#   raw      the raw `mcap` writer in-process (examples/raw_writer.rs): 2 M messages of the lab mix
#            (7 wrench : 1 joint state (7 joints) : 1 pose), CDR encoded beforehand, with the recorder's
#            settings (zstd on the writing thread, 1 MiB chunks, a flush per second, but no fdatasync)
#            -- the ceiling for any recorder of these messages.
#   max      the highest aggregate rate of the lab mix (9 kHz x K, K in LADDER) that `acquire record`
#            sustains for SECONDS_PUB (10) s with nothing lost: a separate publisher process
#            (examples/bench_publisher.rs, never-blocking sends like a real driver) reports 0 failed
#            sends, and the recorder, told the rates with --rate as a lab would, reports 0 sequence
#            gaps, 0 dropped, received == sent. The recorder is stopped (SIGINT) as soon as the
#            publisher ends; the rate quoted is sent / (SECONDS_PUB + the time it then takes to write its
#            backlog and finish the file), so buffering cannot pass for throughput.
#   cpu      the recorder's CPU (user+sys, % of one core, from /proc/<pid>/stat) over 8 s at lab rate:
#            F/T 7 kHz + joint states 1 kHz + tracker 1 kHz.
#
# Newest figures: bench/README.md (2026-12-24, chunks compressed on a worker, wrench and pose written to
# CDR directly, LADDER="64 72 80 88 96 104 112 120": 0.77 M msg/s loss-free, 1.14 x the raw writer of the
# same runs, CPU at lab rate 4.75 %; 2-core AMD EPYC at load 0.7-1.9).
# Figures (2-core Intel Xeon sandbox, load ~1 from other work; medians of 3 runs), 2026-12-13, the code then:
#   raw writer 2.07 M msg/s (1.98, 2.07, 2.12); recorder loss-free 1.79 M msg/s (2.04, 1.67, 1.79)
#   = 0.86 x raw (target 0.8: met); CPU at lab rate 3.38 % of one core (3.38, 3.00, 3.62; target < 5 %:
#   met). Three earlier full runs the same day, before the receive clock was read once per 32 takes:
#   0.81 x, 0.82 x and 0.796 x; CPU 2.75 %, 3.00 %, 3.00 %. In every lossy step the failed sends were
#   counted as gaps, except at most 81 failed in the publisher's last instants, which no later sequence
#   number can reveal. Before declared rates, zstd on the write thread and in-place CDR encoding:
#   0.58 M msg/s, 0.32 x.
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nullstiff-target}"
RUNS="${RUNS:-3}"
# Steps of K=8 (72 k msg/s) where this 2-core host tops out, coarser above.
LADDER="${LADDER:-32 64 72 80 88 96 104 112 120 128 160 192 240}"
SECONDS_PUB="${SECONDS_PUB:-10}"
RAW_MESSAGES="${RAW_MESSAGES:-2000000}"
LAB_SECONDS="${LAB_SECONDS:-8}"
[ "${NO_BUILD:-0}" = 1 ] || cargo build --release -q -p nullstiff-acquire --bins --examples
T="$CARGO_TARGET_DIR/release"
E="$T/examples"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
TCK="$(getconf CLK_TCK)"

median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
summary_losses() { # file.json -> "received gaps dropped"
  python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['summary']['topics']; print(sum(x['received'] for x in t), sum(x['sequence_gaps'] for x in t), sum(x['dropped'] for x in t))" "$1"
}

echo "== raw mcap writer"
for _ in $(seq "$RUNS"); do
  "$E/raw_writer" "$TMP/raw.mcap" "$RAW_MESSAGES" | awk '{print $6}'
done | tee "$TMP/raw" | tr '\n' ' '; echo
RAW="$(median < "$TMP/raw")"

echo "== recorder, highest loss-free rate (lab mix x K, rates declared with --rate)"
for run in $(seq "$RUNS"); do
  best=0
  for k in $LADDER; do
    rig="bench$$r${run}k$k"
    rates="wrench=$((7000 * k)),joint_state=$((1000 * k)),tcp_pose=$((1000 * k))"
    # A fresh file per step: the recorder rightly refuses to overwrite one.
    "$T/acquire" record --out "$TMP/rate-$run-$k.mcap" --rig "$rig" --status off --rate "$rates" \
      --topics joint_state,wrench,tcp_pose --json > "$TMP/rate.json" 2>/dev/null &
    rp=$!
    sleep 0.5
    read -r _ sent _ failed < <("$E/bench_publisher" "$rig" $((7000 * k)) $((1000 * k)) $((1000 * k)) "$SECONDS_PUB" 2>/dev/null)
    # Stop at once: what the recorder still holds then (its backlog) must be written within the drain.
    t0=$(date +%s.%N)
    kill -INT "$rp"
    wait "$rp"
    drain=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN {printf "%.2f", b - a}')
    read -r received gaps dropped < <(summary_losses "$TMP/rate.json")
    rate=$(awk -v n="$sent" -v s="$SECONDS_PUB" -v d="$drain" 'BEGIN {printf "%d", n / (s + d)}')
    echo "  run $run K=$k $((9000 * k))/s: sent $sent failed $failed received $received gaps $gaps dropped $dropped drain ${drain}s -> $rate msg/s"
    if [[ "$failed" == 0 && "$gaps" == 0 && "$dropped" == 0 && "$received" == "$sent" ]]; then
      best=$(( rate > best ? rate : best ))
    else
      break
    fi
  done
  echo "$best" >> "$TMP/max"
done
MAX="$(median < "$TMP/max")"

echo "== recorder CPU at lab rate (7 kHz + 1 kHz + 1 kHz) over $LAB_SECONDS s, without and with --robot (its /tf drawn at 100 Hz)"
for run in $(seq "$RUNS"); do
  for robot in none iiwa14; do
    rig="benchlab$$r$run$robot"
    flags=()
    [ "$robot" = none ] || flags=(--robot "$robot")
    "$T/acquire" record --out "$TMP/lab-$run-$robot.mcap" --rig "$rig" --duration $((LAB_SECONDS + 6)) --status off \
      --topics joint_state,wrench,tcp_pose "${flags[@]}" --json > "$TMP/lab.json" 2>/dev/null &
    rp=$!
    sleep 0.5
    "$E/bench_publisher" "$rig" 7000 1000 1000 $((LAB_SECONDS + 4)) > "$TMP/pub" 2>/dev/null &
    pp=$!
    sleep 3
    a=$(awk '{print $14 + $15}' "/proc/$rp/stat")
    sleep "$LAB_SECONDS"
    b=$(awk '{print $14 + $15}' "/proc/$rp/stat")
    wait "$pp" "$rp"
    cpu=$(awk -v a="$a" -v b="$b" -v t="$TCK" -v s="$LAB_SECONDS" 'BEGIN {printf "%.2f", 100 * (b - a) / t / s}')
    echo "  run $run robot $robot: $cpu % ($(cat "$TMP/pub"); recorder received gaps dropped: $(summary_losses "$TMP/lab.json"))"
    echo "$cpu" >> "$TMP/cpu-$robot"
  done
done
CPU="$(median < "$TMP/cpu-none")"
CPU_ROBOT="$(median < "$TMP/cpu-iiwa14")"

echo
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "raw writer median:          $RAW msg/s"
echo "recorder loss-free median:  $MAX msg/s"
echo "ratio recorder/raw writer:  $(awk -v m="$MAX" -v r="$RAW" 'BEGIN {printf "%.2f", m / r}') x (target 1.1)"
echo "recorder CPU at lab median: $CPU % of one core (target < 5); with --robot iiwa14: $CPU_ROBOT %"
