"""benchmarks/baselines_table.py bookkeeping: the commands a cell runs (state recordings and the
env's state for the state-based policies, the recipe's policy fields), reuse of a finished run,
merging into one results file (the oracle keeps the 2DoF rows apart), and the generated tables
(no training here: LeRobot's scripts are replaced by fakes that write what they would)."""

from __future__ import annotations

import json

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def bt():
    return load_benchmark("baselines_table")


def _value(text):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _fake_scripts(bt, monkeypatch, score=0.75):
    """Replace sample_efficiency.run (every ravens-record / lerobot-train / lerobot-eval call) by
    a fake that records the command and writes the files the real one would."""
    calls = []

    def run(cmd, log):
        calls.append(cmd)
        prog = cmd[0].rsplit("/", 1)[-1]
        flags = dict(a[2:].split("=", 1) for a in cmd[1:] if a.startswith("--") and "=" in a)
        if prog == "lerobot-train":
            out = bt.Path(flags["output_dir"])
            steps, every = int(flags["steps"]), int(flags["save_freq"])
            cfg = {"policy": {"type": flags["policy.type"]}, "batch_size": int(flags["batch_size"]),
                   "seed": int(flags["seed"]), "dataset": {"episodes": json.loads(flags["dataset.episodes"]),
                                                          "root": flags["dataset.root"]}}  # fmt: skip
            for k, v in flags.items():
                if k.startswith("policy.") and k != "policy.type" and k != "policy.device":
                    cfg["policy"][k[len("policy."):]] = _value(v)
            for step in range(every, steps + 1, every):
                ckpt = out / "checkpoints" / f"{step:06d}" / "pretrained_model"
                ckpt.mkdir(parents=True, exist_ok=True)
                (ckpt / "train_config.json").write_text(json.dumps(cfg))
                (ckpt / "model.safetensors").write_text("w")
        elif prog == "lerobot-eval":
            out = bt.Path(flags["output_dir"])
            out.mkdir(parents=True, exist_ok=True)
            (out / "eval_info.json").write_text(json.dumps(
                {"overall": {"avg_sum_reward": score, "pc_success": 100 * score}}))
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text("")

    monkeypatch.setattr(bt.se, "run", run)
    return calls


def _progs(calls):
    return [c[0].rsplit("/", 1)[-1] for c in calls]


def test_a_state_cell_records_state_trains_the_recipe_and_evaluates_with_the_envs_state(bt, tmp_path, monkeypatch):
    calls = _fake_scripts(bt, monkeypatch)
    results = tmp_path / "r.json"
    argv = ["run", "--recipe", "gt-state-mlp", "--tasks", "block-insertion", "--demos", "10", "--workdir",
            str(tmp_path / "w"), "--results", str(results)]
    bt.main(argv)
    recipe = bt.BASELINE_RECIPES["gt-state-mlp"]
    assert recipe.steps == 40000  # the paper's schedule
    assert _progs(calls) == ["ravens-record", "lerobot-train"] + ["lerobot-eval"] * (len(recipe.eval_steps) + 1)
    assert "--include-state" in calls[0] and "--no-maps" in calls[0] and calls[0][calls[0].index("--root") + 1].endswith("block-insertion/demos_state")
    train = calls[1]
    assert "--policy.type=gt_state_mlp" in train and "--policy.steps=1" in train
    assert f"--steps={recipe.steps}" in train and f"--batch_size={recipe.batch_size}" in train
    assert "--dataset.episodes=[0, 1, 2, 3, 4, 5, 6, 7, 8, 9]" in train
    assert all("--env.include_state=true" in c for c in calls[2:])
    assert [next(a for a in c if a.startswith("--eval.n_episodes")) for c in calls[2:]] == [
        "--eval.n_episodes=20"] * len(recipe.eval_steps) + ["--eval.n_episodes=100"]
    (cell,) = bt.load(results)["cells"]
    assert (cell["method"], cell["oracle"], cell["demos"], cell["test"], cell["test_completion"]) == (
        "GT-State MLP", "stochastic", 10, 0.75, 0.75)
    assert cell["command"].endswith("--recipe gt-state-mlp --tasks block-insertion --oracle stochastic --demos 10 --seeds 1000")
    # a rerun reuses the finished run and its evaluations: only the (idempotent) recording runs
    calls.clear()
    bt.main(argv)
    assert _progs(calls) == ["ravens-record"]


