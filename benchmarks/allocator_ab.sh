#!/bin/bash
# Side by side on one core, alternating A B A B: a short cpu-v2 lerobot-train of the Transporter with
# the policy's glibc malloc tuning off (--policy.keep_freed_memory=false) and on (the default), plus
# the same tuning set by environment variables before the process starts, and jemalloc (default
# settings) where a libjemalloc.so.2 is given. Prints LeRobot's per-step update and data times and
# /usr/bin/time's wall, user, system seconds, minor page faults and peak RSS of each run.
#
#   bash benchmarks/allocator_ab.sh [--steps 60] [--reps 2] [--core 1] [--width-divisor 4] [--jemalloc PATH]
#
# Records 10 place-red-in-green demos (orthographic) into outputs/allocator_ab/demos once.
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=60 REPS=2 CORE=1 WIDTH=4 JEMALLOC=""
while [ $# -gt 0 ]; do
  case "$1" in
    --steps) STEPS=$2; shift 2 ;;
    --reps) REPS=$2; shift 2 ;;
    --core) CORE=$2; shift 2 ;;
    --width-divisor) WIDTH=$2; shift 2 ;;
    --jemalloc) JEMALLOC=$2; shift 2 ;;
    -h|--help) sed -n 2,10p "$0"; exit 0 ;;
    *) echo "allocator_ab: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
BIN=.venv/bin
OUT=outputs/allocator_ab
ROOT=$OUT/demos
[ -d "$ROOT/meta" ] || "$BIN/ravens-record" --task place-red-in-green --episodes 10 --root "$ROOT" \
  --heightmap-source orthographic --no-progress > "$OUT.record.log" 2>&1
echo "# $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), core $CORE, OMP_NUM_THREADS=1, $(date -I)"
run() {  # label, policy flag, then environment assignments
  local label=$1 flag=$2; shift 2
  rm -rf "$OUT/run_$label"
  env "$@" OMP_NUM_THREADS=1 taskset -c "$CORE" /usr/bin/time \
    -f "$label wall_s %e user_s %U sys_s %S minor_faults %R max_rss_kb %M" \
    "$BIN/lerobot-train" --policy.type=transporter --policy.width_divisor="$WIDTH" --policy.aug_rotation_std_deg=180.0 \
    --policy.lr=0.0003 --policy.device=cpu "$flag" --dataset.repo_id=local/ravens_place-red-in-green \
    --dataset.root="$ROOT" "--dataset.episodes=[0,1,2,3,4,5,6,7,8,9]" --steps="$STEPS" --batch_size=2 --seed=1000 \
    --save_checkpoint=false --env_eval_freq=0 --num_workers=0 --log_freq=20 --wandb.enable=false \
    --output_dir="$OUT/run_$label" 2>&1 \
    | grep -E "updt_s|wall_s " | sed -E "s/^.*(step:[^ ]+).*(updt_s:[^ ]+).*(data_s:[^ ]+).*/$label \1 \2 \3/"
}
for _ in $(seq "$REPS"); do
  run glibc_default --policy.keep_freed_memory=false X=1
  run keep_freed_memory --policy.keep_freed_memory=true X=1
  run env_variables --policy.keep_freed_memory=false MALLOC_MMAP_THRESHOLD_=33554432 \
    MALLOC_TRIM_THRESHOLD_=2147483647 MALLOC_TOP_PAD_=268435456
  [ -z "$JEMALLOC" ] || run jemalloc --policy.keep_freed_memory=false LD_PRELOAD="$JEMALLOC"
done
