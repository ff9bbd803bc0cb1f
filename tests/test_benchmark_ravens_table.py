"""benchmarks/ravens_table.py bookkeeping: cells merge into one results file (a rerun replaces its
own cell and seed, keeps every other), the generated tables mark missing cells and spreads, the
ten-task mean appears only when all ten cells are in, and the README's committed table is the one
the committed results file generates (no training here)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def rt():
    return load_benchmark("ravens_table")


def _row(task, demos, test, seed=1000, recipe="cpu-v2", completion=None):
    return {"recipe": recipe, "task": task, "demos": demos, "seed": seed, "test": test,
            "test_completion": completion, "val": {"1000": test}, "best_step": 1000, "train_s": 1.0}


def test_a_rerun_replaces_its_own_cell_and_keeps_the_others(rt):
    recipe = rt.RECIPES["cpu-v2"]
    data = rt.merge({"recipes": {}, "cells": []}, [_row("towers-of-hanoi", 10, 0.5), _row("block-insertion", 1, 0.9)],
                    recipe)
    data = rt.merge(data, [_row("block-insertion", 1, 0.8, seed=1001)], recipe)  # another seed: kept apart
    data = rt.merge(data, [_row("towers-of-hanoi", 10, 0.7)], recipe)  # the same cell and seed: replaced
    got = [(r["task"], r["demos"], r["seed"], r["test"]) for r in data["cells"]]
    # in the paper's task order, then demos and seed
    assert got == [("block-insertion", 1, 1000, 0.9), ("block-insertion", 1, 1001, 0.8), ("towers-of-hanoi", 10, 1000, 0.7)]
    assert data["recipes"]["cpu-v2"]["steps"] == recipe.steps and data["recipes"]["cpu-v2"]["eval_steps"] == [1000, 2000]


def test_the_results_file_round_trips_and_a_bad_cell_is_named(rt, tmp_path):
    path = tmp_path / "r.json"
    data = rt.merge(rt.load(path), [_row("block-insertion", 1, 0.9)], rt.RECIPES["cpu-v2"])
    rt.save(data, path)
    assert rt.load(path) == data
    path.write_text(json.dumps({"recipes": {}, "cells": [{"recipe": "cpu-v2", "task": "block-insertion"}]}))
    with pytest.raises(SystemExit, match=r"cells\[0\] lacks demos, seed, test"):
        rt.load(path)


def test_tables_mark_missing_cells_spreads_and_incomplete_means(rt):
    recipe = rt.RECIPES["cpu-v2"]
    rows = [_row("block-insertion", 1, s, seed=1000 + i, completion=c)
            for i, (s, c) in enumerate([(0.97, 0.9), (0.88, 0.8), (0.91, 0.85)])]
    data = rt.merge({"recipes": {}, "cells": []}, rows, recipe)
    summary = "\n".join(rt.summary_table(data, "cpu-v2"))
    assert "| block-insertion | 92.0 (88.0-97.0, 3 seeds) / 100 / 100 (all) | - / 100 / 100 (all) |" in summary
    assert "| towers-of-hanoi | - / 73.1 / 98.2 (GR) |" in summary
    assert "- (1/10 tasks) / 52.9 /" in summary  # no mean over one task
    assert rt.cells(data, "cpu-v2")[("block-insertion", 1)].completion_text() == "85"
    # all ten tasks in at 10 demos: the mean is theirs
    data = rt.merge(data, [_row(t, 10, 0.5 + 0.05 * i) for i, t in enumerate(rt.TASKS)], recipe)
    mean, have = rt.task_mean(rt.cells(data, "cpu-v2"), 10)
    assert have == 10 and mean == pytest.approx(100 * (0.5 + 0.05 * 4.5))
    assert ("towers-of-hanoi", 10) not in rt.missing_cells(data, "cpu-v2")
    assert ("towers-of-hanoi", 1) in rt.missing_cells(data, "cpu-v2")
    # the published means are the paper's and the successors' own
    assert rt.published_mean("TN", 10) == pytest.approx(77.3, abs=0.05)
    assert rt.published_mean("ETN", 1) == pytest.approx(72.9, abs=0.06)  # 72.85, published as 72.9
    assert rt.best_published("stack-block-pyramid", 1) == (71.0, "CLIPort")


def test_the_readme_block_is_replaced_and_the_rest_kept(rt, tmp_path):
    readme, doc = tmp_path / "README.md", tmp_path / "docs" / "t.md"
    readme.write_text(f"# Title\n\nbefore\n\n{rt.README_BEGIN}\nold\n{rt.README_END}\n\nafter\n")
    data = rt.merge({"recipes": {}, "cells": []}, [_row("block-insertion", 10, 0.99)], rt.RECIPES["cpu-v2"])
    rt.write_tables(data, readme, doc)
    text = readme.read_text()
    assert text.startswith("# Title\n\nbefore\n\n") and text.endswith("\n\nafter\n") and "old" not in text
    assert "| block-insertion | - / 100 / 100 (all) | 99.0 / 100 / 100 (all) |" in text
    assert "| block-insertion | 10 | 1000 | 99.0 |" in doc.read_text()
    readme.write_text("# no block\n")
    with pytest.raises(SystemExit, match="no generated block"):
        rt.write_tables(data, readme, doc)


def test_the_committed_tables_are_generated_from_the_committed_results(rt):
    """README.md and docs/benchmarks/ravens_table.md say what benchmarks/results/ravens_table.json
    holds: edit the file, then run `python benchmarks/ravens_table.py table`."""
    data = rt.load()
    assert rt.readme_block(data) in rt.README.read_text()
    assert rt.DOC.read_text() == rt.doc_page(data)


def test_run_merges_each_cell_with_its_recipe_seed_and_machine(rt, tmp_path, monkeypatch):
    """`run` passes the recipe and the seed to sample_efficiency's cell runner and merges each
    finished cell at once (a later failure keeps the earlier cells)."""
    se = load_benchmark("sample_efficiency")
    seen = []

    def run_cell(task, n, demo_root, args, eval_steps, save_every):
        seen.append((task, n, args.seed, args.steps, args.aug_rotation_std_deg, args.width_divisor, eval_steps,
                     args.eval_cores, args.record_workers))
        if n == 100:
            raise SystemExit("sample_efficiency: command failed")
        return {"test": 0.5, "test_completion": 0.4, "val": {1000: 0.5}, "best_step": 1000, "train_s": 9.0}

    fake = SimpleNamespace(build_parser=se.build_parser, record_demos=lambda task, n, args: tmp_path / "demos",
                           run_cell=run_cell, check_cores=se.check_cores)
    monkeypatch.setattr(rt, "_sample_efficiency", lambda: fake)
    results = tmp_path / "r.json"
    with pytest.raises(SystemExit):
        rt.main(["run", "--tasks", "towers-of-hanoi", "--demos", "1", "10", "100", "--seeds", "1001",
                 "--workdir", str(tmp_path / "w"), "--results", str(results), "--eval-cores", "0",
                 "--record-workers", "2"])
    assert seen[0] == ("towers-of-hanoi", 1, 1001, 2000, 180.0, 4, [1000, 2000], [0], 2)
    cells = rt.load(results)["cells"]
    assert [(c["demos"], c["seed"], c["test_completion"]) for c in cells] == [(1, 1001, 0.4), (10, 1001, 0.4)]
    assert cells[0]["command"] == "python benchmarks/ravens_table.py run --recipe cpu-v2 --tasks towers-of-hanoi --demos 1 --seeds 1001"
    assert cells[0]["cpu"] and cells[0]["date"]
    with pytest.raises(SystemExit):
        rt.main(["run", "--demos", "0"])


def test_trailing_cells_get_their_failure_analysis_in_the_page(rt, tmp_path):
    """A cell more than 10 points below the paper is listed with its analysis' measured causes, or
    as not analysed yet; a cell at the paper's level is not listed."""
    recipe = rt.RECIPES["cpu-v2"]
    hanoi, bi = _row("towers-of-hanoi", 10, 0.5), _row("block-insertion", 10, 0.99)
    data = rt.merge({"recipes": {}, "cells": []}, [hanoi, bi], recipe)
    assert rt.trailing(hanoi) and not rt.trailing(bi)
    assert "not analysed yet" in "\n".join(rt.failure_section(data, "cpu-v2", tmp_path))
    summary = {"episodes": 4, "mean_total_reward": 0.5, "completed": 1,
               "outcomes": {"rewarded": 6, "refused": 0, "pick missed": 1, "place wrong": 3},
               "by_step": {"0": {"rewarded": 4, "refused": 0, "pick missed": 0, "place wrong": 0},
                           "1": {"rewarded": 1, "refused": 0, "pick missed": 1, "place wrong": 2},
                           "2": {"rewarded": 1, "refused": 0, "pick missed": 0, "place wrong": 1}},
               "first_action": {"pick_error_mm": 3.0, "place_error_mm": 4.5, "place_yaw_error_deg": 2.0,
                                "same_object_as_oracle": 4}}
    path = rt.failure_path(hanoi, tmp_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"summary": summary, "episodes": [], "command": "python benchmarks/failure_analysis.py x"}))
    text = "\n".join(rt.failure_section(data, "cpu-v2", tmp_path))
    assert "**towers-of-hanoi, 10 demos (seed 1000):** 50.0 against the paper's 83.9." in text
    assert "60% earned reward, 10% picked where no object was, 30% picked an object but earned nothing" in text
    assert "Step 2 is the first at which most episodes earned nothing (3 of the 4 that reached it)." in text
    assert "block-insertion" not in text
    assert "first place pose" not in text
    assert "took back" not in text  # a report without per-step rewards
    summary["reward_per_episode"] = {"gained": 0.9, "lost": 0.4, "steps_lowering": 2.5}
    path.write_text(json.dumps({"summary": summary, "episodes": []}))
    text = "\n".join(rt.failure_section(data, "cpu-v2", tmp_path))
    assert "the rewarded steps gained 90.0 and 2.5 steps that lowered the total took back 40.0." in text
    del summary["reward_per_episode"]
    # an SE(3) cell's paragraph adds its place-pose errors (the cell's ``mae``)
    sixdof = dict(_row("block-insertion-sixdof", 10, 0.5),
                  mae={"z": 20.4, "yaw": 14.4, "roll": 21.3, "pitch": 19.5, "tilt": 31.2})
    data = rt.merge(data, [sixdof], recipe)
    rt.failure_path(sixdof, tmp_path).write_text(json.dumps({"summary": summary, "episodes": []}))
    text = "\n".join(rt.failure_section(data, "cpu-v2", tmp_path))
    assert ("z 20.4 mm, roll 21.3, pitch 19.5, yaw 14.4 deg, tilt 31.2 deg." in text
            and "**block-insertion-sixdof, 10 demos (seed 1000):** 50.0 against the paper's 76." in text)


