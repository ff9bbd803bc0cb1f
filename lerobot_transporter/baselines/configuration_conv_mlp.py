"""``ConvMlpConfig``: the ConvMLP baseline of Zeng et al. 2020 (LeRobot policy type ``conv_mlp``).

ConvMLP (after Levine et al. 2016, as the paper's appendix "Additional Baseline Details"
describes it): three convolutional layers (64, 64, 64 channels) on the same top-down colour and
height maps as the Transporter, the height map through its own 7x7 layer and fused with the
colour after the first layer, a spatial soft-argmax (an expected image position per channel),
then an MLP (128, 128) regressing the pick and place poses as a mixture of 26 Gaussians at
training temperature 2.5 (1 m weighs as 0.1 rad). Adam lr 2e-4; the paper trains 20k steps at
batch 4 (``--batch_size=4 --steps=20000``). Same random SE(2) augmentation as the image models.

Departures from the paper, all fields: the first colour layer starts from scratch (the paper
initialises it from ImageNet GoogLeNet; no installed package ships those weights here), and the
pick and place heights are regressed too (``regress_z``, as the GT-State MLP here: this
project's primitives start their slow descent just above the commanded height). Importing this
module registers the type with LeRobot; it imports neither a simulator nor the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode

from ..policy.map_inputs import MapPolicyConfig
from ..policy.optim import SingleStepAdamPolicyConfig
from .mdn_fields import check_mdn_head_fields

COLOR_KEY = "observation.images.color"
HEIGHT_KEY = "observation.heightmap"


@PreTrainedConfig.register_subclass("conv_mlp")
@dataclass
class ConvMlpConfig(SingleStepAdamPolicyConfig, MapPolicyConfig, PreTrainedConfig):
    """Fields (units in brackets).

    Inputs (the Transporter's: ``TransporterConfig``)
        color_key: feature key of the top-down colour map, (3, H, W) in [0, 1] or uint8.
        height_key: feature key of the top-down height map, (1, H, W) or (H, W), in ``height_unit``.
        height_unit: "mm" (this project's datasets and env) or "m".
        done_key: batch key flagging an episode's final observation (no loss). "": every frame.
        bounds: workspace (x_min, x_max, y_min, y_max, z_min, z_max) [m]; pixel (row, col) is at
            x = x_min + col * pixel_size, y = y_min + row * pixel_size.
        pixel_size: side of one map pixel [m] (with ``bounds``: 320 x 160 for Ravens).

    Model
        conv_channels: output channels of the three convolutional layers [-] (64, 64, 64; the
            first is the colour layer's, and the height layer's too: the second layer sees both).
        hidden_dims: MLP widths [-] (128, 128).
        dropout: dropout after each hidden layer [-] (0: the paper found it hurt here).
        sinusoid: feed ``[z, cos z, sin z]`` of the soft-argmax features ``z`` to the MLP (the
            paper: it improved generalisation).
        num_gaussians: mixture components [-] (26). temperature: mixture-weight softmax
            temperature [-] (2.5). angle_scale: angles enter the targets as ``angle_scale * rad``
            beside metres [-] (0.1).
        regress_z: also regress the pick and place heights [m] (not in the paper, which puts both
            at z = 0.02 m). False: both at ``fixed_z`` [m].
        action_selection: "sample" (a component by weight, then a Gaussian draw with variance
            var^sample_variance_power; the public code's agent) or "mode" (the heaviest
            component's mean).

    Training
        augment: random SE(2) augmentation of the maps and the targets in ``forward``.
        aug_rotation_std_deg: rotation standard deviation [deg] (60, the paper's).
        lr: Adam learning rate [-] (2e-4). adam_eps: Adam epsilon [-] (1e-7). adam_fused: torch's
            fused Adam where available. grad_clip_norm: 0 disables [-].
    """

    # inputs
    color_key: str = COLOR_KEY
    height_key: str = HEIGHT_KEY
    height_unit: str = "mm"
    done_key: str = "next.done"
    bounds: tuple[float, float, float, float, float, float] = (0.25, 0.75, -0.5, 0.5, 0.0, 0.28)
    pixel_size: float = 0.003125

    # model
    conv_channels: tuple[int, int, int] = (64, 64, 64)
    hidden_dims: tuple[int, ...] = (128, 128)
    dropout: float = 0.0
    sinusoid: bool = True
    num_gaussians: int = 26
    temperature: float = 2.5
    angle_scale: float = 0.1
    regress_z: bool = True
    fixed_z: float = 0.02
    action_selection: str = "sample"
    sample_variance_power: float = 4.0

    # training
    augment: bool = True
    aug_rotation_std_deg: float = 60.0
    lr: float = 2e-4
    adam_eps: float = 1e-7
    adam_fused: bool = True
    grad_clip_norm: float = 0.0

    # LeRobot
    push_to_hub: bool = False  # the base default (True) would demand --policy.repo_id
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,  # Ravens' fixed colour normalisation, in the model
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_map_fields(multiple_of=1, min_side=16, why="7x7 stride-2 layer, then two 5x5 layers")
        if len(self.conv_channels) != 3 or any(int(c) < 1 for c in self.conv_channels):
            raise ValueError(f"conv_channels: expected three positive channel counts, got {self.conv_channels}")
        check_mdn_head_fields(self)

    # ---- derived -------------------------------------------------------------------

    @property
    def targets(self) -> tuple[str, ...]:
        """The regressed values (``state_labels.action_targets`` names), in output order."""
        if self.regress_z:
            return ("pick_x", "pick_y", "pick_z", "place_x", "place_y", "place_z", "yaw")
        return ("pick_x", "pick_y", "place_x", "place_y", "yaw")

    @property
    def aug_rotation_std(self) -> float:
        return math.radians(self.aug_rotation_std_deg)

    # ---- PreTrainedConfig contract ---------------------------------------------------

    # delta indices, optimizer and scheduler presets: SingleStepAdamPolicyConfig; image_shape and
    # validate_features (the maps and the action): MapPolicyConfig
