"""Inputs, augmentation and targets of the GT-State MLPs, in torch (batched).

Inputs: the flat ``observation.environment_state`` (``schema`` "Environment state": 14 numbers
per object slot) -> per object, as the reference code's ``info_to_gt_obs``:

* ``"se2"``: ``x, y, s*yaw``; ``"se2z"``: ``x, y, z, s*yaw`` (the object's height too, needed when
  the pose heights are regressed); ``"se3"``: ``x, y, z, s*roll, s*pitch, s*yaw`` (the 3-step
  model's full poses, Euler angles of ``R = Rz(yaw) Ry(pitch) Rx(roll)``);
* then the bounding-box size ``sx, sy, sz`` (``use_sizes``) and the colour ``r, g, b``
  (``use_colors``);
* padding slots (mask 0) are all zeros, as the reference code's zero padding.

``s`` is ``angle_scale`` (0.1: 10 rad weigh as much as 1 m, the reference code's division by 10).

Targets from the 14-number action: the pick ``x, y`` (``z``), and the place ``x, y`` (``z``) and
the place yaw relative to the pick, ``s*yaw(R_place R_pick^-1)`` (the pick's own yaw is
free for a suction cup: the demos pick at the identity, and the policy does too); for the 3-step
model the place orientation relative to the pick is split into Euler yaw / roll / pitch.

Augmentation (the paper: "all observations ... adjusted as if the data was observed from the
augmentation frame"): a random world SE(2) transform about the workspace centre, rotation
~ N(0, rot_std^2), translation ~ N(0, trans_std^2) per axis (the image models' 60 deg and
min(H, W)/6 px), applied to every object pose and to the pick and place positions; the relative
place rotation ``G`` becomes ``Rz(a) G Rz(-a)`` (its yaw is unchanged). As the image models'
augmentation, a transform that moves the pick or place outside the workspace is drawn again.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..schema import ENV_COLOR, ENV_MASK, ENV_SIZE, ENV_STATE_OBJECT_DIM

POSE_FEATURES = {"se2": 3, "se2z": 4, "se3": 6}


# ------------------------------------------------------------------------------ quaternions (x, y, z, w)
def quat_mul(a: Tensor, b: Tensor) -> Tensor:
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack([aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx,
                        aw * bz + ax * by - ay * bx + az * bw,
                        aw * bw - ax * bx - ay * by - az * bz], dim=-1)


def quat_conj(q: Tensor) -> Tensor:
    return torch.cat([-q[..., :3], q[..., 3:]], dim=-1)


def quat_normalize(q: Tensor) -> Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def quat_from_yaw(yaw: Tensor) -> Tensor:
    z = torch.zeros_like(yaw)
    return torch.stack([z, z, torch.sin(yaw / 2), torch.cos(yaw / 2)], dim=-1)


def euler_from_quat(q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """(..., 4) -> roll, pitch, yaw of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (``geometry.euler_from_quat``)."""
    x, y, z, w = quat_normalize(q).unbind(-1)
    roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = torch.asin((2 * (w * y - z * x)).clamp(-1.0, 1.0))
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_from_euler(roll: Tensor, pitch: Tensor, yaw: Tensor) -> Tensor:
    """Inverse of ``euler_from_quat`` (``geometry.quat_from_euler``)."""
    cr, sr = torch.cos(roll / 2), torch.sin(roll / 2)
    cp, sp = torch.cos(pitch / 2), torch.sin(pitch / 2)
    cy, sy = torch.cos(yaw / 2), torch.sin(yaw / 2)
    return torch.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                        cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], dim=-1)


def wrap(angle: Tensor) -> Tensor:
    return torch.atan2(torch.sin(angle), torch.cos(angle))


# ------------------------------------------------------------------------------ state
def split_state(state: Tensor) -> dict[str, Tensor]:
    """(B, 14 N) -> poses (B, N, 7), sizes (B, N, 3), colors (B, N, 3), mask (B, N) bool."""
    slots = state.reshape(state.shape[0], -1, ENV_STATE_OBJECT_DIM)
    return {"poses": slots[..., 0:7], "sizes": slots[..., ENV_SIZE], "colors": slots[..., ENV_COLOR],
            "mask": slots[..., ENV_MASK] > 0.5}


def object_features(state: dict[str, Tensor], pose_features: str, angle_scale: float, use_sizes: bool,
                    use_colors: bool) -> Tensor:
    """Split state -> (B, N * F) MLP input (module docstring); padding slots are zeros."""
    poses = state["poses"]
    pos = poses[..., 0:3]
    roll, pitch, yaw = euler_from_quat(poses[..., 3:7])
    s = float(angle_scale)
    if pose_features == "se2":
        parts = [pos[..., 0:2], (s * yaw).unsqueeze(-1)]
    elif pose_features == "se2z":
        parts = [pos, (s * yaw).unsqueeze(-1)]
    elif pose_features == "se3":
        parts = [pos, torch.stack([s * roll, s * pitch, s * yaw], dim=-1)]
    else:
        raise ValueError(f"pose_features: expected one of {sorted(POSE_FEATURES)}, got {pose_features!r}")
    if use_sizes:
        parts.append(state["sizes"])
    if use_colors:
        parts.append(state["colors"])
    feats = torch.cat(parts, dim=-1) * state["mask"].unsqueeze(-1).to(poses.dtype)
    return feats.reshape(feats.shape[0], -1)


# ------------------------------------------------------------------------------ augmentation
def workspace_centre(bounds) -> tuple[float, float]:
    return (bounds[0] + bounds[1]) / 2.0, (bounds[2] + bounds[3]) / 2.0


def transform_xy(xy: Tensor, angle: Tensor, trans: Tensor, centre) -> Tensor:
    """(B, ..., 2) world x, y -> ``R(angle) (xy - c) + c + trans`` per sample."""
    c = xy.new_tensor(centre)
    shape = (xy.shape[0],) + (1,) * (xy.ndim - 2)
    ca, sa = torch.cos(angle).view(shape), torch.sin(angle).view(shape)
    d = xy - c
    x = ca * d[..., 0] - sa * d[..., 1]
    y = sa * d[..., 0] + ca * d[..., 1]
    return torch.stack([x, y], dim=-1) + c + trans.view(*shape, 2)


def sample_augmentation(pick_xy: Tensor, place_xy: Tensor, bounds, rot_std: float, trans_std: float,
                        max_tries: int = 100, generator: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
    """Per sample (angle (B,) rad, translation (B, 2) m) keeping pick and place inside the workspace
    footprint; a sample never accepted gets the identity."""
    B = pick_xy.shape[0]
    dt, dev = pick_xy.dtype, pick_xy.device
    angle = torch.zeros(B, dtype=dt, device=dev)
    trans = torch.zeros(B, 2, dtype=dt, device=dev)
    todo = torch.ones(B, dtype=torch.bool, device=dev)
    centre = workspace_centre(bounds)
    for _ in range(max_tries):
        n = int(todo.sum())
        if n == 0:
            break
        a = torch.randn(n, generator=generator, dtype=dt).to(dev) * rot_std
        t = torch.randn(n, 2, generator=generator, dtype=dt).to(dev) * trans_std
        ok = torch.ones(n, dtype=torch.bool, device=dev)
        for xy in (pick_xy[todo], place_xy[todo]):
            q = transform_xy(xy, a, t, centre)
            ok &= (q[:, 0] >= bounds[0]) & (q[:, 0] <= bounds[1]) & (q[:, 1] >= bounds[2]) & (q[:, 1] <= bounds[3])
        ids = torch.nonzero(todo).squeeze(1)[ok]
        angle[ids], trans[ids] = a[ok], t[ok]
        todo[ids] = False
    return angle, trans


def augment_state(state: dict[str, Tensor], angle: Tensor, trans: Tensor, centre) -> dict[str, Tensor]:
    """Object poses seen from the augmentation frame: positions moved, orientations ``Rz(a) R``;
    padding slots stay zero."""
    poses = state["poses"]
    xy = transform_xy(poses[..., 0:2], angle, trans, centre)
    rz = quat_from_yaw(angle).unsqueeze(1).expand(-1, poses.shape[1], -1)
    quat = quat_mul(rz, poses[..., 3:7])
    new = torch.cat([xy, poses[..., 2:3], quat], dim=-1) * state["mask"].unsqueeze(-1).to(poses.dtype)
    return {**state, "poses": new}


# ------------------------------------------------------------------------------ targets and actions
def relative_place_rotation(action: Tensor) -> Tensor:
    """(B, 14) -> (B, 4) ``G = R_place R_pick^-1``: the object's rotation during the move."""
    return quat_mul(quat_normalize(action[:, 10:14]), quat_conj(quat_normalize(action[:, 3:7])))


