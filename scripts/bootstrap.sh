#!/usr/bin/env bash
# Create or refresh the project virtual environment (.venv) from pinned versions.
# Sourced or run by every other script; idempotent and fast when nothing changed.
#   - requirements.lock or the Python version changed: the venv is rebuilt from scratch;
#   - only a package's setup.py/setup.cfg/package.xml changed: the packages are re-installed
#     (editable) into the existing venv, which stays usable meanwhile.
# Afterwards numba's cache is warmed (python -m hsv_bringup.warm), so no kernel compiles on
# first use.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
python="${HSV_PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3
pip_quiet=(--quiet --disable-pip-version-check)
# (the interpreter's version is read with SIGINT ignored: a Ctrl-C meanwhile must not print a
# KeyboardInterrupt traceback; the calling script's trap reports it)
py_version="$(trap '' INT; "$python" -c 'import sys; print(sys.version)')"
lock_stamp="$({ cat "$repo/requirements.lock"; echo "$py_version"; } | sha256sum | cut -d' ' -f1)"
pkg_stamp="$(cat "$repo"/src/*/setup.py "$repo"/src/*/setup.cfg "$repo"/src/*/package.xml 2>/dev/null | sha256sum | cut -d' ' -f1)"
have_lock="$(cat "$venv/.hsv-lock-stamp" 2>/dev/null || true)"
have_pkg="$(cat "$venv/.hsv-pkg-stamp" 2>/dev/null || true)"
changed=0
if [ "$lock_stamp" != "$have_lock" ] || [ ! -x "$venv/bin/python" ]; then
  echo "bootstrap: building $venv from requirements.lock (one-time, ~1 min)" >&2
  "$python" -c 'import sys; assert sys.version_info[:2] == (3, 11), "CPython 3.11 is required (ROS 2 Jazzy wheels), found %s" % sys.version.split()[0]' \
    || { echo "bootstrap: error: need CPython 3.11 (set HSV_PYTHON=/path/to/python3.11)" >&2; exit 2; }
  rm -rf "$venv"
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install "${pip_quiet[@]}" --upgrade "pip==26.3" "setuptools==80.9.0"
  "$venv/bin/python" -m pip install "${pip_quiet[@]}" -r "$repo/requirements.lock"
  echo "$lock_stamp" > "$venv/.hsv-lock-stamp"
  have_pkg=""
  changed=1
fi
if [ "$pkg_stamp" != "$have_pkg" ]; then
  echo "bootstrap: installing the packages of src/ (editable)" >&2
  editable=()
  for pkg in "$repo"/src/hsv_*/; do editable+=(-e "$pkg"); done
  # setuptools' notes about editable installs are noise here; shown only if pip fails
  "$venv/bin/python" -m pip install "${pip_quiet[@]}" --no-deps --no-build-isolation \
    "${editable[@]}" >"$venv/.pip-packages.log" 2>&1 \
    || { cat "$venv/.pip-packages.log" >&2; echo "bootstrap: error: installing src/ failed" >&2; exit 1; }
  echo "$pkg_stamp" > "$venv/.hsv-pkg-stamp"
  changed=1
fi
if [ "$changed" = 1 ]; then
  "$venv/bin/python" -m hsv_bringup.warm
  echo "bootstrap: ready" >&2
fi
