#!/usr/bin/env bash
# The limb stage on 12 Mpx photos (issue 17, item 6): the sample's leg photos upscaled to
# 4000×3000 (bicubic, `hires_set` example) with its camera calibration scaled to match
# (focal lengths ×3.906, principal point as a pixel position), then, timed with
# /usr/bin/time (wall seconds, peak resident memory):
#   `legcal legs --intrinsics fixed` on the first 10 photos and on all 40,
#   `legcal run --camera … --no-overlays` on all 40 (no board photos: the camera is given),
# and the axes of `legcal legs` on the 40 against the truth (limbs_eval, truth-limbs.json
# scaled with the photos).
#
#   benches/hires.sh [OUT]                  (default target/hires)
#   LEGCAL=/path/to/legcal benches/hires.sh (default: this checkout's release build)
#   WIDTH=6000 benches/hires.sh             (another width; the height in proportion)
#
# The set is made once per width (about 2 min on 2 cores, 128 MB for 4000×3000); the sample's
# camera is calibrated first from its boards (`legcal camera`).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/target/hires}
target=${CARGO_TARGET_DIR:-$root/target}
width=${WIDTH:-4000}
sample=$root/calib-data/sample
mkdir -p "$out"

cargo build --release -p legcal-cli -p legcal-tests --example hires_set --example limbs_eval \
    --manifest-path "$root/Cargo.toml"
legcal=${LEGCAL:-$target/release/legcal}

set40=$out/set-$width
set10=$out/set-$width-10
if [ ! -f "$set40/legs.csv" ]; then
    "$legcal" -q camera "$sample/camera" --config "$sample/i4.toml" --out "$out/camera.json" --force
    "$target/release/examples/hires_set" "$sample" "$out/camera.json" "$set40" "$width" 40
fi
# The first 10 photos: the same files, legs.csv cut.
mkdir -p "$set10"
for f in legs i4.toml camera.json truth.json truth-limbs.json straightness.csv; do
    ln -sfn "$set40/$f" "$set10/$f"
done
head -11 "$set40/legs.csv" >"$set10/legs.csv"

timed() { # label, command…
    local label=$1
    shift
    /usr/bin/time -f "$label: %e s, peak %M KB" -o "$out/time.txt" "$@" >"$out/$label.out" 2>"$out/$label.err" || true
    cat "$out/time.txt"
}
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
timed legs-10 "$legcal" legs "$set10" --camera "$set40/camera.json" --intrinsics fixed \
    --out "$out/axes-10.json" --force
timed legs-40 "$legcal" legs "$set40" --camera "$set40/camera.json" --intrinsics fixed \
    --out "$out/axes-40.json" --force
timed run-40 "$legcal" run "$set40" --camera "$set40/camera.json" --truth "$set40/truth.json" \
    --out "$out/run-40" --no-overlays --force
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
grep -h "bars in" "$out/legs-10.out" "$out/legs-40.out" || true
grep -A8 "^I4 parameters" "$out/run-40.out" || tail -3 "$out/run-40.err"
"$target/release/examples/limbs_eval" "$set40" --axes "$out/axes-40.json"
