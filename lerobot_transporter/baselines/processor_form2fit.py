"""Pre/post-processors of Form2Fit: LeRobot's default pipelines.

Pre: rename_observations_processor -> to_batch_processor -> device_processor ->
normalizer_processor; post: unnormalizer_processor -> device_processor (cpu). Normalisation is
IDENTITY for every feature type (``Form2FitConfig.normalization_mapping``): the model applies
Ravens' fixed colour and height normalisation itself, as the Transporter does.
"""

from __future__ import annotations

from lerobot.processor import make_default_pre_post_processors

from .configuration_form2fit import Form2FitConfig


def make_form2fit_pre_post_processors(config: Form2FitConfig, dataset_stats=None):
    """-> (preprocessor, postprocessor) ``PolicyProcessorPipeline`` pair."""
    return make_default_pre_post_processors(config, dataset_stats)
