"""Training and evaluation recipes: one fixed set of settings applied unchanged to every task.

A recipe is what the Ravens table (``benchmarks/ravens_table.py``) trains each task x demo-count
cell with, and what ``configs/cpu/ravens_<task>.json`` hold (``scripts/make_configs.py``), so that
``lerobot-train --config_path=configs/cpu/ravens_kitting.json`` trains the model the table scores.
Pure Python (no torch, no pybullet).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace


@dataclass(frozen=True)
class Recipe:
    """One training and evaluation recipe."""

    name: str
    # --- training (lerobot-train) ---
    steps: int  # training steps
    eval_steps: tuple[int, ...]  # checkpoints scored on the validation episodes (saved every gcd of them)
    batch_size: int
    width_divisor: int  # the policy's width_divisor: 1 = the paper's network widths
    lr: float  # Adam learning rate
    aug_rotation_std_deg: float  # the policy's training-augmentation rotation std [deg]
    # --- observations (ravens-record and the env) ---
    heightmap_source: str  # "orthographic" (rendered) or "cameras" (fused from the three RGB-D cameras)
    # --- model (the policy's backbone; docs/equivariant.md) ---
    backbone: str = "resnet"  # "resnet": the paper's ResNet43_8s FCNs; "equivariant": C_N group CNNs
    group_order: int = 4  # N of C_N for backbone="equivariant" (ignored by "resnet")
    # --- evaluation (lerobot-eval) ---
    val_episodes: int = 20  # validation seeds 5000+ choose the checkpoint
    test_episodes: int = 100  # test seeds 1000+ score it
    # --- bookkeeping ---
    run_tag: str = ""  # run-directory suffix (sample_efficiency.py --tag): recipes that differ only in
    #                    width would otherwise share a run directory (and refuse each other's runs)
    description: str = ""

    def __post_init__(self):
        if not self.eval_steps or max(self.eval_steps) > self.steps or min(self.eval_steps) < 1:
            raise ValueError(f"Recipe {self.name}: eval_steps must be in 1..steps={self.steps}, got {self.eval_steps}")
        if self.heightmap_source not in ("orthographic", "cameras"):
            raise ValueError(f"Recipe {self.name}: heightmap_source must be 'orthographic' or 'cameras', "
                             f"got {self.heightmap_source!r}")
        if self.backbone not in ("resnet", "equivariant"):
            raise ValueError(f"Recipe {self.name}: backbone must be 'resnet' or 'equivariant', got {self.backbone!r}")
        if self.group_order not in (1, 2, 4):
            raise ValueError(f"Recipe {self.name}: group_order must be 1, 2 or 4, got {self.group_order!r}")

    @property
    def save_every(self) -> int:
        import math

        return math.gcd(*self.eval_steps)

    def as_json(self) -> dict:
        """The recipe's fields as JSON values (tuples as lists), as results files store them."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def train_overrides(self) -> dict:
        """The recipe as lerobot-train config fields (dotted names, as on its command line); the
        backbone fields only where they differ from the paper model's."""
        fields = {"steps": self.steps, "batch_size": self.batch_size, "save_freq": self.save_every,
                  "policy.width_divisor": self.width_divisor, "policy.lr": self.lr,
                  "policy.aug_rotation_std_deg": self.aug_rotation_std_deg,
                  "env.heightmap_source": self.heightmap_source}  # fmt: skip
        if self.backbone != "resnet":
            fields.update({"policy.backbone": self.backbone, "policy.group_order": self.group_order})
        return fields


def equivariant_twin(plain: Recipe, description: str) -> Recipe:
    """``plain`` with the rotation-equivariant backbone (C_4 group CNNs, docs/equivariant.md) and
    nothing else changed but its name (``<plain>-equi``) and ``description``: the side-by-side
    rows of the equivariant model against the paper model's under the same budget."""
    return replace(plain, name=f"{plain.name}-equi", backbone="equivariant", group_order=4, description=description)


