#!/usr/bin/env bash
# The main job, end to end on this machine with no Hub and no network:
#   1. set up .venv (scripts/setup.sh, idempotent),
#   2. record oracle demonstrations of block-insertion into a local LeRobot dataset,
#   3. train the TransporterPolicy with LeRobot's own lerobot-train (configs/ravens_block_insertion.json,
#      shrunk to finish on a CPU in minutes: 1/8-width networks, a few hundred steps),
#   4. evaluate the checkpoint with LeRobot's own lerobot-eval on its test seeds (1000, 1001, ...).
# Environment overrides: OUT (default outputs/quickstart), EPISODES (10), STEPS (500), EVAL_EPISODES (20),
# SEED (1000, lerobot-train's training seed).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1
OUT=${OUT:-outputs/quickstart}
EPISODES=${EPISODES:-10}
STEPS=${STEPS:-500}
EVAL_EPISODES=${EVAL_EPISODES:-20}
SEED=${SEED:-1000}
COMMON=(--env.heightmap_source=orthographic)

echo "== 1/3 recording $EPISODES oracle demos into $OUT/data"
.venv/bin/ravens-record --task block-insertion --episodes "$EPISODES" --root "$OUT/data" \
  --repo-id local/ravens_block_insertion --heightmap-source orthographic

echo "== 2/3 lerobot-train ($STEPS steps, seed $SEED)"
rm -rf "$OUT/train" "$OUT/eval"
.venv/bin/lerobot-train --config_path=configs/ravens_block_insertion.json --dataset.root="$OUT/data" \
  --policy.width_divisor=8 --policy.lr=0.0003 --policy.device=cpu "${COMMON[@]}" \
  --steps="$STEPS" --seed="$SEED" --batch_size=2 --save_freq="$STEPS" --env_eval_freq=0 --num_workers=0 --log_freq=100 \
  --output_dir="$OUT/train"

echo "== 3/3 lerobot-eval ($EVAL_EPISODES episodes)"
.venv/bin/lerobot-eval --policy.path="$OUT/train/checkpoints/last/pretrained_model" --env.type=ravens \
  --env.task=block-insertion "${COMMON[@]}" --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size=1 \
  --output_dir="$OUT/eval"

.venv/bin/python - "$OUT/eval/eval_info.json" <<'PY'
import json, sys
o = json.load(open(sys.argv[1]))["overall"]
print(f"quickstart: block-insertion, {o['n_episodes']} test episodes: mean total reward "
      f"{o['avg_sum_reward']:.3f}, success {o['pc_success']:.1f}% (eval_info.json in {sys.argv[1].rsplit('/', 1)[0]})")
PY
