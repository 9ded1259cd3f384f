#!/usr/bin/env bash
# Seeds the file fuzzers: a small synthetic trial as written (zstd chunks) and the same records
# uncompressed (mutations of compressed chunks mostly stop at zstd), chunked and unchunked, plus the
# crafted files of tests/hostile. RDT and payload targets start from a few well-formed inputs.
# Needs the release binaries (./run demo builds them) and Python 3 (a venv is made under fuzz/.venv).
set -euo pipefail
cd "$(dirname "$0")"
bin="${BIN:-${CARGO_TARGET_DIR:-$HOME/.cache/nullstiff-target}/release}"
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/pip install -q mcap==1.2.2 zstandard lz4
seeds=$(mktemp -d)
trap 'rm -rf "$seeds"' EXIT
"$bin/datasets" generate --robot mrr-r1 --config seed_trial.toml --out "$seeds/tiny-zstd.mcap" >/dev/null
.venv/bin/python uncompress.py "$seeds/tiny-zstd.mcap" "$seeds"
for target in analyze_read analyze_stream recover read_extras; do
  mkdir -p "corpus/$target"
  cp "$seeds"/*.mcap ../tests/hostile/*.mcap "corpus/$target/"
done
mkdir -p corpus/rdt_datagram corpus/live_payloads corpus/netft_calibration
.venv/bin/python small_seeds.py
