"""Sample efficiency: train on n demos, pick the checkpoint on validation seeds, test on 100 seeds.

The paper's protocol (Table 1): for each task and n in {1, 10, 100, 1000} demonstrations,
train, choose the best checkpoint by validation performance, report the mean total reward
(x100) over 100 unseen test episodes. Everything runs through LeRobot's own scripts, as a
user would: ``ravens-record`` (demos, train seeds), ``lerobot-train`` (checkpoints every
``--save-every`` steps), ``lerobot-eval`` on validation seeds (``--val-seed``, default 5000+)
for each checkpoint in ``--eval-steps``, then ``lerobot-eval`` of the best one on the test
seeds (1000, 1001, ...; disjoint from demos and validation).

    # CPU-sized run (1/8-width networks, short schedule):
    python benchmarks/sample_efficiency.py --tasks block-insertion --demos 1 10 \\
        --steps 1000 --eval-steps 500 1000 --width-divisor 8 --heightmap-source orthographic
    # the paper's protocol, unchanged, on a GPU machine:
    python benchmarks/sample_efficiency.py --paper --device cuda

Results go to ``--out`` (markdown table, default benchmarks/results/sample_efficiency.md) and a
JSON file next to it with every validation score.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

PAPER_TASKS = [
    "block-insertion", "place-red-in-green", "towers-of-hanoi", "align-box-corner", "stack-block-pyramid",
    "palletizing-boxes", "assembling-kits", "packing-boxes", "manipulating-rope", "sweeping-piles",
]  # fmt: skip
#: The paper's Table 1 (mean total reward x100 at 1 / 10 / 100 / 1000 demos).
PAPER = {
    "block-insertion": (100, 100, 100, 100),
    "place-red-in-green": (84.5, 100, 100, 100),
    "towers-of-hanoi": (73.1, 83.9, 97.3, 98.1),
    "align-box-corner": (35.0, 85.0, 97.0, 98.0),
    "stack-block-pyramid": (13.3, 42.6, 56.2, 78.2),
    "palletizing-boxes": (63.2, 77.4, 91.7, 97.9),
    "assembling-kits": (28.4, 78.6, 90.4, 94.6),
    "packing-boxes": (56.8, 58.3, 72.1, 81.3),
    "manipulating-rope": (21.9, 73.2, 85.4, 92.1),
    "sweeping-piles": (52.4, 74.4, 71.5, 96.1),
    "block-insertion-sixdof": (38.0, 76.0, 84.0, 91.0),
}
DEMO_COUNTS = (1, 10, 100, 1000)
#: (attention_padding, transport_query) of the paper's model and of the fast variant (--fast).
PAPER_POLICY = ("square", "crops")
FAST_POLICY = ("none", "features")


def _model(args) -> tuple[str, str]:
    """This invocation's (attention_padding, transport_query): --fast sets both, --attention-padding
    and --transport-query one each (the fast variant's halves, for ablations)."""
    if args.fast:
        return FAST_POLICY
    return (args.attention_padding or PAPER_POLICY[0], args.transport_query or PAPER_POLICY[1])


def _backbone(args) -> tuple[str, int]:
    """This invocation's (backbone, group_order); group_order is the equivariant backbone's only."""
    return (args.backbone, args.group_order if args.backbone == "equivariant" else 4)


def _variant(args) -> str | None:
    """Row/run name of a non-paper model: "equivariant" (or "equivariant-c<N>" for N != 4), "fast",
    "attention-none" or "query-features" (None: the paper's)."""
    if args.backbone == "equivariant":
        return "equivariant" if args.group_order == 4 else f"equivariant-c{args.group_order}"
    model = _model(args)
    if model == PAPER_POLICY:
        return None
    if model == FAST_POLICY:
        return "fast"
    return "attention-none" if model[0] != PAPER_POLICY[0] else "query-features"
BIN = Path(sys.executable).parent
#: lerobot-train's default --seed: runs at this training seed keep the plain run directory names.
DEFAULT_SEED = 1000


def run(cmd: list[str], log: Path) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=dict(os.environ, HF_HUB_OFFLINE="1"))
    if proc.returncode != 0:
        raise SystemExit(f"sample_efficiency: command failed (see {log}):\n  {' '.join(cmd)}")


def _eval_what(ckpt: Path, args, seed: int, n: int) -> dict:
    """What an evaluation directory's ``evaluated.json`` records: the checkpoint, seeds and episodes."""
    what = {"checkpoint": str(Path(ckpt).resolve()), "seed": seed, "n_episodes": n}
    if args.test_time_rotations > 1:
        what["test_time_rotations"] = args.test_time_rotations
    return what


