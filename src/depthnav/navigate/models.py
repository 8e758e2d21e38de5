"""Which model files drive which planners, and the embodiment they carry.

The embodiment of a navigation run (the robot, camera, trajectory family and labels: the
generation config every model file carries) comes from its model files, one model per planner
head; two models trained for different embodiments are refused. Without a model (exhaustive and DWA only) the paper's defaults
are used. A ``--set`` of an embodiment key (robot.*, camera.*, trajectory.*, labels.*) is free without
a model; with one it is refused unless forced, and a forced override is printed as a warning and
recorded in the results' provenance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from depthnav.config import (EMBODIMENT_SECTIONS, GenerateConfig, NavigateConfig, embodiment_differences, from_dict,
                             merge_overrides, parse_override, to_dict)
from depthnav.deploy.modelfile import load_model
from depthnav.errors import DepthnavError
from depthnav.navigate.local import NEEDS_HEAD, PLANNERS


SHAPE_KEYS = ("camera.width", "camera.height", "trajectory.n_angles")
"""Embodiment keys a model's tensors depend on: not even --force can change them."""


@dataclass
class ModelSetup:
    """The models of a run and the embodiment they were trained for."""

    embodiment: GenerateConfig
    models: dict[str, Path] = field(default_factory=dict)
    """Head -> model file."""
    forced: list[str] = field(default_factory=list)
    """Embodiment overrides applied with --force against the models' settings."""


def split_overrides(overrides: list[str]) -> tuple[list[str], list[str]]:
    """(navigation overrides, embodiment overrides): embodiment keys start with an EMBODIMENT_SECTIONS
    name (robot, camera, trajectory, labels)."""
    nav, embodiment = [], []
    for text in overrides:
        path, _ = parse_override(text)
        (embodiment if path[0] in EMBODIMENT_SECTIONS else nav).append(text)
    return nav, embodiment


def resolve_models(paths: list[Path], embodiment_overrides: list[str], force: bool) -> tuple[ModelSetup, list[str]]:
    """The run's models and embodiment, and the warning lines to print.

    Raises:
        DepthnavError: a regression model, two models for one head, two models for different
            embodiments, or an embodiment override of a model's setting without ``force``.
    """
    setup = ModelSetup(GenerateConfig())
    first: tuple[Path, GenerateConfig] | None = None
    for path in paths:
        model = load_model(path)
        head = model.head
        if head == "regression":
            raise DepthnavError(f"{path} is a regression model; the planners use collision_free "
                                "(learned planners) and best_angle (naive) models")
        if head in setup.models:
            raise DepthnavError(f"two --model files have head {head} ({setup.models[head]} and {path}); "
                                "give one per head")
        embodiment = model.embodiment
        if first is None:
            first = (Path(path), embodiment)
        else:
            differ = embodiment_differences(first[1], embodiment)
            if differ:
                raise DepthnavError(f"{first[0]} and {path} were trained for different embodiments "
                                    f"({'; '.join(differ[:4])}); give models trained on the same robot, "
                                    "camera and trajectories")
        setup.models[head] = Path(path)
    if first is not None:
        setup.embodiment = first[1]
    warnings: list[str] = []
    if embodiment_overrides:
        data = to_dict(setup.embodiment)
        if first is not None:
            keys = ", ".join(o.split("=", 1)[0] for o in embodiment_overrides)
            fixed = [k for k in keys.split(", ") if k in SHAPE_KEYS]
            if fixed:
                raise DepthnavError(f"{', '.join(fixed)} cannot be overridden: the model's input or output "
                                    f"shape depends on it ({first[0]}); train a model for that setting")
            if not force:
                raise DepthnavError(f"{keys} comes from the model ({first[0]}); drop the --set, or pass "
                                    "--force to override the model's setting")
            for text in embodiment_overrides:
                path, value = parse_override(text)
                node = data
                for part in path[:-1]:
                    node = node.get(part, {}) if isinstance(node, dict) else {}
                old = node.get(path[-1]) if isinstance(node, dict) else None
                setup.forced.append(f"{'.'.join(path)}={value!r} (model: {old!r})")
            warnings.append("warning: overriding the model's " + "; ".join(setup.forced)
                            + " (--force); recorded in provenance.json")
        embodiment = from_dict(GenerateConfig, merge_overrides(data, embodiment_overrides))
        embodiment.validate()
        setup.embodiment = embodiment
    return setup, warnings


def check_planner_steps(cfg: NavigateConfig, embodiment: GenerateConfig) -> None:
    """The planner settings the embodiment bounds: the planners integrate at
    planner.integration_dt, which must divide the pose step (seconds), and the cost map marks
    points from planner.costmap.min_height up to the robot's height (metres), a band that must
    not be empty."""
    steps = embodiment.trajectory.pose_dt / cfg.planner.integration_dt
    if abs(steps - round(steps)) > 1e-9:
        raise DepthnavError(f"planner.integration_dt ({cfg.planner.integration_dt}) must divide the model's "
                            f"trajectory.pose_dt ({embodiment.trajectory.pose_dt})")
    low, top = cfg.planner.costmap.min_height, embodiment.robot.height
    if low >= top:
        raise DepthnavError(f"planner.costmap.min_height ({low:g} m) must be below the robot's height (robot.height "
                            f"{top:g} m): the cost map marks points from there up to the robot's top, so nothing "
                            "would ever be marked; lower planner.costmap.min_height")


def check_simulated_camera(embodiment: GenerateConfig, subject: str, instead: str) -> None:
    """Refuse a camera the episodes cannot simulate: tilted, or mounted outside the robot's
    height band (the cost map, memory and recovery are written for a level camera in it);
    the line starts with ``subject`` (e.g. "navigate simulates") and ends with ``instead``."""
    cam, robot = embodiment.camera, embodiment.robot
    if not (cam.level and robot.floor_tolerance < cam.mount_z < robot.height):
        raise DepthnavError(f"{subject} level cameras inside the robot's height band only; the model's camera is at "
                            f"{cam.mount_z:g} m, pitch {cam.pitch:g}, roll {cam.roll:g} rad: {instead}")


def resolve_planners(names: str, models: dict[str, Path]) -> tuple[list[str], list[str]]:
    """The planners to run and one-line notes about the ones skipped for a missing model."""
    wanted = list(PLANNERS) if names == "all" else [n.strip() for n in names.split(",") if n.strip()]
    twice = sorted({n for n in wanted if wanted.count(n) > 1})
    if twice:
        raise DepthnavError(f"--planners names {', '.join(twice)} twice; give each planner once")
    unknown = [n for n in wanted if n not in PLANNERS]
    if unknown:
        raise DepthnavError(f"unknown planner {unknown[0]!r}; choose from {', '.join(PLANNERS)} or all")
    notes, keep = [], []
    for name in wanted:
        head = NEEDS_HEAD.get(name)
        if head is None or head in models:
            keep.append(name)
        elif names != "all":
            given = ", ".join(sorted(models)) or "none"
            raise DepthnavError(f"planner {name} needs a {head} model; the --model files given are "
                                f"{given}; export one with --head {head} and pass it with --model")
        else:
            notes.append(f"note: skipping planner {name}: no --model with head {head} was given")
    if not keep:
        raise DepthnavError("no planner left to run; pass --model files for the learned planners or "
                            "choose --planners exhaustive,dwa")
    return keep, notes
