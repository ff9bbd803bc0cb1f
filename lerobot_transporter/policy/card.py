"""Model card (README.md) of a Transporter checkpoint: written on every save, and by LeRobot's
own ``push_model_to_hub`` (``lerobot-train --policy.push_to_hub=true``), through
``TransporterPolicy.generate_model_card``.

It carries what the dataset card carries: the task, the commands that made the model
(``ravens-record`` from the training dataset's manifest, then ``lerobot-train``), its results
(a LeRobot ``eval_info.json`` when one is known, else how to make one), the license
(Apache-2.0) and the tags ``lerobot``, ``ravens``, ``transporter`` plus the task. Hub metadata
follows LeRobot's card (``library_name: lerobot``, ``pipeline_tag: robotics``), with the
results also as ``model-index`` entries when known.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from ..cards import BIBTEX, LICENSE, PAPER, hub_tags, recording_info

LEROBOT_BIBTEX = """@misc{cadene2024lerobot,
    author = {Cadene, Remi and Alibert, Simon and Soare, Alexander and Gallouedec, Quentin and Zouitine, Adil and Palma, Steven and Kooijmans, Pepijn and Aractingi, Michel and Shukor, Mustafa and Aubakirova, Dana and Russi, Martino and Capuano, Francesco and Pascal, Caroline and Choghari, Jade and Moss, Jess and Wolf, Thomas},
    title = {LeRobot: State-of-the-art Machine Learning for Real-World Robotics in Pytorch},
    howpublished = "\\url{https://github.com/huggingface/lerobot}",
    year = {2024}
}"""

TEMPLATE = """---
{{ card_data }}
---

# Transporter Networks policy{% if task %} for Ravens `{{ task }}`{% endif %}

A [Transporter Networks]({{ paper }}) pick-and-place policy (Zeng et al., CoRL 2020) trained with
[LeRobot](https://github.com/huggingface/lerobot) and the lerobot-transporter plugin (Transporter
Networks + the Ravens benchmark as a LeRobot 0.6 plugin; install its distribution
`lerobot_policy_transporter` so that `--policy.type=transporter` and `--env.type=ravens` exist).
Each action is one pick pose and one place pose (14 numbers) chosen on a 320 x 160 top-down colour
and height map.

## Model details