def _reusable(ckpt: Path, out: Path, what: dict) -> bool:
    """``out`` already holds this evaluation: its stamp says so and it is newer than the weights."""
    info, stamp, weights = out / "eval_info.json", out / "evaluated.json", ckpt / "model.safetensors"
    return (info.is_file() and stamp.is_file() and weights.is_file() and json.loads(stamp.read_text()) == what
            and info.stat().st_mtime > weights.stat().st_mtime)


def _eval_cmd(ckpt: Path, task: str, args, seed: int, n: int, out: Path) -> list[str]:
    cmd = [str(BIN / "lerobot-eval"), f"--policy.path={ckpt}", "--env.type=ravens", f"--env.task={task}",
           f"--env.heightmap_source={args.heightmap_source}", f"--eval.n_episodes={n}",
           f"--eval.batch_size={args.eval_batch_size}", f"--seed={seed}", f"--policy.device={args.device}",
           f"--output_dir={out}", *getattr(args, "env_flags", ())]  # fmt: skip
    if args.test_time_rotations > 1:
        cmd.append(f"--policy.test_time_rotations={args.test_time_rotations}")
    return cmd


def shard_ranges(seed: int, n: int, shards: int) -> list[tuple[int, int]]:
    """``(first seed, episodes)`` of ``shards`` consecutive pieces of the episodes ``seed`` ..
    ``seed + n - 1``, as even as they divide (the first ones one longer), none empty."""
    shards = max(1, min(shards, n))
    size, extra = divmod(n, shards)
    out, start = [], seed
    for k in range(shards):
        m = size + (k < extra)
        out.append((start, m))
        start += m
    return out


def merge_eval_infos(infos: list[dict]) -> dict:
    """One ``eval_info.json`` from those of shards run on consecutive seed ranges, in seed order:
    the per-episode lists concatenated and the aggregates recomputed as lerobot-eval computes them
    (``overall`` and ``per_group``: nan-means, ``pc_success`` x100). ``eval_s`` is the shards'
    summed seconds and ``eval_ep_s`` that over the episodes: one core's time per episode, the
    figure a single process reports, not the shorter wall time of the shards side by side."""
    keys = ("sum_rewards", "max_rewards", "successes", "video_paths", "predicted_video_paths")

    def concat(parts) -> dict:
        return {k: [x for part in parts for x in part.get(k, [])] for k in keys}

    def aggregate(acc: dict) -> dict:
        def mean(xs):
            return float(np.nanmean(np.asarray(xs, dtype=float))) if xs else float("nan")
        return {"avg_sum_reward": mean(acc["sum_rewards"]), "avg_max_reward": mean(acc["max_rewards"]),
                "pc_success": mean(acc["successes"]) * 100 if acc["successes"] else float("nan"),
                "n_episodes": len(acc["sum_rewards"]), "video_paths": acc["video_paths"],
                "predicted_video_paths": acc["predicted_video_paths"]}

    parts: dict[tuple, list] = {}  # (task group, task id) -> its metrics in each shard, in seed order
    for info in infos:
        for t in info["per_task"]:
            parts.setdefault((t["task_group"], t["task_id"]), []).append(t["metrics"])
    per_task = {key: concat(ms) for key, ms in parts.items()}
    groups = {g: concat(acc for (tg, _), acc in per_task.items() if tg == g) for g, _ in per_task}
    overall = aggregate(concat(per_task.values()))
    overall["eval_s"] = float(sum(info["overall"].get("eval_s", 0.0) for info in infos))
    overall["eval_ep_s"] = overall["eval_s"] / max(1, overall["n_episodes"])
    return {"per_task": [{"task_group": g, "task_id": i, "metrics": acc} for (g, i), acc in per_task.items()],
            "per_group": {g: aggregate(acc) for g, acc in groups.items()}, "overall": overall, "shards": len(infos)}


def _run_shards(jobs: list[tuple[list[str], Path, int]]) -> None:
    """Run ``(command, log, core)`` jobs side by side, each pinned to its core with one thread."""
    procs = []
    for cmd, log, core in jobs:
        log.parent.mkdir(parents=True, exist_ok=True)
        f = open(log, "w")
        env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
        procs.append((subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env,
                                       preexec_fn=lambda c=core: os.sched_setaffinity(0, {c})), f, cmd, log))
    failed = []
    for proc, f, cmd, log in procs:
        if proc.wait() != 0:
            failed.append(f"  {' '.join(cmd)} (see {log})")
        f.close()
    if failed:
        raise SystemExit("sample_efficiency: evaluation shards failed:\n" + "\n".join(failed))


