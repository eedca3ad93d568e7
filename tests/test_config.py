from __future__ import annotations

from pathlib import Path

import pytest

from vagn.config import DEFAULT_CONFIG, Config
from vagn.errors import VagnError


def test_the_shipped_config_is_the_defaults() -> None:
    loaded = Config.from_yaml(DEFAULT_CONFIG)
    assert {**loaded.to_dict(), "source": ""} == {**Config().to_dict(), "source": ""}
    assert loaded.local_costmap.plan_clip_radius_m == 3.0  # half the 6 m window
    assert len(loaded.robot.footprint) == 4


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("robot:\n  nmae: x\n", "unknown key 'robot.nmae'"),
        ("ingest:\n  max_age:\n    scan: 1\n", "unknown key 'ingest.max_age.scan'"),
        ("ingest:\n  rate_hz: fast\n", "'ingest.rate_hz' must be a number"),
        ("ingest:\n  image_size: [96]\n", "'ingest.image_size' must have 2 entries"),
        ("ingest:\n  image_size: [2, 2]\n", "at least 8×8"),
        ("robot:\n  footprint: [[0, 0], [1, 1]]\n", "at least 3 points"),
        ("topics: [1, 2]\n", "'topics' must be a mapping"),
        ("a: [\n", "not valid YAML"),
        ("planer: {}\n", "unknown key .planer."),
        ("tune:\n  free: [max_vel_x, speed]\n", "unknown trajectory_planner parameter 'speed'"),
        ("tune:\n  bounds: {max_vel_x: [0.1, 60.0]}\n", "must lie inside ROS's range"),
        ("tune:\n  budget: 0\n", "tune.budget"),
        ("tune:\n  too_few_steps: skip\n", "too_few_steps"),
        ("planner:\n  name: teb\n", "planner.name"),
        ("planner:\n  trajectory_planner: {simtime: 1.0}\n", "unknown .*'simtime'"),
        ("planner:\n  trajectory_planner: {max_vel_x: 1.0}\n", "is a tuned parameter"),
        ("sim:\n  scan_rate_hz: 30\n", "multiple of sim.scan_rate_hz"),
        ("context:\n  scan_beams: 8\n", "context.scan_beams ≥ 16"),
        ("context:\n  fast_confidence: 0.5\n", "context.fast_confidence must lie in"),
        ("context:\n  fast_confidence: 1.5\n", "context.fast_confidence must lie in"),
        ("context:\n  fast_confidnce: 0.9\n", "unknown key 'context.fast_confidnce'"),
        ("sim:\n  demonstrator: {speed_mps: {grass: -1}}\n", "must be positive"),
        ("sim:\n  odometry: {enable: true}\n", "unknown key 'sim.odometry.enable'"),
        ("sim:\n  odometry: {slip_std: -0.1}\n", "sim.odometry.slip_std must be in"),
        ("sim:\n  odometry: {distance_scale_std: 0.5}\n", "distance_scale_std must be in"),
        ("sim:\n  odometry: {yaw_rate_bias_std_radps: 1.0}\n", "yaw_rate_bias_std_radps must"),
        ("sim:\n  localiser: {rate_hz: 0}\n", "sim.localiser.rate_hz must be in"),
        ("sim:\n  localiser: {rate_hz: 500}\n", "sim.localiser.rate_hz must be in"),
        ("sim:\n  localiser: {noise_xy_std_m: -1}\n", "noise standard deviations must be ≥ 0"),
        ("sim:\n  localiser: {noise_tau_s: 0}\n", "noise_tau_s must be positive"),
        ("move_base:\n  controller_patience: 15\n", "unknown key 'move_base.controller_patience'"),
        ("move_base:\n  controller_frequency: 0\n", "controller_frequency must be positive"),
        ("move_base:\n  aggressive_reset: {affected_maps: all}\n",
         "move_base.aggressive_reset.affected_maps"),
        ("move_base:\n  rotate_recovery: {sim_granularity: 0.1}\n", "unknown key .*granularity'"),
        ("move_base:\n  conservative_reset: {layer_names: obstacles}\n", "must be a list"),
        ("harness:\n  stall_timeout_s: 0\n", "harness.stall_timeout_s"),
        ("local_costmap:\n  obstacle_layer_type: costmap_2d::VoxelLayer\n",
         "local_costmap.obstacle_layer_type: 'costmap_2d::VoxelLayer' is not modelled"),
        ("local_costmap:\n  track_unknown_space: true\n", "track_unknown_space: true .* not modelled"),
        ("local_costmap:\n  rolling_window: false\n", "rolling_window: false .* not modelled"),
        ("local_costmap:\n  combination_method: 0\n", "combination_method: 0 .* not modelled"),
        ("local_costmap:\n  observation_persistence_s: 0.5\n", "observation_persistence_s: 0.5 s"),
        ("local_costmap:\n  inf_is_valid: true\n", "inf_is_valid: true .* not modelled"),
        ("local_costmap:\n  width_m: 6.5\n", "width_m must be whole metres"),
        ("local_costmap:\n  min_obstacle_height_m: 3.0\n", "must not exceed"),
        ("runtime:\n  odom_topic: ''\n", "odom_topic"),
        ("runtime:\n  odom_timeout_s: 0\n", "odom_timeout_s > 0"),
    ],
)
def test_bad_configs_name_the_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(VagnError, match=message) as err:
        Config.from_yaml(path)
    assert "c.yaml" in str(err.value)


def test_partial_config_keeps_defaults_and_overrides(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("topics:\n  scan: /front/scan\ningest:\n  max_age:\n    cmd_s: 1.0\n")
    cfg = Config.from_yaml(path)
    assert cfg.topics.scan == "/front/scan" and cfg.ingest.max_age.cmd_s == 1.0
    assert cfg.ingest.max_age.scan_s == 0.2
    cfg2 = cfg.with_overrides(topics={"scan": None, "odom": "/odometry/filtered"})
    assert cfg2.topics.scan == "/front/scan" and cfg2.topics.odom == "/odometry/filtered"
    with pytest.raises(VagnError, match="config not found"):
        Config.from_yaml(tmp_path / "none.yaml")


def test_a_null_fast_confidence_is_the_fixed_hysteresis(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("context:\n  fast_confidence: null\n")
    assert Config.from_yaml(path).context.fast_confidence is None
    assert Config().context.fast_confidence == 0.85
