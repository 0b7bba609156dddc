#!/usr/bin/env bash
# Verifies `legcal plan` over renders: plans 40 and 20 photos for the sample's mechanism and
# camera, renders each plan COUNT times (`legcal simulate --plan`, seeds FIRST..), runs
# `legcal run` on every render, and compares the errors against truth.json with the plan's
# prediction made at the edge noise measured on the renders, with the refinement's own bound
# on the measured photos and the runs' reported std beside it (tests/examples/plan_verify.rs).
#   bash benches/plan_verify.sh [COUNT] [FIRST_SEED] [WORKDIR]
# A 40-photo render takes 110–700 s and a 20-photo one 160–540 s on 2 cores shared with
# other work (load 6–12), `legcal run` 8–300 s; renders and runs already in WORKDIR are
# reused. The camera of the prediction is the board calibration of
# the sample (`legcal run` writes it to WORKDIR/sample/camera.json first).
set -euo pipefail
cd "$(dirname "$0")/.."
count=${1:-10}
first=${2:-201}
work=${3:-/tmp/legcal-plan-verify}
target=${CARGO_TARGET_DIR:-target}
bash scripts/setup.sh
cargo build -q --release -p legcal-cli -p legcal-tests --example plan_verify
legcal="$target/release/legcal"
mkdir -p "$work"
if [ ! -f "$work/sample/camera.json" ]; then
  "$legcal" run calib-data/sample --out "$work/sample" --no-overlays --force > /dev/null 2>&1
fi
for n in 40 20; do
  if [ ! -f "$work/plan$n.csv" ]; then
    /usr/bin/time -f "plan $n: %e s" "$legcal" plan calib-data/sample --photos "$n" \
      --camera "$work/sample/camera.json" --out "$work/plan$n.csv" --force
  fi
  dirs=()
  for seed in $(seq "$first" $((first + count - 1))); do
    d="$work/p$n-$seed"
    if [ ! -f "$d/truth.json" ]; then
      /usr/bin/time -f "render p$n-$seed: %e s" nice -n 10 "$legcal" simulate --plan "$work/plan$n.csv" \
        --out "$d" --seed "$seed" --force > /dev/null
    fi
    if [ ! -f "$d/out/i4-params.json" ]; then
      /usr/bin/time -f "run p$n-$seed: %e s" nice -n 10 "$legcal" run "$d" --out "$d/out" \
        --truth "$d/truth.json" --no-overlays --force > "$d/run.txt" 2> "$d/run.err" || true
    fi
    # The photos are no longer needed once measured.
    rm -rf "$d/legs" "$d/camera"
    dirs+=("$d")
  done
  "$target/release/examples/plan_verify" --plan "$work/plan$n.csv" \
    --config calib-data/sample/i4.toml --camera "$work/sample/camera.json" "${dirs[@]}"
done
