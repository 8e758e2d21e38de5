from pathlib import Path

import pytest

from depthnav.config import GenerateConfig, from_dict, load_config, to_dict
from depthnav.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_paper_config_file_equals_the_documented_defaults():
    assert load_config(GenerateConfig, ROOT / "configs" / "generate.yaml") == GenerateConfig()


def test_round_trip_through_dict():
    cfg = load_config(GenerateConfig, None, ["scene.n_cans=5", "trajectory.speed=0.4"])
    assert from_dict(GenerateConfig, to_dict(cfg)) == cfg
    assert cfg.scene.n_cans == 5 and cfg.trajectory.speed == 0.4


def test_unknown_key_names_the_dotted_key():
    with pytest.raises(ConfigError, match=r"unknown config key 'scene\.n_canz'"):
        load_config(GenerateConfig, None, ["scene.n_canz=4"])


def test_values_are_converted_by_field_type():
    cfg = load_config(GenerateConfig, None, ["labels.collision_free_threshold=4", "robot.radius=1.5e-1",
                                             "scene.can_radius=0.3"])
    assert isinstance(cfg.labels.collision_free_threshold, float)
    assert cfg.robot.radius == pytest.approx(0.15)
    assert cfg.scene.can_radius == (0.3, 0.3)  # a scalar range is a fixed value
    cfg = from_dict(GenerateConfig, {"robot": {"max_accel": "1e-1"}})  # YAML reads 1e-1 as a string
    assert cfg.robot.max_accel == pytest.approx(0.1)


@pytest.mark.parametrize("override, pattern", [
    ("scene.x_range=[5, 1]", r"scene\.x_range .* is empty"),
    ("scene.can_radius=[-0.2, 0.3]", r"scene\.can_radius .* must be positive"),
    ("samples=0", r"samples must be positive"),
    ("samples=-3", r"samples must be positive"),
    ("robot.radius=abc", r"robot\.radius must be a number"),
    ("scene.n_cans=2.5", r"scene\.n_cans must be an integer"),
    ("renderer=vulkan", r"renderer must be one of gl, raycast"),
    ("trajectory.integration_dt=0.03", r"trajectory\.integration_dt .* must divide"),
    ("camera.max_range=0.2", r"camera\.max_range .* must exceed"),
])
def test_invalid_values_name_the_key(override, pattern):
    with pytest.raises(ConfigError, match=pattern):
        load_config(GenerateConfig, None, [override])


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(GenerateConfig, tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("samples: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(GenerateConfig, bad)


def test_every_stage_config_file_equals_its_documented_defaults():
    from depthnav.config import NavigateConfig, TrainConfig

    assert load_config(TrainConfig, ROOT / "configs" / "train.yaml") == TrainConfig()
    assert load_config(NavigateConfig, ROOT / "configs" / "navigate.yaml") == NavigateConfig()


def test_a_goal_is_a_point_not_a_range():
    from depthnav.config import NavigateConfig

    assert load_config(NavigateConfig, None, ["forest.goal=[7.5, -1]"]).forest.goal == (7.5, -1.0)
    for bad in ("forest.goal=8", "forest.goal=[1, 2, 3]"):
        with pytest.raises(ConfigError, match=r"forest\.goal must be a point \[x, y\]"):
            load_config(NavigateConfig, None, [bad])
    with pytest.raises(ConfigError, match=r"forest\.goal \(20.0, 0.0\) lies outside the world"):
        load_config(NavigateConfig, None, ["forest.goal=[20, 0]"])


def test_a_level_camera_above_the_robot_is_one_line_and_a_tilted_one_is_taken(tmp_path):
    from conftest import assert_one_line_error, cli

    with pytest.raises(ConfigError, match=r"camera\.mount_z \(0\.6\) is above robot\.height"):
        load_config(GenerateConfig, None, ["camera.mount_z=0.6"])
    proc = cli("generate", "--samples", "2", "--out", str(tmp_path / "x.h5"), "--set", "camera.mount_z=0.6")
    assert_one_line_error(proc, "camera.mount_z (0.6) is above robot.height (0.48) with the camera level")
    assert load_config(GenerateConfig, None, ["camera.mount_z=0.6", "camera.pitch=0.3"]).camera.mount_z == 0.6
