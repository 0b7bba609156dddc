#!/usr/bin/env bash
# Monte Carlo of the whole pipeline over fresh renders: renders COUNT datasets (seeds FIRST..),
# runs `legcal run` on each (camera calibrated from its own boards), and prints the four-step and
# refined errors against truth.json and the refined error / reported std.
#   bash benches/run_monte_carlo.sh [COUNT] [FIRST_SEED] [WORKDIR]
# About 80 s per dataset on 2 cores (45 s render, 35 s run); datasets already rendered in
# WORKDIR are reused.
set -euo pipefail
cd "$(dirname "$0")/.."
count=${1:-20}
first=${2:-101}
work=${3:-/tmp/legcal-mc}
bash scripts/setup.sh
cargo build -q --release -p legcal-cli -p legcal-tests --example run_monte_carlo
mkdir -p "$work"
dirs=()
for seed in $(seq "$first" $((first + count - 1))); do
  d="$work/d$seed"
  if [ ! -f "$d/truth.json" ]; then
    ./target/release/legcal simulate --out "$d" --seed "$seed" > /dev/null 2>&1
  fi
  if [ ! -f "$d/out/i4-params.json" ]; then
    ./target/release/legcal run "$d" --out "$d/out" --truth "$d/truth.json" --no-overlays --force > "$d/run.txt" 2> "$d/run.err" || true
  fi
  dirs+=("$d")
done
./target/release/examples/run_monte_carlo "${dirs[@]}"
