#!/usr/bin/env bash
# Run the whole test suite: ruff (lint), then pytest over test/ and every package's test/.
# Builds/refreshes .venv from pinned versions first. Extra arguments go to pytest, e.g.
# scripts/test.sh -k eso -x
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"     # loopback-only DDS; tests pick their domains
cd "$HSV_REPO"
"$HSV_REPO/.venv/bin/ruff" check src test scripts
"$HSV_REPO/scripts/node_deps.sh"     # the live view's third-party client (node, npm)
exec "$HSV_VENV_PYTHON" -m pytest "$@"
