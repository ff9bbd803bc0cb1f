"""SE(3) place labels of the Transporter policy (``place_head="se3"``) and the pose-error
metric the benchmarks report in their terms. Built on the SE(2) labels (``se2_labels``).

The place orientation relative to a pick at identity orientation, ``G = R_place R_pick^-1``,
is split into a yaw (whose ``theta = -yaw`` gives the rotation bin) and a tilt (roll, pitch),
which are regressed, and z is the place position's absolute height [m]. Two splits
(``tilt_frame``):

* ``"world"`` (default), the swing-twist split ``G = S Rz(yaw)`` about world z
  (``geometry.swing_twist``), with ``S`` a rotation about a horizontal axis whose rotation
  vector is ``(roll, pitch, 0)`` in world axes -- a function of the target's tilt alone;
* ``"yaw"``, the Euler split ``G = Rz(yaw) Ry(pitch) Rx(roll)`` of the original Ravens code,
  whose roll and pitch are in the place-yaw frame and so also depend on the object's yaw at
  the pick.

The SE(2) augmentation (a world rotation ``Rz(a)`` about a vertical axis, ``augmentation``)
maps ``G -> Rz(a) G Rz(-a)``; the labels are recomputed from that.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from .. import geometry as geo
from ..geometry_torch import as_tensor
from .se2_labels import labels_to_action, yaw_to_bin

#: The two roll / pitch conventions of the SE(3) head (see the module docstring).
TILT_FRAMES = ("world", "yaw")


def _relative_place_rotation(a: np.ndarray) -> np.ndarray:
    """``G = R_place R_pick^-1`` (quaternion xyzw) of one 14-number action."""
    return geo.quat_multiply(geo.quat_normalize(a[10:14]), geo.quat_inverse(geo.quat_normalize(a[3:7])))


def _split(g: np.ndarray, tilt_frame: str) -> tuple[float, float, float]:
    """Relative place rotation ``g`` -> (roll, pitch, yaw) [rad] in ``tilt_frame``."""
    if tilt_frame == "world":
        swing, twist = geo.swing_twist(g)
        return float(swing[0]), float(swing[1]), twist
    if tilt_frame == "yaw":
        return tuple(float(v) for v in geo.euler_from_quat(g))
    raise ValueError(f"tilt_frame: expected one of {TILT_FRAMES}, got {tilt_frame!r}")


def se3_labels(action, n_rotations: int, aug_yaw=None, tilt_frame: str = "world") -> dict[str, Tensor]:
    """(B, 14) actions -> SE(3) place labels, float64 (B,) each (``bin`` long).

    ``G = R_place R_pick^-1`` is the place orientation for a pick executed at identity
    orientation (the object's rotation during the move; equal to ``R_place`` for the oracle's
    demos, whose pick quaternion is the identity). With the SE(2) augmentation's world yaw
    ``aug_yaw`` (B,) [rad], ``G <- Rz(aug_yaw) G Rz(-aug_yaw)`` (pick and place both rotated).
    Then G is split into yaw and tilt by ``tilt_frame`` (module docstring):
    ``"world"``: ``G = S Rz(yaw)``, ``S`` the rotation by the vector ``(roll, pitch, 0)``;
    ``"yaw"``: ``G = Rz(yaw) Ry(pitch) Rx(roll)`` (``geometry.euler_from_quat``). Labels:

    * ``theta`` = -yaw [rad] (continuous), ``bin`` = round(theta / (2 pi / n)) mod n;
    * ``roll``, ``pitch`` [rad], the tilt;
    * ``z``: the place position's absolute world height [m] (unchanged by the augmentation).
    """
    if tilt_frame not in TILT_FRAMES:
        raise ValueError(f"tilt_frame: expected one of {TILT_FRAMES}, got {tilt_frame!r}")
    a = as_tensor(action)
    if a.ndim == 1:
        a = a.unsqueeze(0)
    B = a.shape[0]
    yaws = np.zeros(B) if aug_yaw is None else as_tensor(aug_yaw).reshape(B).numpy()
    an = a.numpy()
    euler = np.zeros((B, 3))
    for i in range(B):
        g = _relative_place_rotation(an[i])
        if yaws[i] != 0.0:
            rz = geo.quat_from_yaw(yaws[i])
            g = geo.quat_multiply(geo.quat_multiply(rz, g), geo.quat_inverse(rz))
        euler[i] = _split(g, tilt_frame)
    e = torch.from_numpy(euler)
    theta = -e[:, 2]
    return {"bin": yaw_to_bin(theta, n_rotations), "theta": theta, "z": a[:, 9].clone(),
            "roll": e[:, 0], "pitch": e[:, 1]}


def se3_place_quat(yaw, roll, pitch, tilt_frame: str = "world") -> Tensor:
    """(B,) yaw, roll, pitch [rad] -> (B, 4) float64 quaternions xyzw of ``S(roll, pitch) Rz(yaw)``
    (``tilt_frame="world"``) or ``Rz(yaw) Ry(pitch) Rx(roll)`` (``"yaw"``,
    ``geometry.quat_from_euler``); inverse of ``se3_labels`` with ``yaw = -theta``."""
    if tilt_frame not in TILT_FRAMES:
        raise ValueError(f"tilt_frame: expected one of {TILT_FRAMES}, got {tilt_frame!r}")
    y, r, p = (as_tensor(v).reshape(-1).cpu().numpy() for v in (yaw, roll, pitch))
    if not len(y):
        return torch.zeros((0, 4), dtype=torch.float64)
    if tilt_frame == "world":
        return torch.from_numpy(np.stack([geo.quat_from_swing_twist((r[i], p[i]), y[i]) for i in range(len(y))]))
    return torch.from_numpy(np.stack([geo.quat_from_euler(r[i], p[i], y[i]) for i in range(len(y))]))


def se3_labels_to_action(p0: Tensor, p1: Tensor, place_bin: Tensor, z: Tensor, roll: Tensor, pitch: Tensor,
                         height_m: Tensor, bounds, pixel_size: float, n_rotations: int,
                         tilt_frame: str = "world") -> Tensor:
    """SE(2) pixels + bin and the regressed (z [m], roll, pitch [rad]) -> (B, 14) float32 action.

    As ``labels_to_action`` (pick at the identity orientation, pick z from the height map,
    place yaw ``-bin 2 pi / n``) but the place z is ``z`` (absolute) and the place quaternion
    is ``se3_place_quat(yaw, roll, pitch, tilt_frame)``.
    """
    action = labels_to_action(p0, p1, place_bin, height_m, bounds, pixel_size, n_rotations)
    yaw = -place_bin.to(torch.float64).cpu() * (2 * math.pi / n_rotations)
    action[:, 9] = z.to(action.dtype)
    action[:, 10:14] = se3_place_quat(yaw, roll, pitch, tilt_frame).to(action.device, action.dtype)
    return action


# --------------------------------------------------------------------------------------
# Pose-error metric (benchmarks)
# --------------------------------------------------------------------------------------


def se3_pose_errors(pred, target) -> dict[str, Tensor]:
    """Absolute errors (B,) of predicted vs target (B, 14) actions in the ``se3_labels`` terms:
    ``z`` [m] and ``yaw``, ``roll``, ``pitch`` [rad] (angles wrapped into [0, pi]) of the place
    orientation relative to the pick, for the benchmark's per-DoF mean absolute errors.

    The angles are the Euler ones (``tilt_frame="yaw"``, the original's, so errors compare with
    the paper's appendix whatever frame the model was trained in); ``tilt`` [rad] is the angle
    between the two orientations' swings (``tilt_frame="world"``), free of yaw errors."""
    a, b = se3_labels(pred, 1, tilt_frame="yaw"), se3_labels(target, 1, tilt_frame="yaw")
    out = {"z": (a["z"] - b["z"]).abs()}
    for name, key in (("yaw", "theta"), ("roll", "roll"), ("pitch", "pitch")):
        d = a[key] - b[key]
        out[name] = torch.atan2(torch.sin(d), torch.cos(d)).abs()
    out["tilt"] = torch.tensor([_swing_angle(p, t) for p, t in zip(as_tensor(pred).reshape(-1, 14).numpy(),
                                                                     as_tensor(target).reshape(-1, 14).numpy())],
                               dtype=torch.float64)
    return out


def _swing_angle(pred: np.ndarray, target: np.ndarray) -> float:
    """Angle [rad] of the rotation between the swings (``geometry.swing_twist``) of two actions'
    place orientations relative to their picks."""
    def swing(a):
        return geo.quat_from_swing_twist(geo.swing_twist(_relative_place_rotation(a))[0], 0.0)
    return geo.quat_angle(swing(pred), swing(target))
