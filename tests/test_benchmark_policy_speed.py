"""benchmarks/policy_speed.py: its case options and the per-case process environment."""

from __future__ import annotations

import json

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def ps():
    return load_benchmark("policy_speed")


def test_options_map_to_config_overrides(ps):
    assert ps.parse_impl("fft-ckpt-thp") == {"correlation": "fft", "activation_checkpointing": True}
    assert ps.parse_impl("fft-equi-se3") == {"correlation": "fft", "backbone": "equivariant", "place_head": "se3"}
    assert ps.parse_impl("fft-fast") == {"correlation": "fft", "attention_padding": "none",
                                         "transport_query": "features"}
    with pytest.raises(SystemExit, match="-thp"):
        ps.parse_impl("fft-huge")


def test_thp_cases_run_in_a_process_with_torchs_huge_page_variable(ps, tmp_path, monkeypatch):
    pytest.importorskip("torch")
    monkeypatch.delenv("THP_MEM_ALLOC_ENABLE", raising=False)
    out = tmp_path / "speed.json"
    ps.main(["--width-divisor", "64", "--batch-sizes", "1", "--impls", "fft", "fft-thp", "--repeats", "0",
             "--threads", "1", "--no-select", "--json", str(out)])
    rows = {r["impl"]: r for r in json.loads(out.read_text()) if r["what"] == "train"}
    assert rows["fft"]["thp_alloc"] is False
    assert rows["fft-thp"]["thp_alloc"] is True
    assert rows["fft-thp"]["peak_rss_gb"] > 0
