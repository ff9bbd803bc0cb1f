"""The GT-State MLP with a mixture-density head (Zeng et al. 2020, appendix; Bishop 1994).

``MdnMlp`` is the reference code's ``MlpModel`` with ``mdn=True`` in PyTorch:

* input ``z`` -> ``cs(z) = [z, cos z, sin z]`` (``sinusoid``), fed to every layer: hidden layer
  ``i`` sees ``[h_{i-1}, cs(z)]`` (the first one ``cs(z)``), and so does the head;
* hidden layers: Linear -> ReLU -> Dropout(p), widths ``hidden`` (128, 128);
* head: ``K`` mixture weights ``softmax(logits / temperature)``, ``K`` means of the output
  dimension, ``K`` isotropic variances ``exp(.)``;
* weights and biases drawn from N(0, 0.05^2) (Keras' ``"normal"`` initialiser).

``mdn_nll`` is the reference code's negative log-likelihood, computed in log space with the same
clips (each component density and weight clipped to [1e-8, 1e8], then the mixture density), so
the value and the gradient (zero where a clip is active) are the same. ``mdn_sample`` draws a
prediction as the reference code's agent does (a component by weight, then a Gaussian draw whose
variance is the predicted one to the power ``variance_power``, 4 there); ``mdn_mode`` takes the
mean of the heaviest component.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

#: Clip bounds of the reference code's densities.
CLIP_LOW, CLIP_HIGH = 1e-8, 1e8
#: Standard deviation of Keras' ``"normal"`` initialiser (``RandomNormal`` default).
INIT_STD = 0.05


def sinusoid_features(x: Tensor) -> Tensor:
    """(B, D) -> (B, 3 D): ``[x, cos x, sin x]`` (the reference code's order)."""
    return torch.cat([x, torch.cos(x), torch.sin(x)], dim=-1)


class MdnMlp(nn.Module):
    """MLP regressing a ``d_out``-dimensional Gaussian mixture from a ``d_in`` vector."""

    def __init__(self, d_in: int, d_out: int, hidden=(128, 128), dropout: float = 0.1, sinusoid: bool = True,
                 num_gaussians: int = 26, temperature: float = 2.5):
        super().__init__()
        self.d_in, self.d_out = int(d_in), int(d_out)
        self.sinusoid = bool(sinusoid)
        self.num_gaussians = int(num_gaussians)
        self.temperature = float(temperature)
        k = 3 if self.sinusoid else 1
        skip = k * self.d_in
        layers, width = [], 0
        for h in hidden:
            layers.append(nn.Linear(width + skip, int(h)))
            width = int(h)
        self.hidden = nn.ModuleList(layers)
        self.dropout = nn.Dropout(float(dropout))
        head_in = width + skip
        self.pi = nn.Linear(head_in, self.num_gaussians)
        self.mu = nn.Linear(head_in, self.num_gaussians * self.d_out)
        self.logvar = nn.Linear(head_in, self.num_gaussians)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, std=INIT_STD)
                nn.init.normal_(m.bias, std=INIT_STD)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(B, d_in) -> (log mixture weights (B, K), means (B, K, d_out), variances (B, K))."""
        if x.shape[-1] != self.d_in:
            raise ValueError(f"MdnMlp: expected inputs of {self.d_in} numbers, got shape {tuple(x.shape)}")
        skip = sinusoid_features(x) if self.sinusoid else x
        h = skip
        for i, layer in enumerate(self.hidden):
            h = self.dropout(torch.relu(layer(h if i == 0 else torch.cat([h, skip], dim=-1))))
        h = torch.cat([h, skip], dim=-1) if len(self.hidden) else skip
        log_pi = torch.log_softmax(self.pi(h) / self.temperature, dim=-1)
        mu = self.mu(h).view(x.shape[0], self.num_gaussians, self.d_out)
        var = torch.exp(self.logvar(h))
        return log_pi, mu, var


def mdn_nll(y: Tensor, log_pi: Tensor, mu: Tensor, var: Tensor) -> Tensor:
    """Per-sample negative log-likelihood (B,) of targets ``y`` (B, D) under the mixture, with the
    reference code's clips (module docstring)."""
    d = y.shape[-1]
    sq = ((y.unsqueeze(1) - mu) ** 2).sum(-1)  # (B, K)
    log_pdf = -0.5 * sq / var - 0.5 * d * torch.log(2 * math.pi * var)
    lo, hi = math.log(CLIP_LOW), math.log(CLIP_HIGH)
    log_p = torch.logsumexp(log_pdf.clamp(lo, hi) + log_pi.clamp(lo, hi), dim=-1)
    return -log_p.clamp(lo, hi)


def mdn_mode(log_pi: Tensor, mu: Tensor, var: Tensor) -> Tensor:
    """(B, D): the mean of each sample's most weighted component (the code's ``pick_max_mean``)."""
    idx = log_pi.argmax(dim=-1)
    return mu[torch.arange(mu.shape[0], device=mu.device), idx]


def mdn_sample(log_pi: Tensor, mu: Tensor, var: Tensor, variance_power: float = 4.0,
               generator: torch.Generator | None = None) -> Tensor:
    """(B, D): one draw per sample: a component by its weight, then N(mean, var^power I)."""
    probs = torch.exp(log_pi)
    idx = torch.multinomial(probs / probs.sum(-1, keepdim=True), 1, generator=generator).squeeze(-1)
    rows = torch.arange(mu.shape[0], device=mu.device)
    mean = mu[rows, idx]
    std = torch.sqrt(var[rows, idx] ** variance_power).unsqueeze(-1)
    noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
    return mean + std * noise


__all__ = ["MdnMlp", "mdn_nll", "mdn_mode", "mdn_sample", "sinusoid_features"]