def evaluate(ckpt: Path, task: str, args, seed: int, n: int, out: Path) -> float:
    """lerobot-eval of ``ckpt`` into ``out``. A result already there is reused (resume) only if
    ``out/evaluated.json`` says it is of this checkpoint, seeds and episode count and it is newer
    than the checkpoint's weights: the test directory is shared by whichever checkpoint is best.
    ``args.env_flags`` (optional): more ``--env.*`` flags, e.g. ``--env.include_state=true``.

    ``args.eval_cores`` (optional, two or more CPU cores): the episodes are split into that many
    consecutive seed ranges, one ``lerobot-eval`` per core side by side (``out/shard<k>``, each
    reused on resume like a whole evaluation), and their results merged into ``out/eval_info.json``
    (``merge_eval_infos``). Every episode keeps its seed, so a policy that acts deterministically
    (the Transporter's argmax) scores exactly what one process would; one that samples its actions
    draws from a generator seeded per shard instead of once."""
    what = _eval_what(ckpt, args, seed, n)
    info, stamp = out / "eval_info.json", out / "evaluated.json"
    if _reusable(ckpt, out, what):
        return float(json.loads(info.read_text())["overall"]["avg_sum_reward"])
    stamp.unlink(missing_ok=True)
    cores = list(getattr(args, "eval_cores", None) or [])
    ranges = shard_ranges(seed, n, len(cores)) if len(cores) > 1 else []
    if len(ranges) > 1:
        shards = [((s, m), out / f"shard{k}", core) for k, ((s, m), core) in enumerate(zip(ranges, cores))]
        todo = [(r, d, core) for r, d, core in shards if not _reusable(ckpt, d, _eval_what(ckpt, args, *r))]
        for _, d, _ in todo:
            (d / "evaluated.json").unlink(missing_ok=True)
        _run_shards([(_eval_cmd(ckpt, task, args, *r, d), d.with_suffix(".log"), core) for r, d, core in todo])
        for r, d, _ in todo:
            (d / "evaluated.json").write_text(json.dumps(_eval_what(ckpt, args, *r)) + "\n")
        infos = [json.loads((d / "eval_info.json").read_text()) for _, d, _ in shards]
        out.mkdir(parents=True, exist_ok=True)
        info.write_text(json.dumps(merge_eval_infos(infos), indent=2) + "\n")
    else:
        run(_eval_cmd(ckpt, task, args, seed, n, out), out.with_suffix(".log"))
    stamp.write_text(json.dumps(what) + "\n")
    return float(json.loads(info.read_text())["overall"]["avg_sum_reward"])


def pose_errors(ckpt: Path, task: str, args, seed: int, n: int) -> dict[str, float]:
    """Mean absolute errors of the first place pose ``select_action`` predicts vs the oracle's,
    over ``n`` episodes from ``seed``: z [mm] and yaw, roll, pitch, tilt [deg] (``se3_labels.se3_pose_errors``)."""
    import math

    import gymnasium as gym
    import torch

    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.policy.se3_labels import se3_pose_errors
    from lerobot_transporter.viz.qmaps import observation_batch
    from lerobot_transporter.viz.wrapper import load_policy, split_observation

    policy = load_policy(str(ckpt), device=args.device)
    policy.config.test_time_rotations = args.test_time_rotations
    env = gym.make(gym_id(task), heightmap_source=args.heightmap_source, split="test")
    errs = {"z": [], "yaw": [], "roll": [], "pitch": [], "tilt": []}
    try:
        for i in range(n):
            obs, _ = env.reset(seed=seed + i)
            target = torch.as_tensor(env.unwrapped.oracle_action(), dtype=torch.float64)[None]
            color, height, _, _ = split_observation(obs)
            pred = policy.select_action(observation_batch(policy, color, height)).to(torch.float64).cpu()
            for k, v in se3_pose_errors(pred, target).items():
                errs[k].append(float(v[0]))
    finally:
        env.close()
    scale = {"z": 1000.0, "yaw": 180 / math.pi, "roll": 180 / math.pi, "pitch": 180 / math.pi,
             "tilt": 180 / math.pi}
    return {k: round(scale[k] * sum(v) / len(v), 2) for k, v in errs.items()}


def _checkpoints(train_dir: Path) -> list[int]:
    root = train_dir / "checkpoints"
    return sorted(int(d.name) for d in root.iterdir() if d.name.isdigit()) if root.is_dir() else []


def _place_head(task: str) -> str:
    return "se3" if task == "block-insertion-sixdof" else "se2"


def _tilt_frame(task: str, args) -> str | None:
    """The SE(3) head's ``se3_tilt_frame`` for ``task`` (None for SE(2) tasks)."""
    return args.se3_tilt_frame if _place_head(task) == "se3" else None


def _networks(task: str, args) -> str | None:
    """The SE(3) head's regression networks for ``task``: "separate" (the policy's default) or
    "shared" (None for SE(2) tasks)."""
    if _place_head(task) != "se3":
        return None
    return "shared" if args.se3_shared_networks else "separate"


