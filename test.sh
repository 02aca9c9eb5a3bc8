#!/usr/bin/env bash
# Set up (or refresh) the environment, then run the test suite. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup-env.sh
exec .venv/bin/python -m pytest -q "$@"
