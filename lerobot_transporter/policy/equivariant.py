"""Rotation-equivariant Transporter (``backbone="equivariant"``; after Huang et al., "Equivariant
Transporter Network", RSS 2022): the pick FCN and the transport's key and query FCNs are C_N
group CNNs (N = ``group_order`` in 1, 2, 4), written here in plain torch, no extra dependency.

Feature maps of the group CNNs are regular-representation fields: (B, C * N, H, W), channel
``c * N + g`` = field c at group element g. The group element r (rotation by r * 360 / N deg,
``torch.rot90(x, r, dims=(-2, -1))`` on the pixel grid, exact for N | 4) acts on them by rotating
the map spatially and rolling every field's N group channels by +r. Every layer commutes with
that action:

* ``LiftingConv``: scalar input channels -> regular fields; output channel (c, g) uses the kernel
  rotated by g. ``GroupConv``: regular -> regular; output (c, g) uses the kernel rotated by g with
  its input group axis rolled by g. Odd kernels, "same" zero padding; one bias per field.
* ReLU, residual adds and biases are pointwise per field, so they commute too.
* Down-sampling (ResNet43_8s' stride 2) and the bilinear x2 up-sampling must be symmetric under
  rot90 of the whole map: on an even grid (side a multiple of 8, rotated about its centre, a pixel
  corner) a 2 x 2 average pool (x 2) and ``align_corners=False`` up-sampling are; on an odd grid
  (side 8k+1, rotated about its centre pixel) keeping the pixels 0, 2, ..., 2m and
  ``align_corners=True`` up-sampling to 2n-1 are. ``EquivariantResNet`` picks
  by the input's parity: the pick and key inputs are even (320 x 320, 384 x 224), the query
  window odd (97 x 97 for a 64 px crop).

Pick (``EquivariantAttention``): the FCN's last stage has one regular field, averaged over its N
group channels -> an invariant (scalar) logit map: rotating the scene by a group element rotates
the pick logits.

Place (``EquivariantTransport``): key FCN on the padded scene and query FCN on ONE odd window
around the pick (side ``equivariant_query_window(crop)``, big enough to hold the crop turned by
any angle), both with max(1, transport_channels // N) regular output fields: ``transport_channels``
counts correlation channels, as every stage width does (3 -> one field of 4 channels at N = 4,
about the paper model's 3; the FFT correlation's cost grows with them). The kernel of bin k (angle theta_k = k * 360 / n) is the query feature map
sampled at the crop's offsets turned by theta_k (the nearest-neighbour map of the paper's
``rotated_crops``), with the group channels rolled by j(k) = the group element nearest theta_k.
For bins that are group elements this is the group action itself, exact; for the others it
approximates the action by the nearest group element plus a spatial turn of the residual angle.
Either way the place logits are exactly equivariant to group rotations of the scene (all bins:
the map rotates, the bins stay, as the relative place angle stays) and of the picked object alone
(the bins shift by n / N), since nearest-neighbour rounding commutes with rot90. The cross-
correlation and its 36 bins are the paper model's (``networks.CORRELATIONS``), so the losses,
labels, augmentation and ``select_action`` are reused unchanged.

SE(3) place (``EquivariantTransportSE3``, ``place_head="se3"``): the SE(2) logits as above plus
the paper's regression pair as C_N FCNs; z from invariant correlations, the world tilt (roll,
pitch) from per-group-channel ones as a vector that turns with the scene (class docstring).

Widths: every ``ResNet43_8s`` stage width w becomes max(1, w // N) regular fields, i.e. about the
same number of channels and convolution FLOPs per forward as the plain FCN and 1/N of its
parameters.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
import torch.utils.checkpoint
from torch import Tensor, nn

from .networks import (
    CORRELATIONS,
    ENCODER_STRIDES,
    PAPER_WIDTHS,
    SE3_DOFS,
    Attention,
    RegressionMLP,
    Transport,
    correlate_window,
    rotated_crops,
    window_indices,
)
from .preprocessing import pad_and_normalize

#: Group orders N of C_N whose rotations are exact on the pixel grid (rot90 steps).
GROUP_ORDERS = (1, 2, 4)


def _rot(w: Tensor, r: int) -> Tensor:
    """The kernel / map ``w`` (..., k, k) rotated by r * 90 deg (identity for 1 x 1 kernels)."""
    return w if r % 4 == 0 or w.shape[-1] == 1 else torch.rot90(w, r, dims=(-2, -1))


def _glorot(param: Tensor, fan_in: int, fan_out: int) -> None:
    bound = math.sqrt(6.0 / (fan_in + fan_out))  # Keras glorot-uniform on the expanded kernel
    nn.init.uniform_(param, -bound, bound)


class LiftingConv(nn.Module):
    """Scalar channels (B, cin, H, W) -> regular fields (B, cout * N, H, W): output channel
    (c, g) is the cross-correlation with ``weight[c]`` rotated by g * 360 / N deg."""

    def __init__(self, cin: int, cout: int, k: int, group_order: int):
        super().__init__()
        self.n, self.k = group_order, k
        self.weight = nn.Parameter(torch.empty(cout, cin, k, k))
        self.bias = nn.Parameter(torch.zeros(cout))
        _glorot(self.weight, cin * k * k, cout * group_order * k * k)

    def expanded(self) -> Tensor:
        n, step = self.n, 4 // self.n
        w = torch.stack([_rot(self.weight, g * step) for g in range(n)], dim=1)  # (cout, N, cin, k, k)
        return w.reshape(-1, *self.weight.shape[1:])

    def forward(self, x: Tensor) -> Tensor:
        return F.conv2d(x, self.expanded(), self.bias.repeat_interleave(self.n), padding=self.k // 2)


class GroupConv(nn.Module):
    """Regular fields (B, cin * N, H, W) -> regular fields (B, cout * N, H, W): output (c, g)
    uses ``weight[c]`` (cin, N, k, k) rotated by g * 360 / N deg with its group axis rolled by g."""

    def __init__(self, cin: int, cout: int, k: int, group_order: int):
        super().__init__()
        self.n, self.k = group_order, k
        self.weight = nn.Parameter(torch.empty(cout, cin, group_order, k, k))
        self.bias = nn.Parameter(torch.zeros(cout))
        _glorot(self.weight, cin * group_order * k * k, cout * group_order * k * k)

    def expanded(self) -> Tensor:
        n, step = self.n, 4 // self.n
        w = torch.stack([_rot(torch.roll(self.weight, g, dims=2), g * step) for g in range(n)], dim=1)
        cout, _, cin = w.shape[:3]
        return w.reshape(cout * n, cin * n, self.k, self.k)

    def forward(self, x: Tensor) -> Tensor:
        return F.conv2d(x, self.expanded(), self.bias.repeat_interleave(self.n), padding=self.k // 2)


def downsample(x: Tensor, odd: bool) -> Tensor:
    """Halve the resolution, symmetrically under rot90 of the whole map. Odd grid (2m+1): keep
    pixels 0, 2, ..., 2m (ResNet43_8s' stride-2 1x1 conv exactly). Even grid: stride 2 would
    keep one corner of every 2 x 2 block, so the block's mean, times 2 to keep the variance of
    uncorrelated features as the subsampling does (a plain mean shrinks the logits at
    initialisation ~10x and slowed training on a fixed batch)."""
    return x[..., ::2, ::2] if odd else 2.0 * F.avg_pool2d(x, 2)


def upsample(x: Tensor, odd: bool) -> Tensor:
    """Bilinear x2 (even grid: n -> 2n, ``align_corners=False``; odd grid: n -> 2n-1,
    ``align_corners=True``), both symmetric under rot90."""
    if odd:
        h, w = x.shape[-2:]
        return F.interpolate(x, size=(2 * h - 1, 2 * w - 1), mode="bilinear", align_corners=True)
    return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)


class GroupBottleneck(nn.Module):
    """``networks.Bottleneck`` with group convs: 1x1 -> 3x3 -> 1x1, ReLU between, residual add,
    ReLU after unless ``activation`` is False; ``project``: 1x1 group-conv shortcut. Stride 2 is
    a ``downsample`` before the first 1x1 conv and the shortcut."""

    def __init__(self, cin: int, width: int, cout: int, group_order: int, stride: int = 1, project: bool = False,
                 activation: bool = True):
        super().__init__()
        if not project and (cin != cout or stride != 1):
            raise ValueError("an identity block needs cin == cout and stride 1")
        self.conv1 = GroupConv(cin, width, 1, group_order)
        self.conv2 = GroupConv(width, width, 3, group_order)
        self.conv3 = GroupConv(width, cout, 1, group_order)
        self.shortcut = GroupConv(cin, cout, 1, group_order) if project else None
        self.stride = stride
        self.activation = activation

    def forward(self, x: Tensor, odd: bool) -> Tensor:
        if self.stride == 2:
            x = downsample(x, odd)
        y = F.relu(self.conv1(x))
        y = F.relu(self.conv2(y))
        y = self.conv3(y)
        y = y + (self.shortcut(x) if self.shortcut is not None else x)
        return F.relu(y) if self.activation else y


class GroupStage(nn.Module):
    """A projecting block then an identity block (``networks._stage``)."""

    def __init__(self, cin: int, width: int, cout: int, group_order: int, stride: int = 1, activation: bool = True):
        super().__init__()
        self.blocks = nn.ModuleList([
            GroupBottleneck(cin, width, cout, group_order, stride, project=True, activation=activation),
            GroupBottleneck(cout, width, cout, group_order, 1, project=False, activation=activation),
        ])

    def forward(self, x: Tensor, odd: bool) -> Tensor:
        for block in self.blocks:
            x = block(x, odd)
        return x


def equivariant_fields(widths: tuple[int, ...], group_order: int) -> tuple[int, ...]:
    """ResNet43_8s stage widths -> numbers of regular fields: max(1, w // N) (about the plain
    FCN's channel count and FLOPs, 1/N of its parameters)."""
    return tuple(max(1, w // group_order) for w in widths)


class EquivariantResNet(nn.Module):
    """C_N-equivariant ResNet43_8s: lifting 3x3 stem + ReLU, group stages 64 (s1), 128 (s2),
    256 (s2), 512 (s2), 256 (s1), up x2, 128, up x2, 64, up x2, final stage (widths as
    ``equivariant_fields``) with ``out_fields`` regular output fields and no ReLU. ``invariant``:
    the output fields are averaged over their N group channels -> (B, out_fields, H, W) scalar
    maps; else (B, out_fields * N, H, W) regular fields.

    Input sides: multiples of 8 (even grid, rotated about the centre corner) or 8k+1 (odd grid,
    rotated about the centre pixel); square for the 90 deg rotations to map the input onto itself.
    ``checkpoint``: as ``ResNet43_8s.checkpoint`` (recompute the forward in the backward).
    """

    CHECKPOINT_PIXELS = 320 * 320

    def __init__(self, in_channels: int, out_fields: int, widths: tuple[int, ...] = PAPER_WIDTHS,
                 group_order: int = 4, invariant: bool = False):
        super().__init__()
        if group_order not in GROUP_ORDERS:
            raise ValueError(f"group_order: expected one of {GROUP_ORDERS} (rotations exact on the pixel grid), "
                             f"got {group_order}")
        if len(widths) != 9:
            raise ValueError(f"EquivariantResNet widths: expected 9 numbers, got {widths}")
        self.group_order = group_order
        self.invariant = invariant
        self.checkpoint = False
        f = equivariant_fields(widths, group_order)
        self.stem = LiftingConv(in_channels, f[0], 3, group_order)
        enc, cin = [], f[0]
        for width, stride in zip(f[1:6], ENCODER_STRIDES, strict=True):
            enc.append(GroupStage(cin, width, width, group_order, stride))
            cin = width
        self.encoder = nn.ModuleList(enc)
        self.dec1 = GroupStage(cin, f[6], f[6], group_order)
        self.dec2 = GroupStage(f[6], f[7], f[7], group_order)
        self.head = GroupStage(f[7], f[8], out_fields, group_order, activation=False)

    def forward(self, x: Tensor) -> Tensor:
        h, w = x.shape[-2:]
        odd = h % 2 == 1
        if (w % 2 == 1) != odd or (h - odd) % 8 or (w - odd) % 8:
            raise ValueError(f"EquivariantResNet: input sides must both be multiples of 8 or both 8k+1, got {h}x{w}")
        if self.checkpoint and torch.is_grad_enabled():
            per_chunk = max(1, self.CHECKPOINT_PIXELS // (h * w))
            return torch.cat([torch.utils.checkpoint.checkpoint(self._forward, c, odd, use_reentrant=False)
                              for c in x.split(per_chunk)])
        return self._forward(x, odd)

    def _forward(self, x: Tensor, odd: bool) -> Tensor:
        nhwc = not torch.is_grad_enabled() and x.device.type == "cpu"  # as ResNet43_8s._forward
        if nhwc:
            x = x.contiguous(memory_format=torch.channels_last)
        x = F.relu(self.stem(x))
        for stage in self.encoder:
            x = stage(x, odd)
        x = self.dec1(upsample(x, odd), odd)
        x = self.dec2(upsample(x, odd), odd)
        x = self.head(upsample(x, odd), odd)
        if self.invariant:
            x = x.unflatten(1, (-1, self.group_order)).mean(2)
        return x.contiguous() if nhwc else x


class EquivariantAttention(Attention):
    """``networks.Attention`` (same padding and output (B, H, W) logits) with an invariant
    ``EquivariantResNet`` (one field, averaged over the group) as its FCN."""

    def __init__(self, widths: tuple[int, ...] = PAPER_WIDTHS, padding: str = "square", group_order: int = 4):
        nn.Module.__init__(self)
        if padding not in ("square", "none"):
            raise ValueError(f"attention padding: expected 'square' or 'none', got {padding!r}")
        self.padding = padding
        self.net = EquivariantResNet(6, 1, widths, group_order, invariant=True)


def equivariant_query_window(crop_size: int) -> int:
    """Odd side 8k+1 [px] of the window the equivariant query FCN sees: holds the crop_size + 1
    kernel turned by any angle about its centre pixel, +-1 px of rounding (97 for 64)."""
    need = 2 * (math.ceil(crop_size / 2 * math.sqrt(2)) + 1) + 1
    return 8 * math.ceil((need - 1) / 8) + 1


def bin_group_elements(n_rotations: int, group_order: int) -> Tensor:
    """j(k) (n,) long: the group element nearest bin k's angle, floor(k N / n + 1/2) mod N, so
    j(k + n / N) = j(k) + 1."""
    k = torch.arange(n_rotations)
    return torch.div(2 * k * group_order + n_rotations, 2 * n_rotations, rounding_mode="floor") % group_order


class EquivariantTransport(Transport):
    """``networks.Transport`` with C_N-equivariant key and query FCNs (max(1, ``out_channels`` // N)
    regular fields each: ``out_channels`` counts channels, like the stage widths); the query FCN runs once per pick, on an odd window centred on it, and
    the n bins' kernels come from the group structure (module docstring). Output: logits
    (B, n, H, W), the same correlation as the paper model's."""

    def __init__(self, n_rotations: int = 36, crop_size: int = 64, out_channels: int = 3,
                 widths: tuple[int, ...] = PAPER_WIDTHS, correlation: str = "fft", group_order: int = 4):
        nn.Module.__init__(self)  # Transport's attributes, without its plain FCNs
        if correlation not in CORRELATIONS:
            raise ValueError(f"correlation: expected one of {sorted(CORRELATIONS)}, got {correlation!r}")
        if n_rotations % group_order:
            raise ValueError(f"n_rotations ({n_rotations}) must be a multiple of group_order ({group_order})")
        self.n_rotations = n_rotations
        self.crop_size = crop_size
        self.pad = crop_size // 2
        self.correlation = correlation
        self.query_mode = "equivariant"
        self.group_order = group_order
        fields = max(1, out_channels // group_order)
        self.key = EquivariantResNet(6, fields, widths, group_order)
        self.query = EquivariantResNet(6, fields, widths, group_order)
        self.register_buffer("bin_elements", bin_group_elements(n_rotations, group_order), persistent=False)

    def query_window(self, raw: Tensor, p0: Tensor) -> Tensor:
        """(B, 6, s, s) padded + normalised input window of odd side s centred on the picks ``p0``."""
        side = equivariant_query_window(self.crop_size)
        r = side // 2
        big = pad_and_normalize(raw, r, r)
        return torch.stack([big[b, :, int(p0[b, 0]):int(p0[b, 0]) + side, int(p0[b, 1]):int(p0[b, 1]) + side]
                            for b in range(raw.shape[0])])

    def kernels_from_window(self, window: Tensor, query: nn.Module | None = None, bins: Tensor | None = None) -> Tensor:
        """Kernels (B, m, d * N, crop+1, crop+1) of all n bins (or ``bins`` (B, m)) from the query
        FCN on the odd ``window`` (B, 6, s, s): its feature map sampled at the crop offsets turned
        by theta_k about the centre, group channels rolled by j(k)."""
        feats = (query or self.query)(window)  # (B, d * N, s, s)
        B, C, s = feats.shape[0], feats.shape[1], feats.shape[-1]
        k = self.crop_size + 1
        centre = torch.full((B, 2), s // 2 - self.pad, dtype=torch.long, device=feats.device)
        q = rotated_crops(feats, centre, self.n_rotations, k, self.pad, bins)  # (B, m, d * N, k, k)
        n = self.group_order
        j = self.bin_elements.to(feats.device)
        j = j.view(1, -1).expand(B, -1) if bins is None else j[bins]  # (B, m)
        g = torch.arange(n, device=feats.device)
        src = torch.remainder(g.view(1, 1, n) - j.unsqueeze(-1), n)  # (B, m, N): rolled by +j
        idx = (torch.arange(C // n, device=feats.device).view(1, 1, -1, 1) * n + src.unsqueeze(2)).flatten(2)
        return torch.gather(q, 2, idx.view(*idx.shape, 1, 1).expand(-1, -1, -1, k, k))

    def query_kernels(self, raw: Tensor, x: Tensor, p0: Tensor, query: nn.Module, bins: Tensor | None = None) -> Tensor:
        return self.kernels_from_window(self.query_window(raw, p0), query, bins)


def group_world_angles(group_order: int) -> tuple[Tensor, Tensor]:
    """(cos, sin) (N,) of the world yaw of each group element g: ``torch.rot90`` by g * 4 / N
    quarter turns maps pixel (x = col, y = row) to (y, -x), the world rotation Rz(-g 360 / N deg)
    (``augmentation.transform_yaw``'s convention). Multiples of 90 deg, so exact integers."""
    angles = [-2 * math.pi * g / group_order for g in range(group_order)]
    return (torch.tensor([float(round(math.cos(a))) for a in angles], dtype=torch.float64),
            torch.tensor([float(round(math.sin(a))) for a in angles], dtype=torch.float64))


class EquivariantTransportSE3(EquivariantTransport):
    """``networks.TransportSE3`` (the hybrid SE(3) place head) on the equivariant backbone.

    The SE(2) logits are ``EquivariantTransport``'s. The regression has its own C_N key / query
    pair (``rpz_key``, ``rpz_query``: ``channels // N`` regular fields each, split in three equal
    slices of fields for z, roll and pitch; the query runs once per pick, as the SE(2) one) and
    reads its correlations in the same ``window`` x ``window``, +-``rot_window`` bin
    neighbourhood as the paper model's head, through one ``RegressionMLP`` per DoF:

    * z (the place height) is invariant under rotations of the scene: the z slice's correlation
      summed over its fields and group channels, through the z MLP;
    * the tilt (roll, pitch) is the world-axes rotation vector of the target's swing
      (``se3_labels``, ``tilt_frame="world"``), which turns with the scene: a 2-vector field.
      The roll and pitch slices are correlated per group channel g (summed over their fields
      only): values a_g, b_g that a group element r shifts to g + r. Their MLPs map them one by
      one, and the tilt is ``sum_g mlp_roll(a_g) e(phi_g) + mlp_pitch(b_g) e(phi_g + 90 deg)``,
      with phi_g the world angle of group element g (``group_world_angles``): rotating the
      scene by r turns the tilt by phi_r, exactly. With N = 1 this is the paper model's head.

    Only the paper's evaluated configuration is offered: separate regression networks, values
    summed over the slice's channels, the "world" tilt frame (the Euler "yaw" split is not a
    vector field under scene rotations).
    """

    def __init__(self, n_rotations: int = 36, crop_size: int = 64, logit_channels: int = 3, channels: int = 24,
                 widths: tuple[int, ...] = PAPER_WIDTHS, correlation: str = "fft", window: int = 7,
                 rot_window: int = 1, mlp_width: int = 32, group_order: int = 4):
        super().__init__(n_rotations, crop_size, logit_channels, widths, correlation, group_order)
        fields = channels // group_order
        if channels % group_order or fields % 3 or fields == 0:
            raise ValueError(f"EquivariantTransportSE3: channels ({channels}) must be group_order ({group_order}) "
                             f"x a positive multiple of 3 regular fields")
        self.window = window
        self.rot_window = rot_window
        self.rpz_key = EquivariantResNet(6, fields, widths, group_order)
        self.rpz_query = EquivariantResNet(6, fields, widths, group_order)
        s = fields // 3 * group_order  # channels per DoF slice: whole fields
        self.slices = {dof: slice(i * s, (i + 1) * s) for i, dof in enumerate(SE3_DOFS)}
        self.mlps = nn.ModuleDict({dof: RegressionMLP(mlp_width, 1) for dof in SE3_DOFS})
        cos, sin = group_world_angles(group_order)
        self.register_buffer("cos_g", cos.float(), persistent=False)
        self.register_buffer("sin_g", sin.float(), persistent=False)

    def regression_parameters(self) -> list[nn.Parameter]:
        """The MLPs and the ``rpz_key`` / ``rpz_query`` FCNs (as ``TransportSE3``'s)."""
        return [p for m in (self.mlps, self.rpz_key, self.rpz_query) for p in m.parameters()]

    def regress(self, raw: Tensor, p0: Tensor, p1: Tensor, bins: Tensor, features: tuple[Tensor, Tensor] | None = None,
                correlation: str | None = None) -> tuple[dict[str, Tensor], Tensor]:
        """As ``TransportSE3.regress``: ({dof: (B, m, window, window)}, validity mask) around the
        place pixels ``p1`` (B, 2) and bins ``bins`` (B,) for picks ``p0`` (B, 2). ``features``
        (the SE(2) pair's) is unused: the regression networks are separate."""
        H, W = raw.shape[-2], raw.shape[-1]
        ks, valid = window_indices(p1, bins, self.n_rotations, (H, W), self.window, self.rot_window)
        x = pad_and_normalize(raw, self.pad, self.pad)
        key = self.rpz_key(x)  # (B, F * N, H + 2 pad, W + 2 pad)
        kernel = self.query_kernels(raw, x, p0, self.rpz_query, bins=ks)  # (B, m, F * N, crop + 1, crop + 1)
        own = torch.arange(ks.shape[1], device=ks.device).expand_as(ks)
        corr = correlation or self.correlation
        n = self.group_order
        # the correlations and MLPs run in the MLPs' dtype (float32 under a bfloat16 autocast of the FCNs)
        dtype = self.mlps["z"].net[0].weight.dtype
        with torch.autocast(key.device.type, enabled=False):
            key, kernel = key.to(dtype), kernel.to(dtype)
            sl = self.slices["z"]
            z = self.mlps["z"](correlate_window(key[:, sl], kernel[:, :, sl], p1, own, self.window, corr))
            per_group = {}
            for dof in ("roll", "pitch"):
                sl = self.slices[dof]
                v = correlate_window(key[:, sl], kernel[:, :, sl], p1, own, self.window, corr, per_channel=True)
                per_group[dof] = self.mlps[dof](v.unflatten(-1, (-1, n)).sum(-2))  # (B, m, w, w, N)
            a, b = per_group["roll"], per_group["pitch"]
            cos, sin = self.cos_g.to(a), self.sin_g.to(a)
            roll = (a * cos - b * sin).sum(-1)  # a e(phi) + b e(phi + 90 deg), x component
            pitch = (a * sin + b * cos).sum(-1)  # y component
        return {"z": z, "roll": roll, "pitch": pitch}, valid
