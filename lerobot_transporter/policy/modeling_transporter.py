"""``TransporterPolicy``: the Transporter Network (Zeng et al. 2020) as a LeRobot policy.

* pick  = ``Attention``: FCN over the 6-channel (RGB + 3x height) input, softmax over pixels;
* place = ``Transport``: key FCN on the padded input, query FCN on 36 rotated crops around
  the pick, cross-correlation -> (36, H, W) logits, softmax over all of them.

Training labels come from the 14-number action inside ``forward`` (``se2_labels.action_to_labels``);
the random SE(2) augmentation (``augmentation.perturb``) is applied there too, to image and labels
together. The pick and place losses are summed: their parameters are disjoint, so one Adam on
the sum equals the paper's two optimisers. No simulator is imported here.

With ``place_head="se3"`` the place head is ``TransportSE3`` (24-channel FCNs): the SE(2)
logits as above from channels 0:3, plus z / roll / pitch regressed in a window around the
place (``se3_labels.se3_labels`` gives the targets, after the augmentation's world yaw), with
``se3_loss_weight`` x Huber losses added per DoF.

With ``backbone="equivariant"`` the three FCNs are C_N group CNNs (``equivariant.py``): the same
logits and losses, the query run once per pick, its bins' kernels from the group structure;
with ``place_head="se3"`` too, the regression pair is equivariant (``EquivariantTransportSE3``:
z invariant, the tilt a vector that turns with the scene).

Inference (``select_action``) takes the argmax of ``pick_distribution`` and then of
``place_distribution`` given that pick; with ``test_time_rotations`` K > 1 both are averaged
over K rotated copies of the scene (test-time augmentation, beyond the paper).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor

from .allocator import keep_freed_memory
from .augmentation import image_transform_matrix, perturb, transform_pixels, transform_yaw, warp_nearest
from .configuration_transporter import ACTION_DIM, ACTION_KEY, TransporterConfig
from .map_inputs import executed_frames
from .networks import SE3_DOFS, Attention, ResNet43_8s, Transport, TransportSE3, scaled_widths
from .precision import fcn_dtype, guard_ambient_autocast
from .se2_labels import action_to_labels, labels_to_action
from .se3_labels import se3_labels, se3_labels_to_action


class TransporterPolicy(PreTrainedPolicy):
    config_class = TransporterConfig
    name = "transporter"

    def __init__(self, config: TransporterConfig, **kwargs):  # dataset_stats ignored
        super().__init__(config)
        config.validate_features()
        self.config = config
        # for the model card only (policy/card.py): the training dataset (make_policy passes
        # it) and, when known, a LeRobot eval_info dict to report as the card's results
        self._card_dataset_meta = kwargs.get("dataset_meta")
        self.card_eval_info: dict | None = None
        widths = scaled_widths(config.width_divisor)
        self.attention = Attention(widths, config.attention_padding) if config.backbone == "resnet" else None
        if config.backbone == "equivariant":
            self._build_equivariant(widths)
        elif config.place_head == "se3":
            self.transport = TransportSE3(config.n_rotations, config.crop_size, config.transport_channels,
                                          config.se3_channels, widths, config.correlation, config.se3_window,
                                          config.se3_rotation_window, config.se3_mlp_width,
                                          config.se3_separate_networks, config.se3_values, config.transport_query)
        else:
            self.transport = Transport(config.n_rotations, config.crop_size, config.transport_channels, widths,
                                       config.correlation, config.transport_query)
        for module in self.modules():
            if isinstance(module, ResNet43_8s):
                module.checkpoint = config.activation_checkpointing
        self._flush_denormal()
        if config.keep_freed_memory:
            keep_freed_memory()

    def _build_equivariant(self, widths: tuple[int, ...]) -> None:
        """``backbone="equivariant"``: C_N group-CNN pick and transport (``policy/equivariant.py``)."""
        from .equivariant import EquivariantAttention, EquivariantResNet, EquivariantTransport, EquivariantTransportSE3

        cfg = self.config
        self.attention = EquivariantAttention(widths, cfg.attention_padding, cfg.group_order)
        if cfg.place_head == "se3":
            self.transport = EquivariantTransportSE3(cfg.n_rotations, cfg.crop_size, cfg.transport_channels,
                                                     cfg.se3_channels, widths, cfg.correlation, cfg.se3_window,
                                                     cfg.se3_rotation_window, cfg.se3_mlp_width, cfg.group_order)
        else:
            self.transport = EquivariantTransport(cfg.n_rotations, cfg.crop_size, cfg.transport_channels, widths,
                                                  cfg.correlation, cfg.group_order)
        for module in self.modules():
            if isinstance(module, EquivariantResNet):
                module.checkpoint = cfg.activation_checkpointing

    def _flush_denormal(self) -> None:
        """``config.flush_denormal``: subnormal floats flushed to zero on the CPU (process-wide;
        a no-op where the CPU has no such mode)."""
        if self.config.flush_denormal:
            torch.set_flush_denormal(True)

    # ---- LeRobot contract --------------------------------------------------------------

    def _save_pretrained(self, save_directory, state_dict=None) -> None:
        """LeRobot's save (config + weights), plus the model card as README.md (policy/card.py);
        a card that cannot be made is logged and never fails a save."""
        super()._save_pretrained(save_directory, state_dict=state_dict)
        from pathlib import Path

        from .card import build_model_card, card_kwargs_of

        try:
            build_model_card(self.config, **card_kwargs_of(self)).save(str(Path(save_directory) / "README.md"))
        except Exception:  # pragma: no cover - the card is documentation, the checkpoint is what matters
            import logging

            logging.getLogger(__name__).exception("could not write the model card in %s", save_directory)

    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """The card LeRobot's ``push_model_to_hub`` writes as README.md: this project's
        (task, commands, results, license, tags; policy/card.py) instead of the generic one,
        validated against the Hub like LeRobot's."""
        from .card import build_model_card

        card = build_model_card(self.config, cfg=cfg, dataset_meta=dataset_meta or self._card_dataset_meta,
                                eval_info=self.card_eval_info, repo_id=self.config.repo_id)
        card.validate()
        return card

    def get_optim_params(self):
        """All parameters at ``lr``; with ``place_head="se3"`` and ``se3_lr`` set, two Adam
        parameter groups: the regression's own parameters (``TransportSE3.regression_parameters``)
        at ``se3_lr`` and everything else at ``lr``."""
        cfg = self.config
        if cfg.place_head != "se3" or cfg.se3_lr is None:
            return self.parameters()
        regression = self.transport.regression_parameters()
        own = {id(p) for p in regression}
        return [{"params": [p for p in self.parameters() if id(p) not in own]},
                {"params": regression, "lr": cfg.se3_lr}]

    def reset(self) -> None:
        """Nothing to reset: the policy is stateless (one action per observation)."""

    def inputs(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """Batch -> raw input (B, 6, H, W) float32 (RGB in [0, 1], height in metres x 3) and the
        height map (B, H, W) in metres. Accepts colour (B, 3, H, W) float [0, 1] or uint8 and
        the height map as (B, H, W) (env loop) or (B, 1, H, W) (dataset)."""
        cfg = self.config
        h, w = cfg.image_shape
        if cfg.color_key not in batch:
            raise KeyError(f"transporter: batch has no '{cfg.color_key}' (keys: {sorted(batch)})")
        if cfg.height_key not in batch:
            raise KeyError(f"transporter: batch has no '{cfg.height_key}' (keys: {sorted(batch)})")
        color = batch[cfg.color_key]
        if color.dtype == torch.uint8:
            color = color.float() / 255.0
        if color.ndim == 3:
            color = color.unsqueeze(0)
        if color.shape[1:] != (3, h, w):
            raise ValueError(f"transporter: '{cfg.color_key}' has shape {tuple(color.shape)}; expected (B, 3, {h}, {w})")
        height = batch[cfg.height_key]
        if height.ndim == 4:
            if height.shape[1] != 1:
                raise ValueError(f"transporter: '{cfg.height_key}' has shape {tuple(height.shape)}; expected (B, 1, {h}, {w})")
            height = height[:, 0]
        elif height.ndim == 2:
            height = height.unsqueeze(0)
        if height.shape[1:] != (h, w):
            raise ValueError(f"transporter: '{cfg.height_key}' has shape {tuple(height.shape)}; expected (B, {h}, {w})")
        height = height.to(torch.float32)
        if cfg.height_unit == "mm":
            height = height / 1000.0
        color = color.to(torch.float32)
        raw = torch.cat([color, height.unsqueeze(1).expand(-1, 3, -1, -1)], dim=1)
        return raw, height

    def labels(self, action: Tensor, batch_size: int) -> tuple[Tensor, Tensor, Tensor]:
        """(B, 14) action -> pick pixel (B, 2), place pixel (B, 2), place bin (B,) (long)."""
        cfg = self.config
        if action.numel() != batch_size * ACTION_DIM or action.shape[-1] != ACTION_DIM:
            raise ValueError(
                f"transporter: '{ACTION_KEY}' has shape {tuple(action.shape)}; expected ({batch_size}, {ACTION_DIM}) "
                "(pick xyz + quat xyzw, place xyz + quat xyzw)"
            )
        a = action.reshape(batch_size, ACTION_DIM)
        p0, p1, rot = action_to_labels(a.detach().cpu(), cfg.bounds_array, cfg.pixel_size, cfg.image_shape,
                                       cfg.n_rotations)
        return p0, p1, rot

    def losses(self, raw: Tensor, p0: Tensor, p1: Tensor, rot: Tensor) -> tuple[Tensor, Tensor]:
        """Per-sample cross-entropy losses (pick, place), each (B,)."""
        h, w = self.config.image_shape
        dev = raw.device
        p0, p1, rot = p0.to(dev), p1.to(dev), rot.to(dev)
        pick = self.attention(raw).flatten(1)
        loss_pick = F.cross_entropy(pick, p0[:, 0] * w + p0[:, 1], reduction="none")
        place = self.transport(raw, p0).flatten(1)
        target = (rot * h + p1[:, 0]) * w + p1[:, 1]
        loss_place = F.cross_entropy(place, target, reduction="none")
        return loss_pick, loss_place

    def losses_se3(self, raw: Tensor, p0: Tensor, p1: Tensor, targets: dict[str, Tensor]) -> dict[str, Tensor]:
        """Per-sample losses (B,) of the SE(3) model: pick and place cross-entropy (the place
        bin is ``targets["bin"]``) and, per DoF, ``se3_loss_weight`` x the Huber loss averaged
        over the valid window values around the labelled place pixel and bin."""
        cfg = self.config
        h, w = cfg.image_shape
        dev = raw.device
        p0, p1 = p0.to(dev), p1.to(dev)
        rot = targets["bin"].to(dev)
        pick = self.attention(raw).flatten(1)
        out = {"pick": F.cross_entropy(pick, p0[:, 0] * w + p0[:, 1], reduction="none")}
        key, kernel = self.transport.features(raw, p0)
        place = self.transport.logits(key, kernel).flatten(1)
        out["place"] = F.cross_entropy(place, (rot * h + p1[:, 0]) * w + p1[:, 1], reduction="none")
        out.update(self.regression_losses(raw, p0, p1, targets, features=(key, kernel)))
        return out

    def regression_losses(self, raw: Tensor, p0: Tensor, p1: Tensor, targets: dict[str, Tensor],
                          features: tuple[Tensor, Tensor] | None = None) -> dict[str, Tensor]:
        """{dof: (B,)}: ``se3_loss_weight`` x the Huber loss of the regressed z / roll / pitch
        averaged over the valid window values around the labelled place pixel ``p1`` and bin
        ``targets["bin"]`` (``features``: the SE(2) transport's, reused with shared networks)."""
        cfg = self.config
        dev = raw.device
        preds, valid = self.transport.regress(raw, p0.to(dev), p1.to(dev), targets["bin"].to(dev), features=features)
        vf = valid.to(raw.dtype)
        out = {}
        for dof in SE3_DOFS:
            target = targets[dof].to(device=dev, dtype=raw.dtype).view(-1, 1, 1, 1).expand_as(preds[dof])
            hub = F.huber_loss(preds[dof], target, delta=cfg.se3_huber_delta, reduction="none")
            out[dof] = cfg.se3_loss_weight * (hub * vf).flatten(1).sum(1) / vf.flatten(1).sum(1).clamp_min(1.0)
        return out

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Training loss and info. Under LeRobot's ``use_amp`` (a bfloat16 autocast on CPU) on a
        device without native bfloat16 the autocast is switched off, with a warning
        (``precision.guard_ambient_autocast``): emulated bfloat16 is far slower than float32."""
        self._flush_denormal()
        with guard_ambient_autocast(self.attention.net.stem.weight.device):
            if self.config.place_head == "se3":
                return self._forward_se3(batch, reduction)
            return self._forward_se2(batch, reduction)

    def _forward_se2(self, batch: dict[str, Tensor], reduction: str) -> tuple[Tensor, dict]:
        """``forward`` of the SE(2) model: info has loss_pick, loss_place and action_frames."""
        raw, _ = self.inputs(batch)
        p0, p1, rot = self.labels(batch[ACTION_KEY], raw.shape[0])
        # Frames flagged ``next.done`` are an episode's final observation: no action was
        # taken from them (Ravens never trains on them), so they are left out of the loss
        # and of the computation.
        keep = executed_frames(batch, self.config.done_key, raw.shape[0], raw.device)
        n_keep = int(keep.sum())
        if n_keep == 0:
            zero = sum(p.sum() for p in self.parameters()) * 0.0
            info = {"loss_pick": 0.0, "loss_place": 0.0, "action_frames": 0.0}
            return (torch.zeros(raw.shape[0], device=raw.device) if reduction == "none" else zero), info
        if n_keep < raw.shape[0]:
            raw, p0, p1, rot = raw[keep], p0[keep], p1[keep], rot[keep]
        if self.training and self.config.augment:
            raw, p0, p1 = self.augment(raw, p0, p1)
        loss_pick, loss_place = self.losses(raw, p0, p1, rot)
        per_sample = loss_pick + loss_place
        info = {
            "loss_pick": float(loss_pick.detach().mean()),
            "loss_place": float(loss_place.detach().mean()),
            "action_frames": float(n_keep),
        }
        if reduction == "none":
            out = torch.zeros(keep.shape[0], dtype=per_sample.dtype, device=per_sample.device)
            out[keep] = per_sample
            return out, info
        return per_sample.mean(), info

    def _forward_se3(self, batch: dict[str, Tensor], reduction: str) -> tuple[Tensor, dict]:
        """``forward`` of the SE(3) model; info adds loss_z, loss_roll, loss_pitch (the weighted
        terms of the loss, so loss = loss_pick + loss_place + loss_z + loss_roll + loss_pitch)."""
        cfg = self.config
        raw, _ = self.inputs(batch)
        B = raw.shape[0]
        p0, p1, _ = self.labels(batch[ACTION_KEY], B)
        keep = executed_frames(batch, self.config.done_key, B, raw.device)
        n_keep = int(keep.sum())
        names = ("pick", "place", *SE3_DOFS)
        if n_keep == 0:
            zero = sum(p.sum() for p in self.parameters()) * 0.0
            info = {**{f"loss_{k}": 0.0 for k in names}, "action_frames": 0.0}
            return (torch.zeros(B, device=raw.device) if reduction == "none" else zero), info
        action = batch[ACTION_KEY].reshape(B, ACTION_DIM).detach().cpu()
        if n_keep < B:
            kc = keep.cpu()
            raw, p0, p1, action = raw[keep], p0[kc], p1[kc], action[kc]
        aug_yaw = None
        if self.training and cfg.augment:
            raw, p0, p1, m = perturb(raw, p0, p1, rot_sigma=math.radians(cfg.aug_rotation_std_deg),
                                     return_transform=True)
            aug_yaw = transform_yaw(m)
        targets = se3_labels(action, cfg.n_rotations, aug_yaw, cfg.se3_tilt_frame)
        losses = self.losses_se3(raw, p0, p1, targets)
        per_sample = sum(losses[k] for k in names)
        info = {f"loss_{k}": float(losses[k].detach().mean()) for k in names}
        info["action_frames"] = float(n_keep)
        if reduction == "none":
            out = torch.zeros(keep.shape[0], dtype=per_sample.dtype, device=per_sample.device)
            out[keep] = per_sample
            return out, info
        return per_sample.mean(), info

    def augment(self, raw: Tensor, p0: Tensor, p1: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Random SE(2) transform of images and label pixels (torch's global RNG)."""
        return perturb(raw, p0, p1, rot_sigma=math.radians(self.config.aug_rotation_std_deg))

    def _autocast(self, device: torch.device):
        """The FCNs' precision at inference: a bfloat16 autocast when ``inference_dtype`` resolves
        to bfloat16 on ``device`` (``precision.fcn_dtype``: only where it is native), else the
        ambient autocast (LeRobot's ``use_amp``) unless that is a bfloat16 one on a device
        without native bfloat16 (``precision.guard_ambient_autocast``)."""
        if device.type in ("cpu", "cuda") and fcn_dtype(self.config.inference_dtype, device) == torch.bfloat16:
            return torch.autocast(device.type, dtype=torch.bfloat16)
        return guard_ambient_autocast(device)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 1, 14): argmax pick pixel, argmax place pixel + bin -> two world poses (with
        ``test_time_rotations`` > 1, the argmaxes of the view-averaged distributions)."""
        self._flush_denormal()
        raw, height = self.inputs(batch)
        _, p0 = self.pick_distribution(raw)
        _, p1, rot, features = self.place_distribution(raw, p0)
        return self.action_from_pixels(p0, p1, rot, height, raw, features).unsqueeze(1)

    # ---- inference: distributions and test-time rotations ------------------------------

    def view_transforms(self, batch_size: int) -> list[Tensor]:
        """The ``test_time_rotations`` scene rotations as (B, 3, 3) float64 pixel transforms
        (``augmentation.image_transform_matrix`` layout): view k rotates the image about its centre by
        k * 360 / K deg; view 0 is the identity."""
        h, w = self.config.image_shape
        k = self.config.test_time_rotations
        pivot = torch.tensor([w / 2.0, h / 2.0], dtype=torch.float64).expand(batch_size, 2)
        zero = torch.zeros(batch_size, 2, dtype=torch.float64)
        return [image_transform_matrix(torch.full((batch_size,), 2.0 * math.pi * j / k, dtype=torch.float64),
                                       zero, pivot) for j in range(k)]

    def _view_mean(self, raw: Tensor, view_probs) -> Tensor:
        """Mean over the test-time views of ``view_probs(img, transform)`` -> (probabilities
        (B, C, H, W) in that view's frame, (B,) bool "the view counts for this sample" or None for
        all), each rotated back to the original frame. A pixel averages the views that see it;
        the result is renormalised to sum to 1 over C x H x W. View 0 is ``raw`` itself."""
        B = raw.shape[0]
        ones = torch.ones_like(raw[:, :1])
        total = count = None
        for j, m in enumerate(self.view_transforms(B)):
            m = m.to(raw.device)
            if j == 0:
                prob, valid = view_probs(raw, m)
                seen = ones
            else:
                inv = torch.linalg.inv(m)
                prob, valid = view_probs(warp_nearest(raw, m), m)
                prob = warp_nearest(prob, inv)
                seen = warp_nearest(warp_nearest(ones, m), inv)
            if valid is not None:
                seen = seen * valid.view(B, 1, 1, 1).to(seen.dtype)
            total = prob * seen if total is None else total + prob * seen
            count = seen if count is None else count + seen
        mean = (total / count.clamp_min(1.0)).flatten(1)
        return (mean / mean.sum(dim=1, keepdim=True)).view_as(total)

    def pick_distribution(self, raw: Tensor) -> tuple[Tensor, Tensor]:
        """Pick probabilities (B, H, W) (softmax over pixels) and their argmax (B, 2) (row, col).

        With ``test_time_rotations`` K > 1 the probabilities are the mean over the K rotated
        views, each rotated back to the original frame (a pixel averages the views that see it),
        renormalised to sum to 1."""
        h, w = self.config.image_shape
        B = raw.shape[0]
        if self.config.test_time_rotations == 1:
            with self._autocast(raw.device):
                logits = self.attention(raw).float().flatten(1)
            idx = logits.argmax(dim=1)
            return torch.softmax(logits, dim=1).view(B, h, w), torch.stack([idx // w, idx % w], dim=1)

        def view_probs(img: Tensor, _m: Tensor):
            with self._autocast(img.device):
                logits = self.attention(img).float().flatten(1)
            return torch.softmax(logits, dim=1).view(B, 1, h, w), None

        mean = self._view_mean(raw, view_probs).view(B, h * w)
        idx = mean.argmax(dim=1)
        return mean.view(B, h, w), torch.stack([idx // w, idx % w], dim=1)

    def place_distribution(self, raw: Tensor, p0: Tensor):
        """Place probabilities (B, n, H, W) (softmax over rotations x pixels) given the pick
        ``p0`` (B, 2), their argmax pixel (B, 2) and bin (B,), and the transport's (key, kernel)
        features of the original view (None with test-time rotations).

        With ``test_time_rotations`` K > 1: the mean over the views in which the pick stays
        inside the image (the pick moves with the scene; the bins do not shift, since the
        picked object and its target rotate together), each rotated back pixel-wise, then
        renormalised to sum to 1."""
        cfg = self.config
        h, w = cfg.image_shape
        n = cfg.n_rotations
        B = raw.shape[0]
        if cfg.test_time_rotations == 1:
            with self._autocast(raw.device):
                key, kernel = self.transport.features(raw, p0)
            key, kernel = key.float(), kernel.float()
            logits = self.transport.logits(key, kernel).flatten(1)
            features = (key, kernel)
            prob = torch.softmax(logits, dim=1)
            flat = logits.argmax(dim=1)
        else:
            def view_probs(img: Tensor, m: Tensor):
                _, q0 = transform_pixels(p0.cpu(), m.cpu())
                q0 = q0.to(p0.device)
                inside = (q0[:, 0] >= 0) & (q0[:, 0] < h) & (q0[:, 1] >= 0) & (q0[:, 1] < w)
                q0 = torch.stack([q0[:, 0].clamp(0, h - 1), q0[:, 1].clamp(0, w - 1)], dim=1)
                with self._autocast(img.device):
                    key, kernel = self.transport.features(img, q0)
                logits = self.transport.logits(key.float(), kernel.float()).flatten(1)
                return torch.softmax(logits, dim=1).view(B, n, h, w), inside

            prob = self._view_mean(raw, view_probs).flatten(1)
            flat = prob.argmax(dim=1)
            features = None
        rot = flat // (h * w)
        rest = flat % (h * w)
        return prob.view(B, n, h, w), torch.stack([rest // w, rest % w], dim=1), rot, features

    def action_from_pixels(self, p0: Tensor, p1: Tensor, rot: Tensor, height: Tensor, raw: Tensor,
                           features: tuple[Tensor, Tensor] | None = None) -> Tensor:
        """(B, 14) action for chosen pick/place pixels and place bin: the SE(2) poses, or with
        ``place_head="se3"`` the regressed place z, roll and pitch (read around the place from
        the inputs ``raw``; ``features`` = the transport's SE(2) key / kernels if computed)."""
        cfg = self.config
        if cfg.place_head == "se3":
            with self._autocast(raw.device):
                z, roll, pitch = self.regress_se3(raw, p0, p1, rot, features)
            return se3_labels_to_action(p0, p1, rot, z, roll, pitch, height, cfg.bounds_array, cfg.pixel_size,
                                        cfg.n_rotations, cfg.se3_tilt_frame)
        return labels_to_action(p0, p1, rot, height, cfg.bounds_array, cfg.pixel_size, cfg.n_rotations)

    def regress_se3(self, raw: Tensor, p0: Tensor, p1: Tensor, rot: Tensor,
                    features: tuple[Tensor, Tensor] | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """(z [m], roll [rad], pitch [rad]), each (B,) float32: the MLP outputs averaged over the
        valid window values around place pixel ``p1`` and bin ``rot``."""
        preds, valid = self.transport.regress(raw, p0, p1, rot, features=features)
        vf = valid.float()
        n = vf.flatten(1).sum(1).clamp_min(1.0)
        return tuple((preds[d].float() * vf).flatten(1).sum(1) / n for d in SE3_DOFS)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 14) float32 action for LeRobot's env loop."""
        self.eval()
        return self.predict_action_chunk(batch)[:, 0]
