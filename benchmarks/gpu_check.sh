#!/usr/bin/env bash
# GPU check: policy speed, a fresh 10-demo block-insertion dataset, 1000 full-size training
# steps and a 20-episode evaluation, timed, in one go (under 8 minutes on one CUDA GPU).
set -euo pipefail

usage() {
    cat <<'EOF'
Usage: bash benchmarks/gpu_check.sh [--device cuda|cpu] [--tiny] [--out DIR] [--steps N]
                                    [--batch-size N] [--python PATH]

Stages (each one's output in DIR/<stage>.log, its seconds printed when it ends):
  policy_speed  benchmarks/policy_speed.py --device DEVICE --batch-sizes 1 8
                --impls fft fft-fast fft-bf16 --repeats 2 -> DIR/policy_speed_DEVICE.{md,json}
  record        ravens-record --task block-insertion --episodes 10 --heightmap-source orthographic
                -> DIR/demos (recorded afresh)
  train         lerobot-train --policy.type=transporter, full size, N steps (default 1000),
                batch size (default 1, the paper's), one checkpoint at the end -> DIR/train
  eval          lerobot-eval of that checkpoint, block-insertion, 20 episodes from seed 1000,
                orthographic height maps -> DIR/eval
then DIR/gpu_check.json (device name, torch version, date, each stage's seconds, training
steps per second, avg_sum_reward and pc_success, the policy-speed rows) and DIR/gpu_check.md
(the same as markdown tables).

Options:
  --device cuda|cpu  where the policy runs (default cuda; fails early when CUDA is not
                     available; cpu with --tiny is the dry run, about a minute; cpu at
                     full size takes hours)
  --tiny             dry-run sizes: width divisor 16, 1 demo, 2 training steps, 1 eval
                     episode, policy_speed at width divisor 16, batch 1, fft only, 1 repeat,
                     1 thread
  --out DIR          output directory (default outputs/gpu_check in the checkout); its demos/, train/ and
                     eval/ are deleted and made afresh
  --steps N          training steps (default 1000; 2 with --tiny)
  --batch-size N     training batch size (default 1)
  --python PATH      the Python with this project and LeRobot installed (default
                     .venv/bin/python if present, else python)
  -h, --help         this help

HF_HUB_OFFLINE=1 is set for every stage.
EOF
}

die() {
    echo "gpu_check: error: $*" >&2
    exit 2
}

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DEVICE=cuda
TINY=0
OUT="$REPO/outputs/gpu_check"
STEPS=
BATCH_SIZE=1
PY=
ARGS=("$@")

while [[ $# -gt 0 ]]; do
    case "$1" in
        -h | --help) usage; exit 0 ;;
        --device) [[ $# -ge 2 ]] || die "--device needs a value (cuda or cpu)"; DEVICE="$2"; shift 2 ;;
        --device=*) DEVICE="${1#*=}"; shift ;;
        --tiny) TINY=1; shift ;;
        --out) [[ $# -ge 2 ]] || die "--out needs a directory"; OUT="$2"; shift 2 ;;
        --out=*) OUT="${1#*=}"; shift ;;
        --steps) [[ $# -ge 2 ]] || die "--steps needs a number"; STEPS="$2"; shift 2 ;;
        --steps=*) STEPS="${1#*=}"; shift ;;
        --batch-size) [[ $# -ge 2 ]] || die "--batch-size needs a number"; BATCH_SIZE="$2"; shift 2 ;;
        --batch-size=*) BATCH_SIZE="${1#*=}"; shift ;;
        --python) [[ $# -ge 2 ]] || die "--python needs a path"; PY="$2"; shift 2 ;;
        --python=*) PY="${1#*=}"; shift ;;
        *) die "unknown argument: $1 (see --help)" ;;
    esac
done

[[ "$DEVICE" == cuda || "$DEVICE" == cpu ]] || die "--device must be cuda or cpu, got '$DEVICE'"
if [[ $TINY == 1 ]]; then
    STEPS="${STEPS:-2}" DEMOS=1 EVAL_EPISODES=1 WIDTH_DIVISOR=16 LOG_FREQ=1
    SPEED_ARGS=(--width-divisor 16 --batch-sizes 1 --impls fft --repeats 1 --threads 1)
    TINY_FLAG=(--tiny) TINY_NOTE=" (tiny)"
else
    STEPS="${STEPS:-1000}" DEMOS=10 EVAL_EPISODES=20 WIDTH_DIVISOR=1 LOG_FREQ=100
    SPEED_ARGS=(--batch-sizes 1 8 --impls fft fft-fast fft-bf16 --repeats 2)
    TINY_FLAG=() TINY_NOTE=
fi
[[ "$STEPS" =~ ^[1-9][0-9]*$ ]] || die "--steps must be a positive integer, got '$STEPS'"
[[ "$BATCH_SIZE" =~ ^[1-9][0-9]*$ ]] || die "--batch-size must be a positive integer, got '$BATCH_SIZE'"
(( LOG_FREQ <= STEPS )) || LOG_FREQ=$STEPS

if [[ -z "$PY" ]]; then
    if [[ -x "$REPO/.venv/bin/python" ]]; then PY="$REPO/.venv/bin/python"; else PY=python; fi
fi
command -v "$PY" >/dev/null 2>&1 || die "--python: '$PY' is not an executable"
[[ "$PY" != */* ]] || PY="$(cd "$(dirname "$PY")" && pwd)/$(basename "$PY")"  # stays valid after the cd below
# one Python start for both checks: CUDA first (a CPU-only machine fails within seconds), then the packages
CHECK_PY='
import importlib.util, sys
import torch
if sys.argv[1] == "cuda" and not torch.cuda.is_available():
    print(f"--device cuda, but CUDA is not available to torch (torch {torch.__version__}, built for CUDA "
          f"{torch.version.cuda}, torch.cuda.is_available() is False); run on a machine with a CUDA GPU, "
          "or use --device cpu for the dry run")
    sys.exit(3)
missing = [m for m in ("lerobot", "lerobot_transporter") if importlib.util.find_spec(m) is None]
if missing:
    print(f"{sys.executable} lacks {missing}; give the project Python with --python")
    sys.exit(4)
'
CHECK=$("$PY" -c "$CHECK_PY" "$DEVICE" 2>&1) || die "$(tail -n 3 <<<"$CHECK") (python: $PY)"

export HF_HUB_OFFLINE=1
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
cd "$REPO"
rm -rf "$OUT/demos" "$OUT/train" "$OUT/eval" "$OUT/gpu_check.json" "$OUT/gpu_check.md" \
    "$OUT/policy_speed_$DEVICE.md" "$OUT/policy_speed_$DEVICE.json"

now() { date +%s.%N; }
declare -A SECS
# run_stage NAME CMD...: CMD's output into $OUT/NAME.log; its wall seconds into SECS[NAME]
run_stage() {
    local name="$1"; shift
    local log="$OUT/$name.log" t0 rc=0
    echo "gpu_check: $name ... (log: $log)"
    t0=$(now)
    "$@" >"$log" 2>&1 || rc=$?
    SECS[$name]=$(awk -v a="$t0" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }')
    if [[ $rc != 0 ]]; then
        echo "gpu_check: error: stage $name failed (exit $rc) after ${SECS[$name]} s; last lines of $log:" >&2
        tail -n 25 "$log" >&2
        exit 1
    fi
    echo "gpu_check: $name: ${SECS[$name]} s"
}

T_START=$(now)
echo "gpu_check: device $DEVICE$TINY_NOTE, $STEPS steps, out $OUT, python $PY"

run_stage policy_speed "$PY" benchmarks/policy_speed.py --device "$DEVICE" "${SPEED_ARGS[@]}" \
    --out "$OUT/policy_speed_$DEVICE.md" --json "$OUT/policy_speed_$DEVICE.json"
# policy_speed.py reports a failed case and goes on; no rows at all is a failure here
[[ -s "$OUT/policy_speed_$DEVICE.json" ]] || {
    echo "gpu_check: error: policy_speed wrote no results; see $OUT/policy_speed.log" >&2
    tail -n 25 "$OUT/policy_speed.log" >&2
    exit 1
}
if grep -q " failed:" "$OUT/policy_speed.log"; then
    echo "gpu_check: warning: some policy_speed cases failed (see $OUT/policy_speed.log):" >&2
    grep " failed:" "$OUT/policy_speed.log" >&2
fi

run_stage record "$PY" -m lerobot_transporter.scripts.record --task block-insertion --episodes "$DEMOS" \
    --root "$OUT/demos" --heightmap-source orthographic --no-progress

run_stage train "$PY" -m lerobot.scripts.lerobot_train --policy.type=transporter \
    --policy.width_divisor="$WIDTH_DIVISOR" --policy.device="$DEVICE" \
    --dataset.repo_id=local/ravens_block-insertion --dataset.root="$OUT/demos" \
    --steps="$STEPS" --batch_size="$BATCH_SIZE" --save_freq="$STEPS" --log_freq="$LOG_FREQ" \
    --env_eval_freq=0 --num_workers=0 --wandb.enable=false --output_dir="$OUT/train"
CKPT="$OUT/train/checkpoints/$(printf %06d "$STEPS")/pretrained_model"
[[ -f "$CKPT/model.safetensors" ]] || die "training finished but left no checkpoint at $CKPT (see $OUT/train.log)"

run_stage eval "$PY" -m lerobot.scripts.lerobot_eval --policy.path="$CKPT" --env.type=ravens \
    --env.task=block-insertion --env.heightmap_source=orthographic --eval.n_episodes="$EVAL_EPISODES" \
    --eval.batch_size=1 --seed=1000 --policy.device="$DEVICE" --output_dir="$OUT/eval"

TOTAL=$(awk -v a="$T_START" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }')
"$PY" benchmarks/gpu_check_report.py --out "$OUT" --device "$DEVICE" --steps "$STEPS" \
    --batch-size "$BATCH_SIZE" --width-divisor "$WIDTH_DIVISOR" --demos "$DEMOS" \
    --eval-episodes "$EVAL_EPISODES" --total-seconds "$TOTAL" "${TINY_FLAG[@]}" \
    --command "bash benchmarks/gpu_check.sh ${ARGS[*]}" \
    --stage policy_speed="${SECS[policy_speed]}" --stage record="${SECS[record]}" \
    --stage train="${SECS[train]}" --stage eval="${SECS[eval]}" \
    || die "writing the report failed (the stages' outputs are in $OUT)"
echo "gpu_check: total $TOTAL s; wrote $OUT/gpu_check.json and $OUT/gpu_check.md"
if [[ $TINY == 0 ]] && awk -v t="$TOTAL" 'BEGIN { exit !(t > 480) }'; then
    echo "gpu_check: warning: the run took $TOTAL s, more than the 8-minute target" >&2
fi