def test_image_baselines_train_on_the_ravens_tables_own_demos(bt, tmp_path, monkeypatch):
    calls = _fake_scripts(bt, monkeypatch)
    bt.main(["run", "--recipe", "form2fit-cpu", "--tasks", "block-insertion", "--demos", "1", "--workdir",
             str(tmp_path / "w"), "--results", str(tmp_path / "r.json")])
    assert "--include-state" not in calls[0] and calls[0][calls[0].index("--root") + 1].endswith("block-insertion/demos")
    assert "--policy.width_divisor=4" in calls[1]  # the table recipe's width (cpu-v2)
    assert not any("--env.include_state=true" in c for c in calls[2:])


def test_a_run_with_other_settings_is_refused_not_overwritten(bt, tmp_path, monkeypatch):
    _fake_scripts(bt, monkeypatch)
    argv = ["run", "--recipe", "conv-mlp-cpu", "--tasks", "block-insertion", "--demos", "1", "--workdir",
            str(tmp_path / "w"), "--results", str(tmp_path / "r.json")]
    bt.main(argv)
    recipe = bt.BASELINE_RECIPES["conv-mlp-cpu"]
    cfg = bt.run_dir(tmp_path / "w", recipe, "block-insertion", "stochastic", 1, 1000) / "train" / "checkpoints" / (
        f"{recipe.steps:06d}") / "pretrained_model" / "train_config.json"
    saved = json.loads(cfg.read_text())
    cfg.write_text(json.dumps({**saved, "batch_size": 99}))
    with pytest.raises(SystemExit, match="other settings"):
        bt.main(argv)


def test_the_oracle_keeps_the_2dof_rows_apart_and_a_rerun_replaces_its_own_cell(bt):
    recipe = bt.BASELINE_RECIPES["form2fit-cpu"]

    def row(oracle, test, seed=1000):
        return {"recipe": recipe.name, "method": recipe.method, "task": "block-insertion-translation",
                "oracle": oracle, "demos": 10, "seed": seed, "test": test}

    data = bt.merge({"recipes": {}, "cells": []}, [row("stochastic", 0.3), row("deterministic", 1.0)], recipe)
    data = bt.merge(data, [row("stochastic", 0.4)], recipe)
    data = bt.merge(data, [row("stochastic", 0.5, seed=1001)], recipe)
    got = sorted((r["oracle"], r["seed"], r["test"]) for r in data["cells"])
    assert got == [("deterministic", 1000, 1.0), ("stochastic", 1000, 0.4), ("stochastic", 1001, 0.5)]
    assert data["recipes"]["form2fit-cpu"]["policy"] == {"width_divisor": 4}
    table = "\n".join(bt.comparison_table(data, {"recipes": {}, "cells": []}))
    assert "| block-insertion-translation (stochastic) | Form2Fit | - / 100 | 45.0 (40.0-50.0) / 30 | - / 45 |" in table
    assert "| block-insertion-translation (deterministic) | Form2Fit | - / 100 | 100.0 / 100 | - / 100 |" in table


def test_a_superseded_recipes_cells_are_listed_but_leave_the_comparison_to_the_newer_recipe(bt):
    old, new = bt.BASELINE_RECIPES["gt-state-mlp-cpu"], bt.BASELINE_RECIPES["gt-state-mlp"]
    assert old.superseded_by == new.name and old.method == new.method

    def row(recipe, demos, test):
        return {"recipe": recipe.name, "method": recipe.method, "task": "block-insertion", "oracle": "stochastic",
                "demos": demos, "seed": 1000, "test": test}

    data = bt.merge({"recipes": {}, "cells": []}, [row(old, 10, 0.14), row(old, 100, 0.25)], old)
    data = bt.merge(data, [row(new, 100, 0.84)], new)
    none = {"recipes": {}, "cells": []}
    assert "| block-insertion (stochastic) | GT-State MLP | - / 4 | - / 52 | 84.0 / 96 |" in bt.comparison_table(data, none)
    assert ("GT-State MLP", "block-insertion", "stochastic", 10) in bt.missing_cells(data)
    doc = bt.block(data, none, detail=True)
    assert "| gt-state-mlp-cpu | block-insertion | stochastic | 10 | 1000 | 14.0 |" in doc
    assert "Superseded by `gt-state-mlp`: its cells are in the run list below, not in the comparison." in doc
    with pytest.raises(ValueError, match="superseded_by must name a current recipe of the same method"):
        bt.BaselineRecipe(name="x", method="Conv. MLP", policy_type="conv_mlp", policy=(), steps=2, eval_steps=(2,),
                          batch_size=1, superseded_by="gt-state-mlp").check_supersession(bt.BASELINE_RECIPES)


