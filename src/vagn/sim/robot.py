"""The simulated robot: a Jackal-like differential drive integrated at the physics rate.

A command (v, ω) is a velocity set-point, as the Jackal's velocity controller takes it: the
body's velocities move towards it no faster than the acceleration limits of the robot config
and are clamped to its top speeds; the pose follows the exact arc of constant (v, ω) over a tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vagn.config import RobotConfig


@dataclass(frozen=True)
class RobotState:
    """Pose in the map frame and body velocities."""

    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float = 0.0
    w_radps: float = 0.0


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


class DiffDrive:
    def __init__(self, robot: RobotConfig, dt_s: float) -> None:
        self.robot = robot
        self.dt_s = dt_s

    def step(self, state: RobotState, v_cmd_mps: float, w_cmd_radps: float) -> RobotState:
        r, dt = self.robot, self.dt_s
        v_cmd = min(max(v_cmd_mps, -r.max_vel_x_mps), r.max_vel_x_mps)
        w_cmd = min(max(w_cmd_radps, -r.max_vel_theta_radps), r.max_vel_theta_radps)
        dv = min(max(v_cmd - state.v_mps, -r.acc_lim_x_mps2 * dt), r.acc_lim_x_mps2 * dt)
        dw = min(max(w_cmd - state.w_radps, -r.acc_lim_theta_radps2 * dt),
                 r.acc_lim_theta_radps2 * dt)
        v, w = state.v_mps + dv, state.w_radps + dw
        yaw = state.yaw_rad
        if abs(w) > 1e-9:  # the exact arc of constant (v, ω)
            x = state.x_m + v / w * (math.sin(yaw + w * dt) - math.sin(yaw))
            y = state.y_m - v / w * (math.cos(yaw + w * dt) - math.cos(yaw))
        else:
            x = state.x_m + v * dt * math.cos(yaw)
            y = state.y_m + v * dt * math.sin(yaw)
        return RobotState(x, y, _wrap(yaw + w * dt), v, w)
