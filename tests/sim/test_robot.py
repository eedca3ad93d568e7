from __future__ import annotations

import math

import numpy as np
import pytest

from vagn.config import RobotConfig
from vagn.sim.robot import DiffDrive, RobotState


def _drive(cmd: tuple[float, float], seconds: float, dt: float = 0.01) -> list[RobotState]:
    drive = DiffDrive(RobotConfig(), dt)
    state = RobotState(0.0, 0.0, 0.0)
    out = [state]
    for _ in range(round(seconds / dt)):
        state = drive.step(state, *cmd)
        out.append(state)
    return out


def test_constant_command_drives_an_arc_of_radius_v_over_w() -> None:
    states = _drive((1.0, 0.5), 8.0)
    later = np.array([(s.x_m, s.y_m) for s in states[100:]])  # after the acceleration phase
    # fit a circle: x² + y² + D x + E y + F = 0
    a = np.column_stack([later[:, 0], later[:, 1], np.ones(len(later))])
    b = -(later**2).sum(1)
    d, e, f = np.linalg.lstsq(a, b, rcond=None)[0]
    radius = math.sqrt(d * d / 4 + e * e / 4 - f)
    assert radius == pytest.approx(2.0, abs=1e-6)
    assert states[-1].v_mps == pytest.approx(1.0) and states[-1].w_radps == pytest.approx(0.5)


def test_straight_line_and_acceleration_limits() -> None:
    robot = RobotConfig()
    states = _drive((1.5, 0.0), 2.0)
    v = np.array([s.v_mps for s in states])
    assert np.diff(v).max() <= robot.acc_lim_x_mps2 * 0.01 + 1e-12
    assert v[10] == pytest.approx(1.0) and v[15] == pytest.approx(1.5) and v[-1] == 1.5
    assert states[-1].y_m == 0.0 and states[-1].yaw_rad == 0.0
    # distance: ramp 0.15 s at 10 m/s², then cruise
    assert states[-1].x_m == pytest.approx(1.5 * 2.0 - 0.5 * 1.5 * 0.15, abs=0.02)


def test_commands_are_clamped_to_the_top_speeds() -> None:
    robot = RobotConfig()
    s = _drive((5.0, -9.0), 1.0)[-1]
    assert s.v_mps == robot.max_vel_x_mps and s.w_radps == -robot.max_vel_theta_radps
    assert -math.pi <= s.yaw_rad <= math.pi
