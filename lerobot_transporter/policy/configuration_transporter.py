"""``TransporterConfig``: the configuration of the SE(2) Transporter policy (LeRobot type
``transporter``).

Defaults are the paper's model (Zeng et al. 2020, Ravens): three ResNet43_8s FCNs at full
width, a 64 px query crop, 36 rotation bins, Adam lr 1e-4, random SE(2) augmentation.
``width_divisor`` > 1 (smaller FCNs) is meant only for tests and smoke runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim.optimizers import AdamConfig

ACTION_KEY = "action"
ACTION_DIM = 14


@PreTrainedConfig.register_subclass("transporter")
@dataclass
class TransporterConfig(PreTrainedConfig):
    """Fields (units in brackets).

    Inputs
        color_key: feature key of the top-down colour map, (3, H, W) float in [0, 1] [-].
        height_key: feature key of the top-down height map, (1, H, W) or (H, W), in
            ``height_unit`` above the table.
        height_unit: unit of the height map as delivered by the dataset / env: "mm" (the
            project's schema) or "m". Converted to metres inside the policy.
        done_key: batch key flagging an episode's final observation (no action was taken
            from it; such frames get no loss). Empty string: train on every frame.
        bounds: workspace (x_min, x_max, y_min, y_max, z_min, z_max) [m]; pixel (row, col)
            maps to x = x_min + col * pixel_size, y = y_min + row * pixel_size.
        pixel_size: side of one height-map pixel [m]; with ``bounds`` it fixes the image size
            H = (y_max - y_min) / pixel_size rows, W = (x_max - x_min) / pixel_size cols
            (320 x 160 for Ravens).

    Model
        n_rotations: number of place rotation bins over 360 deg [-] (36 -> 10 deg bins).
        crop_size: side of the square query crop around the pick [px]; the transport input is
            zero-padded by crop_size / 2 on every side. Must be a multiple of 8.
        transport_channels: output channels of the key and query FCNs [-] (3 in the paper).
        width_divisor: divide every ResNet43_8s width by this [-]. 1 = paper size (use it for
            real training); larger values only for tests and smoke runs.
        correlation: implementation of the 36-rotation cross-correlation: "fft" (default,
            fastest on CPU), "grouped" (one grouped conv2d) or "reference" (loop over
            samples and rotations). All give the same numbers up to float rounding.

    Training
        augment: random SE(2) augmentation of image and labels inside ``forward`` (Ravens
            ``perturb``: rotation ~ N(0, aug_rotation_std_deg^2), translation ~
            N(0, (min(H, W) / 6)^2) px per axis, nearest neighbour, zero border).
        aug_rotation_std_deg: standard deviation of the augmentation rotation [deg].
        lr: Adam learning rate [-] (paper 1e-4).
        adam_eps: Adam epsilon [-] (1e-7, TensorFlow's default used by Ravens).
        grad_clip_norm: gradient-norm clip, 0 disables [-] (paper: none).
    """

    # inputs
    color_key: str = "observation.images.color"
    height_key: str = "observation.heightmap"
    height_unit: str = "mm"
    done_key: str = "next.done"
    bounds: tuple[float, float, float, float, float, float] = (0.25, 0.75, -0.5, 0.5, 0.0, 0.28)
    pixel_size: float = 0.003125

    # model
    n_rotations: int = 36
    crop_size: int = 64
    transport_channels: int = 3
    width_divisor: int = 1
    correlation: str = "fft"

    # training
    augment: bool = True
    aug_rotation_std_deg: float = 60.0
    lr: float = 1e-4
    adam_eps: float = 1e-7
    grad_clip_norm: float = 0.0

    # LeRobot
    push_to_hub: bool = False  # the base default (True) would demand --policy.repo_id
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,  # Ravens normalisation happens inside the policy
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.height_unit not in ("mm", "m"):
            raise ValueError(f"height_unit: expected 'mm' or 'm', got {self.height_unit!r}")
        if self.correlation not in ("fft", "grouped", "reference"):
            raise ValueError(f"correlation: expected 'fft', 'grouped' or 'reference', got {self.correlation!r}")
        if self.crop_size <= 0 or self.crop_size % 8:
            raise ValueError(f"crop_size: expected a positive multiple of 8 px, got {self.crop_size}")
        if self.n_rotations < 1:
            raise ValueError(f"n_rotations: expected >= 1, got {self.n_rotations}")
        if self.width_divisor < 1:
            raise ValueError(f"width_divisor: expected >= 1, got {self.width_divisor}")
        if len(self.bounds) != 6:
            raise ValueError(f"bounds: expected 6 numbers (x_min, x_max, y_min, y_max, z_min, z_max), got {self.bounds}")
        h, w = self.image_shape
        if h % 8 or w % 8:
            raise ValueError(f"bounds/pixel_size give a {h}x{w} image; both sides must be multiples of 8")

    # ---- derived -------------------------------------------------------------------

    @property
    def image_shape(self) -> tuple[int, int]:
        """(H, W) = (rows along y, cols along x) of the height map, pixels."""
        b = self.bounds
        return round((b[3] - b[2]) / self.pixel_size), round((b[1] - b[0]) / self.pixel_size)

    @property
    def bounds_array(self) -> list[list[float]]:
        """``bounds`` as [[x_min, x_max], [y_min, y_max], [z_min, z_max]] (schema.BOUNDS layout)."""
        b = self.bounds
        return [[b[0], b[1]], [b[2], b[3]], [b[4], b[5]]]

    def default_features(self) -> tuple[dict[str, PolicyFeature], dict[str, PolicyFeature]]:
        """(input_features, output_features) of a Ravens dataset for this config."""
        h, w = self.image_shape
        return (
            {
                self.color_key: PolicyFeature(type=FeatureType.VISUAL, shape=(3, h, w)),
                self.height_key: PolicyFeature(type=FeatureType.VISUAL, shape=(1, h, w)),
            },
            {ACTION_KEY: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))},
        )

    # ---- PreTrainedConfig contract ---------------------------------------------------

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.lr, eps=self.adam_eps, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        """Check that the inputs/outputs are what the policy needs; raise naming the feature.

        Empty feature dicts (a config built by hand) are filled with ``default_features()``.
        """
        default_in, default_out = self.default_features()
        if not self.input_features:
            self.input_features = dict(default_in)
        if not self.output_features:
            self.output_features = dict(default_out)
        h, w = self.image_shape
        feats = self.input_features
        if self.color_key not in feats:
            raise ValueError(
                f"transporter: missing input feature '{self.color_key}' (top-down colour map, 3x{h}x{w}); "
                f"got {sorted(feats)}"
            )
        shape = tuple(feats[self.color_key].shape)
        if shape != (3, h, w):
            raise ValueError(
                f"transporter: feature '{self.color_key}' has shape {shape}; expected (3, {h}, {w}) "
                f"(a {h}x{w} top-down colour map at {self.pixel_size} m/px)"
            )
        if self.height_key not in feats:
            raise ValueError(
                f"transporter: missing input feature '{self.height_key}' (top-down height map, {h}x{w}, "
                f"{self.height_unit}); got {sorted(feats)}"
            )
        shape = tuple(feats[self.height_key].shape)
        if shape not in ((1, h, w), (h, w)):
            raise ValueError(
                f"transporter: feature '{self.height_key}' has shape {shape}; expected (1, {h}, {w}) or ({h}, {w})"
            )
        if ACTION_KEY not in self.output_features:
            raise ValueError(f"transporter: missing output feature '{ACTION_KEY}'; got {sorted(self.output_features)}")
        shape = tuple(self.output_features[ACTION_KEY].shape)
        if shape != (ACTION_DIM,):
            raise ValueError(
                f"transporter: feature '{ACTION_KEY}' has shape {shape}; expected ({ACTION_DIM},) "
                "(pick xyz + quat xyzw, place xyz + quat xyzw)"
            )
