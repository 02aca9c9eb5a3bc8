#!/usr/bin/env bash
# Create or refresh the repo's virtual environment (.venv): torch 2.13.0 (CPU build on local disk) first, then
# towerkit (editable, with the train and test extras: the full set) and every detector plugin under plugins/.
# A second run only checks a stamp. A tower that only runs bundles needs just `pip install towerkit` (no torch).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
VENV=.venv
STAMP="$VENV/.towerkit-setup-stamp"
shopt -s nullglob
PLUGINS=(plugins/*/pyproject.toml)
want="$(cat pyproject.toml "${PLUGINS[@]}" | sha256sum | cut -d' ' -f1)"
if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
  exit 0
fi
echo "setting up $VENV (first run takes a few minutes)..." >&2
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
if ! "$VENV/bin/python" -c "import torch, sys; sys.exit(0 if torch.__version__.startswith('2.13.0') else 1)" 2>/dev/null; then
  "${PIP[@]}" install "torch==2.13.0" 2> >(grep -v "^WARNING: Location" >&2)
fi
"${PIP[@]}" install -e ".[train,test]" 2> >(grep -v "^WARNING: Location" >&2)
for plugin in "${PLUGINS[@]}"; do
  "${PIP[@]}" install --no-deps -e "$(dirname "$plugin")" 2> >(grep -v "^WARNING: Location" >&2)
done
echo "$want" > "$STAMP"