def _values(task: str, args) -> str | None:
    """The SE(3) head's ``se3_values`` ("summed", the paper's, or "per_channel"; None for SE(2))."""
    return args.se3_values if _place_head(task) == "se3" else None


def _se3_lr(task: str, args) -> float | None:
    """The SE(3) regression's own learning rate (policy se3_lr; None: the same as --lr)."""
    return args.se3_lr if _place_head(task) == "se3" else None


def _run_dir(args, task: str, n: int) -> Path:
    """``workdir/task/n<demos>``; an SE(3) run with non-default head settings gets its own
    ``n<demos>[_shared][_tilt-yaw][_per-channel][_se3lr<lr>][_rot<deg>][_fast][_<tag>][_seed<s>]`` so the variants
    can sit side by side."""
    suffix = ("_shared" if _networks(task, args) == "shared" else "") + (
        "_tilt-yaw" if _tilt_frame(task, args) == "yaw" else "") + (
        "_per-channel" if _values(task, args) == "per_channel" else "") + (
        f"_se3lr{args.se3_lr:g}" if _se3_lr(task, args) is not None else "") + (
        f"_rot{args.aug_rotation_std_deg:g}" if args.aug_rotation_std_deg is not None else "") + (
        f"_{_variant(args)}" if _variant(args) else "") + (
        f"_{args.tag}" if args.tag else "") + (
        f"_seed{args.seed}" if args.seed != DEFAULT_SEED else "")
    return args.workdir / task / f"n{n}{suffix}"


def _eval_suffix(args) -> str:
    """Evaluation directories of a test-time-rotation variant: ``val_<step>_ttr<K>``, ``test_ttr<K>``."""
    return f"_ttr{args.test_time_rotations}" if args.test_time_rotations > 1 else ""


def _row_key(r: dict) -> tuple:
    return (r["task"], r["demos"], r.get("steps"), r.get("tilt_frame"), r.get("networks"), r.get("values"),
            r.get("se3_lr"), r.get("tag"), r.get("test_time_rotations"), r.get("aug_rotation_std_deg"),
            r.get("variant"), r.get("seed", DEFAULT_SEED))


def _default_aug_rotation_std_deg() -> float:
    """TransporterConfig's default augmentation rotation std [deg] (imported lazily: lerobot)."""
    from lerobot_transporter.policy.configuration_transporter import TransporterConfig

    return TransporterConfig.__dataclass_fields__["aug_rotation_std_deg"].default


def _same_run(cfg: dict, task: str, n: int, args) -> bool:
    """Whether a saved train_config.json was made with this invocation's settings (so it can be
    continued to more steps instead of retrained)."""
    pol = cfg.get("policy", {})
    # SE(3) runs made before these options existed used the Euler labels and one shared network
    same_frame = _place_head(task) != "se3" or (
        pol.get("se3_tilt_frame", "yaw") == args.se3_tilt_frame
        and pol.get("se3_separate_networks", False) == (_networks(task, args) == "separate")
        and pol.get("se3_values", "summed") == args.se3_values and pol.get("se3_lr") == args.se3_lr)
    # runs made before the benchmark passed it trained at the policy's default (60 deg)
    default_rot = _default_aug_rotation_std_deg()
    rot = default_rot if args.aug_rotation_std_deg is None else args.aug_rotation_std_deg
    # runs made before the fast variant existed are the paper model's
    # runs made before the equivariant backbone existed are the resnet's
    saved_backbone = pol.get("backbone", "resnet")
    saved = (saved_backbone, pol.get("group_order", 4) if saved_backbone == "equivariant" else 4)
    same_model = ((pol.get("attention_padding", "square"), pol.get("transport_query", "crops"))
                  == _model(args)) and saved == _backbone(args)
    return (same_model and cfg.get("seed", DEFAULT_SEED) == args.seed and cfg.get("batch_size") == args.batch_size and pol.get("lr") == args.lr
            and pol.get("aug_rotation_std_deg", default_rot) == rot
            and pol.get("width_divisor") == args.width_divisor and cfg.get("dataset", {}).get("episodes") == list(range(n))
            and pol.get("place_head") == _place_head(task) and same_frame)


