#!/usr/bin/env bash
# Wall time of `legcal camera` on the 13 opencv-doc photos against the equivalent OpenCV-Python
# script, on the same machine in the same run; prints the ratio (target ≤ 1.0).
#   bash benches/camera_vs_opencv_python.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-5}
bash scripts/setup.sh
if ! /usr/bin/python3 -c 'import cv2' 2>/dev/null; then
  apt-get install -y -qq python3-opencv >&2
fi
command -v bc > /dev/null || apt-get install -y -qq bc >&2
cargo build -q --release -p legcal-cli
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/photos"
cp /usr/share/doc/opencv-doc/examples/data/left[01][0-9].jpg "$work/photos/"
best() { sort -n | head -1; }
legcal_times=(); python_times=()
for i in $(seq "$runs"); do
  start=$(date +%s.%N)
  ./target/release/legcal camera "$work/photos" --board 9x6 --square 0.025 --out "$work/camera.json" --force > "$work/legcal.txt" 2>/dev/null
  legcal_times+=("$(echo "$(date +%s.%N) - $start" | bc)")
  start=$(date +%s.%N)
  /usr/bin/python3 benches/calibrate_opencv.py "$work/photos" 9 6 0.025 > "$work/python.txt"
  python_times+=("$(echo "$(date +%s.%N) - $start" | bc)")
done
l=$(printf '%s\n' "${legcal_times[@]}" | best)
p=$(printf '%s\n' "${python_times[@]}" | best)
grep RMS "$work/legcal.txt" | head -1
cat "$work/python.txt"
echo "machine: $(nproc) cores, $(uname -m); best of $runs runs"
echo "legcal camera: ${l} s, opencv-python: ${p} s, ratio legcal/python: $(echo "scale=3; $l / $p" | bc)"
