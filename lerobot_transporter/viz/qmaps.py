"""Pick and place Q-maps of a ``TransporterPolicy``, as numpy arrays.

Uses only the policy's public pieces: ``policy.inputs(batch)`` -> (raw (B, 6, H, W), height
(B, H, W) m), ``policy.pick_distribution(raw)`` -> pick probabilities (B, H, W) and argmax,
``policy.place_distribution(raw, p0)`` -> place probabilities (B, n_rotations, H, W), argmax
pixel and bin, and ``policy.action_from_pixels``: the very computation ``select_action`` makes,
so the maps are the ones the policy acted on (view-averaged when the policy's
``test_time_rotations`` > 1); pixel / yaw conversions come from
``lerobot_transporter.geometry_torch``.

Conventions (``lerobot_transporter/schema.py``): pixels are ``(row, col)``, row along world +y,
col along world +x; height maps in millimetres. Probabilities are the softmax the policy is
trained with: the pick map sums to 1 over pixels, the place volume sums to 1 over
rotations x pixels. ``place_yaw`` is the rotation applied to the picked object (place yaw
minus pick yaw, radians, about world +z), i.e. ``-bin * 2 pi / n`` for bin ``bin``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import schema


@dataclass
class QMaps:
    """The policy's maps for one observation (numpy, float32 unless said).

    pick: (H, W) pick probabilities (softmax over pixels).
    place: (n, H, W) place probabilities (softmax over rotations x pixels), conditioned on
        ``pick_pixel``.
    place_max: (H, W) ``place`` maxed over rotations.
    rotation_scores: (n,) ``place[:, place_pixel]``: the per-rotation place probability at
        the chosen place pixel.
    pick_pixel, place_pixel: (row, col) ints; ``pick_pixel`` is the pick argmax unless it was
        given, ``place_pixel`` / ``place_bin`` the argmax of ``place``.
    place_bin: rotation bin (0..n-1); ``place_yaw`` = object rotation (rad), see module doc.
    action: (14,) float32, the action the policy takes for these argmaxes.
    """

    pick: np.ndarray
    place: np.ndarray
    place_max: np.ndarray
    rotation_scores: np.ndarray
    pick_pixel: tuple[int, int]
    place_pixel: tuple[int, int]
    place_bin: int
    place_yaw: float
    action: np.ndarray

    @property
    def n_rotations(self) -> int:
        return int(self.place.shape[0])


def bin_to_yaw(place_bin: int, n_rotations: int) -> float:
    """Rotation bin -> object rotation (rad) in (-pi, pi], as ``se2_labels.labels_to_action``."""
    yaw = -float(place_bin) * 2.0 * math.pi / n_rotations
    return float(math.atan2(math.sin(yaw), math.cos(yaw)))


def observation_batch(policy, color, height_mm) -> dict:
    """One observation (colour (H, W, 3) uint8 or (3, H, W) float [0, 1]; height (H, W) or
    (1, H, W) mm) -> a batch of 1 keyed as the policy's config expects, on its device."""
    import torch

    cfg = policy.config
    dev = next(policy.parameters()).device
    c = torch.as_tensor(np.asarray(color))
    if c.ndim == 3 and c.shape[-1] == 3 and c.shape[0] != 3:
        c = c.permute(2, 0, 1)
    if c.dtype != torch.uint8:
        c = c.to(torch.float32)
    h = torch.as_tensor(np.asarray(height_mm, dtype=np.float32))
    if h.ndim == 3:
        h = h[0]
    if cfg.height_unit == "m":
        h = h / 1000.0
    return {cfg.color_key: c.unsqueeze(0).to(dev), cfg.height_key: h.unsqueeze(0).to(dev)}


