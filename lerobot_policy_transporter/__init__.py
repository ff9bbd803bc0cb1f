"""LeRobot plugin entry point for lerobot-transporter.

LeRobot's ``register_third_party_plugins()`` imports every installed distribution whose
name starts with ``lerobot_policy_``; this module is that distribution's import name.
Importing it registers the env type ``ravens``, the policy type ``transporter`` (once the
policy package is present) and the baseline policy types ``gt_state_mlp``, ``conv_mlp`` and
``form2fit``. It imports no simulator: pybullet loads only when an env is built, so a simulator problem can never hide a
registered type.
"""

from __future__ import annotations

import logging

_log = logging.getLogger(__name__)

try:  # the policy registers itself on import of its configuration module
    from lerobot_transporter.policy.configuration_transporter import TransporterConfig  # noqa: F401
except ModuleNotFoundError as exc:  # pragma: no cover - only before the policy exists
    if not (exc.name or "").startswith("lerobot_transporter.policy"):
        raise

try:  # the paper's baselines: policy type ``gt_state_mlp`` (lerobot_transporter/baselines)
    from lerobot_transporter.baselines.configuration_gt_state_mlp import GtStateMlpConfig  # noqa: F401
except Exception:  # pragma: no cover - keep the other types usable whatever happens here
    _log.exception("lerobot_policy_transporter: could not register the 'gt_state_mlp' policy type")

try:  # ConvMLP: policy type ``conv_mlp``
    from lerobot_transporter.baselines.configuration_conv_mlp import ConvMlpConfig  # noqa: F401
except Exception:  # pragma: no cover - keep the other types usable whatever happens here
    _log.exception("lerobot_policy_transporter: could not register the 'conv_mlp' policy type")

try:  # Form2Fit: policy type ``form2fit``
    from lerobot_transporter.baselines.configuration_form2fit import Form2FitConfig  # noqa: F401
except Exception:  # pragma: no cover - keep the other types usable whatever happens here
    _log.exception("lerobot_policy_transporter: could not register the 'form2fit' policy type")

try:
    from lerobot_transporter.envs.configuration_ravens import RavensEnvConfig  # noqa: F401
except Exception:  # pragma: no cover - keep the policy type usable whatever happens here
    _log.exception("lerobot_policy_transporter: could not register the 'ravens' env type")
