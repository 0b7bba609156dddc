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

# shellcheck source=scripts/apt-install.sh
source "$(dirname "$0")/apt-install.sh"
apt_install_missing libopencv-dev libopencv-contrib-dev clang libclang-dev opencv-doc python3-mrcal python3-yaml
