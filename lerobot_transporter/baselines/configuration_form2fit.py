"""``Form2FitConfig``: the Form2Fit baseline of Zeng et al. 2020 (LeRobot policy type ``form2fit``).

Form2Fit (Zakka et al., ICRA 2020), as the Transporter paper's appendix and its public code
(the Ravens repository's ``agents/form2fit.py``, ``models/matching.py``) run it: a pick FCN and
a place FCN, each trained as the Transporter's attention (cross-entropy of one pixel), and a
matching FCN of dense descriptors computed on the scene turned into ``n_rotations`` bins. The
pick is the blurred pick heatmap's maximum, the place the blurred place heatmap's, and the place
rotation the bin whose descriptor at the place is nearest the pick's descriptor. The matching
FCN is trained with a contrastive loss: the pick's and the place's descriptors (at the demo's
rotation) pulled together, ``num_negatives`` random (pixel, bin) descriptors pushed at least
``margin`` away from the pick's.

The paper builds all three on 43-layer ResNets of about the Transporter's parameter count; here
they are this project's ResNet43_8s (``width_divisor`` as the Transporter's). Importing this
module registers the type with LeRobot; it imports neither a simulator nor the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode

from ..policy.map_inputs import MapPolicyConfig
from ..policy.optim import SingleStepAdamPolicyConfig
from .configuration_conv_mlp import COLOR_KEY, HEIGHT_KEY


@PreTrainedConfig.register_subclass("form2fit")
@dataclass
class Form2FitConfig(SingleStepAdamPolicyConfig, MapPolicyConfig, PreTrainedConfig):
    """Fields (units in brackets).

    Inputs (the Transporter's: ``TransporterConfig``)
        color_key, height_key, height_unit, done_key, bounds, pixel_size: as ``TransporterConfig``.

    Model
        n_rotations: place rotation bins over 360 deg [-] (24, the public code's).
        descriptor_dim: channels of the matching FCN's descriptors [-] (16).
        width_divisor: divide every ResNet43_8s width by this [-] (1 = the paper's size).
        blur_sigma: standard deviation of the Gaussian blur of the pick and place heatmaps before
            their maximum is taken [px] (7.7: OpenCV's for the code's 49 x 49 kernel).

    Training
        margin: contrastive margin of the negatives [-] (1, TensorFlow Addons' default).
        num_negatives: random (pixel, bin) negatives per sample [-] (100).
        negative_bins: 0 (the code's): negatives from any of the n_rotations bins, so a step runs
            the matching FCN on about all n turned scenes; k > 0: from bin 0, the demo's bins and
            k other random bins only (fewer matching forwards: a CPU economy, not the paper's).
        augment / aug_rotation_std_deg: the image models' random SE(2) augmentation [deg] (60).
        lr: Adam learning rate of the pick and place FCNs [-] (1e-4). match_lr: of the matching
            FCN [-] (1e-5, the code's). adam_eps, adam_fused, grad_clip_norm: Adam.
    """

    # inputs
    color_key: str = COLOR_KEY
    height_key: str = HEIGHT_KEY
    height_unit: str = "mm"
    done_key: str = "next.done"
    bounds: tuple[float, float, float, float, float, float] = (0.25, 0.75, -0.5, 0.5, 0.0, 0.28)
    pixel_size: float = 0.003125

    # model
    n_rotations: int = 24
    descriptor_dim: int = 16
    width_divisor: int = 1
    blur_sigma: float = 7.7

    # training
    margin: float = 1.0
    num_negatives: int = 100
    negative_bins: int = 0
    augment: bool = True
    aug_rotation_std_deg: float = 60.0
    lr: float = 1e-4
    match_lr: float = 1e-5
    adam_eps: float = 1e-7
    adam_fused: bool = True
    grad_clip_norm: float = 0.0

    # LeRobot
    push_to_hub: bool = False  # the base default (True) would demand --policy.repo_id
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,  # Ravens' fixed normalisation, in the model
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_map_fields(multiple_of=8, min_side=8, why="ResNet43_8s works at 1/8 resolution")
        for name in ("n_rotations", "descriptor_dim", "width_divisor", "num_negatives"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
        if isinstance(self.negative_bins, bool) or not isinstance(self.negative_bins, int) or self.negative_bins < 0:
            raise ValueError(f"negative_bins: expected an integer >= 0 (0 = any bin), got {self.negative_bins!r}")
        if not self.blur_sigma >= 0:
            raise ValueError(f"blur_sigma: expected pixels >= 0, got {self.blur_sigma}")
        if not self.margin > 0:
            raise ValueError(f"margin: expected > 0, got {self.margin}")
        if not self.aug_rotation_std_deg >= 0:
            raise ValueError(f"aug_rotation_std_deg: expected a standard deviation >= 0, got {self.aug_rotation_std_deg}")
        if not self.lr > 0 or not self.match_lr > 0:
            raise ValueError(f"lr and match_lr: expected learning rates > 0, got {self.lr}, {self.match_lr}")

    # ---- derived -------------------------------------------------------------------

    @property
    def aug_rotation_std(self) -> float:
        return math.radians(self.aug_rotation_std_deg)

    # ---- PreTrainedConfig contract ---------------------------------------------------

    # delta indices, optimizer and scheduler presets: SingleStepAdamPolicyConfig; image_shape,
    # bounds_array and validate_features (the maps and the action): MapPolicyConfig
