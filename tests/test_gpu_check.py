"""``benchmarks/gpu_check.sh``: the CPU dry run (``--device cpu --tiny``: policy speed, a 1-demo
recording, 2 training steps, a 1-episode evaluation, all through the project's and LeRobot's own
commands as subprocesses) ends with a complete report; ``--device cuda`` on a machine without CUDA
fails at once with a message that says so."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "gpu_check.sh"
STAGES = ("policy_speed", "record", "train", "eval")


def _env():
    return dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def test_gpu_check_cpu_dry_run(tmp_path):
    out = tmp_path / "gpu_check"
    cmd = ["bash", str(SCRIPT), "--device", "cpu", "--tiny", "--out", str(out), "--python", sys.executable]
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    for stage in STAGES:  # a line per stage with its seconds, and its log
        assert f"gpu_check: {stage}: " in proc.stdout, stage
        assert (out / f"{stage}.log").stat().st_size > 0, stage

    report = json.loads((out / "gpu_check.json").read_text())
    assert report["tiny"] is True and report["machine"]["device"] == "cpu"
    assert report["machine"]["torch"] == torch.__version__ and report["machine"]["device_name"]
    assert report["machine"]["date"]
    for stage in STAGES:
        seconds = report["stages"][stage]["seconds"]
        assert isinstance(seconds, float) and seconds > 0, (stage, seconds)
    assert report["total_seconds"] >= sum(report["stages"][s]["seconds"] for s in STAGES) - 1

    train = report["train"]
    assert train["steps"] == 2 and train["steps_per_second"] > 0
    assert train["logged_intervals"] == 2 and train["last_logged_step"] == 2
    assert (out / "train" / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").is_file()

    ev = report["eval"]
    assert isinstance(ev["avg_sum_reward"], (int, float)) and math.isfinite(ev["avg_sum_reward"])
    assert 0.0 <= ev["avg_sum_reward"] <= 1.0
    assert 0.0 <= ev["pc_success"] <= 100.0 and ev["n_episodes"] == 1

    rows = report["policy_speed"]  # --impls fft at batch 1: the two units, fft select and train
    assert {(r["impl"], r["what"]) for r in rows} == {("unit", "select"), ("fft", "select"),
                                                      ("unit", "train"), ("fft", "train")}
    assert all(r["device"] == "cpu" and r["width_divisor"] == 16 and r["seconds"] > 0 for r in rows)

    md = (out / "gpu_check.md").read_text()
    assert "| device | torch |" in md and "avg_sum_reward" in md and "| train | 1 | fft |" in md


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available here")
def test_gpu_check_cuda_without_cuda_fails_early(tmp_path):
    out = tmp_path / "gpu_check"
    cmd = ["bash", str(SCRIPT), "--out", str(out), "--python", sys.executable]  # --device cuda is the default
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "CUDA" in proc.stderr and "--device cpu" in proc.stderr, proc.stderr[-3000:]
    assert not out.exists()  # failed before making anything


def test_gpu_check_help_and_bad_arguments():
    help_ = subprocess.run(["bash", str(SCRIPT), "--help"], capture_output=True, text=True, timeout=30)
    assert help_.returncode == 0 and "--tiny" in help_.stdout and "--device cuda|cpu" in help_.stdout
    for bad in (["--device", "tpu"], ["--steps", "0"], ["--bogus"], ["--out"]):
        proc = subprocess.run(["bash", str(SCRIPT), *bad], capture_output=True, text=True, timeout=30)
        assert proc.returncode != 0 and "gpu_check: error:" in proc.stderr, (bad, proc.stderr)