def train_or_resume(run_dir: Path, steps: int, save_every: int, same_run, fresh_flags: list[str], refusal: str) -> float | None:
    """lerobot-train to ``steps`` in ``run_dir/train``; returns the cumulative training seconds
    (``run_dir/train_time.json``; None when unknown).

    A run that already reached ``steps`` is reused; one that stopped earlier with the same settings
    (``same_run(train_config) -> bool``; or a shorter schedule) is continued from its last checkpoint
    with LeRobot's own ``--resume=true``, so its earlier checkpoints stay valid; anything else is
    trained afresh with ``lerobot-train *fresh_flags --output_dir=run_dir/train``. A finished run with
    other settings stops the program with ``refusal``."""
    train_dir = run_dir / "train"
    timing = run_dir / "train_time.json"
    spent = json.loads(timing.read_text()) if timing.is_file() else {"seconds": None, "steps": 0}
    done = _checkpoints(train_dir)

    def config_path(step: int) -> Path:
        return train_dir / "checkpoints" / f"{step:06d}" / "pretrained_model" / "train_config.json"

    if steps in done:
        if not same_run(json.loads(config_path(steps).read_text())):
            raise SystemExit(f"{refusal} (see {config_path(steps)})")
        # the timing is of the run's last schedule: a shorter schedule reused from a longer run has none
        return spent["seconds"] if spent.get("steps") == steps else None
    log = run_dir / "train.log"
    last = max((s for s in done if s < steps), default=None)
    t0 = time.time()
    if last is not None and same_run(json.loads(config_path(last).read_text())):
        if log.is_file():  # keep the earlier part's log next to the continuation's
            log.rename(run_dir / f"train_to_{last}.log")
        run([str(BIN / "lerobot-train"), f"--config_path={config_path(last)}", "--resume=true", f"--steps={steps}",
             f"--save_freq={save_every}"], log)  # fmt: skip
        previous = spent["seconds"]
    else:
        subprocess.run(["rm", "-rf", str(train_dir)], check=True)
        run([str(BIN / "lerobot-train"), *fresh_flags, f"--output_dir={train_dir}"], log)
        previous = 0.0
    seconds = None if previous is None else round(previous + time.time() - t0, 1)
    timing.write_text(json.dumps({"seconds": seconds, "steps": steps}) + "\n")
    return seconds


def train(task: str, n: int, demo_root: Path, run_dir: Path, args, save_every: int) -> float | None:
    """This benchmark's Transporter run for one cell, through :func:`train_or_resume`."""
    se3_flags = ([f"--policy.se3_tilt_frame={_tilt_frame(task, args)}",
                  f"--policy.se3_separate_networks={str(_networks(task, args) == 'separate').lower()}",
                  f"--policy.se3_values={_values(task, args)}",
                  *([f"--policy.se3_lr={args.se3_lr}"] if args.se3_lr is not None else [])]
                 if _place_head(task) == "se3" else [])
    flags = ["--policy.type=transporter", f"--policy.place_head={_place_head(task)}",
             *se3_flags, f"--policy.width_divisor={args.width_divisor}",
             *([f"--policy.aug_rotation_std_deg={args.aug_rotation_std_deg}"]
               if args.aug_rotation_std_deg is not None else []),
             *([f"--policy.attention_padding={_model(args)[0]}", f"--policy.transport_query={_model(args)[1]}"]
               if _variant(args) and args.backbone == "resnet" else []),
             *([f"--policy.backbone={args.backbone}", f"--policy.group_order={args.group_order}"]
               if args.backbone == "equivariant" else []),
             f"--policy.lr={args.lr}", f"--policy.device={args.device}", f"--dataset.repo_id=local/ravens_{task}",
             f"--dataset.root={demo_root}", f"--dataset.episodes={json.dumps(list(range(n)))}", f"--steps={args.steps}",
             f"--batch_size={args.batch_size}", f"--seed={args.seed}", f"--save_freq={save_every}", "--env_eval_freq=0",
             "--num_workers=0", "--log_freq=100", "--wandb.enable=false"]  # fmt: skip
    return train_or_resume(run_dir, args.steps, save_every, lambda cfg: _same_run(cfg, task, n, args), flags,
                           f"sample_efficiency: {run_dir} holds a finished run with other settings (lr, batch, width, "
                           "demos or SE(3) head); give this run its own --tag or --workdir")


def record_demos(task: str, n: int, args) -> Path:
    """``ravens-record`` of ``n`` oracle demos (train seeds) into ``workdir/task/demos``, once per
    task: datasets with fewer demos use its first episodes, and a longer recording extends it."""
    demo_root = args.workdir / task / "demos"
    run([str(BIN / "ravens-record"), "--task", task, "--episodes", str(n), "--root", str(demo_root),
         "--heightmap-source", args.heightmap_source, "--no-progress",
         *(["--workers", str(args.record_workers)] if args.record_workers > 1 else [])],
        args.workdir / task / "record.log")  # fmt: skip
    return demo_root


