#!/usr/bin/env bash
# Lint with ruff, then run the default test suite (slow tests are marked `slow` and left out;
# run them with `scripts/test.sh -m slow`). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || bash scripts/setup.sh
if [ ! -x .venv/bin/ruff ]; then
  echo "test: ruff is not installed in .venv (it is in the test extra): run bash scripts/setup.sh" >&2
  exit 1
fi
echo "test: ruff check ."
if ! .venv/bin/ruff check .; then
  echo "test: lint failed (ruff check, rules in pyproject.toml [tool.ruff]): fix the lines above," \
       "many with .venv/bin/ruff check --fix . ; pytest was not run" >&2
  exit 1
fi
echo "test: pytest $*"
exec .venv/bin/python -m pytest "$@"
