"""SE(2) labels of the Transporter policy: a 14-number pose action <-> pick pixel, place
pixel and place rotation bin. Torch only (numpy accepted as input).

Conventions (see ``lerobot_transporter/schema.py`` and ``geometry.py``; the pixel / world
conversions are ``geometry_torch``'s):

* pixels are ``(row, col)``; row follows world +y, col follows world +x;
  ``x = x_min + col * pixel_size``, ``y = y_min + row * pixel_size``; world -> pixel rounds;
* quaternions are ``(x, y, z, w)``; yaw is the rotation about world +z;
* rotation labels follow Ravens: ``theta_pick = -yaw_pick``,
  ``theta_place = -yaw_place - theta_pick = yaw_pick - yaw_place``, then ``theta_pick = 0``;
  ``bin = round(theta_place / (2*pi/n)) mod n``. At inference the place yaw is ``-bin * 2*pi/n``
  (relative to a pick at yaw 0, the pick quaternion being the identity).
* The query crop of bin ``k`` samples the input at ``pivot + R(+k * 2*pi/n) @ (q - pivot)`` in
  ``(col, row)`` coordinates (see ``networks.rotated_crops``); the test
  ``tests/test_policy.py::test_rotation_sign_identity_features`` pins the two together.

The SE(3) place head's labels build on these (``se3_labels``); the random SE(2) augmentation
that moves them is ``augmentation``.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..geometry_torch import as_tensor, pix_to_xyz, quat_from_yaw, xyz_to_pix, yaw_from_quat


def yaw_to_bin(theta: Tensor, n_rotations: int) -> Tensor:
    """Angle(s) theta (radians) -> rotation bin ``round(theta / (2 pi / n)) mod n`` (long)."""
    step = 2 * math.pi / n_rotations
    return torch.remainder(torch.round(as_tensor(theta) / step).long(), n_rotations)


def action_to_labels(action, bounds, pixel_size: float, shape: tuple[int, int], n_rotations: int):
    """(B, 14) actions -> (pick pixel (B, 2), place pixel (B, 2), place bin (B,)), all long.

    World -> pixel by rounding (clipped into the image); the place bin from the place yaw
    relative to the pick yaw with Ravens' sign convention (module docstring).
    """
    a = as_tensor(action)
    if a.ndim == 1:
        a = a.unsqueeze(0)
    if a.shape[-1] != 14:
        raise ValueError(
            f"action: expected 14 numbers per sample (pick xyz + quat xyzw, place xyz + quat xyzw), "
            f"got shape {tuple(a.shape)}"
        )
    p0 = xyz_to_pix(a[:, 0:2], bounds, pixel_size, shape=shape)
    p1 = xyz_to_pix(a[:, 7:9], bounds, pixel_size, shape=shape)
    theta0 = -yaw_from_quat(a[:, 3:7])
    theta1 = -yaw_from_quat(a[:, 10:14]) - theta0
    return p0, p1, yaw_to_bin(theta1, n_rotations)


def labels_to_action(p0: Tensor, p1: Tensor, place_bin: Tensor, height_m: Tensor, bounds, pixel_size: float,
                     n_rotations: int) -> Tensor:
    """Pick/place pixels + place bin -> (B, 14) float32 action.

    Heights are read from ``height_m`` (B, H, W) metres; the pick quaternion is the identity
    (yaw 0), the place yaw is ``-bin * 2 pi / n`` wrapped into (-pi, pi].
    """
    xyz0 = pix_to_xyz(p0, height_m, bounds, pixel_size)
    xyz1 = pix_to_xyz(p1, height_m, bounds, pixel_size)
    yaw = -place_bin.to(height_m.dtype) * (2 * math.pi / n_rotations)
    yaw = torch.atan2(torch.sin(yaw), torch.cos(yaw))
    q0 = quat_from_yaw(torch.zeros_like(yaw))
    q1 = quat_from_yaw(yaw)
    return torch.cat([xyz0, q0, xyz1, q1], dim=-1).to(torch.float32)
