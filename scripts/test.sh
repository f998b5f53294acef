#!/usr/bin/env bash
# Everything the tests need, then lint and the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
bash scripts/setup.sh test
bash scripts/services.sh
"$VENV/bin/ruff" check .
"$VENV/bin/ruff" format --check .
# The architecture contracts and the type check, both configured in pyproject.toml.
"$VENV/bin/lint-imports"
"$VENV/bin/mypy" engine service overture_client
# Three test processes (pytest-xdist) on the 2-core machine: most tests wait on processes of
# their own (services, workers, a browser), so three overlap well; a process that is done
# takes tests from another (worksteal). Tests marked `exclusive` run alone (tests/exclusive.py).
# The slowest tests are listed at the end, to keep the run under 15 minutes.
exec "$VENV/bin/python" -m pytest -q -p no:cacheprovider -n 3 --dist worksteal --durations=40 "$@"
