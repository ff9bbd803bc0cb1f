"""Hub round trip of a Transporter policy, with no network: LeRobot's own push code path
(``PreTrainedPolicy.push_model_to_hub`` and the processors' ``push_to_hub``, what
``lerobot-train --policy.push_to_hub=true`` calls) uploads into a local stand-in of the Hub,
and ``TransporterPolicy.from_pretrained("<user>/<repo>")`` downloads it back through
huggingface_hub's own ``hf_hub_download``. The model card it pushes carries the task, the
commands that made the model, its results, the license and the tags.

The stand-in replaces only the two network calls of the upload (``HfApi.create_repo`` and
``HfApi.upload_folder``, plus the card's validate-yaml request): each upload becomes a commit
of a huggingface_hub cache folder (``models--<user>--<repo>/snapshots/<commit>``,
``refs/main``), which ``hf_hub_download`` resolves in offline mode exactly as it resolves a
file it downloaded before (``HF_HUB_CACHE`` + ``HF_HUB_OFFLINE=1``, in a fresh process).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest
import torch

REPO = "alice/transporter_block_insertion"
TASK = "block-insertion"
EVAL = {"overall": {"avg_sum_reward": 0.9, "pc_success": 90.0, "n_episodes": 20}}


class LocalHub:
    """``HfApi.create_repo`` / ``upload_folder`` writing into a huggingface_hub cache."""

    def __init__(self, cache: Path):
        self.cache = cache
        self.uploads: list[dict] = []

    def storage(self, repo_id: str, repo_type: str | None = "model") -> Path:
        return self.cache / f"{(repo_type or 'model')}s--{repo_id.replace('/', '--')}"

    def install(self, monkeypatch) -> None:
        import huggingface_hub

        hub = self

        def create_repo(api, repo_id, *, repo_type=None, exist_ok=False, **kw):
            hub.storage(repo_id, repo_type).mkdir(parents=True, exist_ok=True)
            return types.SimpleNamespace(repo_id=repo_id, url=f"https://huggingface.co/{repo_id}")

        def upload_folder(api, *, repo_id, folder_path, repo_type=None, allow_patterns=None, ignore_patterns=None,
                          **kw):
            from huggingface_hub.utils import filter_repo_objects

            folder = Path(folder_path)
            files = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
            files = list(filter_repo_objects(files, allow_patterns=allow_patterns, ignore_patterns=ignore_patterns))
            store = hub.storage(repo_id, repo_type)
            ref = store / "refs" / "main"
            parent = ref.read_text().strip() if ref.is_file() else None
            digest = hashlib.sha1((parent or "").encode())
            for rel in files:
                digest.update(rel.encode() + (folder / rel).read_bytes())
            commit = digest.hexdigest()
            snap = store / "snapshots" / commit
            if parent:  # a commit keeps the files it does not replace
                shutil.copytree(store / "snapshots" / parent, snap, dirs_exist_ok=True)
            for rel in files:
                (snap / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(folder / rel, snap / rel)
            ref.parent.mkdir(parents=True, exist_ok=True)
            ref.write_text(commit)
            hub.uploads.append({"repo_id": repo_id, "files": files, "commit": commit})
            url = types.SimpleNamespace(url=f"https://huggingface.co/{repo_id}")
            return types.SimpleNamespace(repo_url=url, commit_url=f"{url.url}/commit/{commit}", oid=commit)

        monkeypatch.setattr(huggingface_hub.HfApi, "create_repo", create_repo)
        monkeypatch.setattr(huggingface_hub.HfApi, "upload_folder", upload_folder)
        # the card's metadata check is a Hub API call too (validate-yaml)
        monkeypatch.setattr(huggingface_hub.RepoCard, "validate", lambda self, repo_type=None: None)

    def snapshot(self, repo_id: str) -> Path:
        store = self.storage(repo_id)
        return store / "snapshots" / (store / "refs" / "main").read_text().strip()


def _state_sha(state: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(state):
        h.update(k.encode() + state[k].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One oracle block-insertion episode recorded by ravens-record's code (a few seconds)."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from lerobot_transporter.datasets.recorder import record

    root = tmp_path_factory.mktemp("hubdata") / "ravens_bi"
    record(TASK, 1, root, "local/ravens_bi", heightmap_source="orthographic", progress=False, commit_every=1,
           command=f"ravens-record --task {TASK} --episodes 1 --root {root} --heightmap-source orthographic")
    return root


def _tiny_policy(meta):
    from lerobot_transporter.policy import TransporterConfig
    from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

    torch.manual_seed(0)
    config = TransporterConfig(n_rotations=12, width_divisor=16, device="cpu", push_to_hub=True, repo_id=REPO)
    return TransporterPolicy(config, dataset_meta=meta)


def test_push_with_lerobots_push_loads_back_from_the_hub(recorded, tmp_path, monkeypatch):
    """lerobot-train's end-of-run push (no eval yet), then the evaluated checkpoint pushed again
    with its eval (``policy.hub.push_checkpoint``, the same LeRobot calls); then a fresh process
    loads ``TransporterPolicy.from_pretrained("<user>/<repo>")`` and its processors."""
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_transporter.policy.hub import push_checkpoint

    meta = LeRobotDatasetMetadata("local/ravens_bi", root=recorded)
    policy = _tiny_policy(meta)
    cfg = TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/ravens_bi", root=str(recorded)),
                              policy=policy.config, steps=2, batch_size=1, output_dir=tmp_path / "train")
    pre, post = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    hub = LocalHub(tmp_path / "hf_cache")
    hub.install(monkeypatch)

    # 1. what lerobot-train does at the end of a run with --policy.push_to_hub=true
    policy.push_model_to_hub(cfg, dataset_meta=meta)
    pre.push_to_hub(REPO)
    post.push_to_hub(REPO)
    snap = hub.snapshot(REPO)
    for name in ("config.json", "model.safetensors", "train_config.json", "README.md",
                 "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (snap / name).is_file(), name
    card = (snap / "README.md").read_text()
    meta_yaml = card.split("---")[1]
    for tag in ("lerobot", "ravens", "transporter", TASK):
        assert f"- {tag}\n" in meta_yaml, (tag, meta_yaml)
    assert "license: apache-2.0" in meta_yaml and "library_name: lerobot" in meta_yaml
    assert f"for Ravens `{TASK}`" in card and f"--env.task={TASK}" in card
    assert f"ravens-record --task {TASK} --episodes 1 --root {recorded}" in card  # the data's command
    assert f"lerobot-train --config_path={REPO}" in card  # reproduces the run from its pushed train_config.json
    assert "No evaluation is recorded" in card and "model-index" not in meta_yaml
    assert "Apache-2.0" in card and f'from_pretrained("{REPO}")' in card

    # 2. the checkpoint folder as lerobot-train saves it, evaluated, pushed again with its eval
    ckpt = tmp_path / "pretrained_model"
    policy.save_pretrained(ckpt)
    cfg.save_pretrained(ckpt)
    pre.save_pretrained(ckpt)
    post.save_pretrained(ckpt)
    push_checkpoint(ckpt, REPO, eval_info=EVAL)
    assert hub.snapshot(REPO) != snap and len(hub.uploads) == 6
    card = (hub.snapshot(REPO) / "README.md").read_text()
    meta_yaml = card.split("---")[1]
    assert "model-index" in meta_yaml and "avg_sum_reward" in meta_yaml  # results as Hub metadata
    assert "| 0.900 |" in card and "| 90.0 |" in card and "No evaluation" not in card
    assert f"ravens-record --task {TASK}" in card and f"- {TASK}\n" in meta_yaml

    # 3. download in a fresh process through huggingface_hub's cache resolution, offline
    code = (
        "import json, sys, hashlib\n"
        "from lerobot_transporter.policy.modeling_transporter import TransporterPolicy\n"
        "from lerobot.processor import PolicyProcessorPipeline\n"
        f"p = TransporterPolicy.from_pretrained({REPO!r})\n"
        f"pre = PolicyProcessorPipeline.from_pretrained({REPO!r}, config_filename='policy_preprocessor.json')\n"
        "h = hashlib.sha256()\n"
        "for k, v in sorted(p.state_dict().items()):\n"
        "    h.update(k.encode() + v.detach().cpu().contiguous().numpy().tobytes())\n"
        "print(json.dumps({'sha': h.hexdigest(), 'repo_id': p.config.repo_id, 'n_rotations': p.config.n_rotations,\n"
        "                  'width_divisor': p.config.width_divisor, 'steps': len(pre.steps)}))\n"
    )
    env = dict(os.environ, HF_HUB_CACHE=str(hub.cache), HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {"sha": _state_sha(policy.state_dict()), "repo_id": REPO, "n_rotations": 12, "width_divisor": 16,
                   "steps": len(pre.steps)}


def test_save_pretrained_writes_the_card(recorded, tmp_path):
    """Every save (a lerobot-train checkpoint too) gets README.md with the same fields; with no
    eval known it says how to make one, and the card never claims a result."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    from lerobot_transporter.policy.card import card_context

    policy = _tiny_policy(LeRobotDatasetMetadata("local/ravens_bi", root=recorded))
    policy.save_pretrained(tmp_path / "ckpt")
    card = (tmp_path / "ckpt" / "README.md").read_text()
    assert "license: apache-2.0" in card and f"- {TASK}\n" in card and "- ravens\n" in card
    assert f"ravens-record --task {TASK}" in card and "No evaluation is recorded" in card
    assert "The training command is not known here" in card  # saved outside lerobot-train
    assert f"lerobot-eval --policy.path={REPO} --env.type=ravens --env.task={TASK}" in card
    assert "--env.heightmap_source=orthographic" in card  # evaluated on the maps it was trained on
    assert "model-index" not in card

    ctx = card_context(policy.config, argv=["/x/bin/lerobot-train", "--policy.type=transporter", "--steps=2"])
    assert ctx["train_command"] == "lerobot-train --policy.type=transporter --steps=2"  # as invoked
    assert ctx["tags"][:3] == ["lerobot", "ravens", "transporter"]
