#!/usr/bin/env bash
# The node packages of the live view's third-party client test (test/test_live_view_js.py):
# `npm ci` of the pinned test/js/package.json + package-lock.json into test/js/node_modules
# (gitignored), once, and again when the lock changes. Without node or npm it does nothing
# (that test then skips, saying why); with them, a failing install fails this script.
# Called by scripts/test.sh (and so by CI); quiet unless something goes wrong.
set -euo pipefail
dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/../test/js" && pwd)"
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  exit 0
fi
stamp="$dir/node_modules/.hsv-lock"
if [[ -f "$stamp" ]] && cmp -s "$dir/package-lock.json" "$stamp"; then
  exit 0
fi
if ! log="$(cd "$dir" && npm ci --no-audit --no-fund --loglevel=error 2>&1)"; then
  printf '%s\n' "$log" >&2
  echo "node_deps.sh: error: npm ci in $dir failed (see above); node $(node --version) is" \
       "installed, so the live view's client test needs these packages" >&2
  exit 1
fi
cp "$dir/package-lock.json" "$stamp"