def test_recipes_that_differ_in_width_train_in_their_own_run_directories(rt, tmp_path):
    """cpu-v1 (1/8 width) and cpu-v2 (1/4 width) must not share a run directory: sample_efficiency
    refuses a finished run with other settings, so a shared one would block the second recipe."""
    se = load_benchmark("sample_efficiency")
    dirs = {}
    for name in ("cpu-v1", "cpu-v2", "cpu-v1-equi", "cpu-v2-equi"):
        args = se.build_parser().parse_args(["--tasks", "towers-of-hanoi", "--demos", "10", "--workdir", str(tmp_path),
                                             *rt.sample_efficiency_flags(rt.RECIPES[name])])
        assert args.width_divisor == rt.RECIPES[name].width_divisor
        dirs[name] = se._run_dir(args, "towers-of-hanoi", 10)
    assert len(set(dirs.values())) == 4
    assert dirs["cpu-v2"].name == "n10_rot180_w4" and dirs["cpu-v1"].name == "n10_rot180"


def test_the_readme_lists_the_other_recipes_cells_under_the_main_table(rt):
    assert rt.TABLE_RECIPE == "cpu-v2"
    data = rt.merge({"recipes": {}, "cells": []}, [_row("block-insertion", 1, 0.9, recipe="cpu-v1")],
                    rt.RECIPES["cpu-v1"])
    data = rt.merge(data, [_row("towers-of-hanoi", 10, 0.91)], rt.RECIPES["cpu-v2"])
    block = rt.readme_block(data)
    assert "- `cpu-v1` (cpu-v2 at 1/8 width, the table's recipe until 2026-12-22): block-insertion x1 90.0 / 100." \
        in block
    assert "`cpu-v2` (" not in block  # the main recipe is the table, not a bullet
    assert "| towers-of-hanoi | - / 73.1 / 98.2 (GR) | 91.0 / 83.9 / 99.9 (GR) |" in block