- **Task:** {% if task %}`{{ task }}` (gymnasium id `ravens/{{ task }}-v1`, `--env.type=ravens --env.task={{ task }}`){% if task_description %}: "{{ task_description }}"{% endif %}{% else %}unknown (trained on a dataset not recorded by lerobot-transporter){% endif %}
- **Policy type:** `transporter`, place head `{{ model.place_head }}`, {{ model.n_rotations }} rotations, crop {{ model.crop_size }} px, width divisor {{ model.width_divisor }}{% if model.attention_padding %}, attention padding `{{ model.attention_padding }}`{% endif %}{% if model.transport_query %}, transport query `{{ model.transport_query }}`{% endif %}
{% if heightmap_source %}- **Observations:** `{{ heightmap_source }}` height maps (the env's `--env.heightmap_source`)
{% endif %}{% if dataset %}- **Training data:** {% if dataset.hub %}[{{ dataset.repo_id }}](https://huggingface.co/datasets/{{ dataset.repo_id }}){% else %}`{{ dataset.repo_id }}`{% endif %}{% if dataset.episodes %}, episodes: {{ dataset.episodes }}{% endif %}{% if dataset.frames %}, frames: {{ dataset.frames }}{% endif %}
{% endif %}{% if training %}- **Training:** steps: {{ training.steps }}, batch size: {{ training.batch_size }}{% if training.seed is not none %}, seed {{ training.seed }}{% endif %}{% if training.lr %}, lr {{ training.lr }}{% endif %}, LeRobot {{ training.lerobot_version }}
{% endif %}- **License:** Apache-2.0 (`{{ license }}`)
- **Tags:** {% for t in tags %}`{{ t }}`{% if not loop.last %}, {% endif %}{% endfor %}

{% if input_features %}| input | type | shape |
| --- | --- | --- |
{% for name, f in input_features.items() %}| `{{ name }}` | {{ f.type }} | `{{ f.shape }}` |
{% endfor %}{% for name, f in output_features.items() %}| `{{ name }}` (output) | {{ f.type }} | `{{ f.shape }}` |
{% endfor %}{% endif %}
## How it was made

```bash
{% for c in commands %}{{ c }}
{% endfor %}```
{% if not record_commands %}
(The training dataset's recording commands are not known: it was not recorded by `ravens-record`, or
its manifest was not at hand.)
{% endif %}{% if not train_command %}
(The training command is not known here: this folder was saved outside `lerobot-train`. Its
`train_config.json`, where present, reproduces the run: `lerobot-train --config_path=<this folder>`.)
{% endif %}
## Results

{% if results %}| metric | value |
| --- | --- |
{% for r in results %}| {{ r.name }} | {{ r.value }} |
{% endfor %}
{% if eval_command %}Reproduce with:

```bash
{{ eval_command }}
```
{% endif %}{% else %}No evaluation is recorded with this card. `lerobot-eval` reports the paper's metric, the mean
total reward (`avg_sum_reward`, 0-1), and `pc_success`:

```bash
{{ eval_command }}
```
{% endif %}
## How to use

```python
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

policy = TransporterPolicy.from_pretrained("{{ policy_id }}")
```

## Citation

```bibtex
{{ bibtex }}

{{ lerobot_bibtex }}
```
"""


def _feature_table(features: dict | None) -> dict:
    out = {}
    for name, f in (features or {}).items():
        ftype = getattr(getattr(f, "type", None), "value", None) or (f.get("type") if isinstance(f, dict) else None)
        shape = getattr(f, "shape", None) if not isinstance(f, dict) else f.get("shape")
        out[name] = {"type": ftype, "shape": tuple(shape) if shape is not None else None}
    return out


def _dataset_root(cfg, dataset_meta) -> str | None:
    root = getattr(dataset_meta, "root", None) if dataset_meta is not None else None
    if root is None and cfg is not None:
        root = getattr(getattr(cfg, "dataset", None), "root", None)
    return str(root) if root else None


def train_command(cfg=None, argv: list[str] | None = None, config_path: str | None = None) -> str | None:
    """The ``lerobot-train`` command line: as invoked, when this process is ``lerobot-train``
    (the checkpoint is being written or pushed by it), else the one that reproduces the run
    from its ``train_config.json`` (``config_path``: this folder or the Hub id)."""
    argv = sys.argv if argv is None else argv
    prog = os.path.basename(argv[0]) if argv else ""
    if prog in ("lerobot-train", "lerobot_train.py", "lerobot_train"):
        return shlex.join(["lerobot-train", *argv[1:]])
    if cfg is not None and config_path:
        return f"lerobot-train --config_path={config_path}"
    return None


def eval_command(policy_id: str, task: str | None, heightmap_source: str | None, eval_info: dict | None) -> str:
    n = None
    if eval_info:
        n = (eval_info.get("overall") or {}).get("n_episodes")
    parts = ["lerobot-eval", f"--policy.path={policy_id}", "--env.type=ravens", f"--env.task={task or '<task>'}"]
    if heightmap_source and heightmap_source != "cameras":
        parts.append(f"--env.heightmap_source={heightmap_source}")
    parts += [f"--eval.n_episodes={n or 100}", "--eval.batch_size=1"]
    return " ".join(parts)


def results_from_eval_info(eval_info: dict | None) -> list[dict]:
    """``[{"name", "value", "key"}]`` from a LeRobot ``eval_info.json`` (its ``overall`` block)."""
    if not eval_info:
        return []
    overall = eval_info.get("overall", eval_info)
    rows = []
    if overall.get("avg_sum_reward") is not None:
        rows.append({"name": "mean total reward (`avg_sum_reward`, the paper's metric)",
                     "value": f"{float(overall['avg_sum_reward']):.3f}", "key": "avg_sum_reward",
                     "number": float(overall["avg_sum_reward"])})
    if overall.get("pc_success") is not None:
        rows.append({"name": "success rate (`pc_success`, %)", "value": f"{float(overall['pc_success']):.1f}",
                     "key": "pc_success", "number": float(overall["pc_success"])})
    if overall.get("n_episodes") is not None:
        rows.append({"name": "episodes", "value": str(int(overall["n_episodes"])), "key": "n_episodes",
                     "number": int(overall["n_episodes"])})
    return rows


def card_context(config, cfg=None, dataset_meta=None, eval_info: dict | None = None,
                 repo_id: str | None = None, config_path: str | None = None, argv: list[str] | None = None) -> dict:
    """Plain values of the model card (the template words them; tests read them)."""
    from lerobot.__version__ import __version__

    rec = recording_info(_dataset_root(cfg, dataset_meta))
    task = rec.get("task")
    if task is None and cfg is not None and getattr(getattr(cfg, "env", None), "type", None) == "ravens":
        task = getattr(cfg.env, "task", None)
    description = rec.get("task_description")
    if description is None and dataset_meta is not None:
        tasks = [str(t) for t in getattr(getattr(dataset_meta, "tasks", None), "index", [])]
        description = tasks[0] if len(tasks) == 1 else None
    heightmap_source = rec.get("heightmap_source")
    if heightmap_source is None and cfg is not None and getattr(getattr(cfg, "env", None), "type", None) == "ravens":
        heightmap_source = getattr(cfg.env, "heightmap_source", None)

    dataset = None
    ds_repo = getattr(dataset_meta, "repo_id", None) or getattr(getattr(cfg, "dataset", None), "repo_id", None)
    if ds_repo:
        dataset = {"repo_id": ds_repo, "hub": not str(ds_repo).startswith("local/"),
                   "episodes": getattr(dataset_meta, "total_episodes", None),
                   "frames": getattr(dataset_meta, "total_frames", None)}
        episodes = getattr(getattr(cfg, "dataset", None), "episodes", None)
        if episodes is not None:
            dataset["episodes"] = len(episodes)
    training = None
    if cfg is not None:
        optimizer = getattr(cfg, "optimizer", None)
        training = {"steps": cfg.steps, "batch_size": cfg.batch_size, "seed": cfg.seed,
                    "lr": getattr(optimizer, "lr", None) if optimizer else None, "lerobot_version": __version__}

    repo_id = repo_id or getattr(config, "repo_id", None)
    policy_id = repo_id or "<this folder or its Hub id>"
    record_cmds = rec.get("commands", [])
    train = train_command(cfg, argv, config_path or repo_id)
    commands = [*record_cmds, *([train] if train else [])]
    if not commands:
        commands = ["# the commands are not known: this card was written outside ravens-record / lerobot-train"]
    results = results_from_eval_info(eval_info)
    model = {k: getattr(config, k, None) for k in ("place_head", "n_rotations", "crop_size", "width_divisor",
                                                  "attention_padding", "transport_query")}
    return {
        "task": task,
        "task_description": description,
        "heightmap_source": heightmap_source,
        "model": model,
        "dataset": dataset,
        "training": training,
        "license": LICENSE,
        "tags": hub_tags(task, ["robotics", "lerobot-transporter", *(getattr(config, "tags", None) or [])]),
        "input_features": _feature_table(getattr(config, "input_features", None)),
        "output_features": _feature_table(getattr(config, "output_features", None)),
        "record_commands": record_cmds,
        "train_command": train,
        "commands": commands,
        "results": results,
        "eval_command": (eval_info or {}).get("command") or eval_command(policy_id, task, heightmap_source, eval_info),
        "policy_id": policy_id,
        "paper": PAPER,
        "bibtex": BIBTEX,
        "lerobot_bibtex": LEROBOT_BIBTEX,
    }


def build_model_card(config, cfg=None, dataset_meta=None, eval_info: dict | None = None,
                     repo_id: str | None = None, config_path: str | None = None, argv: list[str] | None = None):
    """A ``huggingface_hub.ModelCard`` (not validated against the Hub: that is a network call,
    which LeRobot's push makes itself)."""
    from huggingface_hub import EvalResult, ModelCard, ModelCardData

    ctx = card_context(config, cfg, dataset_meta, eval_info, repo_id, config_path, argv)
    ds = ctx["dataset"]
    eval_results = None
    if ctx["results"] and ctx["task"]:
        eval_results = [EvalResult(task_type="robotics", task_name="pick and place",
                                   dataset_type=f"ravens/{ctx['task']}-v1", dataset_name=f"Ravens {ctx['task']}",
                                   dataset_split="test", metric_type=r["key"], metric_name=r["key"],
                                   metric_value=r["number"])
                        for r in ctx["results"] if r["key"] in ("avg_sum_reward", "pc_success")]
    card_data = ModelCardData(
        license=ctx["license"],
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=ctx["tags"],
        model_name=f"transporter-{ctx['task']}" if ctx["task"] else "transporter",
        datasets=[ds["repo_id"]] if ds and ds["hub"] else None,
        eval_results=eval_results,
    )
    return ModelCard.from_template(card_data, template_str=TEMPLATE, **ctx)


def read_eval_info(path: str | Path | None) -> dict | None:
    """A LeRobot ``eval_info.json`` (``lerobot-eval``'s output) as a dict, or None."""
    if not path:
        return None
    return json.loads(Path(path).read_text())


def card_kwargs_of(policy) -> dict[str, Any]:
    """What a policy instance knows for its card beyond its config: the training dataset's
    metadata (given to it by ``make_policy``) and an eval (``policy.card_eval_info``)."""
    return {"dataset_meta": getattr(policy, "_card_dataset_meta", None),
            "eval_info": getattr(policy, "card_eval_info", None)}
