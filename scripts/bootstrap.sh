#!/usr/bin/env bash
# Create or refresh the project virtual environment (.venv) from pinned versions.
# Sourced or run by every other script; idempotent and fast when nothing changed.
# The venv is rebuilt when requirements.lock or any package's setup files change.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
python="${HSV_PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3
stamp_inputs() {
  cat "$repo/requirements.lock" "$repo"/src/*/setup.py "$repo"/src/*/setup.cfg "$repo"/src/*/package.xml 2>/dev/null
  "$python" -c 'import sys; print(sys.version)'
}
want="$(stamp_inputs | sha256sum | cut -d' ' -f1)"
have="$(cat "$venv/.hsv-stamp" 2>/dev/null || true)"
if [ "$want" != "$have" ] || [ ! -x "$venv/bin/python" ]; then
  echo "bootstrap: building $venv from requirements.lock (one-time, ~1 min)" >&2
  "$python" -c 'import sys; assert sys.version_info[:2] == (3, 11), "CPython 3.11 is required (ROS 2 Jazzy wheels), found %s" % sys.version.split()[0]' \
    || { echo "bootstrap: error: need CPython 3.11 (set HSV_PYTHON=/path/to/python3.11)" >&2; exit 2; }
  rm -rf "$venv"
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade "pip==26.3" "setuptools==80.9.0"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$repo/requirements.lock"
  for pkg in "$repo"/src/hsv_*/; do
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e "$pkg"
  done
  echo "$want" > "$venv/.hsv-stamp"
  echo "bootstrap: ready" >&2
fi
