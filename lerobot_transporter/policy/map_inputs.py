"""The top-down map inputs shared by the image policies here (ConvMLP, Form2Fit): the feature
checks of their configs and the batch decoding of their models, in one place.

The maps are the Transporter's (``TransporterConfig``): ``observation.images.color`` (3, H, W) in
[0, 1] (or uint8) and ``observation.heightmap`` (1, H, W) or (H, W) in ``height_unit``, with
(H, W) = (rows along y, cols along x) fixed by ``bounds`` and ``pixel_size``. Imports no
simulator.
"""

from __future__ import annotations

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from torch import Tensor

from ..schema import ACTION_DIM, FEATURE_ACTION


class MapPolicyConfig:
    """Mixin for a policy config with the fields ``color_key``, ``height_key``, ``bounds`` and
    ``pixel_size``: the map shape and LeRobot's ``validate_features`` (errors name the policy
    type, the feature and the shape expected). Place it before ``PreTrainedConfig`` in the bases."""

    @property
    def image_shape(self) -> tuple[int, int]:
        """(H, W) = (rows along y, cols along x) of the maps."""
        b = self.bounds
        return round((b[3] - b[2]) / self.pixel_size), round((b[1] - b[0]) / self.pixel_size)

    @property
    def bounds_array(self) -> list[list[float]]:
        """``bounds`` as [[x_min, x_max], [y_min, y_max], [z_min, z_max]] (schema.BOUNDS layout)."""
        b = self.bounds
        return [[b[0], b[1]], [b[2], b[3]], [b[4], b[5]]]

    def check_map_fields(self, *, multiple_of: int = 8, min_side: int = 1, why: str = "") -> None:
        """The ``__post_init__`` checks of the map fields: ``height_unit``, ``bounds``,
        ``pixel_size``, and the image they give (both sides multiples of ``multiple_of`` and at
        least ``min_side``; ``why`` says which layers need it)."""
        if self.height_unit not in ("mm", "m"):
            raise ValueError(f"height_unit: expected 'mm' or 'm', got {self.height_unit!r}")
        if len(self.bounds) != 6:
            raise ValueError(f"bounds: expected 6 numbers (x_min, x_max, y_min, y_max, z_min, z_max), got {self.bounds}")
        if not self.pixel_size > 0:
            raise ValueError(f"pixel_size: expected metres > 0, got {self.pixel_size}")
        h, w = self.image_shape
        if h % multiple_of or w % multiple_of or min(h, w) < min_side:
            need = " and ".join([*([f"multiples of {multiple_of}"] if multiple_of > 1 else []),
                                 *([f">= {min_side}"] if min_side > 1 else [])])
            raise ValueError(f"bounds/pixel_size give a {h}x{w} image; {self.type} needs both sides {need}"
                             + (f" ({why})" if why else ""))

    def validate_features(self) -> None:
        """Check the two maps and the action; empty feature dicts (a config built by hand) get the
        defaults."""
        who = self.type
        h, w = self.image_shape
        if not self.input_features:
            self.input_features = {
                self.color_key: PolicyFeature(type=FeatureType.VISUAL, shape=(3, h, w)),
                self.height_key: PolicyFeature(type=FeatureType.VISUAL, shape=(1, h, w)),
            }
        if not self.output_features:
            self.output_features = {FEATURE_ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))}
        feats = self.input_features
        for key, what, shapes in ((self.color_key, "top-down colour map", ((3, h, w),)),
                                  (self.height_key, "top-down height map", ((1, h, w), (h, w)))):
            if key not in feats:
                raise ValueError(f"{who}: missing input feature '{key}' ({what}, {shapes[0]}); got {sorted(feats)}")
            shape = tuple(feats[key].shape)
            if shape not in shapes:
                raise ValueError(f"{who}: feature '{key}' has shape {shape}; expected "
                                 f"{' or '.join(map(str, shapes))} (a {h}x{w} map at {self.pixel_size} m/px)")
        if FEATURE_ACTION not in self.output_features:
            raise ValueError(f"{who}: missing output feature '{FEATURE_ACTION}'; got {sorted(self.output_features)}")
        shape = tuple(self.output_features[FEATURE_ACTION].shape)
        if shape != (ACTION_DIM,):
            raise ValueError(f"{who}: feature '{FEATURE_ACTION}' has shape {shape}; expected ({ACTION_DIM},) "
                             "(pick xyz + quat xyzw, place xyz + quat xyzw)")


def maps_from_batch(config, batch: dict[str, Tensor], device) -> tuple[Tensor, Tensor]:
    """Batch -> colour (B, 3, H, W) float32 in [0, 1] and height (B, H, W) float32 [m] on
    ``device``, for a ``MapPolicyConfig``; raises naming the feature and the shape expected."""
    who = config.type
    h, w = config.image_shape
    for key in (config.color_key, config.height_key):
        if key not in batch:
            raise KeyError(f"{who}: the batch has no '{key}' (keys: {sorted(batch)})")
    color = torch.as_tensor(batch[config.color_key])
    color = color.float() / 255.0 if color.dtype == torch.uint8 else color.float()
    if color.ndim == 3:
        color = color.unsqueeze(0)
    if color.shape[1:] != (3, h, w):
        raise ValueError(f"{who}: '{config.color_key}' has shape {tuple(color.shape)}; expected (B, 3, {h}, {w})")
    height = torch.as_tensor(batch[config.height_key]).float()
    if height.ndim == 4 and height.shape[1] == 1:
        height = height[:, 0]
    elif height.ndim == 2:
        height = height.unsqueeze(0)
    if height.shape[1:] != (h, w):
        raise ValueError(f"{who}: '{config.height_key}' has shape {tuple(height.shape)}; expected "
                         f"(B, 1, {h}, {w}) or (B, {h}, {w})")
    if config.height_unit == "mm":
        height = height / 1000.0
    return color.to(device), height.to(device)


def action_from_batch(batch: dict[str, Tensor], who: str, batch_size: int) -> Tensor:
    """The batch's action as (B, 14) (``schema`` layout); raises naming ``who`` (the policy type),
    the feature and the shape expected."""
    if FEATURE_ACTION not in batch:
        raise KeyError(f"{who}: the batch has no '{FEATURE_ACTION}' (keys: {sorted(batch)})")
    action = torch.as_tensor(batch[FEATURE_ACTION])
    if action.numel() != batch_size * ACTION_DIM:
        raise ValueError(f"{who}: '{FEATURE_ACTION}' has shape {tuple(action.shape)}; expected "
                         f"({batch_size}, {ACTION_DIM}) (pick xyz + quat xyzw, place xyz + quat xyzw)")
    return action.reshape(batch_size, ACTION_DIM)


def executed_frames(batch: dict[str, Tensor], done_key: str, batch_size: int, device) -> Tensor:
    """Bool (B,): True for frames whose action was executed, False for an episode's final
    observation (flagged ``done_key``; no action was taken from it). ``done_key`` "": all True."""
    done = batch.get(done_key) if done_key else None
    if done is None:
        return torch.ones(batch_size, dtype=torch.bool, device=device)
    # LeRobot's batch<->transition round trip turns a missing next.done into a plain False
    done = torch.as_tensor(done).reshape(-1).to(device=device, dtype=torch.bool)
    if done.numel() == 1 and batch_size != 1:
        done = done.expand(batch_size)
    return ~done
