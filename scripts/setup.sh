#!/usr/bin/env bash
# Installs the system packages legcal needs to build and test, once.
# Idempotent: a package already installed is left alone; nothing runs when all are present.
#   libopencv-dev clang libclang-dev  build the `opencv` crate against Debian's OpenCV 4.6
#   libopencv-contrib-dev             OpenCV's aruco module (ChArUco boards), a contrib module
#   opencv-doc                        the 13 real checkerboard photos the camera tests use, and
#                                     left_intrinsics.yml, an OpenCV-written camera file
#   python3-mrcal python3-yaml        the camera-file tests: mrcal loads and projects the
#                                     camera.cameramodel legcal writes, PyYAML reads camera-ros.yaml
set -euo pipefail

packages=(libopencv-dev libopencv-contrib-dev clang libclang-dev opencv-doc python3-mrcal python3-yaml)
missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

echo "setup: installing ${missing[*]}" >&2
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  sudo_cmd=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
# Another install may hold dpkg's or apt's lock: wait for it (up to 15 minutes) instead of failing.
wait_lock=(-o DPkg::Lock::Timeout=900)
for attempt in $(seq 1 90); do
  if "${sudo_cmd[@]}" apt-get "${wait_lock[@]}" update -qq; then
    break
  fi
  [ "$attempt" -eq 90 ] && { echo "setup: apt-get update kept failing" >&2; exit 1; }
  echo "setup: apt-get update failed (another install running?); retrying in 10 s" >&2
  sleep 10
done
"${sudo_cmd[@]}" apt-get "${wait_lock[@]}" install -y -qq --no-install-recommends "${missing[@]}" >&2
