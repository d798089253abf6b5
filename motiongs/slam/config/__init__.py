"""Typed configuration: dataclasses with the paper's values as defaults, loaded from YAML.

YAML files may start with ``inherit_from: other.yaml`` (a path relative to the file, or the name of a
config shipped in ``motiongs.configs``); keys are merged section by section, unknown keys are an error,
and ``--set section.key=value`` overrides apply last. The resolved config is saved with every run.

``schema`` holds the sections (what each setting means and its default), ``loading`` how files and
overrides become a checked ``Config``; everything is importable from here.
"""

from motiongs.errors import ConfigError
from motiongs.slam.config.loading import (
    apply_mapping,
    apply_yaml,
    config_to_dict,
    load_config,
    parse_override,
    save_config,
    validate,
)
from motiongs.slam.config.schema import (
    ADD_ENERGIES,
    BLUR_MOTION_MODELS,
    BLUR_WEIGHT_RULES,
    LI_COVERAGES,
    LI_GAINS,
    LI_INTERPS,
    LI_RESOLUTIONS,
    LI_WINDOWS,
    PIXEL_ALIGNMENTS,
    BlurConfig,
    Config,
    EventConfig,
    KeyframeConfig,
    LossConfig,
    MappingConfig,
    MethodConfig,
    RenderConfig,
    StartConfig,
    SystemConfig,
    TrackingConfig,
)

__all__ = [
    "ConfigError", "apply_mapping", "apply_yaml", "config_to_dict", "load_config", "parse_override",
    "save_config", "validate", "ADD_ENERGIES", "BLUR_MOTION_MODELS", "BLUR_WEIGHT_RULES", "LI_COVERAGES",
    "LI_GAINS", "LI_INTERPS", "LI_RESOLUTIONS", "LI_WINDOWS", "PIXEL_ALIGNMENTS", "BlurConfig", "Config",
    "EventConfig", "KeyframeConfig", "LossConfig", "MappingConfig", "MethodConfig", "RenderConfig",
    "StartConfig", "SystemConfig", "TrackingConfig",
]
