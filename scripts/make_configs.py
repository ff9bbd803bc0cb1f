"""Write configs/ravens_<name>.json: one ready lerobot-train config per Ravens task.

    .venv/bin/python scripts/make_configs.py

Each config trains the paper-size TransporterPolicy on the task's locally recorded demos
(``ravens-record --task <task> --root data/ravens_<name>``) with the paper's schedule
(40k Adam steps at lr 1e-4, batch 1, a checkpoint every 1k steps) and evaluates in the env
during training. Use as ``lerobot-train --config_path=configs/ravens_<name>.json``; any field
can be overridden on the command line (e.g. ``--batch_size=8 --dataset.root=...``).
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_transporter.envs import TASK_SHORT_NAMES, TASKS

#: Config name of each task (short names as in the paper's figures).
CONFIG_NAMES = TASK_SHORT_NAMES


def config_for(task: str) -> dict:
    name = CONFIG_NAMES[task]
    return {
        "dataset": {"repo_id": f"local/ravens_{name}", "root": f"data/ravens_{name}"},
        "env": {"type": "ravens", "task": task},
        # 6DoF insertion needs the paper's hybrid SE(3) place head (z, roll, pitch regression).
        "policy": {"type": "transporter", **({"place_head": "se3"} if task == "block-insertion-sixdof" else {})},
        "output_dir": None,
        "job_name": f"transporter_{name}",
        "seed": 1000,
        "steps": 40000,
        "batch_size": 1,
        "num_workers": 2,
        "log_freq": 100,
        "save_freq": 1000,
        "env_eval_freq": 5000,
        "eval": {"n_episodes": 20, "batch_size": 1, "use_async_envs": False},
        "wandb": {"enable": False},
    }


def main() -> None:
    out = Path(__file__).resolve().parent.parent / "configs"
    out.mkdir(exist_ok=True)
    missing = set(TASKS) - set(CONFIG_NAMES)
    if missing:
        raise SystemExit(f"make_configs: no config name for {sorted(missing)}")
    for task in TASKS:
        path = out / f"ravens_{CONFIG_NAMES[task]}.json"
        path.write_text(json.dumps(config_for(task), indent=2) + "\n")
        print(path)


if __name__ == "__main__":
    main()
