"""Pre/post-processors of the GT-State MLPs: LeRobot's default pipelines.

Pre: rename_observations_processor -> to_batch_processor -> device_processor ->
normalizer_processor; post: unnormalizer_processor -> device_processor (cpu). Normalisation is
IDENTITY for every feature type (``GtStateMlpConfig.normalization_mapping``), as the public code,
which computes input statistics but does not apply them.
"""

from __future__ import annotations

from lerobot.processor import make_default_pre_post_processors

from .configuration_gt_state_mlp import GtStateMlpConfig


def make_gt_state_mlp_pre_post_processors(config: GtStateMlpConfig, dataset_stats=None):
    """-> (preprocessor, postprocessor) ``PolicyProcessorPipeline`` pair."""
    return make_default_pre_post_processors(config, dataset_stats)
