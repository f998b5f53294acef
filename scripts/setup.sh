#!/usr/bin/env bash
# Creates the virtual environment and installs the project into it.
#   scripts/setup.sh          the project (what `overture serve` needs)
#   scripts/setup.sh test     plus the test and benchmark extras, and Debian's chromium
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}

if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
if [ "${1:-}" = "test" ]; then
  "$VENV/bin/python" -m pip install -q -e '.[test,bench]'
  # Browser tests drive Debian's chromium; no test tool downloads a browser of its own.
  if [ ! -x /usr/bin/chromium ]; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q chromium
  fi
else
  "$VENV/bin/python" -m pip install -q -e .
fi
# The kernels compiled ahead of time (engine/kernels.py); a no-op when they are current.
"$VENV/bin/python" -m engine.build_kernels
# Byte-compiled once here: where PYTHONDONTWRITEBYTECODE is set, every process (each CLI
# render, each worker) would otherwise compile the project's modules again.
"$VENV/bin/python" -m compileall -q engine service overture_client
