#!/usr/bin/env bash
# Wall time of `legcal camera` on the board photos of calib-data/sample and of the Mitsuba sets
# (benches/mitsuba_sets.sh), and the intrinsics against each set's truth.json: one line a set.
#   bash benches/camera_sets.sh [SETS] [RUNS]     (default target/mitsuba-sets, best of 3)
#   LEGCAL=/path/to/legcal bash benches/camera_sets.sh ...   (default: this checkout's release build)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
sets=${1:-$root/target/mitsuba-sets}
runs=${2:-3}
legcal=${LEGCAL:-${CARGO_TARGET_DIR:-$root/target}/release/legcal}
[ -n "${LEGCAL:-}" ] || (cd "$root" && cargo build -q --release -p legcal-cli)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "machine: $(nproc) cores, load $(cut -d' ' -f1 /proc/loadavg); best of $runs runs"
for set in "$root/calib-data/sample" "$sets"/{dark-plastic,bright-textured,metal-blur1.3-jpeg90,blur2-noise3-clutter}; do
  [ -d "$set/camera" ] || { echo "$(basename "$set"): no camera/ folder, skipped"; continue; }
  best=
  for _ in $(seq "$runs"); do
    start=$(date +%s.%N)
    "$legcal" camera "$set/camera" --config "$set/i4.toml" --out "$work/camera.json" --force > /dev/null 2>&1
    t=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.2f}')" "$start" "$(date +%s.%N)")
    best=$(python3 -c "import sys; print(min(float(a) for a in sys.argv[1:] if a))" "$t" "$best")
  done
  python3 - "$set" "$work/camera.json" "$best" <<'PY'
import json, sys
set_dir, camera, seconds = sys.argv[1:]
d = json.load(open(camera))
t = json.load(open(f"{set_dir}/truth.json"))["camera"]
used = sum(v["used"] for v in d["views"])
print(f"{set_dir.rstrip('/').split('/')[-1]}: {seconds} s, {used}/{len(d['views'])} views, RMS {d['rms_px']:.3f} px, "
      + ", ".join(f"{k} {d[k]:.2f} ± {d['std'][k]:.2f} ({d[k] - t[k]:+.2f})" for k in ("fx", "fy", "cx", "cy")))
PY
done