# Chosen on validation seeds of block-insertion, place-red-in-green and align-box-corner
# (docs/benchmarks/sample_efficiency.md): 2000 steps beat 500-1000 on align-box-corner at 10
# demos, and a near-uniform rotation augmentation (std 180 deg) lifted block-insertion from
# 1 demo from 85 to 97. Roughly an hour of training per cell on one core of a 2-core CPU.
_CPU_V1 = Recipe(
    name="cpu-v1", steps=2000, eval_steps=(1000, 2000), batch_size=2, width_divisor=8, lr=3e-4,
    aug_rotation_std_deg=180.0, heightmap_source="orthographic",
    description="cpu-v2 at 1/8 width, the table's recipe until 2026-12-22: 1/8-width networks, 2000 steps "
                "at batch 2, Adam lr 3e-4, rotation augmentation std 180 deg, orthographic heightmaps; "
                "checkpoints 1000 and 2000 validated on 20 episodes (seeds 5000+), the best tested on 100 "
                "(seeds 1000+)")
# cpu-v1 at 1/4 width, the table's recipe since 2026-12-22 (TABLE_RECIPE). On towers-of-hanoi
# from 10 demos the 1/8-width cpu-v1 plateaued at 14.3 while 1/4 width validated 91.4 at step
# 2000 (docs/notes/multi_step_failures.md); a step costs about 1.6x cpu-v1's, 1-2 hours per cell.
_CPU_V2 = Recipe(
    name="cpu-v2", steps=2000, eval_steps=(1000, 2000), batch_size=2, width_divisor=4, lr=3e-4,
    aug_rotation_std_deg=180.0, heightmap_source="orthographic", run_tag="w4",
    description="1/4-width networks, 2000 steps at batch 2, Adam lr 3e-4, rotation augmentation std 180 deg, "
                "orthographic heightmaps; checkpoints 1000 and 2000 validated on 20 episodes (seeds 5000+), the "
                "best tested on 100 (seeds 1000+)")

RECIPES = {
    "cpu-v1": _CPU_V1,
    "cpu-v1-equi": equivariant_twin(
        _CPU_V1, description="cpu-v1 with backbone=equivariant (C_4 group CNNs, the query run once per pick): "
                             "1/8-width networks, 2000 steps at batch 2, Adam lr 3e-4, rotation augmentation std 180 "
                             "deg, orthographic heightmaps; checkpoints 1000 and 2000 validated on 20 episodes (seeds "
                             "5000+), the best tested on 100 (seeds 1000+)"),
    "cpu-v2": _CPU_V2,
    # the equivariant issue's rows against the table's own cells
    "cpu-v2-equi": equivariant_twin(
        _CPU_V2, description="cpu-v2 with backbone=equivariant (C_4 group CNNs, the query run once per pick): "
                             "1/4-width networks, 2000 steps at batch 2, Adam lr 3e-4, rotation augmentation std 180 "
                             "deg, orthographic heightmaps; checkpoints 1000 and 2000 validated on 20 episodes (seeds "
                             "5000+), the best tested on 100 (seeds 1000+)"),
    # The paper's protocol (Ravens' train.py: 40k steps at batch 1, lr 1e-4, full-size networks).
    "paper": Recipe(
        name="paper", steps=40000, eval_steps=(1000, 2000, 5000, 10000, 20000, 40000), batch_size=1,
        width_divisor=1, lr=1e-4, aug_rotation_std_deg=60.0, heightmap_source="cameras",
        description="the paper's: full-size networks, 40k steps at batch 1, Adam lr 1e-4, rotation augmentation "
                    "std 60 deg, camera heightmaps; checkpoints 1k-40k validated on 20 episodes, the best tested on 100"),
}  # fmt: skip