def compute_qmaps(policy, batch: dict, pick_pixel=None) -> list[QMaps]:
    """Q-maps for every sample of ``batch`` (one ``QMaps`` each).

    ``pick_pixel``: optional (B, 2) or (2,) (row, col) to condition the place map on (e.g.
    the demonstrator's pick when replaying a dataset) instead of the pick argmax.
    """
    import torch

    n = policy.config.n_rotations
    was_training = policy.training
    policy.eval()
    try:
        with torch.no_grad():
            raw, height = policy.inputs(batch)
            B = raw.shape[0]
            pick, p0 = policy.pick_distribution(raw)
            if pick_pixel is not None:
                p0 = torch.as_tensor(np.asarray(pick_pixel), dtype=torch.long).reshape(-1, 2).to(raw.device)
                if p0.shape[0] == 1 and B > 1:
                    p0 = p0.expand(B, 2)
            place, p1, rot, features = policy.place_distribution(raw, p0)
            action = policy.action_from_pixels(p0, p1, rot, height, raw, features)  # as select_action
    finally:
        policy.train(was_training)
    out = []
    pick_np, place_np = pick.cpu().numpy(), place.cpu().numpy()
    for b in range(B):
        r1, c1 = int(p1[b, 0]), int(p1[b, 1])
        out.append(QMaps(
            pick=pick_np[b].astype(np.float32),
            place=place_np[b].astype(np.float32),
            place_max=place_np[b].max(axis=0).astype(np.float32),
            rotation_scores=place_np[b][:, r1, c1].astype(np.float32),
            pick_pixel=(int(p0[b, 0]), int(p0[b, 1])),
            place_pixel=(r1, c1),
            place_bin=int(rot[b]),
            place_yaw=bin_to_yaw(int(rot[b]), n),
            action=action[b].cpu().numpy().astype(np.float32),
        ))
    return out


def compute_qmaps_single(policy, color, height_mm, pick_pixel=None) -> QMaps:
    """``compute_qmaps`` for one observation (colour + height map in mm)."""
    return compute_qmaps(policy, observation_batch(policy, color, height_mm), pick_pixel)[0]


@dataclass
class ActionPixels:
    """An action (14 numbers, world frame) drawn on the maps: pick / place pixels (row, col),
    clipped into the image, and the object rotation ``yaw`` = place yaw - pick yaw (rad)."""

    pick_pixel: tuple[int, int]
    place_pixel: tuple[int, int]
    yaw: float


def action_to_pixels(action, bounds=schema.BOUNDS, pixel_size: float = schema.PIXEL_SIZE,
                     shape: tuple[int, int] = schema.HEIGHTMAP_SHAPE) -> ActionPixels:
    """World action (14,) -> ``ActionPixels`` (``geometry_torch`` does the conversions)."""
    import torch

    from ..geometry_torch import xyz_to_pix, yaw_from_quat

    a = torch.as_tensor(np.asarray(action, dtype=np.float64)).reshape(-1)
    if a.shape[0] != schema.ACTION_DIM:
        raise ValueError(f"action: expected {schema.ACTION_DIM} numbers, got shape {tuple(a.shape)}")
    b = np.asarray(bounds, dtype=np.float64).reshape(3, 2)
    p0 = xyz_to_pix(a[0:2], b, pixel_size, shape=shape)
    p1 = xyz_to_pix(a[7:9], b, pixel_size, shape=shape)
    yaw = float(yaw_from_quat(a[10:14]) - yaw_from_quat(a[3:7]))
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    return ActionPixels((int(p0[0]), int(p0[1])), (int(p1[0]), int(p1[1])), yaw)


def yaw_vector(yaw: float, length: float = 20.0) -> tuple[float, float]:
    """Object rotation (rad) -> 2D image vector (x = col, y = row) of ``length`` px: the
    object's +x axis after the rotation (world +x = +col, world +y = +row)."""
    return float(length * math.cos(yaw)), float(length * math.sin(yaw))


def colorize(values: np.ndarray, vmin: float | None = None, vmax: float | None = None) -> np.ndarray:
    """(H, W) floats -> (H, W, 3) uint8 RGB with the jet colour map (cv2), scaled to
    [vmin, vmax] (default: the map's own min / max)."""
    import cv2

    v = np.asarray(values, dtype=np.float64)
    lo = float(np.min(v)) if vmin is None else float(vmin)
    hi = float(np.max(v)) if vmax is None else float(vmax)
    scaled = np.zeros_like(v) if hi <= lo else np.clip((v - lo) / (hi - lo), 0.0, 1.0)
    bgr = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_JET)
    return np.ascontiguousarray(bgr[..., ::-1])


def overlay(color: np.ndarray, values: np.ndarray, alpha: float = 0.6) -> np.ndarray:
    """The colour map (H, W, 3) uint8 blended with the jet-coloured ``values`` (H, W)."""
    heat = colorize(values).astype(np.float32)
    base = np.asarray(color, dtype=np.float32)
    return np.clip((1 - alpha) * base + alpha * heat, 0, 255).astype(np.uint8)
