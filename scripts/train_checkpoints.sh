#!/usr/bin/env bash
# Train the pretrained lesson-preset checkpoints that notebook 07 loads, then evaluate each one.
#   scripts/train_checkpoints.sh [dataset] [steps]        (resumable: re-run after an interruption)
# Writes data/checkpoints/<dataset>/<algo>/{checkpoint.pt,evaluation.json,card.json}.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATASET=${1:-hopper-medium-replay}
STEPS=${2:-5000}
SEED=${SEED:-0}
EPISODES=${EPISODES:-10}
for algo in bc dt cgm-noae cgm; do
  out=data/checkpoints/$DATASET/$algo
  cmd="python -m cgm_lite train --dataset $DATASET --algo $algo --preset lesson --steps $STEPS --seed $SEED --bf16 --out $out"
  echo "== $cmd"
  $PY -m cgm_lite train --dataset "$DATASET" --algo "$algo" --preset lesson --steps "$STEPS" --seed "$SEED" \
      --bf16 --out "$out"
  $PY -m cgm_lite evaluate --checkpoint "$out/checkpoint.pt" --episodes "$EPISODES" --seed 100 \
      --json "$out/evaluation.json"
  $PY - "$out" "$cmd" <<'PY'
import json, platform, sys, os
from pathlib import Path
import torch, cgm_lite
out, cmd = Path(sys.argv[1]), sys.argv[2]
ev = json.loads((out / "evaluation.json").read_text())
state = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=True)
card = {"algo": ev["algo"], "dataset": ev["dataset"], "dataset_fingerprint": ev["dataset_fingerprint"],
        "preset": ev["preset"], "updates": state["step"], "seed": state["seed"],
        "train_config": state["train_config"], "final_loss_mean_last_100": sum(state["losses"][-100:]) / 100,
        "training_command": cmd,
        "evaluation_command": f"python -m cgm_lite evaluate --checkpoint {out}/checkpoint.pt --episodes {ev['episodes']} --seed 100",
        "evaluation": {k: ev[k] for k in ("episodes", "seed", "return_mean", "return_std", "normalized_mean",
                                          "normalized_std", "length_mean")},
        "score_reported": "last iteration (no checkpoint selection)",
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, CPU only", "torch": torch.__version__,
        "cgm_lite": cgm_lite.__version__}
from cgm_lite.utils import atomic_write_json
atomic_write_json(out / "card.json", card)
print("card:", out / "card.json", card["evaluation"])
PY
done
