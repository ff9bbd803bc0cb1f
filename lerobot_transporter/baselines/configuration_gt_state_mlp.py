"""``GtStateMlpConfig``: the GT-State MLP baselines of Zeng et al. 2020 (LeRobot policy type
``gt_state_mlp``): ``steps=1`` the GT-State MLP, ``steps=2`` the 2-step GT-State MLP (a place MLP
conditioned on the pick), ``steps=3`` the 3-step SE(3) GT-State MLP (a third MLP for the place
height, roll and pitch).

Defaults are the paper's (appendix, "Additional Baseline Details") and its public code's: MLP
widths 128, 128, dropout 0.1, a mixture of 26 Gaussians at training temperature 2.5, Adam lr
2e-4 (train with ``--batch_size=128 --steps=40000``), the image models' random SE(2)
augmentation applied to the state. Input: ``observation.environment_state``
(``--env.include_state=true``, ``ravens-record --include-state``). Importing this module
registers the type with LeRobot; it imports neither a simulator nor the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature

from ..policy.optim import SingleStepAdamPolicyConfig
from ..schema import ACTION_DIM, FEATURE_ACTION, FEATURE_ENV_STATE, PIXEL_SIZE, env_state_dim
from .mdn_fields import check_mdn_head_fields

#: Tasks whose boxes vary in size: the state input adds each object's bounding box (the paper:
#: palletizing-boxes, align-box-corner, packing-boxes).
SIZE_TASKS = ("align-box-corner", "palletizing-boxes", "packing-boxes")
#: Tasks whose state input adds each object's colour (the paper: place-red-in-green).
COLOR_TASKS = ("place-red-in-green",)
#: Translation standard deviation of the image models' augmentation, min(H, W) / 6 px, in metres.
AUG_TRANSLATION_STD = 160 / 6 * PIXEL_SIZE

MISSING_STATE_HINT = ("record the dataset with `ravens-record --include-state`, or evaluate in an env built with "
                      "`--env.include_state=true`")


@PreTrainedConfig.register_subclass("gt_state_mlp")
@dataclass
class GtStateMlpConfig(SingleStepAdamPolicyConfig, PreTrainedConfig):
    """Fields (units in brackets).

    Inputs
        state_key: feature key of the ground-truth state (``schema`` "Environment state").
        task: the Ravens task whose state layout (``max_objects`` slots) the policy reads, e.g.
            ``block-insertion``. None: taken from the training dataset's task description.
        done_key: batch key flagging an episode's final observation (no action was taken from
            it: no loss). Empty string: train on every frame.
        bounds: workspace (x_min, x_max, y_min, y_max, z_min, z_max) [m]: the augmentation's
            centre and the footprint its picks and places must stay in.

    Model
        steps: 1 (one MLP for both poses), 2 (pick MLP, then a place MLP fed the state and the
            pick; teacher forcing in training) or 3 (pick, place x / y / yaw, then place z /
            roll / pitch, each MLP fed the outputs before it; for 6DoF block-insertion).
        hidden_dims: widths of the hidden layers [-] (128, 128).
        dropout: dropout after each hidden layer [-] (0.1).
        sinusoid: feed ``[z, cos z, sin z]`` of the input ``z`` to every layer (the public code's
            MLP; the paper describes it for ConvMLP, whose MLP the GT-State model shares).
        num_gaussians: mixture components [-] (26).
        temperature: the mixture weights are ``softmax(logits / temperature)`` [-] (2.5).
        angle_scale: angles enter inputs and targets as ``angle_scale * rad`` beside metres [-]
            (0.1, the public code's division by 10: 10 rad weigh as 1 m).
        use_sizes: add each object's bounding-box size to the input; None = the paper's choice
            (``SIZE_TASKS``).
        use_colors: add each object's RGB colour to the input; None = the paper's choice
            (``COLOR_TASKS``).
        regress_z: also regress the pick and place heights [m], with each object's height in
            the input (not in the paper, whose SE(2) MLPs put both poses at z = 0.02 m: this
            project's primitives start their slow descent just above the commanded height, so a
            fixed height drives the tool into stacks). False: heights ``fixed_z``. With steps=3
            the place height is always regressed (third MLP), as in the paper.
        fixed_z: the heights when not regressed [m] (0.02, the public code's).
        action_selection: "sample" (the public code's agent: a component drawn by its weight,
            then a Gaussian draw with variance var^sample_variance_power) or "mode" (the mean of
            the heaviest component).
        sample_variance_power: exponent of the predicted variance when sampling [-] (4, the
            public code's).

    Training
        augment: random SE(2) augmentation of state and targets in ``forward``.
        aug_rotation_std_deg: rotation standard deviation [deg] (60, the paper's).
        aug_translation_std: translation standard deviation per axis [m] (min(H, W) / 6 px of
            the image models = 0.0833).
        lr: Adam learning rate [-] (2e-4). adam_eps: Adam epsilon [-] (1e-7, TensorFlow's).
        adam_fused: torch's fused Adam where available. grad_clip_norm: 0 disables [-] (none).
    """

    # inputs
    state_key: str = FEATURE_ENV_STATE
    task: str | None = None
    done_key: str = "next.done"
    bounds: tuple[float, float, float, float, float, float] = (0.25, 0.75, -0.5, 0.5, 0.0, 0.28)

    # model
    steps: int = 1
    hidden_dims: tuple[int, ...] = (128, 128)
    dropout: float = 0.1
    sinusoid: bool = True
    num_gaussians: int = 26
    temperature: float = 2.5
    angle_scale: float = 0.1
    use_sizes: bool | None = None
    use_colors: bool | None = None
    regress_z: bool = True
    fixed_z: float = 0.02
    action_selection: str = "sample"
    sample_variance_power: float = 4.0

    # training
    augment: bool = True
    aug_rotation_std_deg: float = 60.0
    aug_translation_std: float = AUG_TRANSLATION_STD
    lr: float = 2e-4
    adam_eps: float = 1e-7
    adam_fused: bool = True
    grad_clip_norm: float = 0.0

    # LeRobot
    push_to_hub: bool = False  # the base default (True) would demand --policy.repo_id
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,  # the public code computes input statistics but does not apply them
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.steps not in (1, 2, 3):
            raise ValueError(f"steps: expected 1 (GT-State MLP), 2 (2-step) or 3 (3-step SE(3)), got {self.steps!r}")
        if self.task is not None:
            from ..envs.tasks import get_task_class

            get_task_class(self.task)  # a clear error listing the task names
        check_mdn_head_fields(self)
        if not self.aug_translation_std >= 0:
            raise ValueError(f"aug_translation_std: expected a standard deviation >= 0, got {self.aug_translation_std}")
        if len(self.bounds) != 6:
            raise ValueError(f"bounds: expected 6 numbers (x_min, x_max, y_min, y_max, z_min, z_max), got {self.bounds}")

    # ---- derived -------------------------------------------------------------------

    @property
    def max_objects(self) -> int:
        from ..envs.state import task_max_objects

        if self.task is None:
            raise ValueError("gt_state_mlp: no task: set --policy.task=<task> (the Ravens task whose state layout "
                             "the policy reads), or train on a Ravens dataset, whose task it then takes")
        return task_max_objects(self.task)

    @property
    def state_dim(self) -> int:
        return env_state_dim(self.max_objects)

    @property
    def sizes_used(self) -> bool:
        return self.task in SIZE_TASKS if self.use_sizes is None else bool(self.use_sizes)

    @property
    def colors_used(self) -> bool:
        return self.task in COLOR_TASKS if self.use_colors is None else bool(self.use_colors)

    @property
    def pose_features(self) -> str:
        """Per-object pose input: "se3" (3-step), "se2z" (with heights) or "se2"."""
        return "se3" if self.steps == 3 else ("se2z" if self.regress_z else "se2")

    @property
    def step_targets(self) -> list[tuple[str, ...]]:
        """The target names (``state_labels.action_targets``) each MLP regresses, in order."""
        pick = ("pick_x", "pick_y", "pick_z") if self.regress_z else ("pick_x", "pick_y")
        if self.steps == 3:
            return [pick, ("place_x", "place_y", "yaw"), ("place_z", "roll", "pitch")]
        place = ("place_x", "place_y", "place_z", "yaw") if self.regress_z else ("place_x", "place_y", "yaw")
        return [pick + place] if self.steps == 1 else [pick, place]

    @property
    def aug_rotation_std(self) -> float:
        return math.radians(self.aug_rotation_std_deg)

    def layout_description(self) -> str:
        from ..envs.state import describe_task_layout

        return describe_task_layout(self.task)

    # ---- PreTrainedConfig contract ---------------------------------------------------

    # observation/action/reward delta indices, optimizer and scheduler presets: SingleStepAdamPolicyConfig

    def validate_features(self) -> None:
        """Check the state input and the action output; raise naming the feature, the option that
        adds it, or the task layout expected. Empty feature dicts (a config built by hand) get the
        task's layout."""
        if not self.input_features and self.task is not None:
            self.input_features = {self.state_key: PolicyFeature(type=FeatureType.ENV, shape=(self.state_dim,))}
        if not self.output_features:
            self.output_features = {FEATURE_ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))}
        feats = self.input_features
        if self.state_key not in feats:
            raise ValueError(f"gt_state_mlp: missing input feature '{self.state_key}' (the ground-truth object "
                             f"state); got {sorted(feats)}. To add it, {MISSING_STATE_HINT}")
        shape = tuple(feats[self.state_key].shape)
        if shape != (self.state_dim,):
            raise ValueError(f"gt_state_mlp: feature '{self.state_key}' has shape {shape}; expected "
                             f"({self.state_dim},), {self.layout_description()}. Is the data from the "
                             f"{self.task} task (--policy.task)?")
        if FEATURE_ACTION not in self.output_features:
            raise ValueError(f"gt_state_mlp: missing output feature '{FEATURE_ACTION}'; got {sorted(self.output_features)}")
        shape = tuple(self.output_features[FEATURE_ACTION].shape)
        if shape != (ACTION_DIM,):
            raise ValueError(f"gt_state_mlp: feature '{FEATURE_ACTION}' has shape {shape}; expected ({ACTION_DIM},) "
                             "(pick xyz + quat xyzw, place xyz + quat xyzw)")


__all__ = ["GtStateMlpConfig", "SIZE_TASKS", "COLOR_TASKS", "MISSING_STATE_HINT"]
