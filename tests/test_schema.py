"""The action layout and its validation."""

import numpy as np
import pytest

from lerobot_transporter.schema import (
    ACTION_DIM,
    ACTION_NAMES,
    InvalidActionError,
    Pose,
    check_action_in_workspace,
    decode_action,
    encode_action,
    height_to_obs,
    obs_to_height,
)


def _poses():
    return Pose([0.5, 0.1, 0.02], [0, 0, 0, 1]), Pose([0.4, -0.2, 0.03], [0, 0, np.sin(0.3), np.cos(0.3)])


def test_encode_decode_round_trip():
    pick, place = _poses()
    a = encode_action(pick, place)
    assert a.dtype == np.float32 and a.shape == (ACTION_DIM,) and len(ACTION_NAMES) == ACTION_DIM
    p2, q2 = decode_action(a)
    assert np.allclose(p2.position, pick.position) and np.allclose(q2.quaternion, place.quaternion, atol=1e-6)


def test_decode_normalises_quaternion():
    a = encode_action(*_poses())
    a[3:7] = [0, 0, 0, 5]
    assert np.allclose(decode_action(a)[0].quaternion, [0, 0, 0, 1])


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda a: a[:13], "14 numbers"),
        (lambda a: a.reshape(2, 7), "14 numbers"),
        (lambda a: np.where(np.arange(14) == 8, np.nan, a), "place_y"),
        (lambda a: np.where(np.arange(14) == 0, np.inf, a), "pick_x"),
        (lambda a: np.where((np.arange(14) >= 10), 0.0, a), "place quaternion"),
    ],
)
def test_bad_actions_name_the_field(mutate, words):
    a = encode_action(*_poses())
    with pytest.raises(InvalidActionError, match=words):
        decode_action(mutate(a))


def test_workspace_check():
    pick, place = _poses()
    assert check_action_in_workspace(pick, place) is None
    far = Pose([1.5, 0.0, 0.02], [0, 0, 0, 1])
    assert "place position" in check_action_in_workspace(pick, far)
    high = Pose([0.5, 0.0, 2.0], [0, 0, 0, 1])
    assert "pick height" in check_action_in_workspace(high, place)


def test_height_units_round_trip():
    h = np.random.default_rng(0).uniform(0, 0.28, size=(320, 160)).astype(np.float32)
    mm = height_to_obs(h)
    assert mm.dtype == np.float32 and np.allclose(mm, h * 1000)
    assert np.allclose(obs_to_height(mm), h, atol=1e-7)
