#!/usr/bin/env bash
# Set up (or refresh) the environment, then run the main job on the embedded default airport (Changi, WSSS).
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/setup-env.sh
exec .venv/bin/towerkit demo "$@"
