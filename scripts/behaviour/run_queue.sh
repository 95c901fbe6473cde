#!/usr/bin/env bash
# Train the three behaviour policies in stages on one core, resumably (see train_sac.py).
#   nohup scripts/behaviour/run_queue.sh > behaviour.log 2>&1 &
# Each stage resumes from data/policies/<env>/resume/ if present, so re-running the queue after an
# interruption continues where it stopped.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
CORE=${CORE:-1}
stage() { taskset -c "$CORE" "$PY" scripts/behaviour/train_sac.py --env "$1" --total-steps "$2"; }
stage Hopper-v5 300000
stage Walker2d-v5 300000
stage HalfCheetah-v5 300000
stage Hopper-v5 1000000
stage HalfCheetah-v5 1000000
stage Walker2d-v5 1000000