#: The Ravens table's recipe: the one every task's cells are run under, the README's table, the
#: ``configs/cpu/`` configs and the Transporter rows of the baseline comparison. cpu-v2 replaced
#: cpu-v1 on 2026-12-22 after the checks in docs/notes/cpu_recipe.md ("The decision").
TABLE_RECIPE = "cpu-v2"
_TABLE = RECIPES[TABLE_RECIPE]


@dataclass(frozen=True)
class BaselineRecipe:
    """One training and evaluation recipe of a baseline policy (``benchmarks/baselines_table.py``):
    the policy type and its fields, the schedule, and the checkpoints validated, applied unchanged
    to every task of the comparison."""

    name: str
    method: str  # the paper's name of the method, e.g. "GT-State MLP"
    policy_type: str  # LeRobot policy type (--policy.type)
    policy: tuple[tuple[str, object], ...]  # policy fields (--policy.<field>=<value>), beyond the type's defaults
    steps: int
    eval_steps: tuple[int, ...]
    batch_size: int
    include_state: bool = False  # the policy reads observation.environment_state (ravens-record --include-state)
    heightmap_source: str = "orthographic"
    val_episodes: int = 20
    test_episodes: int = 100
    superseded_by: str = ""  # a newer recipe of the same method: this one's cells stay in the results
    #                          file and its run list, and leave the comparison to the newer recipe's
    description: str = ""

    def __post_init__(self):
        if not self.eval_steps or max(self.eval_steps) > self.steps or min(self.eval_steps) < 1:
            raise ValueError(f"BaselineRecipe {self.name}: eval_steps must be in 1..steps={self.steps}, "
                             f"got {self.eval_steps}")
        if self.heightmap_source not in ("orthographic", "cameras"):
            raise ValueError(f"BaselineRecipe {self.name}: heightmap_source must be 'orthographic' or 'cameras', "
                             f"got {self.heightmap_source!r}")
        if self.batch_size < 1:
            raise ValueError(f"BaselineRecipe {self.name}: batch_size must be >= 1, got {self.batch_size}")

    @property
    def save_every(self) -> int:
        import math

        return math.gcd(*self.eval_steps)

    def check_supersession(self, recipes: dict) -> None:
        """``superseded_by`` names a recipe of ``recipes`` of the same method that is not itself superseded."""
        if not self.superseded_by:
            return
        newer = recipes.get(self.superseded_by)
        if newer is None or newer.method != self.method or newer.superseded_by:
            raise ValueError(f"BaselineRecipe {self.name}: superseded_by must name a current recipe of the same "
                             f"method ({self.method!r}), got {self.superseded_by!r}")

    def as_json(self) -> dict:
        """The recipe's fields as JSON values (tuples as lists, the policy fields as a dict, as a
        saved ``train_config.json`` holds them)."""
        out = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        out["policy"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.policy}
        return out

    def policy_flags(self) -> list[str]:
        """``--policy.type`` and the recipe's policy fields as lerobot-train flags."""
        def text(v):
            if isinstance(v, tuple):
                return "[" + ",".join(map(text, v)) + "]"
            return "null" if v is None else str(v).lower() if isinstance(v, bool) else str(v)

        return [f"--policy.type={self.policy_type}", *(f"--policy.{k}={text(v)}" for k, v in self.policy)]


_CPU_EVAL = "checkpoints validated on 20 episodes (seeds 5000+), the best tested on 100 (seeds 1000+)"

