"""Input preprocessing of the Transporter policy: Ravens' image normalisation and padding.

The raw input is (B, 6, H, W): RGB on a [0, 1] scale, then the height map in metres three
times. Ravens pads first, then normalises, so padded pixels become ``-mean / std``.
"""

from __future__ import annotations

import torch
from torch import Tensor

# Ravens' input normalisation (colour on a [0, 1] scale, height in metres).
COLOR_MEAN = 0.18877631
COLOR_STD = 0.07276466
HEIGHT_MEAN = 0.00509261
HEIGHT_STD = 0.00903967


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
