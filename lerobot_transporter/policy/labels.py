"""Labels for the Transporter policy: pose <-> pixel / rotation bin, input normalisation and
the random SE(2) augmentation (Ravens' ``perturb``). Torch only (numpy accepted as input).

Conventions (see ``lerobot_transporter/schema.py`` and ``geometry.py``):

* pixels are ``(row, col)``; row follows world +y, col follows world +x;
  ``x = x_min + col * pixel_size``, ``y = y_min + row * pixel_size``; world -> pixel rounds;
* quaternions are ``(x, y, z, w)``; yaw is the rotation about world +z;
* rotation labels follow Ravens: ``theta_pick = -yaw_pick``,
  ``theta_place = -yaw_place - theta_pick = yaw_pick - yaw_place``, then ``theta_pick = 0``;
  ``bin = round(theta_place / (2*pi/n)) mod n``. At inference the place yaw is ``-bin * 2*pi/n``
  (relative to a pick at yaw 0, the pick quaternion being the identity).
* SE(3) place head (``place_head="se3"``, see ``se3_labels``): the place orientation relative
  to a pick at identity orientation, ``G = R_place R_pick^-1``, is split into a yaw (whose
  ``theta = -yaw`` gives the rotation bin) and a tilt (roll, pitch), which are regressed, and
  z is the place position's absolute height [m]. Two splits (``tilt_frame``):
  ``"world"`` (default), the swing-twist split ``G = S Rz(yaw)`` about world z, with ``S`` a
  rotation about a horizontal axis whose rotation vector is ``(roll, pitch, 0)`` in world
  axes -- a function of the target's tilt alone; ``"yaw"``, the Euler split
  ``G = Rz(yaw) Ry(pitch) Rx(roll)`` of the original Ravens code, whose roll and pitch are in
  the place-yaw frame and so also depend on the object's yaw at the pick. The SE(2)
  augmentation (a world rotation ``Rz(a)`` about a vertical axis) maps ``G -> Rz(a) G Rz(-a)``;
  the labels are recomputed from that.
* The query crop of bin ``k`` samples the input at ``pivot + R(+k * 2*pi/n) @ (q - pivot)`` in
  ``(col, row)`` coordinates (see ``networks.rotated_crops``); the test
  ``tests/test_policy_labels.py::test_rotation_sign_identity_features`` pins the two together.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from .. import geometry as geo

# Ravens' input normalisation (colour on a [0, 1] scale, height in metres).
COLOR_MEAN = 0.18877631
COLOR_STD = 0.07276466
HEIGHT_MEAN = 0.00509261
HEIGHT_STD = 0.00903967


def _t(x, dtype=torch.float64) -> Tensor:
    if isinstance(x, Tensor):
        return x.to(dtype)
    return torch.as_tensor(np.asarray(x), dtype=dtype)


# --------------------------------------------------------------------------------------
# Normalisation
# --------------------------------------------------------------------------------------


def normalize_image(raw: Tensor) -> Tensor:
    """Raw (B, 6, H, W) input (RGB in [0, 1], height in metres x3) -> Ravens-normalised input."""
    mean = raw.new_tensor([COLOR_MEAN] * 3 + [HEIGHT_MEAN] * 3).view(1, 6, 1, 1)
    std = raw.new_tensor([COLOR_STD] * 3 + [HEIGHT_STD] * 3).view(1, 6, 1, 1)
    return (raw - mean) / std


def pad_and_normalize(raw: Tensor, pad_rows: int, pad_cols: int) -> Tensor:
    """Zero-pad the raw input (rows top+bottom, cols left+right), THEN normalise (Ravens order:
    padded pixels become ``-mean/std``)."""
    padded = torch.nn.functional.pad(raw, (pad_cols, pad_cols, pad_rows, pad_rows))
    return normalize_image(padded)


# --------------------------------------------------------------------------------------
# Quaternion / yaw (torch, batched, (x, y, z, w))
# --------------------------------------------------------------------------------------


def yaw_from_quat(q: Tensor) -> Tensor:
    """(..., 4) quaternions (x, y, z, w) -> yaw (...) radians, as ``geometry.yaw_from_quat``."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    x, y, z, w = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_yaw(yaw: Tensor) -> Tensor:
    """yaw (...) radians -> (..., 4) quaternion (0, 0, sin(yaw/2), cos(yaw/2))."""
    zeros = torch.zeros_like(yaw)
    return torch.stack([zeros, zeros, torch.sin(yaw / 2), torch.cos(yaw / 2)], dim=-1)


# --------------------------------------------------------------------------------------
# Pixel <-> world
# --------------------------------------------------------------------------------------


