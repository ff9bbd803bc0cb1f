"""Every torch twin in ``geometry_torch`` equals its numpy namesake in ``geometry``."""

import inspect

import numpy as np
import pytest
import torch

from lerobot_transporter import geometry as g, geometry_torch as gt
from lerobot_transporter.schema import BOUNDS, HEIGHTMAP_SHAPE, PIXEL_SIZE

TWINS = ("pix_to_xyz", "xyz_to_pix", "quat_from_yaw", "yaw_from_quat")


@pytest.mark.parametrize("name", TWINS)
def test_twin_has_the_numpy_name_and_signature(name):
    np_params = inspect.signature(getattr(g, name)).parameters
    torch_params = inspect.signature(getattr(gt, name)).parameters
    assert [(p.name, p.kind, p.default) for p in np_params.values()] == \
           [(p.name, p.kind, p.default) for p in torch_params.values()]


def test_geometry_and_schema_do_not_import_torch():
    import subprocess
    import sys

    code = ("import sys; import lerobot_transporter.geometry, lerobot_transporter.schema; "
            "sys.exit(1 if 'torch' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True) * rng.uniform(0.5, 2.0, size=(n, 1))


def test_pix_to_xyz_with_a_height_map_matches_numpy():
    rng = np.random.default_rng(0)
    n = 50
    maps = rng.uniform(0.0, 0.2, size=(n, *HEIGHTMAP_SHAPE))
    pix = np.stack([rng.integers(0, HEIGHTMAP_SHAPE[0], n), rng.integers(0, HEIGHTMAP_SHAPE[1], n)], axis=1)
    out = gt.pix_to_xyz(torch.from_numpy(pix), torch.from_numpy(maps))
    assert out.shape == (n, 3) and out.dtype == torch.float64
    want = np.stack([g.pix_to_xyz(pix[i], maps[i]) for i in range(n)])
    np.testing.assert_allclose(out.numpy(), want, rtol=0, atol=1e-12)
    # one pixel, one map: the numpy call's shapes
    np.testing.assert_allclose(gt.pix_to_xyz(pix[0], maps[0]).numpy(), want[0], rtol=0, atol=1e-12)


def test_pix_to_xyz_with_a_scalar_height_and_other_bounds_matches_numpy():
    rng = np.random.default_rng(1)
    bounds = np.array([[0.1, 0.9], [-0.3, 0.3], [0.05, 0.3]])
    pix = rng.integers(0, 100, size=(4, 5, 2))
    out = gt.pix_to_xyz(pix, 0.07, bounds, 0.01)
    assert out.shape == (4, 5, 3)
    want = np.array([[g.pix_to_xyz(p, 0.07, bounds, 0.01) for p in row] for row in pix])
    np.testing.assert_allclose(out.numpy(), want, rtol=0, atol=1e-12)


def test_pix_to_xyz_rejects_maps_of_the_wrong_batch():
    with pytest.raises(ValueError, match="height"):
        gt.pix_to_xyz(torch.zeros(3, 2, dtype=torch.long), torch.zeros(2, 4, 4))


@pytest.mark.parametrize("clip", [True, False])
def test_xyz_to_pix_matches_numpy(clip):
    rng = np.random.default_rng(2)
    # inside and outside the workspace, on and off the pixel centres (ties round half to even)
    xyz = rng.uniform([0.1, -0.7, 0.0], [0.9, 0.7, 0.3], size=(300, 3))
    xyz[:20, 0] = BOUNDS[0, 0] + (np.arange(20) + 0.5) * PIXEL_SIZE
    out = gt.xyz_to_pix(torch.from_numpy(xyz), clip=clip)
    assert out.dtype == torch.long and out.shape == (300, 2)
    assert [tuple(int(v) for v in p) for p in out] == [g.xyz_to_pix(p, clip=clip) for p in xyz]
    shape = (80, 40)
    out = gt.xyz_to_pix(xyz[:, :2], BOUNDS, 0.0125, clip, shape)
    assert [tuple(int(v) for v in p) for p in out] == [g.xyz_to_pix(p, BOUNDS, 0.0125, clip, shape) for p in xyz]


def test_quat_from_yaw_matches_numpy():
    yaw = np.random.default_rng(3).uniform(-2 * np.pi, 2 * np.pi, size=200)
    out = gt.quat_from_yaw(torch.from_numpy(yaw))
    assert out.shape == (200, 4) and out.dtype == torch.float64
    np.testing.assert_allclose(out.numpy(), np.stack([g.quat_from_yaw(y) for y in yaw]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(gt.quat_from_yaw(0.3).numpy(), g.quat_from_yaw(0.3), rtol=0, atol=1e-15)


def test_yaw_from_quat_matches_numpy():
    q = _random_quats(np.random.default_rng(4), 200).reshape(10, 20, 4)
    out = gt.yaw_from_quat(torch.from_numpy(q))
    assert out.shape == (10, 20) and out.dtype == torch.float64
    want = np.array([[g.yaw_from_quat(p) for p in row] for row in q])
    np.testing.assert_allclose(out.numpy(), want, rtol=0, atol=1e-12)
    assert float(gt.yaw_from_quat(q[0, 0].tolist())) == pytest.approx(want[0, 0], abs=1e-12)
