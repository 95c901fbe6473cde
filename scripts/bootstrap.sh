#!/usr/bin/env bash
# Create .venv (if missing) and install environment.txt + cgm_lite (if changed since last time).
# Idempotent and quick when nothing changed: a stamp file records the hash of what was installed.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}
if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV with $($PYTHON --version)"
  "$PYTHON" -m venv "$VENV"
fi
want=$(cat environment.txt pyproject.toml | sha256sum | cut -c1-16)
stamp="$VENV/.cgm_lite-installed"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "[setup] installing environment.txt into $VENV (first time: a few minutes)"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r environment.txt
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps -e .
  echo "$want" > "$stamp"
fi
