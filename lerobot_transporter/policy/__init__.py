"""The SE(2) Transporter policy (LeRobot type ``transporter``). Never imports a simulator.

``TransporterConfig`` registers the type on import; the policy class and processors load
lazily (``from lerobot_transporter.policy import TransporterPolicy``).
"""

from .configuration_transporter import TransporterConfig

__all__ = ["TransporterConfig", "TransporterPolicy", "make_transporter_pre_post_processors"]


def __getattr__(name: str):
    if name == "TransporterPolicy":
        from .modeling_transporter import TransporterPolicy

        return TransporterPolicy
    if name == "make_transporter_pre_post_processors":
        from .processor_transporter import make_transporter_pre_post_processors

        return make_transporter_pre_post_processors
    raise AttributeError(name)
