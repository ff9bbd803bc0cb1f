"""The random SE(2) augmentation of the Transporter policy (Ravens' ``perturb``), batched.

One random rigid transform of the image plane per sample (rotation ~ N(0, 60 deg) about the
image centre, translation ~ N(0, (min(H, W) / 6)^2) px per axis) warps the raw input and
moves the pick and place pixels with it; samples whose labels would leave the image are
drawn again. Transforms are (B, 3, 3) float64 matrices acting on pixels written
``(col, row, 1)`` = ``(x, y, 1)``, so a pixel rotation by ``a`` is the world rotation
``Rz(a)`` (``transform_yaw``); the SE(3) labels are recomputed from it
(``se3_labels.se3_labels(..., aug_yaw=...)``). Rotation bins are unchanged: pick and place
rotate together.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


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
