#!/usr/bin/env bash
# The four acceptance sets rendered by an independent, physically based renderer (Mitsuba 3,
# scripts/mitsuba/render.py; docs/mitsuba.md), and what legcal makes of them:
#   (a) dark-plastic            dark lab backdrop, rough-plastic bars
#   (b) bright-textured         strongly textured bright floor, rough-plastic bars
#   (c) metal-blur1.3-jpeg90    rough aluminium bars, Gaussian PSF σ 1.3 px, JPEG q 90
#   (d) blur2-noise3-clutter    (b)'s renders (the sample's clutter: 6 boxes and cables) through PSF σ 2 px and 3× the sample's noise
#   (b') bright-textured-lit, (d') blur2-noise3-clutter-lit: (b) and (d) with a large even
#       panel over the camera and the leg photos exposed for their floor (median grey 110; in
#       (b) and (d) the floor falls off from one panel and its median is 38)
# Each: the sample's 40 leg poses (seed 1) and 26 board photos, 1024×768, the sample's lens
# (LEGS=1-3,6-8,… and BOARDS=1-13 render a subset, by row of legs.csv and board number).
# Then `legcal legs` with the true camera (truth.json's, zero std), evaluated against
# truth-limbs.json (limbs_eval), and `legcal run` (its own camera calibration from the board
# photos), compared with truth.json. Prints one table.
#
#   benches/mitsuba_sets.sh [OUT]        (default target/mitsuba-sets)
#   LEGCAL=/path/to/legcal benches/mitsuba_sets.sh    (default: this checkout's release build)
#   STYLES="dark-plastic" benches/mitsuba_sets.sh     (a subset)
#   REVERSE=1 ...   render last photo first: a second instance on the same cache meets the first
#
# Linear renders are cached in target/mitsuba-cache (the board photos are rendered once for
# all four sets); renders run under nice -n 10. About 25–60 s per photo on 2 busy cores.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/target/mitsuba-sets}
target=${CARGO_TARGET_DIR:-$root/target}
styles=${STYLES:-"dark-plastic bright-textured metal-blur1.3-jpeg90 blur2-noise3-clutter bright-textured-lit blur2-noise3-clutter-lit"}
mkdir -p "$out"

"$root/scripts/setup-mitsuba.sh"
# shellcheck source=../scripts/mitsuba/env.sh
source "$root/scripts/mitsuba/env.sh"
if [ -z "${LEGCAL:-}" ]; then
  (cd "$root" && cargo build --release -q -p legcal-cli)
  LEGCAL="$target/release/legcal"
fi
if [ -z "${LIMBS_EVAL:-}" ]; then
  (cd "$root" && cargo build --release -q -p legcal-tests --example limbs_eval)
  LIMBS_EVAL="$target/release/examples/limbs_eval"
fi
selection=()
[ -n "${LEGS:-}" ] && selection+=(--legs "$LEGS")
[ -n "${BOARDS:-}" ] && selection+=(--boards "$BOARDS")
[ -n "${REVERSE:-}" ] && selection+=(--reverse)

# The geometry: legcal's sets and their scenes (our own build writes --export-scenes).
make_legcal_set() { # name, extra simulate arguments
  local name=$1
  shift
  if [ ! -f "$out/$name/truth-limbs.json" ] || [ ! -d "$out/$name-scenes/legs" ]; then
    (cd "$root" && cargo build --release -q -p legcal-cli)
    nice -n 10 "$target/release/legcal" simulate --out "$out/$name" --export-scenes "$out/$name-scenes" --seed 1 "$@" --force
  fi
}
make_legcal_set legcal-seed1

for style in $styles; do
  set_name=legcal-seed1
  if [ ! -f "$out/$style/truth-limbs.json" ]; then
    start=$(date +%s)
    nice -n 10 "$MITSUBA_PY" "$root/scripts/mitsuba/render.py" --legcal-set "$out/$set_name" \
      --scenes "$out/$set_name-scenes" --style "$style" --out "$out/$style" \
      --cache "$root/target/mitsuba-cache" "${selection[@]}" 2> "$out/$style.render.log"
    echo "$style: rendered in $(($(date +%s) - start)) s ($(tail -1 "$out/$style.render.log"))" >&2
  fi
  # The true camera, as legcal reads it.
  "$MITSUBA_PY" - "$out/$style/truth.json" "$out/$style.true-camera.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))["camera"]
c.update(rms_px=0.0, std={"fx": 0.0, "fy": 0.0, "cx": 0.0, "cy": 0.0, "dist": [0.0] * len(c["dist"])})
json.dump(c, open(sys.argv[2], "w"))
PY
  set +e
  "$LEGCAL" legs "$out/$style" --camera "$out/$style.true-camera.json" --out "$out/$style.axes.json" --force \
    > "$out/$style.legs.log" 2>&1
  echo "legs_exit=$?" >> "$out/$style.legs.log"
  "$LIMBS_EVAL" "$out/$style" --axes "$out/$style.axes.json" > "$out/$style.limbs.txt" 2>&1
  "$LEGCAL" run "$out/$style" --out "$out/$style.run" --truth "$out/$style/truth.json" \
    --no-overlays --force > "$out/$style.run.log" 2>&1
  echo "run_exit=$?" >> "$out/$style.run.log"
  set -e
done

"$MITSUBA_PY" "$root/scripts/mitsuba/table.py" "$out" $styles