def test_tables_replace_only_their_block_and_a_missing_marker_is_named(bt, tmp_path):
    readme, doc = tmp_path / "README.md", tmp_path / "doc.md"
    for p in (readme, doc):
        p.write_text(f"before\n{bt.BEGIN}\nold\n{bt.END}\nafter\n")
    bt.write_tables({"recipes": {}, "cells": []}, {"recipes": {}, "cells": []}, readme=readme, doc=doc)
    for p in (readme, doc):
        text = p.read_text()
        assert text.startswith("before\n") and text.endswith("after\n") and "old" not in text
    assert "No baseline cell has been run yet" in readme.read_text()
    assert "| block-insertion (stochastic) | GT-State MLP | - / 4 | - / 52 | - / 96 |" in doc.read_text()
    doc.write_text("no markers\n")
    with pytest.raises(SystemExit, match="doc.md lacks the markers"):
        bt.write_tables({"recipes": {}, "cells": []}, {"recipes": {}, "cells": []}, readme=readme, doc=doc)


def test_the_committed_tables_are_generated_from_the_committed_results(bt):
    data, ravens = bt.load(), bt.rt.load()
    for path, detail in ((bt.README, False), (bt.DOC, True)):
        assert bt.block(data, ravens, detail) in path.read_text(), f"{path}: run `python benchmarks/baselines_table.py table`"


def test_bad_arguments_are_named(bt):
    with pytest.raises(SystemExit):
        bt.main(["run", "--recipe", "gt-state-mlp-cpu", "--tasks", "block-insertion", "--oracle", "deterministic"])
    with pytest.raises(SystemExit):
        bt.main(["run", "--recipe", "gt-state-mlp-cpu", "--tasks", "block-insertion", "--demos", "0"])
    with pytest.raises(SystemExit):
        bt.main(["run", "--recipe", "no-such-recipe", "--tasks", "block-insertion"])


def _train_once_then_reuse(bt, monkeypatch, tmp_path, recipe, task, demos):
    """Runs one cell of ``recipe`` with the fake scripts, then the same command again: returns
    (the argv, its lerobot-train command), after checking that the rerun trained nothing (the
    saved config matched the recipe) and that a cell at 1 demo is refused (outside the scope)."""
    calls = _fake_scripts(bt, monkeypatch)
    argv = ["run", "--recipe", recipe, "--tasks", task, "--demos", str(demos), "--workdir",
            str(tmp_path / "w"), "--results", str(tmp_path / "r.json")]
    bt.main(argv)
    (train,) = [c for c in calls if c[0].endswith("lerobot-train")]
    n = len(calls)
    bt.main(argv)
    assert not any(c[0].endswith("lerobot-train") for c in calls[n:])
    with pytest.raises(SystemExit):
        bt.main([*argv[:6], "1", *argv[7:]])
    return argv, train


def test_diffusion_recipe_reaches_lerobot_train_and_a_rerun_reuses_it(bt, tmp_path, monkeypatch):
    """LeRobot's Diffusion Policy: list fields reach lerobot-train as lists (``[256,512]``), the
    saved config's lists match the recipe's tuples (so a rerun reuses the finished run), and it is
    compared where ACT is."""
    _, train = _train_once_then_reuse(bt, monkeypatch, tmp_path, "diffusion-cpu", "place-red-in-green", 100)
    assert "--policy.type=diffusion" in train and "--policy.down_dims=[256,512]" in train
    assert "--policy.crop_shape=null" in train and "--policy.do_mask_loss_for_padding=true" in train
    assert "--policy.horizon=4" in train and "--policy.drop_n_last_frames=1" in train
    assert bt.SCOPE["Diffusion Policy (LeRobot)"] == bt.SCOPE["ACT (LeRobot)"]


