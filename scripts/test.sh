#!/usr/bin/env bash
# Run the default test suite (slow tests are marked `slow` and left out; run them with
# `scripts/test.sh -m slow`). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || bash scripts/setup.sh
exec .venv/bin/python -m pytest "$@"
