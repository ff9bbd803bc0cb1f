"""benchmarks/sample_efficiency.py bookkeeping: each head variant gets its own run directory and
table row, a finished run is only reused with the settings it was trained with, and rows from
earlier invocations survive a rerun (no training here: the run directories are made by hand)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def se():
    return load_benchmark("sample_efficiency")


def _args(se, tmp_path, *extra):
    return se.build_parser().parse_args(
        ["--steps", "1500", "--eval-steps", "1000", "1500", "--batch-size", "2", "--lr", "3e-4", "--width-divisor", "8",
         "--workdir", str(tmp_path / "work"), "--out", str(tmp_path / "results" / "se.md"), *extra])  # fmt: skip


def _train_config(se, args, task, n):
    """The train_config.json lerobot-train would save for this invocation's settings."""
    pol = {"place_head": se._place_head(task), "lr": args.lr, "width_divisor": args.width_divisor}
    if pol["place_head"] == "se3":
        pol.update(se3_tilt_frame=args.se3_tilt_frame, se3_separate_networks=not args.se3_shared_networks,
                   se3_values=args.se3_values, se3_lr=args.se3_lr)
    return {"batch_size": args.batch_size, "dataset": {"episodes": list(range(n))}, "policy": pol}


def test_head_variants_get_their_own_run_dirs(se, tmp_path):
    six = "block-insertion-sixdof"
    dirs = {
        se._run_dir(_args(se, tmp_path, *flags), six, 100).name
        for flags in ([], ["--se3-values", "per_channel"], ["--se3-lr", "1e-4"], ["--se3-shared-networks"],
                      ["--se3-tilt-frame", "yaw"], ["--tag", "lr1e-4"])
    }
    assert dirs == {"n100", "n100_per-channel", "n100_se3lr0.0001", "n100_shared", "n100_tilt-yaw", "n100_lr1e-4"}
    # a training-augmentation variant gets its own run too, for SE(2) tasks as well
    assert se._run_dir(_args(se, tmp_path, "--aug-rotation-std-deg", "180"), "block-insertion", 1).name == "n1_rot180"
    # SE(3) options do not rename (or retrain) an SE(2) task's run
    assert se._run_dir(_args(se, tmp_path, "--se3-values", "per_channel", "--se3-lr", "1e-4"), "block-insertion", 10).name == "n10"


def test_a_finished_run_is_reused_only_with_its_own_settings(se, tmp_path):
    task, n = "block-insertion-sixdof", 100
    made = _args(se, tmp_path, "--se3-lr", "1e-4", "--se3-values", "per_channel")
    run_dir = se._run_dir(made, task, n)
    ckpt = run_dir / "train" / "checkpoints" / "001500" / "pretrained_model"
    ckpt.mkdir(parents=True)
    (ckpt / "train_config.json").write_text(json.dumps(_train_config(se, made, task, n)))
    (run_dir / "train_time.json").write_text(json.dumps({"seconds": 123.0, "steps": 1500}))
    assert se.train(task, n, tmp_path / "demos", run_dir, made, 500) == 123.0  # reused, nothing run
    # a shorter schedule of the same run is reused too, without the longer schedule's timing
    short = _args(se, tmp_path, "--se3-lr", "1e-4", "--se3-values", "per_channel")
    short.steps = 1000
    (run_dir / "train" / "checkpoints" / "001000" / "pretrained_model").mkdir(parents=True)
    (run_dir / "train" / "checkpoints" / "001000" / "pretrained_model" / "train_config.json").write_text(
        json.dumps(_train_config(se, short, task, n)))
    assert se.train(task, n, tmp_path / "demos", run_dir, short, 500) is None
    for other in (["--se3-values", "per_channel"], ["--se3-lr", "3e-4", "--se3-values", "per_channel"],
                  ["--se3-lr", "1e-4"]):
        args = _args(se, tmp_path, *other)
        assert not se._same_run(json.loads((ckpt / "train_config.json").read_text()), task, n, args)
        with pytest.raises(SystemExit, match="--tag"):  # same dir forced: refused, not mis-scored
            se.train(task, n, tmp_path / "demos", run_dir, args, 500)
    # a run saved before se3_values / se3_lr existed counts as summed values at one lr
    old = _train_config(se, _args(se, tmp_path), task, n)
    del old["policy"]["se3_values"], old["policy"]["se3_lr"]
    assert se._same_run(old, task, n, _args(se, tmp_path))
    assert not se._same_run(old, task, n, _args(se, tmp_path, "--se3-values", "per_channel"))