def run_cell(task: str, n: int, demo_root: Path, args, eval_steps: list[int], save_every: int) -> dict:
    """Train (or reuse, or resume) one task x demo-count run, validate each checkpoint in
    ``eval_steps``, test the best one; returns the result row."""
    run_dir = _run_dir(args, task, n)
    train_s = train(task, n, demo_root, run_dir, args, save_every)
    train_dir = run_dir / "train"
    val = {}
    for step in eval_steps:
        ckpt = train_dir / "checkpoints" / f"{step:06d}" / "pretrained_model"
        val[step] = evaluate(ckpt, task, args, args.val_seed, args.val_episodes,
                             run_dir / f"val_{step}{_eval_suffix(args)}")
    best = max(val, key=lambda s: (val[s], -s))
    ckpt = train_dir / "checkpoints" / f"{best:06d}" / "pretrained_model"
    test_dir = run_dir / f"test{_eval_suffix(args)}"
    test = evaluate(ckpt, task, args, 1000, args.test_episodes, test_dir)
    overall = json.loads((test_dir / "eval_info.json").read_text())["overall"]
    row = {"task": task, "demos": n, "steps": args.steps, "lr": args.lr, "val": val, "best_step": best,
           "test": test, "train_s": train_s, "checkpoint": str(ckpt)}
    # the stricter metric beside the paper's: the share of test episodes completed (LeRobot's pc_success)
    if "pc_success" in overall:
        row["test_completion"] = round(float(overall["pc_success"]) / 100, 4)
    if "eval_ep_s" in overall:
        row["test_eval_ep_s"] = round(float(overall["eval_ep_s"]), 2)
    if args.seed != DEFAULT_SEED:
        row["seed"] = args.seed
    if args.tag:
        row["tag"] = args.tag
    if _variant(args):
        row["variant"] = _variant(args)
    if args.aug_rotation_std_deg is not None:
        row["aug_rotation_std_deg"] = args.aug_rotation_std_deg
    if args.test_time_rotations > 1:
        row["test_time_rotations"] = args.test_time_rotations
    if _place_head(task) == "se3":
        row["tilt_frame"], row["networks"] = _tilt_frame(task, args), _networks(task, args)
        row["values"] = _values(task, args)
        if args.se3_lr is not None:
            row["se3_lr"] = args.se3_lr
        row["mae"] = pose_errors(ckpt, task, args, 1000, args.test_episodes)
    return row


def write_table(results: list[dict], args, argv, eval_steps) -> None:
    """Write ``results`` (this invocation's rows, in order) merged into the rows already in
    ``--out``'s JSON, re-read now so that invocations running side by side keep each other's rows."""
    args.out.parent.mkdir(parents=True, exist_ok=True)
    json_path = args.out.with_suffix(".json")
    on_disk = json.loads(json_path.read_text()) if json_path.is_file() else []
    mine = {_row_key(r) for r in results}
    results = [r for r in on_disk if _row_key(r) not in mine] + results
    settings = (f"{args.steps} steps, batch {args.batch_size}, width divisor {args.width_divisor}, lr {args.lr}, "
                + (f"SE(3) regression lr {args.se3_lr}, " if args.se3_lr is not None else "")
                + (f"augmentation rotation std {args.aug_rotation_std_deg:g} deg, "
                   if args.aug_rotation_std_deg is not None else "")
                + (f"{args.test_time_rotations} test-time rotations, " if args.test_time_rotations > 1 else "")
                + (f"attention_padding={_model(args)[0]}, transport_query={_model(args)[1]}, " if _variant(args) else "")
                + f"{args.heightmap_source} heightmaps, checkpoints {eval_steps} validated on {args.val_episodes} "
                f"episodes (seeds {args.val_seed}+), best tested on {args.test_episodes} episodes (seeds 1000+), "
                f"device {args.device}")
    command = "python benchmarks/sample_efficiency.py " + " ".join(argv if argv is not None else sys.argv[1:])
    for r in results:
        r.setdefault("command", command)
        r.setdefault("settings", settings)
    json_path.write_text(json.dumps(results, indent=1) + "\n")
    commands = list(dict.fromkeys((r["command"], r["settings"]) for r in results))
    lines = ["Commands (rows accumulate across runs; each row names its command):", ""]
    lines += [f"{i + 1}. `{c}`: {st}." for i, (c, st) in enumerate(commands)]
    lines += [
        "",
        "| task | demos | steps | test mean total reward x100 | paper | best checkpoint | validation by checkpoint | train s | command |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        paper = PAPER.get(r["task"])
        ref = paper[DEMO_COUNTS.index(r["demos"])] if paper and r["demos"] in DEMO_COUNTS else "-"
        vals = ", ".join(f"{s}: {100 * v:.1f}" for s, v in r["val"].items())
        train_s = "-" if r.get("train_s") is None else r["train_s"]
        variant = []
        if r.get("networks") == "shared":
            variant.append("shared networks")
        if r.get("tilt_frame") == "yaw":
            variant.append("Euler tilt labels")
        if r.get("values") == "per_channel":
            variant.append("per-channel values")
        if r.get("se3_lr") is not None:
            variant.append(f"lr {r['lr']:g}, regression lr {r['se3_lr']:g}")
        if r.get("aug_rotation_std_deg") is not None:
            variant.append(f"augmentation rotation std {r['aug_rotation_std_deg']:g} deg")
        if r.get("variant"):
            variant.append({"fast": "fast variant"}.get(r["variant"], r["variant"]))
        if r.get("tag"):
            variant.append(r["tag"])
        if r.get("test_time_rotations"):
            variant.append(f"{r['test_time_rotations']} test-time rotations")
        task = r["task"] + (f" ({', '.join(variant)})" if variant else "")
        lines.append(f"| {task} | {r['demos']} | {r.get('steps', '-')} | {100 * r['test']:.1f} | {ref} | {r['best_step']} | {vals} | {train_s} | {commands.index((r['command'], r['settings'])) + 1} |")
    se3 = [r for r in results if "mae" in r]
    if se3:
        lines += [
            "",
            f"Place-pose mean absolute error of the best checkpoint's first action vs the oracle's, on the first "
            f"{args.test_episodes} test seeds (paper appendix, 1000 demos: roll/pitch 3-4 deg, yaw about 10 deg). "
            "Roll, pitch and yaw are the Euler angles of the place rotation (the original code's, whatever "
            "tilt frame the model was trained with); tilt is the angle between the predicted and the oracle's "
            "swing (the rotation away from upright), free of yaw errors:",
            "",
            "| task | networks | tilt frame | values | lr | test-time rotations | demos | steps | checkpoint "
            "| z mm | roll deg | pitch deg | yaw deg | tilt deg |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in se3:
            m = r["mae"]
            lr = f"{r.get('lr', '-')}" + (f" (regression {r['se3_lr']:g})" if r.get("se3_lr") is not None else "")
            lines.append(f"| {r['task']} | {r.get('networks', 'shared')} | {r.get('tilt_frame', 'yaw')} "
                         f"| {r.get('values', 'summed')} | {lr} | {r.get('test_time_rotations') or 1} | {r['demos']} "
                         f"| {r.get('steps', '-')} | {r['best_step']} | {m['z']} | {m['roll']} | {m['pitch']} "
                         f"| {m['yaw']} | {m.get('tilt', '-')} |")
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines), flush=True)


