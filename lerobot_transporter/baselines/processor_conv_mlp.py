"""Pre/post-processors of ConvMLP: LeRobot's default pipelines.

Pre: rename_observations_processor -> to_batch_processor -> device_processor ->
normalizer_processor; post: unnormalizer_processor -> device_processor (cpu). Normalisation is
IDENTITY for every feature type (``ConvMlpConfig.normalization_mapping``): the model applies
Ravens' fixed colour normalisation itself, as the public code does.
"""

from __future__ import annotations

from lerobot.processor import make_default_pre_post_processors

from .configuration_conv_mlp import ConvMlpConfig


def make_conv_mlp_pre_post_processors(config: ConvMlpConfig, dataset_stats=None):
    """-> (preprocessor, postprocessor) ``PolicyProcessorPipeline`` pair."""
    return make_default_pre_post_processors(config, dataset_stats)
