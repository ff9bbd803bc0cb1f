"""The paper's baselines as LeRobot policies. Never imports a simulator.

* ``gt_state_mlp`` (``GtStateMlpConfig``): the GT-State MLP, 2-step and 3-step SE(3) GT-State
  MLPs (``steps`` 1, 2, 3) on ``observation.environment_state``.
* ``conv_mlp`` (``ConvMlpConfig``): ConvMLP, three convolutional layers, a spatial soft-argmax
  and the same mixture-density MLP, on the Transporter's colour and height maps.
* ``form2fit`` (``Form2FitConfig``): Form2Fit, pick and place FCNs and a matching FCN of dense
  descriptors over turned scenes, on the same maps.

The configurations register their types on import; the policy classes and processors load
lazily (``from lerobot_transporter.baselines import GtStateMlpPolicy``). docs/baselines.md.
"""

from .configuration_conv_mlp import ConvMlpConfig
from .configuration_form2fit import Form2FitConfig
from .configuration_gt_state_mlp import GtStateMlpConfig

_LAZY = {
    "GtStateMlpPolicy": ("modeling_gt_state_mlp", "GtStateMlpPolicy"),
    "make_gt_state_mlp_pre_post_processors": ("processor_gt_state_mlp", "make_gt_state_mlp_pre_post_processors"),
    "ConvMlpPolicy": ("modeling_conv_mlp", "ConvMlpPolicy"),
    "make_conv_mlp_pre_post_processors": ("processor_conv_mlp", "make_conv_mlp_pre_post_processors"),
    "Form2FitPolicy": ("modeling_form2fit", "Form2FitPolicy"),
    "make_form2fit_pre_post_processors": ("processor_form2fit", "make_form2fit_pre_post_processors"),
}

__all__ = ["ConvMlpConfig", "Form2FitConfig", "GtStateMlpConfig", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(f"{__name__}.{module}"), attr)
    raise AttributeError(name)
