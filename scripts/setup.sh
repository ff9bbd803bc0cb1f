#!/usr/bin/env bash
# Create .venv with Python >= 3.12 and install lerobot-transporter (editable) with its
# test extra. Idempotent: a second run only checks the install. No network is needed
# beyond the package registries. It prints one line per step; pip's output goes to
# .venv/setup.log and is shown only when a step fails.
set -euo pipefail
cd "$(dirname "$0")/.."

find_python() {
  local cand
  for cand in "${PYTHON:-}" python3.12 python3.13 python3; do
    [ -n "$cand" ] || continue
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  # pyenv-managed interpreters (e.g. this project's machines: PYENV_VERSION=3.12.1 python3.12)
  if command -v pyenv >/dev/null 2>&1; then
    local v
    for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.(1[2-9])' | sort -V); do
      local exe; exe="$(pyenv root)/versions/$v/bin/python3"
      if [ -x "$exe" ]; then echo "$exe"; return 0; fi
    done
  fi
  return 1
}

# Disk: the install below (pybullet's build, torch's CUDA build and lerobot) peaked 8.8 GB above
# the starting use on a fresh machine: 6.4 GB stays in .venv, the rest (downloaded wheels, the
# build) passes through $TMPDIR. A full
# disk otherwise shows up only as pip's "[Errno 28] No space left on device" after minutes of
# compiling and downloading, so check first and say what is needed where.
check_free() {  # check_free DIR NEED_MB
  local free_mb; free_mb=$(df -Pm "$1" | awk 'NR == 2 {print $4}')
  if [ -n "$free_mb" ] && [ "$free_mb" -lt "$2" ]; then
    echo "setup: only ${free_mb} MB free on the filesystem of $1, and installing torch (a CUDA" \
         "build) and lerobot needs about $2 MB there. Free some space, or set" \
         "LEROBOT_TRANSPORTER_SKIP_DISK_CHECK=1 to try anyway." >&2
    exit 1
  fi
}
if ! { [ -x .venv/bin/python ] && .venv/bin/python -c 'import torch' 2>/dev/null; } && [ "${LEROBOT_TRANSPORTER_SKIP_DISK_CHECK:-0}" != 1 ]; then
  tmp="${TMPDIR:-/tmp}"
  # Same filesystem when df names the same mount point (device names such as tmpfs repeat).
  if [ "$(df -P . | awk 'NR == 2 {print $NF}')" = "$(df -P "$tmp" | awk 'NR == 2 {print $NF}')" ]; then
    check_free . 9500
  else
    check_free . 7000
    check_free "$tmp" 3000
  fi
fi
if [ ! -x .venv/bin/python ]; then
  PY="$(find_python)" || { echo "setup: no Python >= 3.12 found (set PYTHON=/path/to/python3.12)" >&2; exit 1; }
  echo "setup: creating .venv with $PY ($("$PY" --version))"
  "$PY" -m venv .venv
  fresh=1
else
  echo "setup: using the existing .venv ($(.venv/bin/python --version))"
  fresh=0
fi

# pip and the builds print pages of warnings: each step's output goes to this log, shown only
# when the step fails.
LOG=.venv/setup.log
: >"$LOG"
step() {  # step MESSAGE COMMAND...: print MESSAGE, run COMMAND with its output in $LOG
  local msg="$1"; shift
  echo "setup: $msg"
  local start; start=$(($(wc -l <"$LOG") + 1))
  printf '\n== %s\n$ %s\n' "$msg" "$*" >>"$LOG"
  if ! "$@" >>"$LOG" 2>&1; then
    echo "setup: FAILED: $msg. Its output (the whole log is $LOG):" >&2
    tail -n +"$start" "$LOG" >&2
    exit 1
  fi
}
pybullet_has_numpy() { .venv/bin/python -c 'import pybullet, sys; sys.exit(not pybullet.isNumpyEnabled())'; }

if [ "$fresh" = 1 ]; then
  step "upgrading pip and wheel" .venv/bin/python -m pip install --quiet --upgrade pip wheel
fi
# pybullet has no wheel for Python >= 3.12 and compiles from source. Built in pip's usual
# isolated environment it lacks numpy support, and then every camera image comes back as a
# Python tuple (renders ~2x slower). So build it once against the venv's numpy, keep the
# wheel in a local wheelhouse, and install from there.
PYBULLET_VERSION=3.2.7
WHEELHOUSE="${XDG_CACHE_HOME:-$HOME/.cache}/lerobot_transporter/wheels"
if ! pybullet_has_numpy >>"$LOG" 2>&1; then
  step "installing numpy and setuptools for the pybullet build" \
    .venv/bin/python -m pip install --quiet "numpy>=2.0,<2.3" "setuptools>=71,<82" wheel
  PYTAG=$(.venv/bin/python -c 'import sys; print(f"cp{sys.version_info[0]}{sys.version_info[1]}")')
  wheel=$(ls "$WHEELHOUSE"/pybullet-"$PYBULLET_VERSION"-"$PYTAG"-*.whl 2>/dev/null | head -n 1 || true)
  if [ -z "$wheel" ]; then
    mkdir -p "$WHEELHOUSE"
    step "compiling pybullet $PYBULLET_VERSION with numpy support (about 10 minutes, once; the wheel is kept in $WHEELHOUSE)" \
      .venv/bin/python -m pip wheel --quiet --no-build-isolation --no-deps --no-cache-dir \
      "pybullet==$PYBULLET_VERSION" -w "$WHEELHOUSE"
    wheel=$(ls "$WHEELHOUSE"/pybullet-"$PYBULLET_VERSION"-"$PYTAG"-*.whl | head -n 1)
  fi
  step "installing pybullet from $wheel" .venv/bin/python -m pip install --quiet --no-deps --force-reinstall "$wheel"
else
  echo "setup: pybullet with numpy support is already installed"
fi
# lerobot 0.6.1 pins torch < 2.12; pip takes it from PyPI (a CUDA build, runs on the CPU).
step "installing lerobot-transporter (editable) with lerobot 0.6.1, torch and the test tools (minutes the first time)" \
  .venv/bin/python -m pip install --quiet -e '.[test]'
pybullet_has_numpy >>"$LOG" 2>&1 \
  || echo "setup: warning: pybullet was built without numpy support; rendering will be slow" >&2
step "checking that the packages import" \
  .venv/bin/python -c 'import lerobot_transporter, lerobot_policy_transporter, pybullet'
echo "setup: done (.venv is ready; the install log is $LOG)"