def xy_to_pixel(xy, bounds, pixel_size: float, shape: tuple[int, int], clip: bool = True) -> Tensor:
    """World (..., >=2) x, y in metres -> (..., 2) long pixels (row, col), by rounding.

    ``bounds`` is (3, 2) [[x_min, x_max], [y_min, y_max], [z_min, z_max]]. With ``clip`` the
    pixel is clipped into the ``shape = (rows, cols)`` image.
    """
    xy = _t(xy)
    b = _t(bounds)
    col = torch.round((xy[..., 0] - b[0, 0]) / pixel_size)
    row = torch.round((xy[..., 1] - b[1, 0]) / pixel_size)
    pix = torch.stack([row, col], dim=-1).long()
    if clip:
        pix[..., 0] = pix[..., 0].clamp(0, shape[0] - 1)
        pix[..., 1] = pix[..., 1].clamp(0, shape[1] - 1)
    return pix


def pixel_to_xyz(pix: Tensor, height_m: Tensor, bounds, pixel_size: float) -> Tensor:
    """(B, 2) long pixels (row, col) + (B, H, W) heights in metres -> (B, 3) world xyz, metres.

    z is the height map at the pixel plus ``z_min`` (as ``geometry.pix_to_xyz``).
    """
    b = _t(bounds, dtype=height_m.dtype).to(height_m.device)
    row, col = pix[:, 0], pix[:, 1]
    x = b[0, 0] + col.to(height_m.dtype) * pixel_size
    y = b[1, 0] + row.to(height_m.dtype) * pixel_size
    z = b[2, 0] + height_m[torch.arange(pix.shape[0], device=pix.device), row, col]
    return torch.stack([x, y, z], dim=-1)


# --------------------------------------------------------------------------------------
# Action <-> labels
# --------------------------------------------------------------------------------------


def yaw_to_bin(theta: Tensor, n_rotations: int) -> Tensor:
    """Angle(s) theta (radians) -> rotation bin ``round(theta / (2 pi / n)) mod n`` (long)."""
    step = 2 * math.pi / n_rotations
    return torch.remainder(torch.round(_t(theta) / step).long(), n_rotations)


def action_to_labels(action, bounds, pixel_size: float, shape: tuple[int, int], n_rotations: int):
    """(B, 14) actions -> (pick pixel (B, 2), place pixel (B, 2), place bin (B,)), all long.

    World -> pixel by rounding (clipped into the image); the place bin from the place yaw
    relative to the pick yaw with Ravens' sign convention (module docstring).
    """
    a = _t(action)
    if a.ndim == 1:
        a = a.unsqueeze(0)
    if a.shape[-1] != 14:
        raise ValueError(
            f"action: expected 14 numbers per sample (pick xyz + quat xyzw, place xyz + quat xyzw), "
            f"got shape {tuple(a.shape)}"
        )
    p0 = xy_to_pixel(a[:, 0:2], bounds, pixel_size, shape)
    p1 = xy_to_pixel(a[:, 7:9], bounds, pixel_size, shape)
    theta0 = -yaw_from_quat(a[:, 3:7])
    theta1 = -yaw_from_quat(a[:, 10:14]) - theta0
    return p0, p1, yaw_to_bin(theta1, n_rotations)


def labels_to_action(p0: Tensor, p1: Tensor, place_bin: Tensor, height_m: Tensor, bounds, pixel_size: float,
                     n_rotations: int) -> Tensor:
    """Pick/place pixels + place bin -> (B, 14) float32 action.

    Heights are read from ``height_m`` (B, H, W) metres; the pick quaternion is the identity
    (yaw 0), the place yaw is ``-bin * 2 pi / n`` wrapped into (-pi, pi].
    """
    xyz0 = pixel_to_xyz(p0, height_m, bounds, pixel_size)
    xyz1 = pixel_to_xyz(p1, height_m, bounds, pixel_size)
    yaw = -place_bin.to(height_m.dtype) * (2 * math.pi / n_rotations)
    yaw = torch.atan2(torch.sin(yaw), torch.cos(yaw))
    q0 = quat_from_yaw(torch.zeros_like(yaw))
    q1 = quat_from_yaw(yaw)
    return torch.cat([xyz0, q0, xyz1, q1], dim=-1).to(torch.float32)


# --------------------------------------------------------------------------------------
# SE(2) augmentation (Ravens ``perturb``)
# --------------------------------------------------------------------------------------