def test_rows_of_other_invocations_survive_a_rerun(se, tmp_path):
    def row(demos, test, **kw):
        return {"task": "block-insertion-sixdof", "demos": demos, "steps": 1500, "lr": 3e-4, "val": {"1000": test},
                "best_step": 1000, "test": test, "train_s": 1.0, "tilt_frame": "world", "networks": "separate",
                "values": "summed", "mae": {"z": 1.0, "roll": 2.0, "pitch": 3.0, "yaw": 4.0, "tilt": 5.0}, **kw}

    args = _args(se, tmp_path)
    se.write_table([row(100, 0.5), row(10, 0.4)], args, ["first"], [1000, 1500])
    se.write_table([row(100, 0.7, values="per_channel", se3_lr=1e-4)], args, ["second"], [1000, 1500])
    se.write_table([row(100, 0.6)], args, ["third"], [1000, 1500])  # replaces the first run's n100 row
    rows = json.loads(args.out.with_suffix(".json").read_text())
    assert sorted((r["demos"], r.get("values"), r["test"], r["command"].split()[-1]) for r in rows) == [
        (10, "summed", 0.4, "first"), (100, "per_channel", 0.7, "second"), (100, "summed", 0.6, "third")]
    table = args.out.read_text()
    assert "block-insertion-sixdof (per-channel values, lr 0.0003, regression lr 0.0001) | 100 | 1500 | 70.0" in table
    assert "| separate | world | per_channel | 0.0003 (regression 0.0001) | 1 | 100 | 1500 | 1000 |" in table
    # a test-time-rotation row's pose errors say so: they are not the single view's
    se.write_table([row(100, 0.65, test_time_rotations=6)], args, ["fourth"], [1000, 1500])
    assert "| separate | world | summed | 0.0003 | 6 | 100 | 1500 | 1000 |" in args.out.read_text()


def test_an_evaluation_is_reused_only_for_its_own_checkpoint(se, tmp_path, monkeypatch):
    """The test directory is shared by whichever checkpoint validates best: a result of another
    checkpoint (or other seeds) is re-evaluated, never reported for this one."""
    calls = []

    def fake_run(cmd, log):  # stands in for lerobot-eval: scores 0.1 x the checkpoint's step
        calls.append(cmd)
        ckpt = Path(next(c for c in cmd if c.startswith("--policy.path=")).split("=", 1)[1])
        out = Path(next(c for c in cmd if c.startswith("--output_dir=")).split("=", 1)[1])
        out.mkdir(parents=True, exist_ok=True)
        score = int(ckpt.parent.name) / 10000
        (out / "eval_info.json").write_text(json.dumps({"overall": {"avg_sum_reward": score, "n_episodes": 5}}))

    monkeypatch.setattr(se, "run", fake_run)
    args = _args(se, tmp_path)
    ckpts = {}
    for step in ("000500", "001000"):
        ckpts[step] = tmp_path / "train" / "checkpoints" / step / "pretrained_model"
        ckpts[step].mkdir(parents=True)
        (ckpts[step] / "model.safetensors").write_bytes(b"w")
    test = tmp_path / "test"
    assert se.evaluate(ckpts["000500"], "block-insertion", args, 1000, 5, test) == 0.05 and len(calls) == 1
    assert se.evaluate(ckpts["000500"], "block-insertion", args, 1000, 5, test) == 0.05 and len(calls) == 1  # reused
    assert se.evaluate(ckpts["001000"], "block-insertion", args, 1000, 5, test) == 0.1 and len(calls) == 2
    assert se.evaluate(ckpts["001000"], "block-insertion", args, 2000, 5, test) == 0.1 and len(calls) == 3


