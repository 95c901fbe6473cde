#!/usr/bin/env bash
# Train the shipped lesson-preset checkpoints (every algorithm of the registry) with their learning curves,
# then evaluate each one and write its card.
#   scripts/train_checkpoints.sh [dataset] [algo ...]        (resumable: re-run after an interruption)
# Writes data/checkpoints/<dataset>/<algo>/{checkpoint.pt,evaluation.json,card.json}. The training length
# of each algo is its entry in STEPS_OF below (STEPS=N sets it for all); the curve is evaluated every
# EVAL_EVERY updates. A longer STEPS later continues a finished run (the same weights as one long run).
set -euo pipefail
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}  # one torch thread (what the cards say)
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATASET=${1:-hopper-medium-replay}
shift || true
ALGOS=${*:-cgm dt act cgm-noae bc rvs iql cql}
SEED=${SEED:-0}
EPISODES=${EPISODES:-10}
EVAL_EVERY=${EVAL_EVERY:-2500}
declare -A STEPS_OF=([cgm]=30000 [cgm-noae]=30000 [dt]=30000 [act]=30000 [bc]=50000 [rvs]=50000 [iql]=50000
                     [cql]=15000)
for algo in $ALGOS; do
  out=data/checkpoints/$DATASET/$algo
  steps=${STEPS:-${STEPS_OF[$algo]}}
  bf16=""
  case $algo in cgm|cgm-noae|dt|act) bf16="--bf16";; esac   # the MLP agents train in fp32
  cmd="python -m cgm_lite train --dataset $DATASET --algo $algo --preset lesson --steps $steps --seed $SEED $bf16 --eval-every $EVAL_EVERY --out $out"
  echo "== $cmd"
  $PY -m cgm_lite train --dataset "$DATASET" --algo "$algo" --preset lesson --steps "$steps" --seed "$SEED" \
      $bf16 --eval-every "$EVAL_EVERY" --out "$out"
  $PY -m cgm_lite evaluate --checkpoint "$out/checkpoint.pt" --episodes "$EPISODES" --seed 100 \
      --json "$out/evaluation.json"
  $PY - "$out" "$cmd" <<'PY'
import json, platform, sys, os
from pathlib import Path
import torch, cgm_lite
from cgm_lite.utils import atomic_write_json
out, cmd = Path(sys.argv[1]), sys.argv[2]
ev = json.loads((out / "evaluation.json").read_text())
state = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=True)
card = {"algo": ev["algo"], "dataset": ev["dataset"], "dataset_fingerprint": ev["dataset_fingerprint"],
        "preset": ev["preset"], "updates": state["step"], "seed": state["seed"],
        "run_config": state["extra"]["run_config"],
        "final_loss_mean_last_100": sum(state["losses"][-100:]) / max(1, len(state["losses"][-100:])),
        "training_command": cmd, "training_seconds": round(state["clock"]["seconds"], 1),
        "training_cpu_seconds": round(state["clock"]["cpu_seconds"], 1),
        "learning_curve": state["curve"],
        "evaluation_command": f"python -m cgm_lite evaluate --checkpoint {out}/checkpoint.pt --episodes {ev['episodes']} --seed 100",
        "evaluation": {k: ev[k] for k in ("episodes", "seed", "return_mean", "return_std", "normalized_mean",
                                          "normalized_std", "length_mean")},
        "score_reported": "last iteration (no checkpoint selection)",
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, CPU only, {torch.get_num_threads()} torch "
                   "thread(s); the other core busy with other training",
        "torch": torch.__version__, "cgm_lite": cgm_lite.__version__}
atomic_write_json(out / "card.json", card)
print("card:", out / "card.json", card["evaluation"])
PY
done
