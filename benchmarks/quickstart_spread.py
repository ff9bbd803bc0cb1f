"""The quickstart's spread: `bash scripts/quickstart.sh` once per training seed.

One quickstart run (10 block-insertion demos, 500 steps of the 1/8-width Transporter, 20 test
episodes) is one sample of a number that varies with the training seed and the machine; this runs
it with several seeds (``SEED=<s> OUT=outputs/quickstart_seed<s>``) and reports the mean and the
range, as the README states it.

    python benchmarks/quickstart_spread.py --seeds 1000 1001 1002

Results: ``--out`` (markdown) and a JSON file beside it; a seed whose run already finished (its
``eval_info.json`` is there) is read, not rerun.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_seed(seed: int, workdir: Path, log_dir: Path) -> dict:
    out = workdir / f"quickstart_seed{seed}"
    info = out / "eval" / "eval_info.json"
    if not info.is_file():
        log_dir.mkdir(parents=True, exist_ok=True)
        with open(log_dir / f"quickstart_seed{seed}.log", "w") as log:
            proc = subprocess.run(["bash", str(ROOT / "scripts" / "quickstart.sh")], cwd=ROOT, stdout=log,
                                  stderr=subprocess.STDOUT, env=dict(os.environ, SEED=str(seed), OUT=str(out)))
        if proc.returncode != 0:
            raise SystemExit(f"quickstart_spread: seed {seed} failed (see {log_dir / f'quickstart_seed{seed}.log'})")
    overall = json.loads(info.read_text())["overall"]
    return {"seed": seed, "mean_total_reward": float(overall["avg_sum_reward"]),
            "success": float(overall["pc_success"]) / 100, "n_episodes": int(overall["n_episodes"])}


def report(rows: list[dict], cpu: str, command: str) -> str:
    rewards = [100 * r["mean_total_reward"] for r in rows]
    lines = ["# Quickstart spread", "", f"`{command}` on {cpu}, {datetime.date.today().isoformat()}.", "",
             "| training seed | test episodes | mean total reward x100 | success % |", "|---|---|---|---|"]
    lines += [f"| {r['seed']} | {r['n_episodes']} | {100 * r['mean_total_reward']:.1f} | {100 * r['success']:.1f} |"
              for r in rows]
    lines += ["", f"Mean {statistics.fmean(rewards):.1f}, range {min(rewards):.1f}-{max(rewards):.1f} over "
              f"{len(rows)} training seeds.", ""]
    return "\n".join(lines)


def main(argv=None) -> None:
    from lerobot_transporter.machine import cpu_model

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001, 1002], help="lerobot-train --seed values")
    ap.add_argument("--workdir", type=Path, default=ROOT / "outputs")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "quickstart_spread.md")
    args = ap.parse_args(argv)
    command = "python benchmarks/quickstart_spread.py " + " ".join(argv if argv is not None else sys.argv[1:])
    rows = []
    for seed in args.seeds:
        rows.append(run_seed(seed, args.workdir, args.workdir / "logs"))
        print(json.dumps(rows[-1]), flush=True)
    text = report(rows, cpu_model(), command)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps({"command": command, "cpu": cpu_model(),
                                                          "date": datetime.date.today().isoformat(),
                                                          "runs": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
