"""``GtStateMlpPolicy``: the GT-State MLP baselines (Zeng et al. 2020) as a LeRobot policy.

An MLP (``mdn.MdnMlp``) on the ground-truth state vector (``state_labels.object_features``)
regresses the pick and place poses as a mixture density; with ``steps`` 2 or 3 the poses are
regressed by a chain of MLPs, each fed the state and the targets of the MLPs before it (teacher
forcing in training, their own predictions at inference). The MLPs' parameters are disjoint,
so one Adam on the summed losses equals the public code's one optimiser per MLP.

``forward`` drops frames flagged ``next.done`` (no action was taken from them), applies the
random SE(2) augmentation to state and targets together, and returns the mean summed negative
log-likelihood. ``select_action`` returns the 14-number action of ``schema``: pick at the
identity orientation, place orientation relative to it. No simulator is imported here.
"""

from __future__ import annotations

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from ..policy.map_inputs import action_from_batch, executed_frames
from . import state_labels as sl
from .configuration_gt_state_mlp import MISSING_STATE_HINT, GtStateMlpConfig
from .mdn import MdnMlp, mdn_mode, mdn_nll, mdn_sample


def task_from_dataset_meta(dataset_meta) -> str | None:
    """The Ravens task of a dataset whose frames carry one task's description, else None."""
    from ..envs.tasks import TASKS

    tasks = getattr(dataset_meta, "tasks", None)
    if tasks is None:
        return None
    names = [str(t) for t in getattr(tasks, "index", tasks)]
    by_description = {cls.description: name for name, cls in TASKS.items()}
    found = {by_description[n] for n in names if n in by_description}
    return found.pop() if len(found) == 1 else None


class GtStateMlpPolicy(PreTrainedPolicy):
    config_class = GtStateMlpConfig
    name = "gt_state_mlp"

    def __init__(self, config: GtStateMlpConfig, dataset_meta=None, **kwargs):  # dataset_stats ignored
        super().__init__(config)
        if config.task is None and dataset_meta is not None:
            config.task = task_from_dataset_meta(dataset_meta)
        config.validate_features()
        self.config = config
        n = config.max_objects
        per_object = sl.POSE_FEATURES[config.pose_features] + 3 * config.sizes_used + 3 * config.colors_used
        d_in = n * per_object
        nets = []
        for targets in config.step_targets:
            nets.append(MdnMlp(d_in, len(targets), config.hidden_dims, config.dropout, config.sinusoid,
                               config.num_gaussians, config.temperature))
            d_in += len(targets)
        self.nets = nn.ModuleList(nets)

    # ---- LeRobot contract --------------------------------------------------------------

    def get_optim_params(self):
        return self.parameters()

    def reset(self) -> None:
        """Nothing to reset: the policy is stateless (one action per observation)."""

    # ---- inputs --------------------------------------------------------------------------

    def state(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, 14 N) float32 state from the batch; raises naming the feature and the layout."""
        cfg = self.config
        if cfg.state_key not in batch:
            raise KeyError(f"gt_state_mlp: the batch has no '{cfg.state_key}' (keys: {sorted(batch)}); "
                           f"to add it, {MISSING_STATE_HINT}")
        state = torch.as_tensor(batch[cfg.state_key])
        if state.ndim == 1:
            state = state.unsqueeze(0)
        if state.ndim != 2 or state.shape[1] != cfg.state_dim:
            raise ValueError(f"gt_state_mlp: '{cfg.state_key}' has shape {tuple(state.shape)}; expected "
                             f"(B, {cfg.state_dim}), {cfg.layout_description()}. Is the env the {cfg.task} task "
                             f"(--env.task={cfg.task})?")
        return state.to(device=self._device(), dtype=torch.float32)

    def _device(self) -> torch.device:
        return self.nets[0].pi.weight.device

    def features(self, split: dict[str, Tensor]) -> Tensor:
        cfg = self.config
        return sl.object_features(split, cfg.pose_features, cfg.angle_scale, cfg.sizes_used, cfg.colors_used)

    # ---- training ------------------------------------------------------------------------

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Summed MDN negative log-likelihood of the MLPs; info has ``loss_step<i>`` per MLP and
        ``action_frames``."""
        cfg = self.config
        state = self.state(batch)
        B = state.shape[0]
        action = action_from_batch(batch, "gt_state_mlp", B).to(state)
        keep = executed_frames(batch, cfg.done_key, B, self._device())
        n_keep = int(keep.sum())
        names = [f"loss_step{i + 1}" for i in range(len(self.nets))]
        if n_keep == 0:
            zero = sum(p.sum() for p in self.parameters()) * 0.0
            info = {**{k: 0.0 for k in names}, "action_frames": 0.0}
            return (torch.zeros(B, device=state.device) if reduction == "none" else zero), info
        split = sl.split_state(state[keep])
        act = action[keep]
        angle = trans = None
        centre = sl.workspace_centre(cfg.bounds)
        if self.training and cfg.augment:
            angle, trans = sl.sample_augmentation(act[:, 0:2], act[:, 7:9], cfg.bounds, cfg.aug_rotation_std,
                                                  cfg.aug_translation_std)
            split = sl.augment_state(split, angle, trans, centre)
        targets = sl.action_targets(act, angle, trans, centre, cfg.angle_scale)
        x = self.features(split)
        losses = []
        for net, step in zip(self.nets, cfg.step_targets):
            y = torch.stack([targets[k] for k in step], dim=-1)
            losses.append(mdn_nll(y, *net(x)))
            x = torch.cat([x, y], dim=-1)  # teacher forcing: the next MLP sees the demo's values
        per_sample = sum(losses)
        info = {k: float(v.detach().mean()) for k, v in zip(names, losses)}
        info["action_frames"] = float(n_keep)
        if reduction == "none":
            out = torch.zeros(B, dtype=per_sample.dtype, device=per_sample.device)
            out[keep] = per_sample
            return out, info
        return per_sample.mean(), info

    # ---- inference -----------------------------------------------------------------------

    @torch.no_grad()
    def predict_values(self, state: Tensor) -> dict[str, Tensor]:
        """(B, 14 N) state -> predicted target values (``state_labels.action_targets`` names),
        each MLP fed the state and the predictions before it."""
        return self.values_from_features(self.features(sl.split_state(state)))

    @torch.no_grad()
    def values_from_features(self, x: Tensor, action_selection: str | None = None) -> dict[str, Tensor]:
        """(B, D) object features -> predicted target values, each MLP fed the features and the
        predictions before it; ``action_selection`` ("sample" or "mode") defaults to the config's."""
        cfg = self.config
        selection = action_selection or cfg.action_selection
        values = {}
        for net, step in zip(self.nets, cfg.step_targets):
            out = net(x)
            y = mdn_sample(*out, variance_power=cfg.sample_variance_power) if selection == "sample" else mdn_mode(*out)
            values.update({k: y[:, i] for i, k in enumerate(step)})
            x = torch.cat([x, y], dim=-1)
        return values

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 1, 14) actions."""
        values = self.predict_values(self.state(batch))
        return sl.assemble_action(values, self.config.angle_scale, self.config.fixed_z).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 14) float32 action for LeRobot's env loop."""
        self.eval()
        return self.predict_action_chunk(batch)[:, 0]


__all__ = ["GtStateMlpPolicy", "task_from_dataset_meta"]
