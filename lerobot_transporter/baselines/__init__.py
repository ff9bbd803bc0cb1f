"""The paper's baselines as LeRobot policies. Never imports a simulator.

* ``gt_state_mlp`` (``GtStateMlpConfig``): the GT-State MLP, 2-step and 3-step SE(3) GT-State
  MLPs (``steps`` 1, 2, 3) on ``observation.environment_state``.

The configuration registers the type on import; the policy class and processors load lazily
(``from lerobot_transporter.baselines import GtStateMlpPolicy``). docs/baselines.md.
"""

from .configuration_gt_state_mlp import GtStateMlpConfig

__all__ = ["GtStateMlpConfig", "GtStateMlpPolicy", "make_gt_state_mlp_pre_post_processors"]


def __getattr__(name: str):
    if name == "GtStateMlpPolicy":
        from .modeling_gt_state_mlp import GtStateMlpPolicy

        return GtStateMlpPolicy
    if name == "make_gt_state_mlp_pre_post_processors":
        from .processor_gt_state_mlp import make_gt_state_mlp_pre_post_processors

        return make_gt_state_mlp_pre_post_processors
    raise AttributeError(name)