def test_stored_descriptions_follow_the_recipes_module_only_where_the_settings_match(rt):
    """A description is prose and is refreshed from recipes.py; a stored recipe whose settings
    differ from today's (or one recipes.py no longer has) keeps the description it ran under."""
    data = rt.merge({"recipes": {}, "cells": []}, [_row("block-insertion", 1, 0.9, recipe="cpu-v1")],
                    rt.RECIPES["cpu-v1"])
    data["recipes"]["cpu-v1"]["description"] = "an old wording"
    del data["recipes"]["cpu-v1"]["run_tag"]  # a field added after the cell ran
    data["recipes"]["cpu-v2"] = {**rt.RECIPES["cpu-v2"].as_json(), "steps": 999, "description": "ran at 999"}
    data["recipes"]["gone"] = {"name": "gone", "description": "kept"}
    out = rt.refresh_descriptions(data)
    assert out["recipes"]["cpu-v1"]["description"] == rt.RECIPES["cpu-v1"].description
    assert out["recipes"]["cpu-v2"]["description"] == "ran at 999"
    assert out["recipes"]["gone"]["description"] == "kept"
    assert data["recipes"]["cpu-v1"]["description"] == "an old wording"  # the input is not changed


def test_the_page_says_no_1000_demo_cell_ran_until_one_has(rt):
    recipe = rt.RECIPES["cpu-v2"]
    data = rt.merge({"recipes": {}, "cells": []}, [_row("block-insertion", 10, 0.9)], recipe)
    assert "1000 demos: no cell run yet" in rt.doc_page(data)
    data = rt.merge(data, [_row("block-insertion", 1000, 0.99)], recipe)
    page = rt.doc_page(data)
    assert "no cell run yet" not in page and "| block-insertion | - / 100 / 100 (all) | 90.0 / 100" in page
    assert "99.0 / 100 / 100 (all) |" in page
    assert "1000 demos: run so far for block-insertion (" in page
