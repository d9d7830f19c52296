#!/usr/bin/env bash
# One part of the training of a reference model on the v1 train split, resumable across sessions and machines.
#
#   perf/train_v1.sh MODEL SECONDS [TRAIN_DIR VAL_DIR]
#
# MODEL: lte (the only run defined so far). SECONDS: the wall-time slot of this part (gi-bench train
# --time-limit-s). TRAIN_DIR / VAL_DIR: `gi-bench generate --preset v1 --split train --workers 2 --out TRAIN_DIR`
# and `--split val --out VAL_DIR` (default: v1-train and v1-val in the repository's root). The first part starts
# the run; every later one resumes it from checkpoints/MODEL-v1/resume.pt with the same settings (they decide the
# weights: a resume that changed one would be refused). After each part, commit checkpoints/MODEL-v1/resume.pt and
# log.csv. The settings, and why: docs/models.md ("Training on the v1 train split").
set -euo pipefail
[ $# -eq 2 ] || [ $# -eq 4 ] || { echo "usage: perf/train_v1.sh MODEL SECONDS [TRAIN_DIR VAL_DIR]" >&2; exit 2; }
MODEL=$1 SECONDS_SLOT=$2 TRAIN=${3:-v1-train} VAL=${4:-v1-val}
REPO=$(cd "$(dirname "$0")/.." && pwd)
cd "$REPO"
case "$MODEL" in
  # 3,000 steps x 3 scenes x 8,192 queries at ~4.5 s per step on a 2-core CPU: ~3.75 h + 6 validations (budget 4 h)
  lte) ARGS=(--model lte --preset tiny --steps 3000 --lr 1e-3 --augment rigid --val-every 500 --val-queries 4096
             --checkpoint-every 100 --seed 0 --device cpu) ;;
  *) echo "perf/train_v1.sh: no v1 run is defined for model '$MODEL' yet; choose lte" >&2; exit 2 ;;
esac
OUT=checkpoints/$MODEL-v1/resume.pt
RESUME=()
[ -f "$OUT" ] && RESUME=(--resume)
mkdir -p "$(dirname "$OUT")"
exec "${GI_BENCH:-.venv/bin/gi-bench}" train "${ARGS[@]}" --data "$TRAIN" --val-data "$VAL" --out "$OUT" \
  --time-limit-s "$SECONDS_SLOT" "${RESUME[@]}"
