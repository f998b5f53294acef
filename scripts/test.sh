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
# The slowest tests are listed at the end, to keep the run under 15 minutes.
exec "$VENV/bin/python" -m pytest -q -p no:cacheprovider --durations=40 "$@"
