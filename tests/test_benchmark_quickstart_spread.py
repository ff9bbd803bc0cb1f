"""benchmarks/quickstart_spread.py: a finished seed is read, not rerun, and the report states the
mean and range over seeds (no quickstart is run here)."""

import json

from _helpers import load_benchmark


def test_finished_seeds_are_read_and_the_spread_reported(tmp_path, monkeypatch):
    qs = load_benchmark("quickstart_spread")
    for seed, reward in ((1000, 0.95), (1001, 0.85)):
        info = tmp_path / f"quickstart_seed{seed}" / "eval" / "eval_info.json"
        info.parent.mkdir(parents=True)
        info.write_text(json.dumps({"overall": {"avg_sum_reward": reward, "pc_success": 100 * reward, "n_episodes": 20}}))
    monkeypatch.setattr(qs.subprocess, "run", lambda *a, **k: (_ for _ in ()).throw(AssertionError("reran a seed")))
    out = tmp_path / "spread.md"
    qs.main(["--seeds", "1000", "1001", "--workdir", str(tmp_path), "--out", str(out)])
    text = out.read_text()
    assert "| 1001 | 20 | 85.0 | 85.0 |" in text and "Mean 90.0, range 85.0-95.0 over 2 training seeds." in text
    assert [r["seed"] for r in json.loads(out.with_suffix(".json").read_text())["runs"]] == [1000, 1001]