def check_cores(ap: argparse.ArgumentParser, args) -> None:
    """``--eval-cores`` names distinct cores this machine has; ``--record-workers`` is >= 1."""
    cores, count = args.eval_cores or [], os.cpu_count() or 1
    if any(c < 0 or c >= count for c in cores) or len(set(cores)) != len(cores):
        ap.error(f"--eval-cores: expected distinct CPU core numbers 0-{count - 1}, got {cores}")
    if args.record_workers < 1:
        ap.error(f"--record-workers: expected an integer >= 1, got {args.record_workers}")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=["block-insertion", "place-red-in-green", "align-box-corner"])
    ap.add_argument("--demos", nargs="*", type=int, default=[1, 10])
    ap.add_argument("--steps", type=int, default=1000, help="training steps")
    ap.add_argument("--eval-steps", nargs="*", type=int, default=None, help="checkpoints to validate (default: --steps)")
    ap.add_argument("--save-every", type=int, default=None, help="checkpoint interval (default: gcd of eval steps)")
    ap.add_argument("--batch-size", type=int, default=1)
    ap.add_argument("--width-divisor", type=int, default=1, help="1 = paper-size networks")
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--val-episodes", type=int, default=20)
    ap.add_argument("--test-episodes", type=int, default=100)
    ap.add_argument("--val-seed", type=int, default=5000, help="first validation seed (test seeds are 1000+)")
    ap.add_argument("--heightmap-source", default="cameras", choices=["cameras", "orthographic"])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--eval-batch-size", type=int, default=1)
    ap.add_argument("--eval-cores", nargs="+", type=int, default=None, metavar="CORE",
                    help="split each evaluation's episodes across these CPU cores, one lerobot-eval pinned to "
                         "each with one thread, side by side (the same seeds, so the Transporter scores what "
                         "one process would); default: one lerobot-eval as this process is pinned")
    ap.add_argument("--record-workers", type=int, default=1,
                    help="ravens-record --workers: simulator processes recording the demos (the demos do not "
                         "depend on it)")
    ap.add_argument("--se3-tilt-frame", default="world", choices=["world", "yaw"],
                    help="SE(3) tasks: the policy's se3_tilt_frame (yaw = the original code's labels)")
    ap.add_argument("--se3-shared-networks", action="store_true",
                    help="SE(3) tasks: one key/query pair for the place logits and the regression "
                         "(se3_separate_networks=false) instead of the paper's separate ones")
    ap.add_argument("--se3-values", default="summed", choices=["summed", "per_channel"],
                    help="SE(3) head: how a window's correlations reach the MLPs (policy se3_values; "
                         "summed is the paper's evaluated model)")
    ap.add_argument("--se3-lr", type=float, default=None,
                    help="SE(3) head: learning rate of the regression's own parameters (policy se3_lr; "
                         "default: --lr)")
    ap.add_argument("--aug-rotation-std-deg", type=float, default=None,
                    help="the policy's aug_rotation_std_deg: standard deviation of the training augmentation's "
                         "rotation [deg] (default: the policy's, 60 as in the paper; 180 is close to uniform "
                         "over all orientations)")
    ap.add_argument("--fast", action="store_true",
                    help="train the fast variant (policy attention_padding=none, transport_query=features: the "
                         "pick FCN on the unpadded image, the query FCN once per pick with its features rotated "
                         "into the bins) instead of the paper's model; own run directories (_fast) and rows")
    ap.add_argument("--attention-padding", choices=["square", "none"], default=None,
                    help="policy attention_padding alone (one half of --fast; default: the paper's square)")
    ap.add_argument("--transport-query", choices=["crops", "features"], default=None,
                    help="policy transport_query alone (the other half of --fast; default: the paper's crops)")
    ap.add_argument("--backbone", choices=["resnet", "equivariant"], default="resnet",
                    help="policy backbone: resnet (the paper's FCNs) or equivariant (C_N group CNNs, "
                         "docs/equivariant.md); equivariant runs get their own run directories (_equivariant) and rows")
    ap.add_argument("--group-order", type=int, choices=[1, 2, 4], default=4,
                    help="policy group_order, N of C_N for --backbone equivariant (default 4)")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED,
                    help="training seed (lerobot-train --seed: initialisation, batch order, augmentation); "
                         f"a seed other than {DEFAULT_SEED} gets its own run directories (_seed<s>) and rows")
    ap.add_argument("--tag", default="", help="name suffix for this variant's run directories and table rows "
                    "(e.g. lr1e-4), so it sits beside the runs of other settings")
    ap.add_argument("--test-time-rotations", type=int, default=1,
                    help="evaluate with the policy's test_time_rotations=K (K rotated views averaged per "
                         "action; 1 = the paper's single view). Training is unaffected, so a finished run is "
                         "reused and only evaluated again, into val_<step>_ttr<K> / test_ttr<K>")
    ap.add_argument("--workdir", type=Path, default=Path("outputs/sample_efficiency"))
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/sample_efficiency.md"))
    ap.add_argument("--paper", action="store_true",
                    help="the paper's protocol: 10 tasks x {1,10,100,1000} demos, 40k steps, checkpoints "
                         "1k/2k/5k/10k/20k/40k, full-size networks, camera heightmaps")  # fmt: skip
    return ap


