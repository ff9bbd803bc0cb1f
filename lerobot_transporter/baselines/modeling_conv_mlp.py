"""``ConvMlpPolicy``: the ConvMLP baseline (Zeng et al. 2020, after Levine et al. 2016) as a
LeRobot policy.

::

    colour (B, 3, H, W) [0, 1] --(c - mean) / std--> conv 7x7 /2 -> BN -> ReLU --\\
                                                                                  concat (B, 2 c1, H', W')
    height (B, 1, H, W) [m] --x3 channels-------> conv 7x7 /2 -> BN -> ReLU --/
        -> conv 5x5 -> BN -> ReLU -> conv 5x5 -> BN -> ReLU      (B, c3, H'', W''), 149 x 69 for Ravens
        -> spatial soft-argmax: per channel the softmax-weighted mean (row, col) in [-1, 1]  (B, 2 c3)
        -> MdnMlp: [z, cos z, sin z] -> 128 -> 128 -> 26 Gaussians over the targets       (B, K, D)

The targets are the GT-State MLP's (``state_labels.action_targets``): pick x, y (z), place x, y
(z) [m] and the place yaw relative to the pick [0.1 rad]. ``forward`` drops frames flagged
``next.done``, applies the image models' random SE(2) augmentation to the maps (nearest
neighbour, ``policy.augmentation``) and the same world transform to the targets, and returns
the mean mixture negative log-likelihood. ``select_action`` samples the mixture (or takes its
heaviest mean) and returns the 14-number action of ``schema``. No simulator is imported here.
"""

from __future__ import annotations

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from ..policy.augmentation import sample_perturbation, transform_yaw, warp_nearest
from ..policy.map_inputs import action_from_batch, executed_frames, maps_from_batch
from ..policy.preprocessing import COLOR_MEAN, COLOR_STD
from . import state_labels as sl
from .configuration_conv_mlp import ConvMlpConfig
from .mdn import MdnMlp, mdn_mode, mdn_nll, mdn_sample


def spatial_soft_argmax(x: Tensor) -> Tensor:
    """(B, C, H, W) feature maps -> (B, 2 C): per channel the expected (row, col) position under a
    softmax over its H x W pixels, each coordinate on a [-1, 1] grid (the public code's order:
    channel-major, row then col)."""
    B, C, H, W = x.shape
    p = torch.softmax(x.reshape(B, C, H * W), dim=-1).reshape(B, C, H, W)
    rows = torch.linspace(-1.0, 1.0, H, dtype=x.dtype, device=x.device)
    cols = torch.linspace(-1.0, 1.0, W, dtype=x.dtype, device=x.device)
    r = (p.sum(dim=3) * rows).sum(dim=-1)  # (B, C)
    c = (p.sum(dim=2) * cols).sum(dim=-1)
    return torch.stack([r, c], dim=-1).reshape(B, 2 * C)


def _conv_bn_relu(cin: int, cout: int, k: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride=stride), nn.BatchNorm2d(cout), nn.ReLU())


