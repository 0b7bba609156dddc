# Sourced by the setup scripts: `apt_install_missing PACKAGE…` installs, with apt-get, the
# Debian packages of the list that are not installed yet, and does nothing when all are.
# Another install may hold dpkg's or apt's lock: it waits for it instead of failing.

apt_install_missing() {
  local missing=() p
  for p in "$@"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$p")
    fi
  done
  if [ ${#missing[@]} -eq 0 ]; then
    return 0
  fi
  echo "setup: installing ${missing[*]}" >&2
  local sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then
    sudo_cmd=(sudo)
  fi
  export DEBIAN_FRONTEND=noninteractive
  # Wait for another install's lock (up to 15 minutes) instead of failing.
  local wait_lock=(-o DPkg::Lock::Timeout=900) attempt
  for attempt in $(seq 1 90); do
    if "${sudo_cmd[@]}" apt-get "${wait_lock[@]}" update -qq; then
      break
    fi
    [ "$attempt" -eq 90 ] && { echo "setup: apt-get update kept failing" >&2; return 1; }
    echo "setup: apt-get update failed (another install running?); retrying in 10 s" >&2
    sleep 10
  done
  "${sudo_cmd[@]}" apt-get "${wait_lock[@]}" install -y -qq --no-install-recommends "${missing[@]}" >&2
}