def image_transform_matrix(theta: Tensor, trans: Tensor, pivot: Tensor) -> Tensor:
    """(B,) rotations (rad), (B, 2) translations (px, (x=col, y=row)), (B, 2) pivots -> (B, 3, 3).

    ``T = Tpivot @ [R(theta) | trans] @ Tpivot^-1``: maps an INPUT pixel (col, row, 1) to its
    output position.
    """
    B = theta.shape[0]
    c, s = torch.cos(theta), torch.sin(theta)
    m = torch.zeros(B, 3, 3, dtype=theta.dtype, device=theta.device)
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
    m[:, 2, 2] = 1
    # R (q - pivot) + pivot + trans
    m[:, :2, 2] = pivot + trans - torch.einsum("bij,bj->bi", m[:, :2, :2], pivot)
    return m


def transform_pixels(pix: Tensor, transform: Tensor) -> tuple[Tensor, Tensor]:
    """(B, 2) (row, col) pixels through (B, 3, 3) -> (exact float (B, 2), rounded long (B, 2))."""
    pts = torch.stack([pix[:, 1].to(transform.dtype), pix[:, 0].to(transform.dtype),
                       torch.ones_like(pix[:, 0], dtype=transform.dtype)], dim=-1)
    out = torch.einsum("bij,bj->bi", transform, pts)[:, :2].flip(-1)  # (row, col)
    return out, torch.round(out).long()


def warp_nearest(img: Tensor, transform: Tensor) -> Tensor:
    """Warp (B, C, H, W) images by (B, 3, 3) input->output transforms, nearest neighbour,
    zero border (like ``cv2.warpAffine(..., INTER_NEAREST)``)."""
    B, C, H, W = img.shape
    inv = torch.linalg.inv(transform)
    rows, cols = torch.meshgrid(torch.arange(H, dtype=inv.dtype, device=img.device),
                                torch.arange(W, dtype=inv.dtype, device=img.device), indexing="ij")
    pts = torch.stack([cols, rows, torch.ones_like(rows)], dim=0).view(3, -1)  # (3, HW)
    src = torch.einsum("bij,jn->bin", inv, pts)  # (B, 3, HW)
    sc = torch.round(src[:, 0]).long()
    sr = torch.round(src[:, 1]).long()
    valid = (sc >= 0) & (sc < W) & (sr >= 0) & (sr < H)
    idx = (sr.clamp(0, H - 1) * W + sc.clamp(0, W - 1))  # (B, HW)
    flat = img.reshape(B, C, H * W)
    out = torch.gather(flat, 2, idx.unsqueeze(1).expand(B, C, H * W))
    out = out * valid.unsqueeze(1).to(img.dtype)
    return out.view(B, C, H, W)


def sample_perturbation(p0: Tensor, p1: Tensor, shape: tuple[int, int], rot_sigma: float = math.pi / 3,
                        trans_sigma: float | None = None, max_tries: int = 1000,
                        generator: torch.Generator | None = None) -> Tensor:
    """Random SE(2) image transforms (B, 3, 3) (float64) keeping both label pixels inside.

    theta ~ N(0, rot_sigma^2) (60 deg), translation ~ N(0, (min(H, W)/6)^2) px per axis,
    pivot = image centre; samples whose pick or place pixel (exact or rounded) would leave the
    image are drawn again. Uses torch's RNG (``generator`` or the global one).
    """
    H, W = shape
    B = p0.shape[0]
    if trans_sigma is None:
        trans_sigma = min(H, W) / 6.0
    pivot = torch.tensor([W / 2.0, H / 2.0], dtype=torch.float64).expand(B, 2)
    out = torch.eye(3, dtype=torch.float64).repeat(B, 1, 1)
    todo = torch.ones(B, dtype=torch.bool)
    for _ in range(max_tries):
        n = int(todo.sum())
        if n == 0:
            break
        theta = torch.randn(n, dtype=torch.float64, generator=generator) * rot_sigma
        trans = torch.randn(n, 2, dtype=torch.float64, generator=generator) * trans_sigma
        m = image_transform_matrix(theta, trans, pivot[:n])
        ok = torch.ones(n, dtype=torch.bool)
        for p in (p0[todo].cpu(), p1[todo].cpu()):
            exact, rounded = transform_pixels(p, m)
            for q in (exact, rounded.to(torch.float64)):
                ok &= (q[:, 0] >= 0) & (q[:, 1] >= 0) & (q[:, 0] < H) & (q[:, 1] < W)
        ids = torch.nonzero(todo).squeeze(1)[ok]
        out[ids] = m[ok]
        todo[ids] = False
    return out  # samples never accepted keep the identity


