#!/usr/bin/env bash
# Install the system packages the test suite needs when they are missing:
#   - postgresql: the database tests also run against a real PostgreSQL server
#   - chromium:   the browser test drives Debian's Chromium with Playwright
set -euo pipefail
need=()
ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1 || need+=(postgresql)
[ -x /usr/bin/chromium ] || need+=(chromium)
if [ ${#need[@]} -eq 0 ]; then exit 0; fi
if [ "$(id -u)" -eq 0 ]; then
  echo "sysdeps: installing ${need[*]} with apt-get"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
elif command -v sudo >/dev/null 2>&1; then
  echo "sysdeps: installing ${need[*]} with sudo apt-get"
  sudo apt-get update -qq
  sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
else
  echo "sysdeps: missing ${need[*]}; install them (Debian: apt-get install ${need[*]})." >&2
  echo "sysdeps: the PostgreSQL and browser tests will be skipped until then." >&2
fi
