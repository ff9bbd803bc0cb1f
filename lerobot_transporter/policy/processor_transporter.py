"""Pre/post-processors of the Transporter policy: LeRobot's default pipelines.

Pre: rename_observations_processor -> to_batch_processor -> device_processor ->
normalizer_processor; post: unnormalizer_processor -> device_processor (cpu). The step names
are kept so that ``lerobot-eval`` / fine-tuning overrides find them. Normalisation is
IDENTITY for every feature type (``TransporterConfig.normalization_mapping``): the Ravens
normalisation and mm -> m conversion happen inside the policy.
"""

from __future__ import annotations

from lerobot.processor import make_default_pre_post_processors

from .configuration_transporter import TransporterConfig


def make_transporter_pre_post_processors(config: TransporterConfig, dataset_stats=None):
    """-> (preprocessor, postprocessor) ``PolicyProcessorPipeline`` pair."""
    return make_default_pre_post_processors(config, dataset_stats)
