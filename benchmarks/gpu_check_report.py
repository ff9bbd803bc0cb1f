"""Summarise a ``benchmarks/gpu_check.sh`` run: ``<out>/gpu_check.json`` and ``<out>/gpu_check.md``.

Reads what the stages left in ``--out``: the policy-speed rows (``policy_speed_<device>.json``),
the training log (``train.log``: LeRobot's per-interval ``updt_s`` / ``data_s`` and the loss) and
the evaluation (``eval/eval_info.json``: ``avg_sum_reward``, ``pc_success``), and takes each
stage's wall seconds from ``--stage NAME=SECONDS``. Called by gpu_check.sh; on its own:

    python benchmarks/gpu_check_report.py --out outputs/gpu_check --device cuda --steps 1000 \\
        --batch-size 1 --demos 10 --eval-episodes 20 \\
        --stage policy_speed=95.1 --stage record=12.0 --stage train=140.2 --stage eval=40.3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

STAGES = ("policy_speed", "record", "train", "eval")
# LeRobot's training log line (each value the mean over the logged interval), e.g.
# "... step:200 smpl:200 ... loss:3.210 ... updt_s:0.041 data_s:0.007 smp/s:21 ... action_frames:0.520"
LOG_KEYS = ("step", "loss", "updt_s", "data_s")


def machine(device: str) -> dict:
    """Device name (``torch.cuda.get_device_name`` on cuda, the CPU model on cpu) and versions."""
    import torch

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from policy_speed import cpu_model

    try:
        import lerobot

        lerobot_version = getattr(lerobot, "__version__", None)
    except ImportError:
        lerobot_version = None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).resolve().parent).stdout.strip() or None
    except OSError:
        commit = None
    return {
        "device": device,
        "device_name": torch.cuda.get_device_name(0) if device == "cuda" else cpu_model(),
        "torch": torch.__version__,
        "torch_cuda": torch.version.cuda,
        "lerobot": lerobot_version,
        "git_commit": commit,
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def parse_steps(value: str) -> int:
    """LeRobot writes large step counts in short form ("1K", "1.5K")."""
    scale = {"K": 1e3, "M": 1e6, "B": 1e9}.get(value[-1:].upper(), 1)
    return int(float(value[:-1] if scale != 1 else value) * scale)


def log_intervals(log: Path) -> list[dict]:
    """The ``key:value`` fields of each of LeRobot's training log lines."""
    rows = []
    for line in log.read_text(errors="replace").splitlines():
        fields = dict(tok.split(":", 1) for tok in line.split() if ":" in tok)
        if all(k in fields for k in LOG_KEYS):
            rows.append(fields)
    return rows


def train_summary(log: Path, steps: int, batch_size: int, seconds: float | None) -> dict:
    """Steps per second over the whole stage (process start-up, data loading and checkpoint save
    included) and over the training loop alone: LeRobot's mean update + data seconds per step of
    each logged interval, the first interval (warm-up: CUDA start, cuFFT plans) left out when
    there are more. A sampled frame that is an episode's last observation has no action and costs
    no computation (the policy leaves it out), so ``action_samples_per_second`` (loop steps per
    second x the mean action frames per step) is the throughput in trained samples."""
    intervals = log_intervals(log)
    out = {"steps": steps, "batch_size": batch_size, "seconds": seconds,
           "steps_per_second": round(steps / seconds, 3) if seconds else None,
           "loop_steps_per_second": None, "mean_action_frames_per_step": None, "action_samples_per_second": None,
           "final_loss": None, "logged_intervals": len(intervals)}
    if intervals:
        timed = intervals[1:] if len(intervals) > 1 else intervals
        per_step = sum(float(r["updt_s"]) + float(r["data_s"]) for r in timed) / len(timed)
        out["loop_steps_per_second"] = round(1.0 / per_step, 3) if per_step > 0 else None
        if all("action_frames" in r for r in timed):
            frames = sum(float(r["action_frames"]) for r in timed) / len(timed)
            out["mean_action_frames_per_step"] = round(frames, 3)
            if out["loop_steps_per_second"] is not None:
                out["action_samples_per_second"] = round(out["loop_steps_per_second"] * frames, 3)
        out["final_loss"] = float(intervals[-1]["loss"])
        out["last_logged_step"] = parse_steps(intervals[-1]["step"])
    return out


def eval_summary(info_path: Path) -> dict:
    overall = json.loads(info_path.read_text())["overall"]
    return {k: overall.get(k) for k in ("avg_sum_reward", "avg_max_reward", "pc_success", "n_episodes", "eval_s")}