BASELINE_RECIPES = {
    # The paper's GT-State MLPs (appendix "Additional Baseline Details"): MLP 128-128, dropout 0.1,
    # 26 Gaussians, Adam 2e-4, batch 128, 40k steps: the paper's schedule, 4-27 minutes of one
    # core here (1-100 demos). At 5000 steps (the first recipes, below) the place yaw was not fitted even on
    # the training frames (docs/baselines.md, "At the paper's 40,000 steps the yaw is fitted").
    "gt-state-mlp": BaselineRecipe(
        name="gt-state-mlp", method="GT-State MLP", policy_type="gt_state_mlp", policy=(("steps", 1),),
        steps=40000, eval_steps=(20000, 40000), batch_size=128, include_state=True,
        description=f"the paper's GT-State MLP at the paper's schedule, 40k steps at batch 128, Adam 2e-4; {_CPU_EVAL}"),
    "gt-state-mlp-2step": BaselineRecipe(
        name="gt-state-mlp-2step", method="GT-State MLP 2-Step", policy_type="gt_state_mlp",
        policy=(("steps", 2),), steps=40000, eval_steps=(20000, 40000), batch_size=128, include_state=True,
        description=f"the paper's 2-step GT-State MLP at the paper's schedule, 40k steps at batch 128, Adam 2e-4; "
                    f"{_CPU_EVAL}"),
    # The 3-step SE(3) GT-State MLP of the paper's 6DoF table: full object poses in, a third MLP
    # for the place's z, roll and pitch; the same schedule.
    "gt-state-mlp-3step": BaselineRecipe(
        name="gt-state-mlp-3step", method="GT-State MLP 3-Step SE(3)", policy_type="gt_state_mlp",
        policy=(("steps", 3),), steps=40000, eval_steps=(20000, 40000), batch_size=128, include_state=True,
        description=f"the paper's 3-step SE(3) GT-State MLP at the paper's schedule, 40k steps at batch 128, "
                    f"Adam 2e-4; {_CPU_EVAL}"),
    "gt-state-mlp-cpu": BaselineRecipe(
        name="gt-state-mlp-cpu", method="GT-State MLP", policy_type="gt_state_mlp", policy=(("steps", 1),),
        steps=5000, eval_steps=(2500, 5000), batch_size=128, include_state=True, superseded_by="gt-state-mlp",
        description=f"the paper's GT-State MLP, 5000 steps at batch 128 (the paper: 40k), Adam 2e-4; {_CPU_EVAL}"),
    "gt-state-mlp-2step-cpu": BaselineRecipe(
        name="gt-state-mlp-2step-cpu", method="GT-State MLP 2-Step", policy_type="gt_state_mlp",
        policy=(("steps", 2),), steps=5000, eval_steps=(2500, 5000), batch_size=128, include_state=True,
        superseded_by="gt-state-mlp-2step",
        description=f"the paper's 2-step GT-State MLP, 5000 steps at batch 128 (the paper: 40k), Adam 2e-4; {_CPU_EVAL}"),
    # ConvMLP: the paper trains 20k steps at batch 4, Adam 2e-4. Its two 5x5 layers of 64
    # channels on the 160 x 80 map make a batch-4 step about 1.8 s on one AMD EPYC core, so the
    # CPU recipe stops at 2000 steps (about an hour, a cpu-v1 Transporter cell's cost).
    "conv-mlp-cpu": BaselineRecipe(
        name="conv-mlp-cpu", method="Conv. MLP", policy_type="conv_mlp", policy=(),
        steps=2000, eval_steps=(1000, 2000), batch_size=4,
        description=f"ConvMLP from scratch, 2000 steps at batch 4 (the paper: 20k), Adam 2e-4; {_CPU_EVAL}"),
    # Form2Fit at the Transporter's CPU width (the table recipe's): ResNet43_8s FCNs, 2000 steps.
    "form2fit-cpu": BaselineRecipe(
        name="form2fit-cpu", method="Form2Fit", policy_type="form2fit",
        policy=(("width_divisor", _TABLE.width_divisor),), steps=2000, eval_steps=(1000, 2000), batch_size=2,
        description=f"Form2Fit with 1/{_TABLE.width_divisor}-width ResNet43_8s FCNs (as "
                    f"{TABLE_RECIPE}), 2000 steps at batch 2, lr 1e-4 / 1e-5 (matching); {_CPU_EVAL}"),
    # LeRobot's own ACT (Zhao et al. 2023), the policy a LeRobot user would reach for, sized for
    # this CPU: the ResNet-18 backbone from scratch (torchvision's ImageNet weights need a
    # download), a 256-wide transformer with 2 encoder layers and no VAE, one action per
    # inference (a Ravens step is a whole pick-and-place, so there is nothing to chunk), lr 1e-4.
    "act-cpu": BaselineRecipe(
        name="act-cpu", method="ACT (LeRobot)", policy_type="act",
        policy=(("chunk_size", 1), ("n_action_steps", 1), ("pretrained_backbone_weights", None), ("use_vae", False),
                ("dim_model", 256), ("dim_feedforward", 1024), ("n_encoder_layers", 2), ("optimizer_lr", 1e-4),
                ("optimizer_lr_backbone", 1e-4), ("push_to_hub", False)),
        steps=2000, eval_steps=(1000, 2000), batch_size=8,
        description=f"LeRobot's ACT on the top-down colour image and the tool pose: ResNet-18 from scratch, "
                    f"transformer width 256, 2 encoder layers, no VAE, chunk size 1, 2000 steps at batch 8, "
                    f"Adam lr 1e-4; {_CPU_EVAL}"),
    # LeRobot's own Diffusion Policy (Chi et al. 2023) on the same inputs as ACT, sized the same way:
    # one observation and one executed action per inference, the shortest horizon its two-stage
    # 1-D U-Net takes (4: the actions after the episode's last are padding, masked out of the
    # loss), only the final observation (no action taken from it) left out of the samples, the
    # whole image (no crop, LeRobot's default, kept explicit: a random crop would move the
    # workspace under absolute pick and place coordinates), the ResNet-18 from scratch (LeRobot's
    # default is ImageNet weights, a download) with group norm in place of batch norm, as in the
    # Diffusion Policy paper's ResNet-18; DDPM with 100 steps, Adam lr 1e-4 with
    # a cosine schedule (LeRobot's defaults), 2000 steps at batch 8.
    "diffusion-cpu": BaselineRecipe(
        name="diffusion-cpu", method="Diffusion Policy (LeRobot)", policy_type="diffusion",
        policy=(("n_obs_steps", 1), ("horizon", 4), ("n_action_steps", 1), ("drop_n_last_frames", 1),
                ("down_dims", (256, 512)), ("crop_shape", None), ("do_mask_loss_for_padding", True),
                ("pretrained_backbone_weights", None), ("use_group_norm", True), ("push_to_hub", False)),
        steps=2000, eval_steps=(1000, 2000), batch_size=8,
        description=f"LeRobot's Diffusion Policy on the top-down colour image and the tool pose: ResNet-18 from "
                    f"scratch with group norm, one observation and one action per inference, horizon 4, U-Net widths 256-512, "
                    f"DDPM 100 steps, 2000 steps at batch 8, Adam lr 1e-4; {_CPU_EVAL}"),
    # The Transporter under the same runner, so its 2DoF rows (deterministic demos) sit beside the
    # baselines': the table recipe's settings exactly (its other rows come from the Ravens table).
    f"transporter-{TABLE_RECIPE}": BaselineRecipe(
        name=f"transporter-{TABLE_RECIPE}", method="Transporter", policy_type="transporter",
        policy=(("width_divisor", _TABLE.width_divisor), ("lr", _TABLE.lr),
                ("aug_rotation_std_deg", _TABLE.aug_rotation_std_deg)),
        steps=_TABLE.steps, eval_steps=_TABLE.eval_steps, batch_size=_TABLE.batch_size,
        description=f"the Transporter under recipe {TABLE_RECIPE} (1/{_TABLE.width_divisor} width, {_TABLE.steps} "
                    f"steps at batch {_TABLE.batch_size}, lr {_TABLE.lr:g}, rotation augmentation std "
                    f"{_TABLE.aug_rotation_std_deg:g} deg); {_CPU_EVAL}"),
}  # fmt: skip

for _r in BASELINE_RECIPES.values():
    _r.check_supersession(BASELINE_RECIPES)
del _r