def test_test_time_rotations_are_evaluated_apart_and_reuse_the_training(se, tmp_path, monkeypatch):
    """--test-time-rotations K passes the policy override to lerobot-eval, evaluates into its own
    directories (never reusing a single-view score), keeps the run directory (so the training is
    reused) and gets its own table row."""
    calls = []

    def fake_run(cmd, log):
        calls.append(cmd)
        out = Path(next(c for c in cmd if c.startswith("--output_dir=")).split("=", 1)[1])
        out.mkdir(parents=True, exist_ok=True)
        score = 0.9 if "--policy.test_time_rotations=6" in cmd else 0.8
        (out / "eval_info.json").write_text(json.dumps({"overall": {"avg_sum_reward": score, "n_episodes": 5}}))

    monkeypatch.setattr(se, "run", fake_run)
    plain, ttr = _args(se, tmp_path), _args(se, tmp_path, "--test-time-rotations", "6")
    assert se._run_dir(plain, "block-insertion", 1) == se._run_dir(ttr, "block-insertion", 1)
    assert (se._eval_suffix(plain), se._eval_suffix(ttr)) == ("", "_ttr6")
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "model.safetensors").write_bytes(b"w")
    out = tmp_path / "test"
    assert se.evaluate(ckpt, "block-insertion", plain, 1000, 5, out) == 0.8
    assert not any(c.startswith("--policy.test_time_rotations") for c in calls[-1])
    # same directory forced: the single-view result is not reused for K = 6
    assert se.evaluate(ckpt, "block-insertion", ttr, 1000, 5, out) == 0.9 and len(calls) == 2
    assert se.evaluate(ckpt, "block-insertion", ttr, 1000, 5, out) == 0.9 and len(calls) == 2  # its own: reused

    def row(test, **kw):
        return {"task": "block-insertion", "demos": 1, "steps": 1500, "lr": 3e-4, "val": {"1000": test},
                "best_step": 1000, "test": test, "train_s": 1.0, **kw}

    se.write_table([row(0.8)], plain, ["plain"], [1000, 1500])
    se.write_table([row(0.9, test_time_rotations=6)], ttr, ["ttr"], [1000, 1500])
    rows = json.loads(plain.out.with_suffix(".json").read_text())
    assert {(r.get("test_time_rotations"), r["test"]) for r in rows} == {(None, 0.8), (6, 0.9)}
    assert "| block-insertion (6 test-time rotations) | 1 | 1500 | 90.0 |" in plain.out.read_text()
    with pytest.raises(SystemExit):
        se.main(["--test-time-rotations", "0", "--workdir", str(tmp_path / "w"), "--out", str(tmp_path / "o.md")])


def test_the_augmentation_rotation_is_passed_checked_and_labelled(se, tmp_path, monkeypatch):
    """--aug-rotation-std-deg reaches lerobot-train as the policy field, a run trained at another
    rotation std is never reused for it (a run saved without the field counts as the policy's
    default, 60 deg), its row says so, and a negative value is refused up front."""
    task, n = "block-insertion", 1
    wide = _args(se, tmp_path, "--aug-rotation-std-deg", "180")
    cfg = _train_config(se, wide, task, n)
    assert not se._same_run(cfg, task, n, wide)  # no field = trained at the default 60 deg
    cfg["policy"]["aug_rotation_std_deg"] = 180.0
    assert se._same_run(cfg, task, n, wide) and not se._same_run(cfg, task, n, _args(se, tmp_path))
    assert se._same_run(_train_config(se, _args(se, tmp_path), task, n), task, n,
                        _args(se, tmp_path, "--aug-rotation-std-deg", "60"))
    calls = []
    monkeypatch.setattr(se, "run", lambda cmd, log: calls.append(cmd))
    for args in (wide, _args(se, tmp_path)):
        se._run_dir(args, task, n).mkdir(parents=True)
        se.train(task, n, tmp_path / "demos", se._run_dir(args, task, n), args, 500)
    assert "--policy.aug_rotation_std_deg=180.0" in calls[0]
    assert not any(c.startswith("--policy.aug_rotation_std_deg") for c in calls[1])
    row = {"task": task, "demos": n, "steps": 1500, "lr": 3e-4, "val": {"1000": 0.9}, "best_step": 1000,
           "test": 0.9, "train_s": 1.0, "aug_rotation_std_deg": 180.0}
    se.write_table([row], wide, ["wide"], [1000, 1500])
    assert "| block-insertion (augmentation rotation std 180 deg) | 1 | 1500 | 90.0 |" in wide.out.read_text()
    with pytest.raises(SystemExit):
        se.main(["--aug-rotation-std-deg", "-1", "--workdir", str(tmp_path / "w"), "--out", str(tmp_path / "o.md")])


