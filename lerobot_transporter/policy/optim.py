"""``TransporterAdamConfig``: LeRobot's Adam (optimizer type ``transporter_adam``) with torch's
fused kernel.

LeRobot's ``AdamConfig`` builds ``torch.optim.Adam`` with its per-parameter loop (on CPU torch
picks neither the foreach nor the fused path by itself): about 10 separate kernels for each of
the paper model's 342 tensors every step. The fused kernel does the same update in one pass
(same numbers; 136 -> 40 ms a step at paper size, one CPU thread).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from lerobot.optim.optimizers import AdamConfig, OptimizerConfig

#: Device types whose parameters torch's fused Adam supports.
FUSED_DEVICES = ("cpu", "cuda")


def _devices(params) -> set[str]:
    params = list(params)
    tensors = [t for g in params for t in (g["params"] if isinstance(g, dict) else [g])]
    return {t.device.type for t in tensors}


@OptimizerConfig.register_subclass("transporter_adam")
@dataclass
class TransporterAdamConfig(AdamConfig):
    """``AdamConfig`` plus ``fused``: run torch's fused Adam when every parameter lives on a
    device that has it (``FUSED_DEVICES``); elsewhere (e.g. MPS) the per-parameter loop."""

    fused: bool = True

    def build(self, params) -> torch.optim.Optimizer:
        params = list(params)
        kwargs = asdict(self)
        kwargs.pop("grad_clip_norm")
        fused = kwargs.pop("fused") and _devices(params) <= set(FUSED_DEVICES)
        return torch.optim.Adam(params, **kwargs, fused=fused or None)


class SingleStepAdamPolicyConfig:
    """The part of LeRobot's ``PreTrainedConfig`` contract shared by this project's policies (the
    Transporter and the GT-State baselines): one observation frame in, one action out (no delta
    indices), the fused Adam above from the config's ``lr``, ``adam_eps``, ``grad_clip_norm`` and
    ``adam_fused`` fields, no scheduler. A mixin placed before ``PreTrainedConfig`` in the bases."""

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> TransporterAdamConfig:
        return TransporterAdamConfig(lr=self.lr, eps=self.adam_eps, grad_clip_norm=self.grad_clip_norm,
                                     fused=self.adam_fused)

    def get_scheduler_preset(self) -> None:
        return None