def action_targets(action: Tensor, angle: Tensor | None, trans: Tensor | None, centre, angle_scale: float) -> dict:
    """(B, 14) actions (augmented by ``angle``, ``trans`` when given) -> dict of (B,) tensors:
    pick_x, pick_y, pick_z, place_x, place_y, place_z [m]; yaw, roll, pitch [rad, x angle_scale]
    of the place rotation relative to the pick (Euler ``Rz Ry Rx``)."""
    pick_xy, place_xy = action[:, 0:2], action[:, 7:9]
    g = relative_place_rotation(action)
    if angle is not None:
        pick_xy = transform_xy(pick_xy, angle, trans, centre)
        place_xy = transform_xy(place_xy, angle, trans, centre)
        rz = quat_from_yaw(angle)
        g = quat_mul(quat_mul(rz, g), quat_conj(rz))
    roll, pitch, yaw = euler_from_quat(g)
    s = float(angle_scale)
    return {"pick_x": pick_xy[:, 0], "pick_y": pick_xy[:, 1], "pick_z": action[:, 2],
            "place_x": place_xy[:, 0], "place_y": place_xy[:, 1], "place_z": action[:, 9],
            "yaw": s * yaw, "roll": s * roll, "pitch": s * pitch}


def assemble_action(values: dict[str, Tensor], angle_scale: float, fixed_z: float) -> Tensor:
    """Predicted target values (the ``action_targets`` names; missing heights take ``fixed_z``,
    missing roll / pitch 0) -> (B, 14) float32: pick at the identity orientation, place
    orientation ``quat_from_euler(roll, pitch, yaw)`` relative to it."""
    ref = values["pick_x"]
    B = ref.shape[0]

    def get(name, default=0.0):
        v = values.get(name)
        return torch.full((B,), float(default), dtype=ref.dtype, device=ref.device) if v is None else v

    s = float(angle_scale)
    yaw, roll, pitch = (wrap(get(k) / s) for k in ("yaw", "roll", "pitch"))
    q_pick = torch.zeros(B, 4, dtype=ref.dtype, device=ref.device)
    q_pick[:, 3] = 1.0
    q_place = quat_from_euler(roll, pitch, yaw)
    out = torch.cat([torch.stack([get("pick_x"), get("pick_y"), get("pick_z", fixed_z)], -1), q_pick,
                     torch.stack([get("place_x"), get("place_y"), get("place_z", fixed_z)], -1), q_place], dim=-1)
    return out.to(torch.float32)


__all__ = ["POSE_FEATURES", "split_state", "object_features", "sample_augmentation", "augment_state",
           "action_targets", "assemble_action", "workspace_centre", "quat_from_euler", "euler_from_quat"]