def test_fast_variant_and_its_halves_get_their_own_runs(se, tmp_path):
    """--fast (both halves), --attention-padding none and --transport-query features each get a run
    directory and row name, and a run of one model is never reused for another."""
    task = "block-insertion"
    paper = _args(se, tmp_path)
    cases = {"fast": ["--fast"], "attention-none": ["--attention-padding", "none"],
             "query-features": ["--transport-query", "features"]}
    assert se._variant(paper) is None and se._run_dir(paper, task, 1).name == "n1"
    cfg = _train_config(se, paper, task, 1)
    assert se._same_run(cfg, task, 1, paper)
    for name, extra in cases.items():
        args = _args(se, tmp_path, *extra)
        assert se._variant(args) == name and se._run_dir(args, task, 1).name == f"n1_{name}"
        assert not se._same_run(cfg, task, 1, args)  # a paper-model run is not this model's
        mine = _train_config(se, args, task, 1)
        mine["policy"].update(attention_padding=se._model(args)[0], transport_query=se._model(args)[1])
        assert se._same_run(mine, task, 1, args) and not se._same_run(mine, task, 1, paper)


def test_a_training_seed_gets_its_own_run_and_reaches_lerobot_train(se, tmp_path, monkeypatch):
    """--seed S (not LeRobot's default 1000) trains into n<d>_seed<S>, passes --seed to
    lerobot-train and never reuses a run of another seed."""
    task = "block-insertion"
    plain, other = _args(se, tmp_path), _args(se, tmp_path, "--seed", "1001")
    assert se._run_dir(plain, task, 1).name == "n1" and se._run_dir(other, task, 1).name == "n1_seed1001"
    cfg = _train_config(se, plain, task, 1)
    assert se._same_run(cfg, task, 1, plain)  # a config without a seed field: LeRobot's default
    cfg["seed"] = 1000
    assert se._same_run(cfg, task, 1, plain) and not se._same_run(cfg, task, 1, other)
    calls = []
    monkeypatch.setattr(se, "run", lambda cmd, log: calls.append(cmd))
    se._run_dir(other, task, 1).mkdir(parents=True)
    se.train(task, 1, tmp_path / "demos", se._run_dir(other, task, 1), other, 500)
    assert "--seed=1001" in calls[0]


def test_the_equivariant_backbone_gets_its_own_run_and_reaches_lerobot_train(se, tmp_path, monkeypatch):
    """--backbone equivariant trains into n<d>_equivariant (n<d>_equivariant-c2 for --group-order 2),
    passes both policy fields to lerobot-train, never reuses a resnet run (nor one of another group
    order), and refuses the resnet-only options."""
    task = "block-insertion"
    plain = _args(se, tmp_path)
    equi, c2 = _args(se, tmp_path, "--backbone", "equivariant"), _args(se, tmp_path, "--backbone", "equivariant",
                                                                       "--group-order", "2")
    assert se._variant(equi) == "equivariant" and se._run_dir(equi, task, 1).name == "n1_equivariant"
    assert se._run_dir(c2, task, 1).name == "n1_equivariant-c2"
    resnet_cfg = _train_config(se, plain, task, 1)
    assert se._same_run(resnet_cfg, task, 1, plain) and not se._same_run(resnet_cfg, task, 1, equi)
    equi_cfg = _train_config(se, equi, task, 1)
    equi_cfg["policy"].update(backbone="equivariant", group_order=4)
    assert se._same_run(equi_cfg, task, 1, equi)
    assert not se._same_run(equi_cfg, task, 1, c2) and not se._same_run(equi_cfg, task, 1, plain)
    calls = []
    monkeypatch.setattr(se, "run", lambda cmd, log: calls.append(cmd))
    se._run_dir(c2, task, 1).mkdir(parents=True)
    se.train(task, 1, tmp_path / "demos", se._run_dir(c2, task, 1), c2, 500)
    assert "--policy.backbone=equivariant" in calls[0] and "--policy.group_order=2" in calls[0]
    assert not any(a.startswith("--policy.transport_query") for a in calls[0])
    with pytest.raises(SystemExit):
        se.main(["--backbone", "equivariant", "--fast", "--workdir", str(tmp_path / "w")])


_FAKE_EVAL = """
import json, sys, time
from pathlib import Path
seed, n, out = int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
out.mkdir(parents=True, exist_ok=True)
rewards = [(s % 7) / 10 for s in range(seed, seed + n)]  # a deterministic score per episode seed
metrics = {"sum_rewards": rewards, "max_rewards": rewards, "successes": [r >= 0.5 for r in rewards],
           "video_paths": [], "predicted_video_paths": []}
overall = {"avg_sum_reward": sum(rewards) / n, "pc_success": 100 * sum(r >= 0.5 for r in rewards) / n,
           "n_episodes": n, "eval_s": 2.0 * n, "eval_ep_s": 2.0}
(out / "eval_info.json").write_text(json.dumps({"per_task": [{"task_group": "ravens", "task_id": 0,
                                                "metrics": metrics}], "overall": overall}))
"""


