#!/usr/bin/env bash
# Install the system packages the test suite needs when they are missing:
#   - postgresql: the database tests also run against a real PostgreSQL server
#   - chromium:   the browser test drives Debian's Chromium with Playwright
# Another apt holding its lock (a fresh VM's unattended-upgrades) is waited for, up to
# APT_LOCK_WAIT_S seconds (default 600), instead of failing at once.
set -euo pipefail
APT_LOCK_WAIT_S="${APT_LOCK_WAIT_S:-600}"
APT_RETRY_S="${APT_RETRY_S:-10}"

# apt_get [sudo] ARGS...: apt-get ARGS, waiting for the dpkg lock (DPkg::Lock::Timeout) and
# retrying while another apt holds the package lists' lock, which `apt-get update` does not wait for
apt_get() {
  local prefix=()
  if [ "${1:-}" = sudo ]; then prefix=(sudo); shift; fi
  local deadline=$((SECONDS + APT_LOCK_WAIT_S)) err status
  err="$(mktemp)"
  while true; do
    status=0
    "${prefix[@]}" env DEBIAN_FRONTEND=noninteractive \
      apt-get -o "DPkg::Lock::Timeout=$APT_LOCK_WAIT_S" "$@" 2>"$err" || status=$?
    if [ "$status" -eq 0 ]; then rm -f "$err"; return 0; fi
    if grep -qiE 'could not get lock|unable to lock|is another process using it' "$err" \
        && [ "$SECONDS" -lt "$deadline" ]; then
      echo "sysdeps: another apt holds its lock; retrying in ${APT_RETRY_S} s" >&2
      sleep "$APT_RETRY_S"
      continue
    fi
    cat "$err" >&2; rm -f "$err"
    return "$status"
  done
}

main() {
  local need=()
  ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1 || need+=(postgresql)
  [ -x /usr/bin/chromium ] || need+=(chromium)
  if [ ${#need[@]} -eq 0 ]; then exit 0; fi
  local sudo=""
  if [ "$(id -u)" -eq 0 ]; then
    echo "sysdeps: installing ${need[*]} with apt-get"
  elif command -v sudo >/dev/null 2>&1; then
    echo "sysdeps: installing ${need[*]} with sudo apt-get"
    sudo=sudo
  else
    echo "sysdeps: missing ${need[*]}; install them (Debian: apt-get install ${need[*]})." >&2
    echo "sysdeps: the PostgreSQL and browser tests will be skipped until then." >&2
    exit 0
  fi
  apt_get $sudo update -qq
  apt_get $sudo install -y -qq --no-install-recommends "${need[@]}" >/dev/null
}

if [ "${BASH_SOURCE[0]}" = "$0" ]; then main "$@"; fi
