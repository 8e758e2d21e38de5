"""Configuration: the loader and one module of dataclasses per stage.

Every number the pipeline uses lives in these dataclasses with its unit, so nothing is a literal
in code. The names are re-exported here, so ``from depthnav.config import GenerateConfig`` works
whichever module holds them.
"""

from depthnav.config.generate import (EMBODIMENT_SECTIONS, CameraConfig, GenerateConfig, LabelConfig,
                                      RobotConfig, SceneConfig, TrajectoryConfig, embodiment_differences,
                                      embodiment_of, validate_embodiment)
from depthnav.config.loader import (Point, Range, collect_overrides, dump_yaml, from_dict,
                                    load_config, merge_overrides, parse_override, read_yaml, to_dict)
from depthnav.config.navigate import ForestConfig, NavigateConfig, SectorConfig
from depthnav.config.planner import PlannerConfig
from depthnav.config.train import PreprocessConfig, TrainConfig

__all__ = [
    "EMBODIMENT_SECTIONS", "CameraConfig", "GenerateConfig", "LabelConfig", "RobotConfig", "SceneConfig",
    "TrajectoryConfig", "embodiment_differences", "embodiment_of", "validate_embodiment", "Point", "Range",
    "collect_overrides", "dump_yaml", "from_dict", "load_config", "merge_overrides", "parse_override",
    "read_yaml", "to_dict", "ForestConfig", "NavigateConfig", "PlannerConfig", "SectorConfig", "PreprocessConfig",
    "TrainConfig",
]
