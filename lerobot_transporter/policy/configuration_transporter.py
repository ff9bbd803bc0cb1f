"""``TransporterConfig``: the configuration of the Transporter policy (LeRobot type
``transporter``): SE(2) by default, the paper's hybrid SE(3) place head with
``place_head="se3"``.

Defaults are the paper's model (Zeng et al. 2020, Ravens): three ResNet43_8s FCNs at full
width, a 64 px query crop, 36 rotation bins, Adam lr 1e-4, random SE(2) augmentation.
``width_divisor`` > 1 (smaller FCNs) is meant only for tests and smoke runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature

from .map_inputs import MapPolicyConfig
from .optim import SingleStepAdamPolicyConfig

ACTION_KEY = "action"
ACTION_DIM = 14


@PreTrainedConfig.register_subclass("transporter")
@dataclass
class TransporterConfig(SingleStepAdamPolicyConfig, MapPolicyConfig, PreTrainedConfig):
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
        transport_channels: output channels of the key and query FCNs [-] (3 in the paper); with
            backbone="equivariant", max(1, transport_channels // group_order) regular fields.
        width_divisor: divide every ResNet43_8s width by this [-]. 1 = paper size (use it for
            real training); larger values only for tests and smoke runs.
        correlation: implementation of the 36-rotation cross-correlation: "fft" (default,
            fastest on CPU), "grouped" (one grouped conv2d) or "reference" (loop over
            samples and rotations). All give the same numbers up to float rounding.
        attention_padding: how the pick FCN sees the image: "square" (default, the paper's:
            zero-padded to 320 x 320) or "none" (the 320 x 160 image itself: half the pick
            FCN's pixels). Part of the fast variant (docs/benchmarks/policy_speed.md).
        transport_query: how the query features reach the n rotation bins: "crops" (default,
            the paper's: the query FCN on n rotated 64 px input crops around the pick) or
            "features" (the query FCN once on a 96 px window around the pick, its output
            rotated into the n bins: the "crop after network" variant in Ravens'
            ``ravens/models/transport.py``; 1/16 of the query's pixels at 36 bins). With
            place_head="se3" it applies to the regression's query as well. A different model
            from the paper's, trained as such; the fast variant's other half.
        backbone: the FCNs: "resnet" (default, the paper's ResNet43_8s) or "equivariant": C_N
            group CNNs for the pick FCN and the transport's key and query (Huang et al. 2022,
            "Equivariant Transporter Network"; ``policy/equivariant.py``, docs/equivariant.md):
            the pick logits rotate with the scene, and the query FCN runs once per pick on one
            window, its n_rotations kernels made from the group structure. Same losses, labels
            and action format. With place_head="se3" the regression pair is equivariant too
            (``EquivariantTransportSE3``; separate networks, summed values and the "world" tilt
            frame only). Not with transport_query="features".
        group_order: N of the rotation group C_N of backbone="equivariant" [-]: 1, 2 or 4 (4 =
            90 deg steps, exact on the pixel grid); n_rotations must be a multiple of it.
            Ignored by backbone="resnet".
        flush_denormal: flush subnormal floats to zero on the CPU (``torch.set_flush_denormal``,
            x86 FTZ/DAZ: a process-wide setting, switched on when the policy is built and at
            each forward) [-]. Values below 1.2e-38 become 0; numbers above are untouched.
            True (default): the paper model's backward produces subnormals that this CPU class
            handles about 100x slower than normal floats, and a paper-size training step runs
            3.3x faster without them (docs/benchmarks/policy_speed.md).
        keep_freed_memory: tune glibc ``malloc`` to keep freed memory for reuse instead of
            returning each freed tensor to the kernel (``mallopt``: mmap threshold 32 MiB, trim
            threshold 2 GiB, top pad 256 MiB; a process-wide setting, applied when the policy is
            built; ``policy/allocator.py``) [-]. True (default): a 1/4-width training ran 4-17%
            faster on an AMD EPYC core, with 3-7x fewer page faults and 1-6% more peak RSS
            (benchmarks/results/allocator_ab_amd_epyc_avx2.md). A no-op where the C library is
            not glibc.
        inference_dtype: precision of the FCNs in ``select_action``: "float32" (default),
            "bfloat16" or "auto" (bfloat16 where the hardware has it natively, else float32).
            bfloat16 (autocast; the correlations stay float32) is 2-3x faster on CUDA and on
            CPUs with AMX or AVX512-BF16, and about 15x slower than float32 on CPUs without
            them, so there "bfloat16" warns once, naming the CPU capability, and runs
            float32 (``policy.precision``). Its argmax can differ from float32's by a pixel
            or a bin. Training is unaffected. LeRobot's ``--policy.use_amp=true`` (an
            autocast around training and the eval loop; bfloat16 on CPU) gets the same
            fallback on a CPU without native bfloat16.
        test_time_rotations: number K of scene rotations ``select_action`` averages over [-]
            (test-time augmentation; not in the paper). 1 (default) = the paper's single view.
            With K > 1 the input is also rotated about the image centre by k * 360 / K deg
            (k = 1..K-1); each view's pick probabilities, and then its place probabilities
            for the chosen pick, are rotated back and averaged over the views that see a
            pixel, and the argmaxes are taken from the averages. The place bins need no
            shift: the picked object and its target turn together. Costs K forward passes
            per action; training ignores it. Override at evaluation with
            ``lerobot-eval --policy.path=... --policy.test_time_rotations=6``.

    SE(3) place head (the paper's hybrid 6DoF model, appendix "SE(3) Transporter Networks")
        place_head: "se2" (default: the SE(2) model, x, y, yaw; place z read from the height
            map) or "se3": the SE(2) transport gives the place pixel and bin as before, and
            a regression key/query pair with ``se3_channels`` outputs gives three
            cross-correlations over channel slices of se3_channels/3 (z 0:8, roll 8:16,
            pitch 16:24), read in a window around the SE(2) place (the label in training,
            the argmax at inference) and mapped value by value through one MLP per DoF.
            The place pose gets z [m, absolute world height] and a tilt (roll, pitch [rad],
            in ``se3_tilt_frame``) of the rotation relative to a pick at identity orientation
            (``se3_labels.se3_labels``).
        se3_tilt_frame: how the place rotation R is split into the yaw (the bin) and the
            regressed roll / pitch. "world" (default): swing-twist about world z,
            ``R = S Rz(yaw)``, S the rotation by the vector (roll, pitch, 0) [rad] in world
            axes -- the tilt of the target alone, which the place features can see. "yaw":
            the original code's Euler split ``R = Rz(yaw) Ry(pitch) Rx(roll)``, whose roll and
            pitch are in the place-yaw frame and so also depend on the object's yaw at the
            pick, which the rotated query crop hides (docs/notes/se3_placing.md).
        se3_separate_networks: True (default): the regression has its own key / query FCNs with
            se3_channels outputs, beside the SE(2) transport's transport_channels ones, as in
            the paper's evaluated model ("both the classification loss and the regression loss
            benefit from using separate networks") and the original code's rpz_model; its query
            runs only on the 2 * se3_rotation_window + 1 crops of the window. False: one
            key / query pair with se3_channels outputs serves both (the logits from channels
            0:transport_channels), cheaper, but the regression's small gradients then share
            every feature with the cross-entropy.
        se3_channels: output channels of the (regression) key and query FCNs with place_head="se3" [-]
            (24 in the paper); a multiple of 3, >= transport_channels. With backbone="equivariant",
            se3_channels // group_order regular fields, which must be a multiple of 3.
        se3_window: side of the square pixel window of regression values around the place
            pixel [px] (7 in the paper); odd. Training applies the loss to every value in the
            window; inference averages the MLP outputs over it.
        se3_rotation_window: half-width of the rotation-bin window [bins] (+-1 in the paper).
        se3_mlp_width: width of the two hidden layers of each per-DoF MLP [-] (32).
        se3_values: what each DoF's MLP reads at a window position. "summed" (default, the
            paper's evaluated model): the one value of the cross-correlation over the DoF's
            se3_channels/3 channels. "per_channel": the se3_channels/3 values of the
            channels correlated one by one (a depthwise correlation), into an MLP with that
            many inputs -- one of the variants the paper's appendix reports working.
        se3_loss_weight: weight of each Huber loss (z, roll, pitch) added to the SE(2)
            cross-entropy [-] (10 in the original code).
        se3_huber_delta: Huber threshold, in the label's unit (m for z, rad for roll/pitch) [-]
            (1.0, the Keras default).
        se3_lr: Adam learning rate of the parameters only the regression uses (the per-DoF
            MLPs and, with se3_separate_networks, its key / query FCNs) [-]; None (default):
            ``lr``. The regression learns tilt at 1e-4 while the SE(2) transport learns faster
            at 3e-4 on short schedules (docs/benchmarks/sample_efficiency.md), so e.g. lr=3e-4, se3_lr=1e-4.

    Training
        augment: random SE(2) augmentation of image and labels inside ``forward`` (Ravens
            ``perturb``: rotation ~ N(0, aug_rotation_std_deg^2), translation ~
            N(0, (min(H, W) / 6)^2) px per axis, nearest neighbour, zero border).
        aug_rotation_std_deg: standard deviation of the augmentation rotation [deg] (60, the
            paper's). Angles wrap, so 180 is close to uniform over all orientations (beyond the
            paper: a demo's scene is then seen at every orientation the test scenes take).
        activation_checkpointing: keep only each FCN's input for the backward and recompute
            its forward there, in chunks of at most 320 x 320 pixels (one pick input, one key
            input or 25 query crops), so the stored activations no longer grow with the batch
            and the 36 crops [-]. Same numbers; about a third more convolution time. False
            (default): everything is stored, fastest (benchmarks/policy_speed.py shows both).
            The resident set is then mostly freed memory glibc keeps; torch's
            ``THP_MEM_ALLOC_ENABLE=1`` in the environment lowers it (docs/benchmarks/policy_speed.md).
        lr: Adam learning rate [-] (paper 1e-4).
        adam_eps: Adam epsilon [-] (1e-7, TensorFlow's default used by Ravens).
        adam_fused: run Adam as torch's fused kernel (one pass over all parameters) where the
            parameters' device has it (CPU, CUDA) [-]. True (default) gives the same update as
            the per-parameter loop, about 3x faster at paper size on CPU.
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
    attention_padding: str = "square"
    transport_query: str = "crops"
    backbone: str = "resnet"
    group_order: int = 4
    flush_denormal: bool = True
    keep_freed_memory: bool = True
    inference_dtype: str = "float32"
    test_time_rotations: int = 1

    # SE(3) place head
    place_head: str = "se2"
    se3_channels: int = 24
    se3_tilt_frame: str = "world"
    se3_separate_networks: bool = True
    se3_window: int = 7
    se3_rotation_window: int = 1
    se3_mlp_width: int = 32
    se3_values: str = "summed"
    se3_loss_weight: float = 10.0
    se3_huber_delta: float = 1.0
    se3_lr: float | None = None

    # training
    augment: bool = True
    aug_rotation_std_deg: float = 60.0
    activation_checkpointing: bool = False
    lr: float = 1e-4
    adam_eps: float = 1e-7
    adam_fused: bool = True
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
        self.check_map_fields(multiple_of=8, why="ResNet43_8s works at 1/8 resolution")
        if self.correlation not in ("fft", "grouped", "reference"):
            raise ValueError(f"correlation: expected 'fft', 'grouped' or 'reference', got {self.correlation!r}")
        if self.attention_padding not in ("square", "none"):
            raise ValueError(f"attention_padding: expected 'square' (the paper's) or 'none', got {self.attention_padding!r}")
        if self.transport_query not in ("crops", "features"):
            raise ValueError(f"transport_query: expected 'crops' (the paper's) or 'features', got {self.transport_query!r}")
        if self.backbone not in ("resnet", "equivariant"):
            raise ValueError(f"backbone: expected 'resnet' (the paper's) or 'equivariant', got {self.backbone!r}")
        if isinstance(self.group_order, bool) or self.group_order not in (1, 2, 4):
            raise ValueError(f"group_order: expected 1, 2 or 4 (C_N rotations exact on the pixel grid), "
                             f"got {self.group_order!r}")
        if self.backbone == "equivariant":
            if self.n_rotations % self.group_order:
                raise ValueError(f"group_order: n_rotations ({self.n_rotations}) must be a multiple of "
                                 f"group_order ({self.group_order}) with backbone='equivariant'")
            if self.place_head == "se3":
                fields = self.se3_channels // self.group_order
                if self.se3_channels % self.group_order or fields % 3:
                    raise ValueError(f"se3_channels: with backbone='equivariant' expected group_order "
                                     f"({self.group_order}) x a multiple of 3 regular fields (e.g. 24), "
                                     f"got {self.se3_channels}")
                if not self.se3_separate_networks:
                    raise ValueError("se3_separate_networks: backbone='equivariant' supports True only (the "
                                     "regression's own key / query pair, the paper's evaluated model)")
                if self.se3_values != "summed":
                    raise ValueError(f"se3_values: backbone='equivariant' supports 'summed' only, "
                                     f"got {self.se3_values!r}")
                if self.se3_tilt_frame != "world":
                    raise ValueError(f"se3_tilt_frame: backbone='equivariant' supports 'world' only (a tilt "
                                     f"vector that turns with the scene), got {self.se3_tilt_frame!r}")
            if self.transport_query != "crops":
                raise ValueError("transport_query: applies to backbone='resnet' only (the equivariant backbone "
                                 f"always runs its query once per pick), got {self.transport_query!r}")
        if self.inference_dtype not in ("float32", "bfloat16", "auto"):
            raise ValueError(f"inference_dtype: expected 'float32', 'bfloat16' or 'auto', got {self.inference_dtype!r}")
        if isinstance(self.test_time_rotations, bool) or not isinstance(self.test_time_rotations, int) \
                or self.test_time_rotations < 1:
            raise ValueError(f"test_time_rotations: expected an integer >= 1 (1 = no test-time rotations), "
                             f"got {self.test_time_rotations!r}")
        if not self.aug_rotation_std_deg >= 0:
            raise ValueError(f"aug_rotation_std_deg: expected a standard deviation >= 0 deg, "
                             f"got {self.aug_rotation_std_deg}")
        if self.crop_size <= 0 or self.crop_size % 8:
            raise ValueError(f"crop_size: expected a positive multiple of 8 px, got {self.crop_size}")
        if self.n_rotations < 1:
            raise ValueError(f"n_rotations: expected >= 1, got {self.n_rotations}")
        if self.place_head not in ("se2", "se3"):
            raise ValueError(f"place_head: expected 'se2' or 'se3', got {self.place_head!r}")
        if self.se3_tilt_frame not in ("world", "yaw"):
            raise ValueError(f"se3_tilt_frame: expected 'world' or 'yaw', got {self.se3_tilt_frame!r}")
        if self.se3_channels < self.transport_channels or self.se3_channels % 3:
            raise ValueError(f"se3_channels: expected a multiple of 3 >= transport_channels "
                             f"({self.transport_channels}), got {self.se3_channels}")
        if self.se3_values not in ("summed", "per_channel"):
            raise ValueError(f"se3_values: expected 'summed' or 'per_channel', got {self.se3_values!r}")
        if self.se3_lr is not None and not self.se3_lr > 0:
            raise ValueError(f"se3_lr: expected a positive learning rate or None, got {self.se3_lr}")
        if self.se3_window < 1 or self.se3_window % 2 == 0:
            raise ValueError(f"se3_window: expected a positive odd number of px, got {self.se3_window}")
        if self.se3_rotation_window < 0 or 2 * self.se3_rotation_window + 1 > self.n_rotations:
            raise ValueError(f"se3_rotation_window: expected 0 <= bins and 2*bins+1 <= n_rotations "
                             f"({self.n_rotations}), got {self.se3_rotation_window}")
        if self.width_divisor < 1:
            raise ValueError(f"width_divisor: expected >= 1, got {self.width_divisor}")

    # ---- derived -------------------------------------------------------------------

    # image_shape, bounds_array: MapPolicyConfig (validate_features is this policy's own, below)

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

    # observation/action/reward delta indices, optimizer and scheduler presets: SingleStepAdamPolicyConfig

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
