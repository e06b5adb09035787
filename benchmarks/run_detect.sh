#!/usr/bin/env bash
# Regenerates the detection results recorded in BENCHMARKS.md (JSON under benchmarks/results/).
# Usage: bash benchmarks/run_detect.sh [timing|small|refine|backends|all]
# Timings are those of one detection at a time (one worker) on this machine.
set -euo pipefail
cd "$(dirname "$0")/.."
out=benchmarks/results
mkdir -p "$out"
part=${1:-all}
run() { gapflyt bench detect "$@" > /dev/null; }
if [[ $part == timing || $part == all ]]; then
  run --trials 150 --json "$out/detect_default_auto.json"
  run --trials 150 --no-refine --json "$out/detect_default_none.json"
  run --trials 150 --preset fast --json "$out/detect_preset_fast.json"
  for flow in dis-medium dis-balanced dis-fast dis-ultrafast; do
    run --trials 150 --flow "$flow" --fallback-flow none --json "$out/detect_${flow}_auto.json"
    run --trials 150 --flow "$flow" --fallback-flow none --no-refine --json "$out/detect_${flow}_none.json"
  done
fi
if [[ $part == small || $part == all ]]; then
  for size in "288 192" "144 96" "72 48" "48 32"; do
    set -- $size
    run --trials 150 --width "$1" --height "$2" --json "$out/detect_default_auto_${2}x${1}.json"
    run --trials 150 --width "$1" --height "$2" --no-refine --json "$out/detect_default_none_${2}x${1}.json"
  done
  # Where 48x72 loses: the exact flow, with and without refinement.
  run --trials 150 --width 72 --height 48 --flow oracle --json "$out/detect_oracle_auto_48x72.json"
  run --trials 150 --width 72 --height 48 --flow oracle --no-refine --json "$out/detect_oracle_none_48x72.json"
  run --trials 150 --width 72 --height 48 --refine layers --json "$out/detect_default_layers_48x72.json"
  run --trials 150 --width 72 --height 48 --refine grabcut --json "$out/detect_default_grabcut_48x72.json"
fi
if [[ $part == refine || $part == all ]]; then
  for refine in layers grabcut layers+grabcut; do
    run --trials 150 --refine "$refine" --json "$out/detect_default_${refine}.json"
  done
  run --trials 150 --flow oracle --json "$out/detect_oracle_auto.json"
  run --trials 150 --flow oracle --no-refine --json "$out/detect_oracle_none.json"
fi
if [[ $part == backends || $part == all ]]; then
  run --trials 150 --flow farneback --fallback-flow none --json "$out/detect_farneback_auto.json"
  run --trials 150 --flow farneback --fallback-flow none --no-refine --json "$out/detect_farneback_none.json"
  for flow in deepflow rlof pcaflow; do
    run --trials 30 --flow "$flow" --fallback-flow none --json "$out/detect_${flow}_auto.json"
  done
  run --trials 10 --flow tvl1 --fallback-flow none --json "$out/detect_tvl1_auto.json"
  gapflyt bench flow --json "$out/flow_epe.json" > /dev/null
fi