class ConvMlpNet(nn.Module):
    """The three-layer ConvMLP (module docstring): raw maps -> mixture (log weights, means, variances)."""

    def __init__(self, config: ConvMlpConfig):
        super().__init__()
        c1, c2, c3 = (int(c) for c in config.conv_channels)
        self.rgb = _conv_bn_relu(3, c1, 7, stride=2)  # "valid" padding, as the public code's Keras layers
        self.depth = _conv_bn_relu(3, c1, 7, stride=2)  # the height map replicated over 3 channels
        self.conv2 = _conv_bn_relu(2 * c1, c2, 5)
        self.conv3 = _conv_bn_relu(c2, c3, 5)
        self.mlp = MdnMlp(2 * c3, len(config.targets), config.hidden_dims, config.dropout, config.sinusoid,
                          config.num_gaussians, config.temperature)

    def features(self, color: Tensor, height: Tensor) -> Tensor:
        """colour (B, 3, H, W) in [0, 1], height (B, 1, H, W) [m] -> soft-argmax features (B, 2 c3)."""
        rgb = self.rgb((color - COLOR_MEAN) / COLOR_STD)  # the public code normalises colour only
        depth = self.depth(height.expand(-1, 3, -1, -1))
        x = self.conv3(self.conv2(torch.cat([rgb, depth], dim=1)))
        return spatial_soft_argmax(x)

    def forward(self, color: Tensor, height: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.mlp(self.features(color, height))


class ConvMlpPolicy(PreTrainedPolicy):
    config_class = ConvMlpConfig
    name = "conv_mlp"

    def __init__(self, config: ConvMlpConfig, **kwargs):  # dataset_stats / dataset_meta unused
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.net = ConvMlpNet(config)

    # ---- LeRobot contract --------------------------------------------------------------

    def get_optim_params(self):
        return self.parameters()

    def reset(self) -> None:
        """Nothing to reset: one action per observation."""

    # ---- inputs --------------------------------------------------------------------------

    def _device(self) -> torch.device:
        return self.net.rgb[0].weight.device

    def inputs(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """Batch -> colour (B, 3, H, W) float32 in [0, 1] and height (B, 1, H, W) float32 [m]
        (``map_inputs.maps_from_batch``)."""
        color, height = maps_from_batch(self.config, batch, self._device())
        return color, height.unsqueeze(1)

    # ---- augmentation --------------------------------------------------------------------

    def world_to_pixels(self, xy: Tensor) -> Tensor:
        """(B, 2) world x, y [m] -> (B, 2) continuous (row, col) pixel coordinates."""
        b, s = self.config.bounds, self.config.pixel_size
        return torch.stack([(xy[:, 1] - b[2]) / s, (xy[:, 0] - b[0]) / s], dim=-1)

    def augment(self, color: Tensor, height: Tensor, action: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """One random SE(2) image transform per sample (``policy.augmentation``: rotation about the
        image centre, translation; drawn again while the pick or place would leave the image),
        applied to both maps -> (colour, height, world rotation (B,) [rad], world translation
        (B, 2) [m] about the workspace centre, for ``state_labels.action_targets``)."""
        cfg = self.config
        h, w = cfg.image_shape
        p0, p1 = self.world_to_pixels(action[:, 0:2]).cpu(), self.world_to_pixels(action[:, 7:9]).cpu()
        m = sample_perturbation(p0, p1, (h, w), rot_sigma=cfg.aug_rotation_std)  # (B, 3, 3) on (col, row)
        maps = warp_nearest(torch.cat([color, height], dim=1), m.to(color.device))
        # a pixel rotation by a about the image centre is the world rotation Rz(a) about the workspace
        # centre (col follows +x, row +y); the pixel translation t is t * pixel_size in the world
        angle = transform_yaw(m)
        pivot = torch.tensor([w / 2.0, h / 2.0], dtype=m.dtype)
        trans_px = m[:, :2, 2] - pivot + torch.einsum("bij,j->bi", m[:, :2, :2], pivot)
        trans = trans_px * cfg.pixel_size
        dt = action.dtype
        return maps[:, :3], maps[:, 3:], angle.to(action.device, dt), trans.to(action.device, dt)

    # ---- training ------------------------------------------------------------------------

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Mean mixture negative log-likelihood of the targets; info has ``loss`` and ``action_frames``."""
        cfg = self.config
        color, height = self.inputs(batch)
        B = color.shape[0]
        action = action_from_batch(batch, "conv_mlp", B).to(color)
        keep = executed_frames(batch, cfg.done_key, B, self._device())
        n_keep = int(keep.sum())
        if n_keep == 0:
            zero = sum(p.sum() for p in self.parameters()) * 0.0
            return (torch.zeros(B, device=color.device) if reduction == "none" else zero), {
                "loss": 0.0, "action_frames": 0.0}
        color, height, act = color[keep], height[keep], action[keep]
        angle = trans = None
        if self.training and cfg.augment:
            color, height, angle, trans = self.augment(color, height, act)
        targets = sl.action_targets(act, angle, trans, sl.workspace_centre(cfg.bounds), cfg.angle_scale)
        y = torch.stack([targets[k] for k in cfg.targets], dim=-1)
        per_sample = mdn_nll(y, *self.net(color, height))
        info = {"loss": float(per_sample.detach().mean()), "action_frames": float(n_keep)}
        if reduction == "none":
            out = torch.zeros(B, dtype=per_sample.dtype, device=per_sample.device)
            out[keep] = per_sample
            return out, info
        return per_sample.mean(), info

    # ---- inference -----------------------------------------------------------------------

    @torch.no_grad()
    def predict_values(self, color: Tensor, height: Tensor) -> dict[str, Tensor]:
        """Maps -> predicted target values (``config.targets``), each (B,)."""
        cfg = self.config
        out = self.net(color, height)
        y = mdn_sample(*out, variance_power=cfg.sample_variance_power) if cfg.action_selection == "sample" \
            else mdn_mode(*out)
        return {k: y[:, i] for i, k in enumerate(cfg.targets)}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 1, 14) actions."""
        values = self.predict_values(*self.inputs(batch))
        return sl.assemble_action(values, self.config.angle_scale, self.config.fixed_z).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 14) float32 action for LeRobot's env loop."""
        self.eval()
        return self.predict_action_chunk(batch)[:, 0]


__all__ = ["ConvMlpNet", "ConvMlpPolicy", "spatial_soft_argmax"]
