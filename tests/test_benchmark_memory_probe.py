"""benchmarks/memory_probe.py: live allocations against the resident set, per training step."""

from __future__ import annotations

import json
import platform

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def mp():
    return load_benchmark("memory_probe")


def test_bad_step_count_is_named(mp):
    with pytest.raises(SystemExit):
        mp.main(["--steps", "0"])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallinfo2 is glibc's")
def test_a_tiny_step_reports_in_use_below_the_resident_peak(mp, capsys):
    pytest.importorskip("torch")
    mp.main(["--steps", "2", "--width-divisor", "64", "--activation-checkpointing"])
    out = json.loads(capsys.readouterr().out)
    assert out["activation_checkpointing"] and len(out["steps"]) == 2
    for s in out["steps"]:
        assert 0 < s["peak_in_use_gb"] < s["peak_rss_gb"]
        assert s["peak_rss_gb"] >= out["peak_rss_after_import_gb"]