def test_shard_ranges_cover_the_episodes_in_order(se):
    assert se.shard_ranges(1000, 100, 2) == [(1000, 50), (1050, 50)]
    assert se.shard_ranges(5000, 5, 3) == [(5000, 2), (5002, 2), (5004, 1)]
    assert se.shard_ranges(5000, 2, 4) == [(5000, 1), (5001, 1)]  # never an empty shard
    assert se.shard_ranges(7, 3, 1) == [(7, 3)]


def test_a_sharded_evaluation_merges_to_the_single_process_result_and_resumes(se, tmp_path, monkeypatch):
    """--eval-cores: one process per shard of consecutive seeds (real subprocesses, both pinned
    to core 0 so that the test runs on one CPU), merged into the eval_info one process over all
    the seeds writes; a finished shard is reused, a missing one is run again."""
    import sys

    script = tmp_path / "fake_eval.py"
    script.write_text(_FAKE_EVAL)
    shard_calls = []

    def fake_cmd(ckpt, task, args, seed, n, out):
        shard_calls.append((seed, n))
        return [sys.executable, str(script), str(seed), str(n), str(out)]

    monkeypatch.setattr(se, "_eval_cmd", fake_cmd)
    monkeypatch.setattr(se, "run", lambda cmd, log: __import__("subprocess").run(cmd, check=True))
    ckpt = tmp_path / "train" / "checkpoints" / "001000" / "pretrained_model"
    ckpt.mkdir(parents=True)
    (ckpt / "model.safetensors").write_bytes(b"w")
    single = se.evaluate(ckpt, "block-insertion", _args(se, tmp_path), 1000, 9, tmp_path / "single")
    assert shard_calls == [(1000, 9)]
    shard_calls.clear()
    sharded_args = _args(se, tmp_path, "--eval-cores", "0", "0")
    sharded = se.evaluate(ckpt, "block-insertion", sharded_args, 1000, 9, tmp_path / "sharded")
    assert shard_calls == [(1000, 5), (1005, 4)]
    one = json.loads((tmp_path / "single" / "eval_info.json").read_text())
    merged = json.loads((tmp_path / "sharded" / "eval_info.json").read_text())
    assert sharded == pytest.approx(single)
    assert merged["per_task"][0]["metrics"]["sum_rewards"] == one["per_task"][0]["metrics"]["sum_rewards"]
    for key in ("avg_sum_reward", "pc_success", "n_episodes", "eval_ep_s"):
        assert merged["overall"][key] == pytest.approx(one["overall"][key]), key
    assert merged["per_group"]["ravens"]["n_episodes"] == 9 and merged["shards"] == 2
    # resumed: nothing runs again; with one shard's result gone, only that shard runs
    shard_calls.clear()
    assert se.evaluate(ckpt, "block-insertion", sharded_args, 1000, 9, tmp_path / "sharded") == sharded
    assert shard_calls == []
    (tmp_path / "sharded" / "evaluated.json").unlink()
    (tmp_path / "sharded" / "shard1" / "eval_info.json").unlink()
    assert se.evaluate(ckpt, "block-insertion", sharded_args, 1000, 9, tmp_path / "sharded") == sharded
    assert shard_calls == [(1005, 4)]


def test_a_failed_shard_names_its_log(se, tmp_path, monkeypatch):
    import sys

    monkeypatch.setattr(se, "_eval_cmd", lambda ckpt, task, args, seed, n, out: [sys.executable, "-c", "raise SystemExit(3)"])
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    with pytest.raises(SystemExit, match="shard0.log"):
        se.evaluate(ckpt, "block-insertion", _args(se, tmp_path, "--eval-cores", "0", "0"), 1000, 4, tmp_path / "ev")


def test_eval_cores_and_record_workers_are_checked(se, tmp_path, capsys):
    import os

    for flags, field in ((["--eval-cores", "0", "0"], "--eval-cores: expected distinct"),
                         (["--eval-cores", str(os.cpu_count())], "--eval-cores: expected distinct"),
                         (["--record-workers", "0"], "--record-workers: expected an integer >= 1")):
        ap = se.build_parser()
        with pytest.raises(SystemExit):
            se.check_cores(ap, ap.parse_args(["--workdir", str(tmp_path), *flags]))
        assert field in capsys.readouterr().err
    ap = se.build_parser()
    se.check_cores(ap, ap.parse_args(["--eval-cores", "0", "--record-workers", "2"]))  # accepted
