"""Transporter networks (torch only): ResNet43_8s FCN, attention (pick), transport (place),
rotated query crops and three interchangeable implementations of the 36-rotation
cross-correlation (reference loop, grouped conv2d, FFT).

Tensors are channel-first: images (B, C, H, W); pixels (B, 2) long (row, col).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
import torch.utils.checkpoint
from torch import Tensor, nn

from .preprocessing import pad_and_normalize

#: Stage widths of ResNet43_8s at paper size: stem, 5 encoder stages (64 s1, 128 s2, 256 s2,
#: 512 s2, 256 s1), 2 decoder stages after upsampling (128, 64) and the final stage (16).
PAPER_WIDTHS = (64, 64, 128, 256, 512, 256, 128, 64, 16)
ENCODER_STRIDES = (1, 2, 2, 2, 1)


def _conv(cin: int, cout: int, k: int, stride: int = 1) -> nn.Conv2d:
    conv = nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=True)
    nn.init.xavier_uniform_(conv.weight)  # Keras glorot-uniform, zero bias
    nn.init.zeros_(conv.bias)
    return conv


class Bottleneck(nn.Module):
    """1x1 -> 3x3 ('same') -> 1x1, all with bias, ReLU between; residual add; ReLU after the
    add unless ``activation`` is False. ``project`` adds the 1x1 projection shortcut (the
    "conv block"); the stride sits on the first 1x1 conv and on the shortcut (ResNet-v1)."""

    def __init__(self, cin: int, width: int, cout: int, stride: int = 1, project: bool = False,
                 activation: bool = True):
        super().__init__()
        self.conv1 = _conv(cin, width, 1, stride)
        self.conv2 = _conv(width, width, 3)
        self.conv3 = _conv(width, cout, 1)
        self.shortcut = _conv(cin, cout, 1, stride) if project else None
        if not project and (cin != cout or stride != 1):
            raise ValueError("an identity block needs cin == cout and stride 1")
        self.activation = activation

    def forward(self, x: Tensor) -> Tensor:
        y = F.relu(self.conv1(x))
        y = F.relu(self.conv2(y))
        y = self.conv3(y)
        y = y + (self.shortcut(x) if self.shortcut is not None else x)
        return F.relu(y) if self.activation else y


def _stage(cin: int, width: int, cout: int, stride: int = 1, activation: bool = True) -> nn.Sequential:
    return nn.Sequential(
        Bottleneck(cin, width, cout, stride, project=True, activation=activation),
        Bottleneck(cout, width, cout, 1, project=False, activation=activation),
    )


class ResNet43_8s(nn.Module):
    """Ravens' ResNet43_8s: conv3x3 stem + ReLU, stages 64 (s1), 128 (s2), 256 (s2), 512 (s2),
    256 (s1), bilinear x2, 128, bilinear x2, 64, bilinear x2, final stage of width 16 with
    ``out_channels`` outputs and no ReLU. Output resolution = input resolution (input sides
    must be multiples of 8). 9,833,203 parameters for 6 -> 1 at paper size.

    ``widths`` (9 numbers, see ``PAPER_WIDTHS``) is only changed for tests and smoke runs.
    """

    #: With ``checkpoint`` on, the pixel budget [px] of one recomputed chunk of images: a
    #: 320 x 320 pick input, one 384 x 224 key input or 25 64 x 64 query crops.
    CHECKPOINT_PIXELS = 320 * 320

    def __init__(self, in_channels: int, out_channels: int, widths: tuple[int, ...] = PAPER_WIDTHS):
        super().__init__()
        #: Activation checkpointing in training: keep only the input, recompute the forward
        #: during the backward in chunks of at most CHECKPOINT_PIXELS pixels (same numbers).
        self.checkpoint = False
        if len(widths) != 9:
            raise ValueError(f"ResNet43_8s widths: expected 9 numbers, got {widths}")
        w = list(widths)
        self.stem = _conv(in_channels, w[0], 3)
        enc = []
        cin = w[0]
        for width, stride in zip(w[1:6], ENCODER_STRIDES, strict=True):
            enc.append(_stage(cin, width, width, stride))
            cin = width
        self.encoder = nn.Sequential(*enc)
        self.dec1 = _stage(cin, w[6], w[6])
        self.dec2 = _stage(w[6], w[7], w[7])
        self.head = _stage(w[7], w[8], out_channels, activation=False)

    @staticmethod
    def _up(x: Tensor) -> Tensor:
        return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)

    def forward(self, x: Tensor) -> Tensor:
        if self.checkpoint and torch.is_grad_enabled():
            per_chunk = max(1, self.CHECKPOINT_PIXELS // (x.shape[-2] * x.shape[-1]))
            return torch.cat([torch.utils.checkpoint.checkpoint(self._forward, c, use_reentrant=False)
                              for c in x.split(per_chunk)])
        return self._forward(x)

    def _forward(self, x: Tensor) -> Tensor:
        # Without autograd (inference) the convolutions run channels-last: oneDNN's NHWC
        # kernels are 1.5x faster in float32 and several times faster in bfloat16 on this
        # CPU class (benchmarks/results/policy_speed.md); the numbers are the same up to float
        # rounding. Training stays NCHW: torch 2.11's CPU backward through this network
        # aborts ("double free or corruption") with channels-last activations.
        nhwc = not torch.is_grad_enabled() and x.device.type == "cpu"
        if nhwc:
            x = x.contiguous(memory_format=torch.channels_last)
        x = F.relu(self.stem(x))
        x = self.encoder(x)
        x = self.dec1(self._up(x))
        x = self.dec2(self._up(x))
        x = self.head(self._up(x))
        return x.contiguous() if nhwc else x


def scaled_widths(divisor: int) -> tuple[int, ...]:
    """Paper widths divided by ``divisor`` (at least 1 channel each)."""
    return tuple(max(1, w // divisor) for w in PAPER_WIDTHS)


# --------------------------------------------------------------------------------------
# Attention (pick)
# --------------------------------------------------------------------------------------


#: How the pick FCN sees the image: "square" (the paper's: zero-padded to a square, as the
#: original pads for its rotations) or "none" (the image as it is: half the pixels at 320x160).
ATTENTION_PADDINGS = ("square", "none")


class Attention(nn.Module):
    """Pick FCN over the 6-channel input, normalised after padding; one output channel cropped
    back to (H, W). Returns logits (B, H, W) (softmax over all pixels is applied by the loss /
    argmax). ``padding="square"`` (the paper's) zero-pads the input to a square first;
    ``"none"`` runs the FCN on the (H, W) image itself (sides multiples of 8)."""

    def __init__(self, widths: tuple[int, ...] = PAPER_WIDTHS, padding: str = "square"):
        super().__init__()
        if padding not in ATTENTION_PADDINGS:
            raise ValueError(f"attention padding: expected one of {ATTENTION_PADDINGS}, got {padding!r}")
        self.padding = padding
        self.net = ResNet43_8s(6, 1, widths)

    def forward(self, raw: Tensor) -> Tensor:
        H, W = raw.shape[-2:]
        side = max(H, W) if self.padding == "square" else None
        pr, pc = ((side - H) // 2, (side - W) // 2) if side else (0, 0)
        x = pad_and_normalize(raw, pr, pc)
        out = self.net(x)[:, 0]
        return out[:, pr:pr + H, pc:pc + W]


# --------------------------------------------------------------------------------------
# Transport (place)
# --------------------------------------------------------------------------------------


def rotation_offsets(n_rotations: int, crop_size: int, pad: int, device=None) -> tuple[Tensor, Tensor]:
    """Integer (d_row, d_col) offsets (n, crop*crop) from the pivot that crop pixel (i, j) of
    bin k samples: nearest of ``R(+k 2pi/n) @ (j - pad, i - pad)`` in (col, row) coordinates."""
    ij = torch.arange(crop_size, dtype=torch.float64) - pad
    ii, jj = torch.meshgrid(ij, ij, indexing="ij")  # row offset, col offset
    th = torch.arange(n_rotations, dtype=torch.float64) * (2 * math.pi / n_rotations)
    c, s = torch.cos(th).view(-1, 1, 1), torch.sin(th).view(-1, 1, 1)
    dx = c * jj - s * ii
    dy = s * jj + c * ii
    dr = torch.round(dy).long().view(n_rotations, -1)
    dc = torch.round(dx).long().view(n_rotations, -1)
    return dr.to(device), dc.to(device)


def rotated_crops(img: Tensor, p0: Tensor, n_rotations: int, crop_size: int, pad: int,
                  bins: Tensor | None = None) -> Tensor:
    """The query crops: (B, C, Hp, Wp) padded+normalised images, pick pixels (B, 2) in UNPADDED
    coordinates -> (B, n, C, crop, crop); with ``bins`` (B, m) only those bins' crops,
    (B, m, C, crop, crop).

    Crop k is the image rotated about the pick pixel (``p0 + pad``) by ``+k 2pi/n`` with the
    output->input mapping ``src = pivot + R(theta_k) (q - pivot)`` (x = col, y = row), nearest
    neighbour, 0 outside the padded image; then the crop whose top-left corner is the pick
    pixel in padded coordinates (i.e. centred on the pick).
    """
    B, C, Hp, Wp = img.shape
    dr, dc = rotation_offsets(n_rotations, crop_size, pad, img.device)  # (n, K)
    dr, dc = (dr.unsqueeze(0), dc.unsqueeze(0)) if bins is None else (dr[bins], dc[bins])  # (1 or B, m, K)
    m = dr.shape[1]
    r = p0[:, 0].view(B, 1, 1) + pad + dr  # (B, m, K)
    c = p0[:, 1].view(B, 1, 1) + pad + dc
    valid = (r >= 0) & (r < Hp) & (c >= 0) & (c < Wp)
    idx = (r.clamp(0, Hp - 1) * Wp + c.clamp(0, Wp - 1)).view(B, 1, -1)  # (B, 1, m*K)
    flat = img.reshape(B, C, Hp * Wp)
    out = torch.gather(flat, 2, idx.expand(B, C, idx.shape[-1]))  # (B, C, m*K)
    out = out * valid.view(B, 1, -1).to(img.dtype)
    return out.view(B, C, m, crop_size, crop_size).permute(0, 2, 1, 3, 4)


def correlate_reference(key: Tensor, kernel: Tensor) -> Tensor:
    """Straightforward cross-correlation: loop over samples and rotations.

    key (B, C, Hk, Wk), kernel (B, n, C, kh, kw) -> (B, n, Hk-kh+1, Wk-kw+1) ('VALID')."""
    B, n = kernel.shape[:2]
    rows = []
    for b in range(B):
        per_rot = [F.conv2d(key[b:b + 1], kernel[b, k:k + 1]) for k in range(n)]
        rows.append(torch.cat(per_rot, dim=1))
    return torch.cat(rows, dim=0)


def correlate_grouped(key: Tensor, kernel: Tensor) -> Tensor:
    """One grouped conv2d over the whole batch (groups = B)."""
    B, n, C, kh, kw = kernel.shape
    out = F.conv2d(key.reshape(1, B * C, *key.shape[-2:]), kernel.reshape(B * n, C, kh, kw), groups=B)
    return out.view(B, n, *out.shape[-2:])


def _sum_of_products(pairs) -> Tensor:
    """``sum(x * y for x, y in pairs)`` accumulated in place: a loop over 3-24 channels or 36
    bins, with no temporary the size of the whole product (einsum permutes and copies into a
    bmm here, several times slower on CPU)."""
    out = None
    for x, y in pairs:
        out = x * y if out is None else out.add_(x * y)
    return out


def _irfft2_corner(spec: Tensor, size: tuple[int, int], keep: tuple[int, int]) -> Tensor:
    """``irfft2(spec, s=size)[..., :keep[0], :keep[1]]`` computing only what is kept: the
    inverse FFT along the rows first, cut to ``keep[0]`` rows, then the inverse real FFT along
    the columns of those rows alone (the kernel gradient keeps 65 of 384 rows)."""
    rows = torch.fft.ifft(spec, n=size[0], dim=-2)[..., : keep[0], :]
    return torch.fft.irfft(rows, n=size[1], dim=-1)[..., : keep[1]]


class _FFTCorrelation(torch.autograd.Function):
    """'VALID' cross-correlation through real FFTs of the key's size, with a hand-written
    backward that stays in real FFTs too (autograd's own backward of ``rfft2`` with zero
    padding runs complex full-size FFTs of the padded kernels, a third of a CPU training step
    at 1/8 width).

    Forward: ``out[b,n] = irfft2(sum_c K[b,c] conj(Q[b,n,c]))`` cropped to the valid window, with
    ``K = rfft2(key)`` and ``Q = rfft2(kernel)`` zero-padded to the key's size. Neither the
    forward nor the gradients wrap around: every index they use stays inside the key.
    Backward, with ``G = rfft2(grad)`` (grad zero-padded to the key's size):
    ``grad_key = irfft2(sum_n G[b,n] Q[b,n,c])`` (the full convolution of grad with the kernel)
    and ``grad_kernel = irfft2(K[b,c] conj(G[b,n]))`` cropped to the kernel's size, of which only
    the kernel's rows and columns are computed (``_irfft2_corner``). Channel and bin sums run as
    loops (``_sum_of_products``); same numbers as the einsum form up to float rounding.
    """

    @staticmethod
    def forward(ctx, key: Tensor, kernel: Tensor) -> Tensor:
        kh, kw = kernel.shape[-2:]
        Hk, Wk = key.shape[-2:]
        fk = torch.fft.rfft2(key, s=(Hk, Wk))  # (B, C, Hk, Wk//2+1)
        fq = torch.fft.rfft2(kernel, s=(Hk, Wk))  # (B, n, C, ...)
        # (B, n, Hk, Wk//2+1): sum over the channels c of K[b, c] conj(Q[b, n, c])
        prod = _sum_of_products((fk[:, c].unsqueeze(1), fq[:, :, c].conj()) for c in range(fk.shape[1]))
        out = torch.fft.irfft2(prod, s=(Hk, Wk))[..., : Hk - kh + 1, : Wk - kw + 1]
        ctx.save_for_backward(fk, fq)
        ctx.shapes = (Hk, Wk, kh, kw)
        return out.contiguous()

    @staticmethod
    def backward(ctx, grad: Tensor):
        fk, fq = ctx.saved_tensors
        Hk, Wk, kh, kw = ctx.shapes
        fg = torch.fft.rfft2(grad, s=(Hk, Wk))  # (B, n, Hk, Wk//2+1)
        grad_key = grad_kernel = None
        if ctx.needs_input_grad[0]:
            # (B, C, Hk, Wk//2+1): sum over the bins n of G[b, n] Q[b, n, c]
            spec = _sum_of_products((fg[:, k].unsqueeze(1), fq[:, k]) for k in range(fq.shape[1]))
            grad_key = torch.fft.irfft2(spec, s=(Hk, Wk))  # (B, C, Hk, Wk)
        if ctx.needs_input_grad[1]:
            prod = fk.unsqueeze(1) * fg.conj().unsqueeze(2)  # (B, n, C, Hk, Wk//2+1)
            grad_kernel = _irfft2_corner(prod, (Hk, Wk), (kh, kw)).contiguous()
        return grad_key, grad_kernel


def correlate_fft(key: Tensor, kernel: Tensor) -> Tensor:
    """Cross-correlation through real FFTs of the key's size (no wrap-around inside the VALID
    window); channels summed in the frequency domain; backward in real FFTs as well
    (``_FFTCorrelation``). Computed in float32 or better."""
    dtype = key.dtype if key.dtype == torch.float64 else torch.float32
    return _FFTCorrelation.apply(key.to(dtype), kernel.to(dtype)).to(key.dtype)


CORRELATIONS = {"reference": correlate_reference, "grouped": correlate_grouped, "fft": correlate_fft}


#: How the transport's query features reach the n rotation bins: "crops" (the paper's: the
#: query FCN on n rotated crops of the input around the pick) or "features" (the query FCN once,
#: on a window around the pick, and its output features rotated into the n bins: the "crop
#: after network" variant left commented out in Ravens' ``ravens/models/transport.py``).
TRANSPORT_QUERIES = ("crops", "features")


def query_window(crop_size: int) -> int:
    """Side [px] of the window the query FCN sees with ``query="features"``: the smallest
    multiple of 8 that holds a ``crop_size`` square rotated by any angle about its centre
    (96 for 64)."""
    need = math.ceil(crop_size * math.sqrt(2)) + 2  # +-1 px of nearest-neighbour rounding
    return 8 * math.ceil(need / 8)


class Transport(nn.Module):
    """Place head: key FCN on the padded image, query features rotated into n bins around the
    pick; the query features, padded by one row and column (bottom/right), are the kernel of a
    cross-correlation with the key features -> logits (B, n, H, W).

    ``query="crops"`` (the paper's): the query FCN runs on the n rotated input crops
    (``rotated_crops``), B*n images of crop x crop. ``query="features"``: it runs once per
    sample on the ``query_window(crop)`` window centred on the pick, and the n kernels are its
    output rotated by the same nearest-neighbour map (``rotated_crops`` of the features): 1/n of
    the query's images (1/16 of its pixels at 36 bins). The FCN is not rotation-equivariant, so
    this is a different model, trained as such."""

    def __init__(self, n_rotations: int = 36, crop_size: int = 64, out_channels: int = 3,
                 widths: tuple[int, ...] = PAPER_WIDTHS, correlation: str = "fft", query: str = "crops"):
        super().__init__()
        if correlation not in CORRELATIONS:
            raise ValueError(f"correlation: expected one of {sorted(CORRELATIONS)}, got {correlation!r}")
        if query not in TRANSPORT_QUERIES:
            raise ValueError(f"transport query: expected one of {TRANSPORT_QUERIES}, got {query!r}")
        self.n_rotations = n_rotations
        self.crop_size = crop_size
        self.pad = crop_size // 2
        self.correlation = correlation
        self.query_mode = query
        self.key = ResNet43_8s(6, out_channels, widths)
        self.query = ResNet43_8s(6, out_channels, widths)

    def query_kernels(self, raw: Tensor, x: Tensor, p0: Tensor, query: nn.Module, bins: Tensor | None = None) -> Tensor:
        """Kernels (B, m, d, crop+1, crop+1) of ``query`` for the pick ``p0`` (B, 2): all n bins,
        or with ``bins`` (B, m) only those. ``x`` is ``raw`` padded by ``pad`` and normalised."""
        c = self.crop_size
        if self.query_mode == "crops":
            crops = rotated_crops(x, p0, self.n_rotations, c, self.pad, bins)  # (B, m, 6, c, c)
            B, m = crops.shape[:2]
            q = query(crops.reshape(B * m, *crops.shape[2:]))
            q = q.view(B, m, *q.shape[1:])
        else:
            side = query_window(c)
            extra = side // 2 - self.pad  # the window's top-left corner is the pick in this padding
            big = pad_and_normalize(raw, self.pad + extra, self.pad + extra)
            win = torch.stack([big[b, :, int(p0[b, 0]):int(p0[b, 0]) + side, int(p0[b, 1]):int(p0[b, 1]) + side]
                               for b in range(raw.shape[0])])  # (B, 6, side, side), centred on the pick
            feats = query(win)  # (B, d, side, side)
            centre = torch.full_like(p0, side // 2 - self.pad)  # rotated_crops' pivot = centre + pad
            q = rotated_crops(feats, centre, self.n_rotations, c, self.pad, bins)  # (B, m, d, c, c)
        return F.pad(q, (0, 1, 0, 1))

    def features(self, raw: Tensor, p0: Tensor) -> tuple[Tensor, Tensor]:
        """-> key features (B, d, H+2pad, W+2pad) and kernels (B, n, d, crop+1, crop+1)."""
        x = pad_and_normalize(raw, self.pad, self.pad)
        return self.key(x), self.query_kernels(raw, x, p0, self.query)

    def logits(self, key: Tensor, kernel: Tensor, correlation: str | None = None) -> Tensor:
        """Place logits (B, n, H, W) from ``features``' key and kernels."""
        return CORRELATIONS[correlation or self.correlation](key, kernel)

    def forward(self, raw: Tensor, p0: Tensor, correlation: str | None = None) -> Tensor:
        key, kernel = self.features(raw, p0)
        return self.logits(key, kernel, correlation)


# --------------------------------------------------------------------------------------
# SE(3) place head (TransportHybrid6DoF, paper appendix "SE(3) Transporter Networks")
# --------------------------------------------------------------------------------------

#: Regressed degrees of freedom of the SE(3) head, in channel-slice order.
SE3_DOFS = ("z", "roll", "pitch")


def window_indices(p1: Tensor, bins: Tensor, n_rotations: int, shape: tuple[int, int], window: int,
                   rot_window: int) -> tuple[Tensor, Tensor]:
    """Rotation bins (B, 2*rot_window+1) around ``bins`` (B,) (wrapping mod n) and the validity
    mask (B, 2*rot_window+1, window, window) of the ``window`` x ``window`` pixels centred on
    ``p1`` (B, 2): True where the pixel lies inside the ``shape`` = (H, W) image."""
    dk = torch.arange(-rot_window, rot_window + 1, device=bins.device)
    ks = torch.remainder(bins.view(-1, 1) + dk.view(1, -1), n_rotations)
    h = window // 2
    d = torch.arange(-h, h + 1, device=p1.device)
    rows = p1[:, 0].view(-1, 1) + d.view(1, -1)  # (B, window)
    cols = p1[:, 1].view(-1, 1) + d.view(1, -1)
    ok = ((rows >= 0) & (rows < shape[0])).unsqueeze(2) & ((cols >= 0) & (cols < shape[1])).unsqueeze(1)
    return ks, ok.unsqueeze(1).expand(-1, ks.shape[1], -1, -1)


def correlate_window(key: Tensor, kernel: Tensor, p1: Tensor, ks: Tensor, window: int,
                     correlation: str = "fft", per_channel: bool = False) -> Tensor:
    """Correlation values only in a window: key (B, C, H+kh-1, W+kw-1), kernels (B, n, C, kh, kw),
    centres p1 (B, 2) (unpadded output pixels), bins ks (B, m) -> (B, m, window, window), equal to
    ``correlate_*(key, kernel)[b, ks[b], p1 +- window//2]`` (0-extended outside the image).
    ``per_channel``: the C channels correlated one by one (not summed) -> (B, m, window, window, C).

    Each sample's key patch covering the window is cut out (the key zero-padded by window//2)
    and correlated with the m selected kernels by the chosen implementation."""
    B, n, C, kh, kw = kernel.shape
    h = window // 2
    keyp = F.pad(key, (h, h, h, h))
    patches = torch.stack([keyp[b, :, int(p1[b, 0]):int(p1[b, 0]) + kh + 2 * h,
                                int(p1[b, 1]):int(p1[b, 1]) + kw + 2 * h] for b in range(B)])
    m = ks.shape[1]
    sel = torch.gather(kernel, 1, ks.view(B, -1, 1, 1, 1).expand(-1, -1, C, kh, kw))
    if not per_channel:
        return CORRELATIONS[correlation](patches, sel)
    # each channel its own sample of a 1-channel correlation
    out = CORRELATIONS[correlation](patches.reshape(B * C, 1, *patches.shape[-2:]),
                                    sel.transpose(1, 2).reshape(B * C, m, 1, kh, kw))
    return out.view(B, C, m, window, window).permute(0, 2, 3, 4, 1)


class RegressionMLP(nn.Module):
    """Per-value MLP 1 -> width -> width -> 1 with ReLU (the paper's f(.), one per DoF);
    weights ~ N(0, 0.05^2) (Keras 'normal'), zero biases. Maps (...) -> (...); with
    ``inputs`` > 1 it reads that many values per position: (..., inputs) -> (...)."""

    def __init__(self, width: int = 32, inputs: int = 1):
        super().__init__()
        self.inputs = inputs
        self.net = nn.Sequential(nn.Linear(inputs, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU(),
                                 nn.Linear(width, 1))
        for m in self.net:
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, std=0.05)
                nn.init.zeros_(m.bias)

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x.unsqueeze(-1) if self.inputs == 1 else x).squeeze(-1)


class TransportSE3(Transport):
    """Hybrid SE(2)-classification / SE(3)-regression place head.

    The SE(2) place logits come from a key / query FCN pair with ``logit_channels`` (3) outputs,
    exactly as ``Transport``. The regression reads a second pair with ``channels`` (24)
    outputs: three cross-correlations over channel slices of ``channels // 3`` (8) give one
    value per (bin, pixel) for each of z (0:8), roll (8:16) and pitch (16:24) -- key and kernel
    use the same slice (the original code pairs key 8:16 with kernel 16:24 for roll, which we
    take for a bug). The values are read only in a ``window`` x ``window`` pixel,
    +-``rot_window`` bin neighbourhood and passed one by one through a ``RegressionMLP`` per DoF.
    ``values="per_channel"``: the slice's channels are correlated one by one and the MLP reads
    their ``channels // 3`` values per position.

    ``separate=True`` (the paper's evaluated model and the original's ``rpz_model``): the
    regression pair is its own network (``rpz_key``, ``rpz_query``), whose query runs only on
    the window's ``2 rot_window + 1`` rotated crops. ``separate=False``: one pair with
    ``channels`` outputs serves both, the logits from its channels 0:logit_channels (cheaper;
    the CE and the regression then share every feature, and z's slice 0:8 holds the logits).
    """

    def __init__(self, n_rotations: int = 36, crop_size: int = 64, logit_channels: int = 3, channels: int = 24,
                 widths: tuple[int, ...] = PAPER_WIDTHS, correlation: str = "fft", window: int = 7,
                 rot_window: int = 1, mlp_width: int = 32, separate: bool = True, values: str = "summed",
                 query: str = "crops"):
        if logit_channels > channels or channels % 3:
            raise ValueError(f"TransportSE3: need channels divisible by 3 and >= logit_channels, got "
                             f"{channels} / {logit_channels}")
        super().__init__(n_rotations, crop_size, logit_channels if separate else channels, widths, correlation,
                         query)
        self.separate = separate
        if separate:
            self.rpz_key = ResNet43_8s(6, channels, widths)
            self.rpz_query = ResNet43_8s(6, channels, widths)
        self.logit_channels = logit_channels
        self.window = window
        self.rot_window = rot_window
        s = channels // 3
        self.slices = {dof: slice(i * s, (i + 1) * s) for i, dof in enumerate(SE3_DOFS)}
        if values not in ("summed", "per_channel"):
            raise ValueError(f"TransportSE3: values must be 'summed' or 'per_channel', got {values!r}")
        self.per_channel = values == "per_channel"
        self.mlps = nn.ModuleDict({dof: RegressionMLP(mlp_width, s if self.per_channel else 1) for dof in SE3_DOFS})

    def regression_parameters(self) -> list[nn.Parameter]:
        """The parameters only the regression uses: the per-DoF MLPs and, with ``separate``, the
        ``rpz_key`` / ``rpz_query`` FCNs (with one shared pair those serve the logits too)."""
        modules = [self.mlps] + ([self.rpz_key, self.rpz_query] if self.separate else [])
        return [p for m in modules for p in m.parameters()]

    def logits(self, key: Tensor, kernel: Tensor, correlation: str | None = None) -> Tensor:
        lc = self.logit_channels
        return CORRELATIONS[correlation or self.correlation](key[:, :lc], kernel[:, :, :lc])

    def forward(self, raw: Tensor, p0: Tensor, correlation: str | None = None) -> Tensor:
        key, kernel = self.features(raw, p0)
        return self.logits(key, kernel, correlation)

    def regression_features(self, raw: Tensor, p0: Tensor, ks: Tensor,
                            features: tuple[Tensor, Tensor] | None = None) -> tuple[Tensor, Tensor]:
        """-> regression key (B, channels, H+2pad, W+2pad) and the kernels of bins ``ks`` (B, m)
        (B, m, channels, crop+1, crop+1). With shared networks these are the SE(2) pair's
        ``features`` (computed if not given) at bins ``ks``."""
        if not self.separate:
            key, kernel = features if features is not None else self.features(raw, p0)
            B, n, C, kh, kw = kernel.shape
            return key, torch.gather(kernel, 1, ks.view(B, -1, 1, 1, 1).expand(-1, -1, C, kh, kw))
        x = pad_and_normalize(raw, self.pad, self.pad)
        return self.rpz_key(x), self.query_kernels(raw, x, p0, self.rpz_query, bins=ks)

    def regress(self, raw: Tensor, p0: Tensor, p1: Tensor, bins: Tensor, features: tuple[Tensor, Tensor] | None = None,
                correlation: str | None = None) -> tuple[dict[str, Tensor], Tensor]:
        """-> ({dof: predictions (B, m, window, window)}, validity mask of the same shape), in the
        window around place pixels ``p1`` (B, 2) and bins ``bins`` (B,) for picks ``p0`` (B, 2)
        on inputs ``raw`` (B, 6, H, W); ``features`` = this head's ``features(raw, p0)`` when
        already computed (used only with shared networks)."""
        H, W = raw.shape[-2], raw.shape[-1]
        ks, valid = window_indices(p1, bins, self.n_rotations, (H, W), self.window, self.rot_window)
        key, kernel = self.regression_features(raw, p0, ks, features)
        own = torch.arange(ks.shape[1], device=ks.device).expand_as(ks)
        out = {}
        # the correlations and MLPs stay float32 under a bfloat16 autocast of the FCNs
        with torch.autocast(key.device.type, enabled=False):
            key, kernel = key.float(), kernel.float()
            for dof, sl in self.slices.items():
                values = correlate_window(key[:, sl], kernel[:, :, sl], p1, own, self.window,
                                          correlation or self.correlation, self.per_channel)
                out[dof] = self.mlps[dof](values)
        return out, valid