def test_act_runs_in_its_scope_only_and_a_rerun_reuses_it(bt, tmp_path, monkeypatch):
    """LeRobot's ACT: its recipe's fields reach lerobot-train (the backbone from scratch as
    ``null``), a rerun reuses the finished run (the saved ``None`` matches the recipe), a cell
    outside its comparison is refused, and its rows appear only where it is compared."""
    argv, train = _train_once_then_reuse(bt, monkeypatch, tmp_path, "act-cpu", "block-insertion", 10)
    assert "--policy.type=act" in train and "--policy.pretrained_backbone_weights=null" in train
    assert "--policy.chunk_size=1" in train and "--policy.use_vae=false" in train and "--batch_size=8" in train
    with pytest.raises(SystemExit):
        bt.main([*argv[:4], "align-box-corner", *argv[5:]])
    data = bt.load(tmp_path / "r.json")
    table = "\n".join(bt.comparison_table(data, {"recipes": {}, "cells": []}))
    assert "| block-insertion (stochastic) | ACT (LeRobot) | - / - | 75.0 / - | - / - |" in table
    assert "| align-box-corner (stochastic) | ACT (LeRobot)" not in table
    assert ("ACT (LeRobot)", "place-red-in-green", "stochastic", 10) in bt.missing_cells(data)
    assert ("ACT (LeRobot)", "block-insertion", "stochastic", 1) not in bt.missing_cells(data)


def test_the_3step_se3_mlp_is_compared_on_6dof_only_and_the_planar_baselines_are_not(bt, tmp_path, monkeypatch):
    """The paper's 6DoF table: the 3-step SE(3) GT-State MLP (``--policy.steps=3``) on 6DoF
    block-insertion's state recording, beside the Transporter's SE(3) cells; a planar baseline
    asked for 6DoF, or the 3-step for a planar task, is refused with the rows it is compared on."""
    calls = _fake_scripts(bt, monkeypatch, score=0.01)
    argv = ["run", "--recipe", "gt-state-mlp-3step", "--tasks", "block-insertion-sixdof", "--demos", "10",
            "--workdir", str(tmp_path / "w"), "--results", str(tmp_path / "r.json")]
    bt.main(argv)
    assert calls[0][calls[0].index("--root") + 1].endswith("block-insertion-sixdof/demos_state")
    assert "--policy.steps=3" in calls[1] and "--steps=40000" in calls[1]
    data = bt.load(tmp_path / "r.json")
    table = "\n".join(bt.comparison_table(data, {"recipes": {}, "cells": []}))
    assert "| block-insertion-sixdof (stochastic) | GT-State MLP 3-Step SE(3) | - / 0 | 1.0 / 1 | - / 1 |" in table
    assert "| block-insertion-sixdof (stochastic) | Transporter | - / 38 | - / 76 | - / 84 |" in table
    assert "| block-insertion-sixdof (stochastic) | GT-State MLP |" not in table
    assert "| block-insertion (stochastic) | GT-State MLP 3-Step SE(3)" not in table
    missing = bt.missing_cells(data)
    assert ("GT-State MLP 3-Step SE(3)", "block-insertion-sixdof", "stochastic", 100) in missing
    assert not any(t == "block-insertion-sixdof" and m != "GT-State MLP 3-Step SE(3)" for m, t, _o, _n in missing)
    assert not any(m == "GT-State MLP 3-Step SE(3)" and t != "block-insertion-sixdof" for m, t, _o, _n in missing)
    with pytest.raises(SystemExit):
        bt.main(["run", "--recipe", "gt-state-mlp", "--tasks", "block-insertion-sixdof"])
    with pytest.raises(SystemExit):
        bt.main(["run", "--recipe", "gt-state-mlp-3step", "--tasks", "block-insertion"])
