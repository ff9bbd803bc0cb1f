"""benchmarks/gt_state_fit.py: a GT-State checkpoint's fit to its own training frames (the
executed frames of a recording with the state), and its refusals."""

from __future__ import annotations

import json

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def gf():
    return load_benchmark("gt_state_fit")


def test_fit_reads_the_executed_frames_and_reports_errors(gf, tmp_path, capsys):
    pytest.importorskip("lerobot")
    from lerobot_transporter.baselines.configuration_gt_state_mlp import GtStateMlpConfig
    from lerobot_transporter.baselines.modeling_gt_state_mlp import GtStateMlpPolicy

    from test_gt_state_train import _make_state_dataset

    ds = _make_state_dataset(tmp_path / "data")
    state, action = gf.frame_arrays(ds.root)
    assert state.shape == (4, 28) and action.shape == (4, 14)  # 2 episodes x 3 frames, the done ones left out
    assert gf.frame_arrays(ds.root, episodes=1)[0].shape[0] == 2

    ckpt = tmp_path / "pretrained_model"
    policy = GtStateMlpPolicy(GtStateMlpConfig(task="block-insertion", hidden_dims=(8,)))
    policy.save_pretrained(ckpt)
    gf.main(["--checkpoint", str(ckpt), "--root", str(ds.root)])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["frames"] == 4
    for part in ("training_frames", "augmented"):
        assert set(out[part]) == {"pick_mm", "place_mm", "yaw_deg"} and 0 <= out[part]["yaw_deg"] <= 180

    # a model whose every component predicts the demo's targets exactly fits with zero error
    import torch

    from lerobot_transporter.baselines import state_labels as sl

    targets = sl.action_targets(action, None, None, None, policy.config.angle_scale)
    y = torch.stack([targets[k] for k in policy.config.step_targets[0]], dim=-1)  # (4, targets)
    net = policy.nets[0]

    def exact(x):
        log_pi, mu, var = type(net).forward(net, x)
        return log_pi, y.unsqueeze(1).expand_as(mu).contiguous(), var

    net.forward = exact
    assert gf.fit_errors(policy, sl.split_state(state), targets) == {"pick_mm": 0.0, "place_mm": 0.0, "yaw_deg": 0.0}


def test_refusals(gf, tmp_path):
    with pytest.raises(SystemExit):
        gf.main(["--checkpoint", str(tmp_path), "--root", str(tmp_path)])  # no config.json
    (tmp_path / "config.json").write_text(json.dumps({"type": "transporter"}))
    with pytest.raises(SystemExit):
        gf.main(["--checkpoint", str(tmp_path), "--root", str(tmp_path)])
    with pytest.raises(SystemExit, match="parquet"):
        gf.frame_arrays(tmp_path)
