"""``Form2FitPolicy``: the Form2Fit baseline (Zakka et al. 2020, as Zeng et al. 2020 run it) as a
LeRobot policy.

::

    raw maps (B, 6, H, W) ----------------> pick FCN  (Attention: ResNet43_8s, 1 channel)  -> (B, H, W) logits
                          ----------------> place FCN (Attention: ResNet43_8s, 1 channel)  -> (B, H, W) logits
                          -> pad to S x S -> turn by -k 360/n, k = 0..n-1 (nearest)
                                          -> matching FCN (ResNet43_8s, D channels)      -> (B, n, D, S, S)
                                          -> turn back by +k 360/n, crop                 -> descriptors (B, n, D, H, W)

Bin k's descriptors describe the scene seen turned by -k 360 / n: the place of an object to be
turned by theta = k 360 / n (this project's and Ravens' place-bin convention, ``se2_labels``)
looks there as the object does at its pick in bin 0. Training: cross-entropy of the pick and
place FCNs on the demo's pixels; for the matching FCN, the contrastive loss of the public code
(positive: the pick's bin-0 descriptor and the place's descriptor in the demo's bin, squared
distance; ``num_negatives`` random (pixel, bin) descriptors pushed ``margin`` away from the
pick's). Inference: the maxima of the Gaussian-blurred pick and place heatmaps, and the bin
whose place descriptor is nearest the pick's. No simulator is imported here.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor

from ..policy.augmentation import perturb
from ..policy.map_inputs import action_from_batch, executed_frames, maps_from_batch
from ..policy.networks import Attention, ResNet43_8s, scaled_widths
from ..policy.preprocessing import pad_and_normalize
from ..policy.se2_labels import action_to_labels, labels_to_action
from .configuration_form2fit import Form2FitConfig


def turn_sources(side: int, angle: float, device=None) -> tuple[Tensor, Tensor]:
    """Nearest source pixel (row, col) of every pixel q of a ``side`` x ``side`` map turned with
    the mapping ``src = pivot + R(angle) (q - pivot)`` about the map's centre (x = col, y = row);
    each (side * side,) long, possibly outside the map."""
    c = (side - 1) / 2.0
    r = torch.arange(side, dtype=torch.float64, device=device) - c
    rows, cols = torch.meshgrid(r, r, indexing="ij")
    ca, sa = math.cos(angle), math.sin(angle)
    src_c = ca * cols - sa * rows + c
    src_r = sa * cols + ca * rows + c
    return torch.round(src_r).long().flatten(), torch.round(src_c).long().flatten()


def turn(img: Tensor, angle: float) -> Tensor:
    """(B, C, S, S) square maps sampled at ``pivot + R(angle) (q - pivot)`` (nearest, 0 outside)."""
    B, C, S, _ = img.shape
    sr, sc = turn_sources(S, angle, img.device)
    valid = (sr >= 0) & (sr < S) & (sc >= 0) & (sc < S)
    idx = (sr.clamp(0, S - 1) * S + sc.clamp(0, S - 1)).view(1, 1, -1).expand(B, C, -1)
    out = torch.gather(img.reshape(B, C, S * S), 2, idx) * valid.to(img.dtype)
    return out.view(B, C, S, S)


def contrastive_loss(anchor: Tensor, positive: Tensor, negatives: Tensor, margin: float) -> Tensor:
    """(B, D) anchor and positive, (B, K, D) negatives -> (B,): ``d(a, p)^2 + mean_k max(margin -
    d(a, n_k), 0)^2`` (the public code's, after TensorFlow Addons' ``contrastive_loss``)."""
    pos = (anchor - positive).norm(dim=-1) ** 2
    neg = torch.clamp(margin - (anchor.unsqueeze(1) - negatives).norm(dim=-1), min=0) ** 2
    return pos + neg.mean(dim=-1)


def gaussian_blur(x: Tensor, sigma: float) -> Tensor:
    """(B, H, W) maps blurred by a separable Gaussian of ``sigma`` px (radius 3.1 sigma, zero
    borders); sigma 0 returns ``x``."""
    if sigma <= 0:
        return x
    radius = max(1, int(round(3.1 * sigma)))
    t = torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device)
    k = torch.exp(-0.5 * (t / sigma) ** 2)
    k = k / k.sum()
    y = F.conv2d(x.unsqueeze(1), k.view(1, 1, 1, -1), padding=(0, radius))
    return F.conv2d(y, k.view(1, 1, -1, 1), padding=(radius, 0))[:, 0]


class Form2FitPolicy(PreTrainedPolicy):
    config_class = Form2FitConfig
    name = "form2fit"

    def __init__(self, config: Form2FitConfig, **kwargs):  # dataset_stats / dataset_meta unused
        super().__init__(config)
        config.validate_features()
        self.config = config
        widths = scaled_widths(config.width_divisor)
        self.pick = Attention(widths, "square")
        self.place = Attention(widths, "square")
        self.match = ResNet43_8s(6, config.descriptor_dim, widths)

    # ---- LeRobot contract --------------------------------------------------------------

    def get_optim_params(self):
        """Two groups: the pick and place FCNs at ``lr``, the matching FCN at ``match_lr``."""
        return [{"params": [*self.pick.parameters(), *self.place.parameters()]},
                {"params": list(self.match.parameters()), "lr": self.config.match_lr}]

    def reset(self) -> None:
        """Nothing to reset: one action per observation."""

    # ---- inputs (the Transporter's layout) -----------------------------------------------

    def _device(self) -> torch.device:
        return self.match.stem.weight.device

    def inputs(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """Batch -> raw input (B, 6, H, W) float32 (RGB in [0, 1], height in metres x 3) and the
        height map (B, H, W) [m] (``map_inputs.maps_from_batch``)."""
        color, height = maps_from_batch(self.config, batch, self._device())
        return torch.cat([color, height.unsqueeze(1).expand(-1, 3, -1, -1)], dim=1), height

    # ---- the matching FCN ------------------------------------------------------------------

    def _square(self, raw: Tensor) -> tuple[Tensor, int, int]:
        """Raw (B, 6, H, W) -> padded + normalised (B, 6, S, S), row and col padding."""
        H, W = raw.shape[-2:]
        side = max(H, W)
        pr, pc = (side - H) // 2, (side - W) // 2
        return pad_and_normalize(raw, pr, pc), pr, pc

    def descriptor_maps(self, raw: Tensor, bins: list[int]) -> dict[int, Tensor]:
        """Raw (B, 6, H, W) -> {bin k: the matching FCN's output on the scene turned by -k 360/n,
        (B, D, S, S), still in the turned frame} (``descriptors_at`` reads them)."""
        x, _, _ = self._square(raw)
        step = 2 * math.pi / self.config.n_rotations
        return {k: self.match(turn(x, -k * step)) for k in bins}

    def descriptors_at(self, maps: dict[int, Tensor], pix: Tensor, bins: Tensor, raw_shape,
                       samples: Tensor | None = None) -> Tensor:
        """Descriptors (N, D) of bin ``bins[i]`` at scene pixel ``pix[i]`` (unpadded (row, col)) of
        sample ``samples[i]`` (default: sample i): the scene point q is at
        ``pivot + R(+k 360/n) (q - pivot)`` in bin k's turned frame. One gather for all N."""
        H, W = raw_shape
        side = max(H, W)
        pr, pc = (side - H) // 2, (side - W) // 2
        c = (side - 1) / 2.0
        keys = sorted(maps)
        stacked = torch.stack([maps[k] for k in keys])  # (m, B, D, S, S)
        slot = torch.full((self.config.n_rotations,), -1, dtype=torch.long)
        slot[torch.tensor(keys)] = torch.arange(len(keys))
        bins = bins.long().cpu()
        a = bins.double() * (2 * math.pi / self.config.n_rotations)
        dr, dc = pix[:, 0].double().cpu() + pr - c, pix[:, 1].double().cpu() + pc - c
        col = torch.round(torch.cos(a) * dc - torch.sin(a) * dr + c).long().clamp(0, side - 1)
        row = torch.round(torch.sin(a) * dc + torch.cos(a) * dr + c).long().clamp(0, side - 1)
        samples = torch.arange(pix.shape[0]) if samples is None else samples.long().cpu()
        dev = stacked.device
        return stacked[slot[bins].to(dev), samples.to(dev), :, row.to(dev), col.to(dev)]

    # ---- training ------------------------------------------------------------------------

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Pick + place cross-entropy + matching contrastive loss; info has ``loss_pick``,
        ``loss_place``, ``loss_match`` and ``action_frames``."""
        cfg = self.config
        raw, _ = self.inputs(batch)
        B = raw.shape[0]
        action = action_from_batch(batch, "form2fit", B)
        h, w = cfg.image_shape
        p0, p1, rot = action_to_labels(action.detach().cpu(), cfg.bounds_array, cfg.pixel_size,
                                       (h, w), cfg.n_rotations)
        keep = executed_frames(batch, cfg.done_key, B, raw.device)
        n_keep = int(keep.sum())
        names = ("loss_pick", "loss_place", "loss_match")
        if n_keep == 0:
            zero = sum(p.sum() for p in self.parameters()) * 0.0
            return (torch.zeros(B, device=raw.device) if reduction == "none" else zero), {
                **{k: 0.0 for k in names}, "action_frames": 0.0}
        k_cpu = keep.cpu()
        raw, p0, p1, rot = raw[keep], p0[k_cpu], p1[k_cpu], rot[k_cpu]
        if self.training and cfg.augment:
            raw, p0, p1 = perturb(raw, p0, p1, rot_sigma=cfg.aug_rotation_std)
        dev = raw.device
        n = raw.shape[0]
        loss_pick = F.cross_entropy(self.pick(raw).flatten(1), (p0[:, 0] * w + p0[:, 1]).to(dev), reduction="none")
        loss_place = F.cross_entropy(self.place(raw).flatten(1), (p1[:, 0] * w + p1[:, 1]).to(dev), reduction="none")
        # negatives: uniform over (bin, pixel), never one of the sample's two positives
        if cfg.negative_bins:
            pool = {0, *rot.tolist()}
            others = [k for k in torch.randperm(cfg.n_rotations).tolist() if k not in pool][:cfg.negative_bins]
            pool = torch.tensor(sorted(pool | set(others)))
            neg_bin = pool[torch.randint(len(pool), (n, cfg.num_negatives))]
        else:
            neg_bin = torch.randint(cfg.n_rotations, (n, cfg.num_negatives))
        neg_pix = torch.stack([torch.randint(h, (n, cfg.num_negatives)), torch.randint(w, (n, cfg.num_negatives))], -1)
        clash = ((neg_bin == 0) & (neg_pix == p0.unsqueeze(1)).all(-1)) | (
            (neg_bin == rot.unsqueeze(1)) & (neg_pix == p1.unsqueeze(1)).all(-1))
        neg_bin[clash] = (neg_bin[clash] + 1) % cfg.n_rotations
        needed = sorted({0, *rot.tolist(), *neg_bin.flatten().tolist()})
        maps = self.descriptor_maps(raw, needed)
        zeros = torch.zeros(n, dtype=torch.long)
        anchor = self.descriptors_at(maps, p0, zeros, (h, w))
        positive = self.descriptors_at(maps, p1, rot, (h, w))
        negatives = self.descriptors_at(maps, neg_pix.reshape(-1, 2), neg_bin.reshape(-1), (h, w),
                                        samples=torch.arange(n).repeat_interleave(cfg.num_negatives))
        negatives = negatives.view(n, cfg.num_negatives, -1)
        loss_match = contrastive_loss(anchor, positive, negatives, cfg.margin)
        per_sample = loss_pick + loss_place + loss_match
        info = {k: float(v.detach().mean()) for k, v in zip(names, (loss_pick, loss_place, loss_match))}
        info["action_frames"] = float(n_keep)
        if reduction == "none":
            out = torch.zeros(B, dtype=per_sample.dtype, device=dev)
            out[keep] = per_sample
            return out, info
        return per_sample.mean(), info

    # ---- inference -----------------------------------------------------------------------

    @torch.no_grad()
    def predict_pixels(self, raw: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Raw (B, 6, H, W) -> pick pixel (B, 2), place pixel (B, 2), place bin (B,), all long."""
        cfg = self.config
        h, w = cfg.image_shape
        B = raw.shape[0]

        def peak(logits: Tensor) -> Tensor:
            probs = torch.softmax(logits.flatten(1), dim=-1).view(B, h, w)
            i = gaussian_blur(probs, cfg.blur_sigma).flatten(1).argmax(-1)
            return torch.stack([i // w, i % w], dim=-1).cpu()

        p0, p1 = peak(self.pick(raw)), peak(self.place(raw))
        maps = self.descriptor_maps(raw, list(range(cfg.n_rotations)))
        anchor = self.descriptors_at(maps, p0, torch.zeros(B, dtype=torch.long), (h, w))
        k = cfg.n_rotations
        places = self.descriptors_at(maps, p1.repeat_interleave(k, 0), torch.arange(k).repeat(B), (h, w),
                                     samples=torch.arange(B).repeat_interleave(k))
        dist = (places.view(B, k, -1) - anchor.unsqueeze(1)).norm(dim=-1)  # (B, n)
        return p0, p1, dist.argmin(-1).cpu()

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 1, 14) actions."""
        cfg = self.config
        raw, height = self.inputs(batch)
        p0, p1, rot = self.predict_pixels(raw)
        dev = height.device
        action = labels_to_action(p0.to(dev), p1.to(dev), rot.to(dev), height, cfg.bounds_array, cfg.pixel_size,
                                  cfg.n_rotations)
        return action.unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 14) float32 action for LeRobot's env loop."""
        self.eval()
        return self.predict_action_chunk(batch)[:, 0]


__all__ = ["Form2FitPolicy", "contrastive_loss", "gaussian_blur", "turn", "turn_sources"]
