"""Checks of the MLP and mixture-density head fields shared by the GT-State MLP and ConvMLP configs.

Both configs (``configuration_gt_state_mlp``, ``configuration_conv_mlp``) carry the same head
fields (``hidden_dims``, ``dropout``, ``num_gaussians``, ``temperature``, ``angle_scale``,
``action_selection``, ``aug_rotation_std_deg``), checked here once. Pure Python: no torch.
"""

from __future__ import annotations


def check_mdn_head_fields(cfg) -> None:
    """Raise ValueError naming the first bad field of ``cfg``'s MLP / MDN head and the expected value."""
    if not cfg.hidden_dims or any(int(d) < 1 for d in cfg.hidden_dims):
        raise ValueError(f"hidden_dims: expected one or more positive widths, got {cfg.hidden_dims}")
    if not 0.0 <= cfg.dropout < 1.0:
        raise ValueError(f"dropout: expected a probability in [0, 1), got {cfg.dropout}")
    if cfg.num_gaussians < 1:
        raise ValueError(f"num_gaussians: expected >= 1, got {cfg.num_gaussians}")
    if not cfg.temperature > 0 or not cfg.angle_scale > 0:
        raise ValueError(f"temperature and angle_scale must be > 0, got {cfg.temperature}, {cfg.angle_scale}")
    if cfg.action_selection not in ("sample", "mode"):
        raise ValueError(f"action_selection: expected 'sample' or 'mode', got {cfg.action_selection!r}")
    if not cfg.aug_rotation_std_deg >= 0:
        raise ValueError(f"aug_rotation_std_deg: expected a standard deviation >= 0, got {cfg.aug_rotation_std_deg}")
