#!/usr/bin/env bash
# Regenerates the detection results recorded in BENCHMARKS.md (JSON under benchmarks/results/).
# Usage: bash benchmarks/run_detect.sh [quality|timing|small|all]
set -euo pipefail
cd "$(dirname "$0")/.."
out=benchmarks/results
mkdir -p "$out"
part=${1:-all}
if [[ $part == timing || $part == all ]]; then
  # One worker so that the timings are those of one detection on this machine.
  for flow in dis-medium dis-fast dis-ultrafast; do
    gapflyt bench detect --trials 150 --flow "$flow" --json "$out/detect_${flow}_auto.json"
    gapflyt bench detect --trials 150 --flow "$flow" --no-refine --json "$out/detect_${flow}_none.json"
  done
fi
if [[ $part == quality || $part == all ]]; then
  gapflyt bench detect --trials 150 --flow farneback --json "$out/detect_farneback_auto.json"
  gapflyt bench detect --trials 150 --flow farneback --no-refine --json "$out/detect_farneback_none.json"
  for flow in deepflow rlof pcaflow; do
    gapflyt bench detect --trials 50 --flow "$flow" --json "$out/detect_${flow}_auto.json"
  done
  gapflyt bench detect --trials 15 --flow tvl1 --json "$out/detect_tvl1_auto.json"
  for refine in layers grabcut layers+grabcut; do
    gapflyt bench detect --trials 150 --refine "$refine" --json "$out/detect_dis-medium_${refine}.json"
  done
fi
if [[ $part == small || $part == all ]]; then
  for size in "144 96" "72 48" "48 32"; do
    set -- $size
    gapflyt bench detect --trials 150 --width "$1" --height "$2" --json "$out/detect_dis-medium_auto_${2}x${1}.json"
    gapflyt bench detect --trials 150 --width "$1" --height "$2" --no-refine --json "$out/detect_dis-medium_none_${2}x${1}.json"
  done
fi
gapflyt bench flow --json "$out/flow_epe.json"