def perturb(raw: Tensor, p0: Tensor, p1: Tensor, rot_sigma: float = math.pi / 3,
            generator: torch.Generator | None = None, return_transform: bool = False):
    """Ravens ``perturb`` for a batch: warp (B, C, H, W) raw images and move the (B, 2) pick and
    place pixels with the same random SE(2) transform. Rotation labels are unchanged (pick
    and place rotate together). Returns (images, p0, p1), plus the (B, 3, 3) float64 pixel
    transforms (``image_transform_matrix`` layout) when ``return_transform``."""
    H, W = raw.shape[-2:]
    m = sample_perturbation(p0, p1, (H, W), rot_sigma=rot_sigma, generator=generator)
    img = warp_nearest(raw, m.to(raw.device))
    _, q0 = transform_pixels(p0.cpu(), m)
    _, q1 = transform_pixels(p1.cpu(), m)
    if return_transform:
        return img, q0.to(p0.device), q1.to(p1.device), m
    return img, q0.to(p0.device), q1.to(p1.device)


def transform_yaw(transform: Tensor) -> Tensor:
    """(B, 3, 3) pixel transforms -> (B,) rotation angle [rad]. Pixels are (col, row) = (x, y),
    so a pixel rotation by ``a`` is the world rotation ``Rz(a)`` (about +z)."""
    return torch.atan2(transform[:, 1, 0], transform[:, 0, 0])


# --------------------------------------------------------------------------------------
# SE(3) place labels (place_head="se3")
# --------------------------------------------------------------------------------------


#: The two roll / pitch conventions of the SE(3) head (see the module docstring).
TILT_FRAMES = ("world", "yaw")


def swing_twist(q) -> tuple[np.ndarray, float]:
    """Quaternion xyzw -> (swing rotation vector (2,) [rad] about world x and y, twist [rad]).

    ``q = swing * Rz(twist)``: the twist is the rotation about world z, the swing a rotation
    by ``|v|`` about the horizontal axis ``(v, 0) / |v|``. Inverse of ``quat_from_swing_twist``.
    """
    x, y, z, w = geo.quat_normalize(q)
    n = math.hypot(z, w)
    twist = np.array([0.0, 0.0, z / n, w / n]) if n > 1e-12 else np.array([0.0, 0.0, 0.0, 1.0])
    s = geo.quat_multiply(np.array([x, y, z, w]), geo.quat_inverse(twist))
    if s[3] < 0:
        s = -s
    v = s[:2]
    sn = float(np.linalg.norm(v))
    angle = 2.0 * math.atan2(sn, s[3])
    return (v * (angle / sn) if sn > 1e-12 else np.zeros(2)), 2.0 * math.atan2(twist[2], twist[3])


def quat_from_swing_twist(swing, twist: float) -> np.ndarray:
    """(rotation vector (2,) [rad] about world x and y, twist [rad] about z) -> quaternion xyzw
    ``swing * Rz(twist)``."""
    v = np.asarray(swing, dtype=np.float64)
    angle = float(np.linalg.norm(v))
    axis = v / angle if angle > 1e-12 else np.zeros(2)
    s = np.array([*(axis * math.sin(angle / 2)), 0.0, math.cos(angle / 2)])
    return geo.quat_multiply(s, geo.quat_from_yaw(twist))


def _relative_place_rotation(a: np.ndarray) -> np.ndarray:
    """``G = R_place R_pick^-1`` (quaternion xyzw) of one 14-number action."""
    return geo.quat_multiply(geo.quat_normalize(a[10:14]), geo.quat_inverse(geo.quat_normalize(a[3:7])))


def _split(g: np.ndarray, tilt_frame: str) -> tuple[float, float, float]:
    """Relative place rotation ``g`` -> (roll, pitch, yaw) [rad] in ``tilt_frame``."""
    if tilt_frame == "world":
        swing, twist = swing_twist(g)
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
    a = _t(action)
    if a.ndim == 1:
        a = a.unsqueeze(0)
    B = a.shape[0]
    yaws = np.zeros(B) if aug_yaw is None else _t(aug_yaw).reshape(B).numpy()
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
    y, r, p = (_t(v).reshape(-1).cpu().numpy() for v in (yaw, roll, pitch))
    if not len(y):
        return torch.zeros((0, 4), dtype=torch.float64)
    if tilt_frame == "world":
        return torch.from_numpy(np.stack([quat_from_swing_twist((r[i], p[i]), y[i]) for i in range(len(y))]))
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
    out["tilt"] = torch.tensor([_swing_angle(p, t) for p, t in zip(_t(pred).reshape(-1, 14).numpy(),
                                                                     _t(target).reshape(-1, 14).numpy())],
                               dtype=torch.float64)
    return out


def _swing_angle(pred: np.ndarray, target: np.ndarray) -> float:
    """Angle [rad] of the rotation between the swings (``swing_twist``) of two actions' place
    orientations relative to their picks."""
    def swing(a):
        return quat_from_swing_twist(swing_twist(_relative_place_rotation(a))[0], 0.0)
    return geo.quat_angle(swing(pred), swing(target))
