"""configs/: the committed lerobot-train configs are the ones scripts/make_configs.py writes, each
parses as LeRobot's TrainPipelineConfig, and the CPU configs hold the Ravens table's recipe."""

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("lerobot")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def make_configs():
    spec = importlib.util.spec_from_file_location("make_configs", ROOT / "scripts" / "make_configs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_configs_are_generated(make_configs):
    """Edit scripts/make_configs.py (or the recipe), then run it: the files follow."""
    made = make_configs.configs()
    on_disk = {str(p.relative_to(ROOT)) for p in (ROOT / "configs").rglob("*.json")}
    assert on_disk == set(made)
    for rel, cfg in made.items():
        assert json.loads((ROOT / rel).read_text()) == cfg, rel


def test_cpu_configs_carry_the_recipe_and_parse_as_lerobot_train_configs(make_configs):
    import draccus
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    from lerobot_transporter.recipes import RECIPES, TABLE_RECIPE

    register_third_party_plugins()
    recipe = RECIPES[TABLE_RECIPE]
    cfg = draccus.parse(TrainPipelineConfig, config_path=ROOT / "configs" / "cpu" / "ravens_kitting.json", args=[])
    assert (cfg.steps, cfg.batch_size, cfg.save_freq, cfg.env_eval_freq) == (recipe.steps, recipe.batch_size, 1000, 0)
    assert cfg.policy.width_divisor == recipe.width_divisor and cfg.policy.lr == recipe.lr
    assert cfg.policy.aug_rotation_std_deg == recipe.aug_rotation_std_deg
    assert cfg.env.task == "assembling-kits" and cfg.env.heightmap_source == "orthographic"
    paper = draccus.parse(TrainPipelineConfig, config_path=ROOT / "configs" / "ravens_kitting.json", args=[])
    assert paper.steps == 40000 and paper.policy.width_divisor == 1


def test_a_recipe_with_checkpoints_beyond_its_schedule_is_refused():
    from lerobot_transporter.recipes import Recipe

    with pytest.raises(ValueError, match="eval_steps must be in 1..steps=100"):
        Recipe(name="x", steps=100, eval_steps=(50, 200), batch_size=1, width_divisor=1, lr=1e-4,
               aug_rotation_std_deg=60.0, heightmap_source="orthographic")
    with pytest.raises(ValueError, match="heightmap_source must be"):
        Recipe(name="x", steps=100, eval_steps=(100,), batch_size=1, width_divisor=1, lr=1e-4,
               aug_rotation_std_deg=60.0, heightmap_source="top")
    with pytest.raises(ValueError, match="backbone must be 'resnet' or 'equivariant'"):
        Recipe(name="x", steps=100, eval_steps=(100,), batch_size=1, width_divisor=1, lr=1e-4,
               aug_rotation_std_deg=60.0, heightmap_source="orthographic", backbone="vit")


@pytest.mark.parametrize("plain_name", ["cpu-v1", "cpu-v2"])
def test_the_equivariant_recipes_are_the_plain_ones_with_the_equivariant_backbone(plain_name):
    """cpu-v1-equi / cpu-v2-equi differ from cpu-v1 / cpu-v2 in the backbone only, and say so to
    lerobot-train and to benchmarks/sample_efficiency.py; the plain recipes pass no backbone field
    (the paper model's default)."""
    from dataclasses import asdict

    from lerobot_transporter.recipes import RECIPES

    from _helpers import load_benchmark

    plain, equi = RECIPES[plain_name], RECIPES[f"{plain_name}-equi"]
    differ = {k for k, v in asdict(plain).items() if asdict(equi)[k] != v}
    assert differ == {"name", "description", "backbone"}
    assert "policy.backbone" not in plain.train_overrides()
    assert equi.train_overrides() == {**plain.train_overrides(), "policy.backbone": "equivariant",
                                      "policy.group_order": 4}
    rt = load_benchmark("ravens_table")
    flags = rt.sample_efficiency_flags(equi)
    i = flags.index("--backbone")
    assert flags[i:i + 4] == ["--backbone", "equivariant", "--group-order", "4"]
    assert flags[:i] + flags[i + 4:] == rt.sample_efficiency_flags(plain)
