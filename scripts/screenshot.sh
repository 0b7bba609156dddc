#!/usr/bin/env bash
# A picture of a legcal report as a browser draws it: installs Debian's chromium once
# (idempotent, waits for another install's lock), then renders the page headless.
#   scripts/screenshot.sh [REPORT.html [OUT.png [WIDTH,HEIGHT]]]
# Defaults: out/sample/report.html, out/report-screenshot.png (outside the run folder, which
# a run replaces whole and refuses when it holds other files), 1200,16000 px (the whole sample
# report; chromium's --screenshot takes the window only, so the window is made as tall as the
# page).
set -euo pipefail

report=${1:-out/sample/report.html}
out=${2:-out/report-screenshot.png}
size=${3:-1200,16000}
[ -f "$report" ] || { echo "screenshot: $report: no such file; run legcal run first" >&2; exit 2; }

# shellcheck source=scripts/apt-install.sh
source "$(dirname "$0")/apt-install.sh"
apt_install_missing chromium

# --no-sandbox: chromium refuses to run as root with its sandbox; the page is our own file.
chromium --headless --no-sandbox --disable-gpu --hide-scrollbars \
  --screenshot="$(realpath -m "$out")" --window-size="$size" \
  "file://$(realpath "$report")" 2>/dev/null
echo "screenshot: wrote $out" >&2
