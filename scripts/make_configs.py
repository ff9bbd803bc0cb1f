"""Write configs/ravens_<name>.json and configs/cpu/ravens_<name>.json: ready lerobot-train
configs per Ravens task, at the paper's schedule and at the CPU recipe.

    .venv/bin/python scripts/make_configs.py

Each config trains the paper-size TransporterPolicy on the task's locally recorded demos
(``ravens-record --task <task> --root data/ravens_<name>``) with the paper's schedule
(40k Adam steps at lr 1e-4, batch 1, a checkpoint every 1k steps) and evaluates in the env
during training. Use as ``lerobot-train --config_path=configs/ravens_<name>.json``; any field
can be overridden on the command line (e.g. ``--batch_size=8 --dataset.root=...``).

``configs/cpu/ravens_<name>.json`` is the same config with the ``cpu-v2`` recipe of
``lerobot_transporter.recipes`` applied (the Ravens table's: 1/4-width networks, 2000 steps at
batch 2, lr 3e-4, rotation augmentation std 180 deg, orthographic heightmaps, a checkpoint every
1000 steps) and no evaluation during training (``lerobot-eval`` scores the checkpoints after).
Record its demos with ``--heightmap-source orthographic``.
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_transporter.envs import TASK_SHORT_NAMES, TASKS
from lerobot_transporter.recipes import RECIPES, TABLE_RECIPE, Recipe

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


def recipe_config_for(task: str, recipe: Recipe) -> dict:
    """``config_for(task)`` with ``recipe`` applied and no env evaluation during training."""
    cfg = json.loads(json.dumps(config_for(task)))
    for dotted, value in recipe.train_overrides().items():
        *parents, leaf = dotted.split(".")
        node = cfg
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    cfg.update(job_name=f"{cfg['job_name']}_{recipe.name}", env_eval_freq=0, num_workers=0)
    return cfg


def configs() -> dict[str, dict]:
    """Every config this script writes, by path relative to the repository root."""
    missing = set(TASKS) - set(CONFIG_NAMES)
    if missing:
        raise SystemExit(f"make_configs: no config name for {sorted(missing)}")
    out = {}
    for task in TASKS:
        out[f"configs/ravens_{CONFIG_NAMES[task]}.json"] = config_for(task)
        out[f"configs/cpu/ravens_{CONFIG_NAMES[task]}.json"] = recipe_config_for(task, RECIPES[TABLE_RECIPE])
    return out


def main() -> None:
    root = Path(__file__).resolve().parent.parent
    for rel, cfg in configs().items():
        path = root / rel
        path.parent.mkdir(exist_ok=True)
        path.write_text(json.dumps(cfg, indent=2) + "\n")
        print(path)


if __name__ == "__main__":
    main()
