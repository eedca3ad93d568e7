from __future__ import annotations

import numpy as np
import pytest

from vagn.errors import VagnError
from vagn.planners.params import DWA_LOCAL_PLANNER, TRAJECTORY_PLANNER, space_for


def test_the_default_box_is_appld_s() -> None:
    s = TRAJECTORY_PLANNER
    assert s.names == [
        "max_vel_x",
        "max_vel_theta",
        "vx_samples",
        "vtheta_samples",
        "occdist_scale",
        "path_distance_bias",
        "goal_distance_bias",
        "inflation_radius",
    ]
    # occdist_scale and vtheta_samples: params.py says why they start above APPLD's
    assert s.lower.tolist() == [0.2, 0.7, 3, 4, 0.01, 0, 0, 0]
    assert DWA_LOCAL_PLANNER.lower.tolist() == [0.2, 0.7, 3, 3, 0.01, 0, 0, 0]
    assert s.upper.tolist() == [2.0, 2.2, 20, 60, 1, 1, 1, 0.5]
    assert list(s.start.values()) == [0.5, 1.57, 6, 20, 0.1, 0.75, 1.0, 0.3]
    assert s.integer_indices == [2, 3]
    assert DWA_LOCAL_PLANNER.names[3] == "vth_samples"  # DWAPlannerROS's name
    for space in (TRAJECTORY_PLANNER, DWA_LOCAL_PLANNER):
        for p in space.parameters:
            assert p.ros_range[0] <= p.lower <= p.upper <= p.ros_range[1]
        assert [p.location for p in space.parameters][-1] == "inflation"


def test_values_are_rounded_clipped_and_split_by_location() -> None:
    v = TRAJECTORY_PLANNER.to_values(np.array([3.0, 1.5, 7.6, 2.0, 0.2, 0.5, 0.5, 0.4]))
    assert v["max_vel_x"] == 2.0 and v["vx_samples"] == 8 and v["vtheta_samples"] == 4
    planner = TRAJECTORY_PLANNER.planner_params(v)
    assert planner["min_vel_theta"] == -1.5 and "inflation_radius" not in planner
    assert TRAJECTORY_PLANNER.inflation_params(v) == {"inflation_radius": 0.4}
    d = DWA_LOCAL_PLANNER.planner_params(DWA_LOCAL_PLANNER.to_values(DWA_LOCAL_PLANNER.upper))
    assert d["max_vel_trans"] == d["max_vel_x"] == 2.0


def test_bounds_must_stay_inside_ros_ranges() -> None:
    with pytest.raises(VagnError, match="occdist_scale.*inside ROS's range"):
        TRAJECTORY_PLANNER.with_bounds({"occdist_scale": (0.0, 6.0)})
    with pytest.raises(VagnError, match="unknown trajectory_planner parameter 'sim_time'"):
        TRAJECTORY_PLANNER.with_bounds({"sim_time": (1.0, 2.0)})
    narrow = TRAJECTORY_PLANNER.with_bounds({"max_vel_x": (0.3, 1.0)}, start={"max_vel_x": 0.4})
    assert narrow.start["max_vel_x"] == 0.4 and narrow.upper[0] == 1.0
    with pytest.raises(VagnError, match="unknown planner"):
        space_for("teb")