def render(report: dict) -> str:
    m, tr, ev, st = report["machine"], report["train"], report["eval"], report["stages"]
    s = report["settings"]
    sec = {k: st[k]["seconds"] for k in STAGES}
    fmt = lambda v, spec=".1f": "-" if v is None else format(v, spec)  # noqa: E731
    lines = [
        f"Command: `{report['command']}`", "",
        f"{m['device_name']} ({m['device']}), torch {m['torch']}"
        + (f" (CUDA {m['torch_cuda']})" if m["torch_cuda"] else "")
        + (f", LeRobot {m['lerobot']}" if m["lerobot"] else "")
        + (f", commit {m['git_commit']}" if m["git_commit"] else "")
        + f", {m['cpus']} CPUs, {m['date']}. "
        f"block-insertion: {s['demos']} demo(s) recorded (orthographic height maps), trained "
        f"{tr['steps']} steps at batch {s['batch_size']} (width divisor {s['width_divisor']}), "
        f"evaluated on {s['eval_episodes']} episode(s) from seed 1000. Train steps/s: over the whole stage "
        "(start-up and checkpoint save included), then over the loop alone (LeRobot's update + data time "
        "per step, first logged interval left out); action samples/s: loop steps/s x the mean frames per "
        "step that have an action (an episode's last frame has none and costs nothing).", "",
        "| device | torch | policy_speed s | record s | train s | train steps/s (loop) | action samples/s "
        "| eval s | avg_sum_reward | pc_success | total s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| {m['device_name']} | {m['torch']} | {fmt(sec['policy_speed'])} | {fmt(sec['record'])} "
        f"| {fmt(sec['train'])} | {fmt(tr['steps_per_second'], '.2f')} ({fmt(tr['loop_steps_per_second'], '.2f')}) "
        f"| {fmt(tr['action_samples_per_second'], '.2f')} | {fmt(sec['eval'])} | {fmt(ev['avg_sum_reward'], '.3f')} "
        f"| {fmt(ev['pc_success'])} | {fmt(report['total_seconds'])} |",
    ]
    rows = report["policy_speed"]
    if rows:
        unit = {r["what"]: r["seconds"] for r in rows if r["impl"] == "unit"}
        gpu = any(r.get("peak_gpu_gb") is not None for r in rows)
        lines += ["", f"Policy speed (`benchmarks/policy_speed.py`, width divisor {rows[0]['width_divisor']}; "
                  "units: seconds / one ResNet43_8s forward+backward (train) or forward (select), same run):", "",
                  "| what | batch | impl | s | s/sample | units | peak GPU GB |" if gpu
                  else "| what | batch | impl | s | s/sample | units | peak RSS GB |",
                  "|---|---|---|---|---|---|---|"]
        for r in rows:
            u = unit.get(r["what"])
            name = "ResNet43_8s unit" if r["impl"] == "unit" else r["impl"]
            mem = r.get("peak_gpu_gb") if gpu else r.get("peak_rss_gb")
            lines.append(f"| {r['what']} | {r['batch_size']} | {name} | {r['seconds']:.4f} "
                         f"| {r['seconds'] / r['batch_size']:.4f} | {r['seconds'] / u if u else float('nan'):.2f} "
                         f"| {fmt(mem, '.2f')} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="the gpu_check output directory")
    ap.add_argument("--device", choices=["cuda", "cpu"], required=True)
    ap.add_argument("--steps", type=int, required=True, help="training steps")
    ap.add_argument("--batch-size", type=int, required=True)
    ap.add_argument("--width-divisor", type=int, default=1)
    ap.add_argument("--demos", type=int, required=True)
    ap.add_argument("--eval-episodes", type=int, required=True)
    ap.add_argument("--stage", action="append", default=[], metavar="NAME=SECONDS",
                    help=f"a stage's wall seconds; stages: {', '.join(STAGES)}")
    ap.add_argument("--total-seconds", type=float, default=None)
    ap.add_argument("--tiny", action="store_true", help="the run used the dry-run sizes")
    ap.add_argument("--command", default="bash benchmarks/gpu_check.sh", help="the command line, for the record")
    args = ap.parse_args(argv)

    seconds = {}
    for item in args.stage:
        name, _, value = item.partition("=")
        if name not in STAGES:
            ap.error(f"--stage: unknown stage {name!r}; expected one of {', '.join(STAGES)}")
        try:
            seconds[name] = round(float(value), 2)
        except ValueError:
            ap.error(f"--stage {item!r}: expected NAME=SECONDS")
    missing = [s for s in STAGES if s not in seconds]
    if missing:
        ap.error(f"--stage: no seconds for {', '.join(missing)}")
    speed_json = args.out / f"policy_speed_{args.device}.json"
    info = args.out / "eval" / "eval_info.json"
    for path in (speed_json, args.out / "train.log", info):
        if not path.is_file():
            raise SystemExit(f"gpu_check_report: {path} is missing; did its stage run?")

    report = {
        "command": args.command,
        "tiny": args.tiny,
        "machine": machine(args.device),
        "settings": {"task": "block-insertion", "heightmap_source": "orthographic", "demos": args.demos,
                     "steps": args.steps, "batch_size": args.batch_size, "width_divisor": args.width_divisor,
                     "eval_episodes": args.eval_episodes, "eval_seed": 1000},
        "stages": {s: {"seconds": seconds[s], "log": f"{s}.log"} for s in STAGES},
        "total_seconds": args.total_seconds,
        "train": train_summary(args.out / "train.log", args.steps, args.batch_size, seconds["train"]),
        "eval": eval_summary(info),
        "policy_speed": json.loads(speed_json.read_text()),
    }
    (args.out / "gpu_check.json").write_text(json.dumps(report, indent=1) + "\n")
    (args.out / "gpu_check.md").write_text(render(report))
    print(render(report), end="")


if __name__ == "__main__":
    main()
