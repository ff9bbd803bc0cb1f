"""Torch twins of ``geometry.py``: same names, same signatures, same conventions, batched.

Each function here computes what its ``geometry`` namesake computes, on tensors with any
leading batch dimensions (``tests/test_geometry_torch.py`` checks every twin against the
numpy one on random inputs). Only modules that already use torch import this one;
``geometry.py`` and ``schema.py`` stay torch-free.

Conventions (as ``geometry.py``): pixels ``(row, col)``, row along world +y, col along +x,
``x = x_min + col * pixel_size``, world -> pixel by rounding; quaternions ``(x, y, z, w)``;
yaw is the rotation about world +z.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from .schema import BOUNDS, HEIGHTMAP_SHAPE, PIXEL_SIZE

__all__ = ["as_tensor", "pix_to_xyz", "quat_from_yaw", "xyz_to_pix", "yaw_from_quat"]


def as_tensor(x, dtype: torch.dtype = torch.float64) -> Tensor:
    """Tensor, numpy array or nested sequence -> tensor of ``dtype`` (a tensor keeps its device)."""
    if isinstance(x, Tensor):
        return x.to(dtype)
    return torch.as_tensor(np.asarray(x), dtype=dtype)


# --------------------------------------------------------------------------------------
# Pixel <-> world
# --------------------------------------------------------------------------------------


def pix_to_xyz(pixel, height, bounds=BOUNDS, pixel_size: float = PIXEL_SIZE) -> Tensor:
    """(..., 2) pixels (row, col) -> (..., 3) world points (x, y, z), metres.

    ``height`` is either height maps (metres, shape ``pixel.shape[:-1] + (H, W)``; z is read
    at each pixel) or heights broadcastable to ``pixel.shape[:-1]`` (a scalar, say). z is the
    height plus ``z_min``. The result has ``height``'s dtype and device (float64 for a
    non-float ``height``).
    """
    h = height if isinstance(height, Tensor) else torch.as_tensor(np.asarray(height))
    if not h.is_floating_point():
        h = h.to(torch.float64)
    pix = (pixel if isinstance(pixel, Tensor) else torch.as_tensor(np.asarray(pixel))).long()
    b = as_tensor(bounds, dtype=h.dtype).to(h.device)
    row, col = pix[..., 0], pix[..., 1]
    x = b[0, 0] + col.to(h.dtype) * pixel_size
    y = b[1, 0] + row.to(h.dtype) * pixel_size
    if h.ndim == pix.ndim + 1:  # height maps, one per pixel
        batch = pix.shape[:-1]
        if tuple(h.shape[:-2]) != tuple(batch):
            raise ValueError(f"height: expected maps of shape {tuple(batch)} + (H, W) for pixels of shape "
                             f"{tuple(pix.shape)}, got {tuple(h.shape)}")
        maps = h.reshape(-1, *h.shape[-2:])
        n = maps.shape[0]
        z = b[2, 0] + maps[torch.arange(n, device=pix.device), row.reshape(n), col.reshape(n)].reshape(batch)
    else:
        z = b[2, 0] + h
    return torch.stack(torch.broadcast_tensors(x, y, z), dim=-1)


def xyz_to_pix(position, bounds=BOUNDS, pixel_size: float = PIXEL_SIZE, clip: bool = True,
               shape=HEIGHTMAP_SHAPE) -> Tensor:
    """(..., >=2) world points (x, y[, z]), metres -> (..., 2) long pixels (row, col), by rounding.

    With ``clip`` the pixel is clipped into the ``shape = (rows, cols)`` heightmap.
    """
    p = as_tensor(position)
    b = as_tensor(bounds)
    col = torch.round((p[..., 0] - b[0, 0]) / pixel_size)
    row = torch.round((p[..., 1] - b[1, 0]) / pixel_size)
    pix = torch.stack([row, col], dim=-1).long()
    if clip:
        pix[..., 0] = pix[..., 0].clamp(0, shape[0] - 1)
        pix[..., 1] = pix[..., 1].clamp(0, shape[1] - 1)
    return pix


# --------------------------------------------------------------------------------------
# Quaternions (x, y, z, w)
# --------------------------------------------------------------------------------------


def quat_from_yaw(yaw) -> Tensor:
    """(...) yaw [rad] -> (..., 4) quaternions (0, 0, sin(yaw/2), cos(yaw/2)); float64 unless
    ``yaw`` is a float tensor."""
    y = yaw if isinstance(yaw, Tensor) and yaw.is_floating_point() else as_tensor(yaw)
    zeros = torch.zeros_like(y)
    return torch.stack([zeros, zeros, torch.sin(y / 2), torch.cos(y / 2)], dim=-1)


def yaw_from_quat(q) -> Tensor:
    """(..., 4) quaternions -> (...) yaw [rad] in (-pi, pi], the rotation about world z."""
    q = q if isinstance(q, Tensor) and q.is_floating_point() else as_tensor(q)
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    x, y, z, w = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