def main(argv=None) -> None:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.paper:
        args.tasks, args.demos, args.steps = PAPER_TASKS, list(DEMO_COUNTS), 40000
        args.eval_steps, args.width_divisor, args.heightmap_source = [1000, 2000, 5000, 10000, 20000, 40000], 1, "cameras"
    eval_steps = sorted(set(args.eval_steps or [args.steps]))
    if args.aug_rotation_std_deg is not None and not args.aug_rotation_std_deg >= 0:
        ap.error(f"--aug-rotation-std-deg: expected a number of degrees >= 0, got {args.aug_rotation_std_deg}")
    if args.test_time_rotations < 1:
        ap.error(f"--test-time-rotations: expected an integer >= 1, got {args.test_time_rotations}")
    check_cores(ap, args)
    if args.backbone == "equivariant" and (args.fast or args.attention_padding or args.transport_query):
        ap.error("--backbone equivariant: --fast, --attention-padding and --transport-query are options of the "
                 "resnet backbone (the equivariant query always runs once per pick)")
    if max(eval_steps) > args.steps:
        ap.error(f"--eval-steps: {max(eval_steps)} is beyond --steps {args.steps}")
    save_every = args.save_every or __import__("math").gcd(*eval_steps)

    # Rows accumulate across invocations (keyed by task, demo count, schedule length and the SE(3)
    # head variant; write_table merges): a rerun replaces its own rows and keeps the others, so the
    # protocol can be run in pieces and a longer schedule sits next to a shorter one.
    results = []
    for task in args.tasks:
        demo_root = record_demos(task, max(args.demos), args)
        for n in args.demos:
            row = run_cell(task, n, demo_root, args, eval_steps, save_every)
            results.append(row)
            print(json.dumps(row), flush=True)
            write_table(results, args, argv, eval_steps)


if __name__ == "__main__":
    main()
