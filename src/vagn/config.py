"""The typed configuration (`configs/*.yaml`) shared by every stage.

Configs are loaded with `yaml.safe_load` into frozen dataclasses; unknown keys, wrong types and
out-of-range values are rejected with a message that names the file and the dotted key. Defaults
live in `configs/jackal.yaml`; the dataclass defaults below are ROS's own where one exists.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

from vagn.errors import VagnError

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "jackal.yaml"


@dataclass(frozen=True)
class RobotConfig:
    """The robot: kinematic limits and the one footprint polygon every stage shares."""

    name: str = "jackal"
    base_frame: str = "base_link"
    #: footprint polygon in the robot frame (m), as costmap_2d's `footprint` parameter
    footprint: tuple[tuple[float, float], ...] = (
        (-0.21, -0.165),
        (-0.21, 0.165),
        (0.21, 0.165),
        (0.21, -0.165),
    )
    footprint_padding_m: float = 0.1  #: the Jackal's local costmap (ROS default 0.01)
    max_vel_x_mps: float = 2.0
    min_vel_x_mps: float = 0.0
    max_vel_theta_radps: float = 4.0
    acc_lim_x_mps2: float = 10.0
    acc_lim_theta_radps2: float = 20.0

    def validate(self, where: str) -> None:
        if len(self.footprint) < 3:
            raise VagnError(f"{where}: robot.footprint needs at least 3 points")
        if self.max_vel_x_mps <= 0 or self.acc_lim_x_mps2 <= 0 or self.acc_lim_theta_radps2 <= 0:
            raise VagnError(f"{where}: robot velocity and acceleration limits must be positive")


@dataclass(frozen=True)
class TopicsConfig:
    """Topic names; `null` means auto-detect by message type (see `vagn.ingest.topics`)."""

    scan: str | None = None
    image: str | None = None
    cmd: str | None = None
    odom: str | None = None
    plan: str | None = None
    planner_cmd: str | None = None


@dataclass(frozen=True)
class PointCloudConfig:
    """PointCloud2 → LaserScan, as ROS's pointcloud_to_laserscan does it."""

    target_frame: str | None = None  #: None: the robot's base frame
    min_height_m: float = -0.1
    max_height_m: float = 0.5
    angle_min_rad: float = -3.14159265
    angle_max_rad: float = 3.14159265
    angle_increment_rad: float = 0.00872665  #: 0.5 degrees
    range_min_m: float = 0.3
    range_max_m: float = 30.0


@dataclass(frozen=True)
class MaxAgeConfig:
    """Staleness bounds (s): a stream's latest message older than this does not count (for
    the odometry: a message farther than this from the step, on either side).

    A stream slower than its bound gets `period_factor` × its median period instead, at most
    `period_cap_s` (`vagn.ingest.sync.staleness_bound`): at one message per period the latest
    is up to a period old, so a 4.5 Hz odometry under a 0.2 s bound would lose most steps."""

    scan_s: float = 0.2
    image_s: float = 0.25
    cmd_s: float = 0.5
    odom_s: float = 0.2
    planner_cmd_s: float = 0.5
    #: 1.5: room for ±50 % jitter in the intervals, yet below 2, so one lost message (a gap of
    #: two periods) still counts as stale; 0 keeps the configured bounds as they are
    period_factor: float = 1.5
    #: 1 s: an older message no longer tells the robot's state at a step (1.4 m at the
    #: demonstrator's cement speed); a larger configured bound is still honoured
    period_cap_s: float = 1.0


@dataclass(frozen=True)
class IngestConfig:
    rate_hz: float | None = None  #: None: one step per scan
    #: (height, width) of stored images; the paper downsamples 256×320, we default smaller for CPUs
    image_size: tuple[int, int] = (96, 120)
    max_age: MaxAgeConfig = field(default_factory=MaxAgeConfig)
    #: how far past the ends of a transform stream tf lookups may extrapolate (s); also how
    #: far the odometry is held past a message when only one side of a step has one
    tf_tolerance_s: float = 0.5
    local_goal_lookahead_m: float = 1.0
    pointcloud: PointCloudConfig = field(default_factory=PointCloudConfig)

    def validate(self, where: str) -> None:
        h, w = self.image_size
        if h < 8 or w < 8:
            raise VagnError(f"{where}: ingest.image_size must be at least 8×8, got {h}×{w}")
        if self.rate_hz is not None and self.rate_hz <= 0:
            raise VagnError(f"{where}: ingest.rate_hz must be positive")
        for name, value in dataclasses.asdict(self.max_age).items():
            if value < 0:
                raise VagnError(f"{where}: ingest.max_age.{name} must not be negative")
        if self.tf_tolerance_s < 0:
            raise VagnError(f"{where}: ingest.tf_tolerance_s must not be negative")


@dataclass(frozen=True)
class SegmentConfig:
    """`vagn segment --auto`: how the camera sees the ground and the bins. The defaults are the
    simulator's look (green grass, grey cement, orange and blue bins) and camera mount
    (`sim.camera`); on a robot they are set for its camera and its world (see the README)."""

    #: the image band whose ground gives the terrain (fractions of the height, 0 the top row,
    #: and of the width): low and central, below the horizon and clear of the walls at the sides
    ground_rows: tuple[float, float] = (0.75, 1.0)
    ground_cols: tuple[float, float] = (0.2, 0.8)
    #: how far ahead of the robot centre that band sees the ground (the camera's mount height,
    #: tilt and field of view fix it): the terrain features are moved this far along the path
    lookahead_m: float = 0.8
    #: the hue (HSV degrees) that tells the terrains apart: the band's chromaticity along it is
    #: the terrain feature (120: green, the excess green of grass against grey cement)
    ground_hue_deg: float = 120.0
    #: the hue bands (HSV degrees, [from, to]; from > to wraps through 0, e.g. red [340, 20]) of
    #: the two kinds of bin: orange (8-28) and blue (200-260)
    bin_hues_deg: tuple[tuple[float, float], tuple[float, float]] = ((8.0, 28.0), (200.0, 260.0))
    #: a pixel counts for a bin colour only this saturated and bright (0-255, as OpenCV's HSV):
    #: bins are vivid, the sky is blue but pale
    min_saturation: int = 128
    min_value: int = 60
    #: a bin within this bearing of straight ahead is in the camera's view (about half its
    #: horizontal field of view: 45° for the simulator's 80°); its colour is remembered only
    #: while it is in view
    view_half_angle_rad: float = 0.7853981633974483

    def validate(self, where: str) -> None:
        for name in ("ground_rows", "ground_cols"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo < hi <= 1.0:
                raise VagnError(f"{where}: segment.{name} must be [from, to] fractions with "
                                f"0 ≤ from < to ≤ 1, got [{lo:g}, {hi:g}]")
        if self.lookahead_m < 0:
            raise VagnError(f"{where}: segment.lookahead_m must be ≥ 0, got {self.lookahead_m:g}")
        if not 0.0 <= self.ground_hue_deg < 360.0:
            raise VagnError(f"{where}: segment.ground_hue_deg must lie in [0, 360), "
                            f"got {self.ground_hue_deg:g}")
        for i, (lo, hi) in enumerate(self.bin_hues_deg):
            if not (0.0 <= lo <= 360.0 and 0.0 <= hi <= 360.0) or lo == hi:
                raise VagnError(f"{where}: segment.bin_hues_deg[{i}] must be two different "
                                f"hues in [0, 360], got [{lo:g}, {hi:g}]")
        first, second = (_hue_span(*band) for band in self.bin_hues_deg)
        if any(a[0] <= b[1] and b[0] <= a[1] for a in first for b in second):
            raise VagnError(f"{where}: segment.bin_hues_deg: the two bands overlap (a pixel "
                            "would count for both kinds of bin)")
        for name in ("min_saturation", "min_value"):
            if not 0 <= getattr(self, name) <= 255:
                raise VagnError(f"{where}: segment.{name} must lie in 0..255")
        if not 0.0 < self.view_half_angle_rad <= 3.14159266:
            raise VagnError(f"{where}: segment.view_half_angle_rad must lie in (0, π]")


def _hue_span(lo: float, hi: float) -> list[tuple[float, float]]:
    """A hue band as intervals of [0, 360] (two when it wraps through 0)."""
    return [(lo, hi)] if lo < hi else [(lo, 360.0), (0.0, hi)]


@dataclass(frozen=True)
class LocalCostmapConfig:
    """move_base's local costmap window (ROS defaults: 10 m × 10 m at 0.05 m; vagn: 6 m)."""

    # 6 m, not the 10 m of some Jackal configs: TrajectoryPlannerROS takes the plan up to half
    # the window ahead, and on a U-turn round a wall a 5 m window reaches the return leg
    # behind it; cells of that wall beyond obstacle_range are cleared and never marked, so the
    # goal distance leaks through the wall and the planner turns back (measured in the closed
    # loop: the default set never finished the built-in course with 10 m, in 95 s with 6 m)
    width_m: float = 6.0
    height_m: float = 6.0
    resolution_m: float = 0.05
    obstacle_range_m: float = 2.5  #: the Jackal's obstacle layer (ROS default 2.5)
    raytrace_range_m: float = 3.0  #: ROS default 3.0
    cost_scaling_factor: float = 10.0  #: the inflation layer's (ROS default 10)
    inflation_radius_m: float = 0.30  #: used when inflation_radius is not tuned (Jackal 0.30)
    inflation_layer: str = (
        "inflater_layer"  #: the plugin's name on the robot (Jackal: inflater_layer)
    )
    #: the obstacle layer plugin's name on the robot (Jackal: obstacles_layer): the costmap
    #: resets of move_base's recoveries clear a layer only when its name is in their layer_names
    obstacle_layer: str = "obstacles_layer"
    # What else of costmap_2d vagn models (docs/costmap.md §12); the rest is refused below
    min_obstacle_height_m: float = -2.0  #: the scan source's (Jackal/BARN; ROS default 0)
    max_obstacle_height_m: float = 2.0  #: the scan source's and the layer's (ROS default 2)
    footprint_clearing_enabled: bool = True  #: ROS default
    #: +inf readings clear up to range_max; vagn ingest keeps every invalid reading as +inf, so
    #: a demo cannot tell them apart: only false (ROS's default) is modelled
    inf_is_valid: bool = False
    track_unknown_space: bool = False  #: only false (the Jackal's) is modelled
    rolling_window: bool = True  #: only a rolling window (a local costmap) is modelled
    combination_method: int = 1  #: the obstacle layer's: only 1 (maximum, ROS default)
    observation_persistence_s: float = 0.0  #: only 0 (the newest scan alone, ROS default)
    obstacle_layer_type: str = "costmap_2d::ObstacleLayer"  #: not the VoxelLayer

    def validate(self, where: str) -> None:
        def refuse(key: str, what: str) -> VagnError:
            return VagnError(f"{where}: local_costmap.{key}: {what} is not modelled by vagn's "
                             "local costmap (docs/costmap.md §12); vagn would tune on a "
                             "different costmap than the robot's")

        if self.obstacle_layer_type != "costmap_2d::ObstacleLayer":
            raise refuse("obstacle_layer_type", f"'{self.obstacle_layer_type}'")
        if self.track_unknown_space:
            raise refuse("track_unknown_space", "true (unknown cells)")
        if not self.rolling_window:
            raise refuse("rolling_window", "false (a static, global costmap)")
        if self.combination_method != 1:
            raise refuse("combination_method", f"{self.combination_method} (only 1, maximum)")
        if self.observation_persistence_s != 0.0:
            raise refuse("observation_persistence_s",
                         f"{self.observation_persistence_s:g} s (only 0, the newest scan)")
        if self.inf_is_valid:
            raise refuse("inf_is_valid", "true (demos keep every invalid reading as +inf)")
        if self.resolution_m <= 0 or self.width_m <= 0 or self.height_m <= 0:
            raise VagnError(f"{where}: local_costmap.width_m, height_m and resolution_m must "
                            "be positive")
        for key in ("width_m", "height_m"):
            value = getattr(self, key)
            if value != int(value):  # Costmap2D.cfg's width and height are int parameters
                raise VagnError(f"{where}: local_costmap.{key} must be whole metres (an int "
                                f"parameter in costmap_2d), got {value:g}")
        if self.obstacle_range_m < 0 or self.raytrace_range_m < 0:
            raise VagnError(f"{where}: local_costmap.obstacle_range_m and raytrace_range_m "
                            "must be ≥ 0")
        if self.min_obstacle_height_m > self.max_obstacle_height_m:
            raise VagnError(f"{where}: local_costmap.min_obstacle_height_m must not exceed "
                            "max_obstacle_height_m")

    @property
    def plan_clip_radius_m(self) -> float:
        """R of transformGlobalPlan: half the larger side of the window, in whole cells."""
        size_x = int(self.width_m / self.resolution_m)
        size_y = int(self.height_m / self.resolution_m)
        return max(size_x * self.resolution_m, size_y * self.resolution_m) / 2.0


@dataclass(frozen=True)
class LidarConfig:
    """The 2-D scan: the Jackal's VLP-16 projected to a plane (360°, 0.5° steps)."""

    frame: str = "front_laser"
    mount_xyz_m: tuple[float, float, float] = (0.12, 0.0, 0.3)  #: in base_link
    angle_min_rad: float = -3.14159265
    angle_increment_rad: float = 0.00872665  #: 0.5 degrees
    num_beams: int = 720
    range_min_m: float = 0.1
    range_max_m: float = 30.0
    noise_std_m: float = 0.01  #: Gaussian range noise


@dataclass(frozen=True)
class CameraConfig:
    """The forward pinhole camera (rendered at `image_size`, H × W)."""

    frame: str = "camera"
    mount_xyz_m: tuple[float, float, float] = (0.2, 0.0, 0.45)  #: in base_link
    pitch_rad: float = 0.2  #: downward tilt
    hfov_rad: float = 1.4  #: horizontal field of view (80°)
    image_size: tuple[int, int] = (96, 120)
    compressed: bool = False  #: publish /camera/image_raw/compressed (JPEG) instead of raw rgb8
    lighting_variation: float = 0.15  #: per-run brightness gain drawn from 1 ± this
    noise_std: float = 3.0  #: per-pixel Gaussian noise (0–255 scale)


@dataclass(frozen=True)
class GlobalPlannerConfig:
    """move_base's global planner on the static map: navfn-like costs on an inflated grid."""

    resolution_m: float = 0.05
    inflation_radius_m: float = 1.5  #: wide, so that plans run mid-corridor
    cost_scaling_factor: float = 2.0
    neutral_cost: float = 50.0  #: navfn's COST_NEUTRAL
    cost_factor: float = 0.8  #: navfn's COST_FACTOR
    publish_period_s: float = 2.0  #: the plan is republished this often (no replanning)
    #: whether the static map holds the bins; by default it holds the walls only (a map made
    #: before the bins were set out), so the plan runs mid-corridor and the local planner alone
    #: decides how to pass each bin, as in the paper's course
    include_obstacles: bool = False
    #: re-plan from the robot's pose at every publication (move_base's planner_frequency > 0)
    replan: bool = False


@dataclass(frozen=True)
class DemonstratorConfig:
    """The human-like teleoperator: its own path, speed by terrain, clearance by bin class."""

    speed_mps: dict[str, float] = field(default_factory=lambda: {"grass": 0.6, "cement": 1.4})
    #: footprint to bin surface when passing a bin, by obstacle class
    clearance_m: dict[str, float] = field(
        default_factory=lambda: {"hostile": 0.40, "nonhostile": 0.10}
    )
    wall_clearance_m: float = 0.35  #: footprint to wall
    accel_mps2: float = 0.8  #: how briskly the human changes speed
    speed_noise_mps: float = 0.03  #: smooth (Ornstein–Uhlenbeck) speed noise, std
    speed_noise_tau_s: float = 1.5
    turn_noise_radps: float = 0.05  #: smooth turn-rate noise, std
    turn_noise_tau_s: float = 0.5

    def validate(self, where: str) -> None:
        if any(v <= 0 for v in self.speed_mps.values()):
            raise VagnError(f"{where}: sim.demonstrator.speed_mps values must be positive")
        if any(v < 0 for v in self.clearance_m.values()):
            raise VagnError(f"{where}: sim.demonstrator.clearance_m values must be ≥ 0")


@dataclass(frozen=True)
class OdometryConfig:
    """The robot's own odometry, which drifts as a Jackal's does (`vagn.sim.odometry`).

    On a Jackal `/odom` is robot_localization's EKF (50 Hz) fusing the wheel encoders' velocities
    with the IMU's (jackal_control/config/control.yaml: odom0 = jackal_velocity_controller/odom,
    imu0 = /imu/data); the distance comes from the wheels, the heading from the gyro. The errors
    are UMBmark's two kinds (Borenstein & Feng, IEEE T-RA 12(6), 1996): systematic ones, drawn
    once per run from the run's seed, and random ones, drawn at every physics tick. With
    `enabled: false` `/odom` is the ground truth (in the odometry frame), as before.

    Off by default for now: libraries tuned with Eq. 1 alone on a drifting demo fail the
    pipeline's closed-loop checks (issue 21's note has the figures); it goes on with the
    closed-loop refinement it exists for."""

    enabled: bool = False
    #: per run: the travelled distance is measured × (1 + N(0, σ)), the wheels' effective rolling
    #: radius against the nominal one (UMBmark's scaling error E_s). The Jackal ships uncalibrated
    #: (wheel_radius_multiplier 1.0 in jackal_control's control.yaml) on rubber tyres that
    #: compress under load and slip on grass; 2 % is a plausible uncalibrated figure, four times
    #: the ~0.5 % of distance that a calibrated skid-steer reaches with a gyro (D. P. Anderson,
    #: "IMU Odometry", jBot, Seattle Robotics Society Encoder, 2006)
    distance_scale_std: float = 0.02
    #: per run: the yaw rate is measured × (1 + N(0, σ)): the gyro's sensitivity scale factor
    #: tolerance, ±3 % at 25 °C for the Jackal-class MEMS IMU (InvenSense MPU-9250 product
    #: specification, rev. 1.0, Table 1), taken as 3σ
    yaw_rate_scale_std: float = 0.01
    #: per run: the gyro's residual zero-rate bias (rad/s) after the at-rest calibration and
    #: imu_filter_madgwick's slow bias estimate (zeta 0.001 in jackal_base's base.launch): the
    #: MPU-9250's zero-rate output varies ±30 °/s over 125 °C (about 0.24 °/s per °C), so half a
    #: degree of warm-up after calibration leaves ~0.12 °/s ≈ 0.002 rad/s (≈ 5° over a 40 s run)
    yaw_rate_bias_std_radps: float = 0.002
    #: per physics tick: each distance increment × (1 + N(0, σ)), random wheel slip (UMBmark's
    #: non-systematic errors); it is also the noise of `/odom`'s reported speed (2 % at 1 m/s is
    #: 2 cm/s, an encoder-derived velocity's noise at 50 Hz)
    slip_std: float = 0.02
    #: per physics tick: the gyro's white noise (rad/s), the MPU-9250's rate noise spectral
    #: density 0.01 °/s/√Hz over the 50 Hz band of 100 Hz samples (0.07 °/s)
    yaw_rate_noise_std_radps: float = 0.0012

    def validate(self, where: str) -> None:
        for name in ("distance_scale_std", "yaw_rate_scale_std", "slip_std"):
            if not 0.0 <= getattr(self, name) <= 0.2:
                raise VagnError(f"{where}: sim.odometry.{name} must be in [0, 0.2] (a fraction)")
        for name in ("yaw_rate_bias_std_radps", "yaw_rate_noise_std_radps"):
            if not 0.0 <= getattr(self, name) <= 0.5:
                raise VagnError(f"{where}: sim.odometry.{name} must be in [0, 0.5] rad/s")


@dataclass(frozen=True)
class LocaliserConfig:
    """The localiser's correction, map→odom on `/tf`, as AMCL publishes it (`vagn.sim.odometry`):
    the robot's estimated pose in the map composed with the inverse of its odometry pose, so that
    map→odom ∘ odom→base_link is the estimate. With `enabled: false` map→odom is the start pose,
    constant, published at `rate_hz` (no localiser: the odometry's drift stays uncorrected). Off
    by default for now, with `OdometryConfig`."""

    enabled: bool = False
    #: AMCL runs once per laser scan; the Jackal's VLP-16 spins at 10 Hz by default
    rate_hz: float = 10.0
    #: the estimate's error (x and y each, m; yaw, rad), a first-order Gauss–Markov process of
    #: these standard deviations: a 2-D laser localiser's pose error is centimetres to about a
    #: decimetre (Lluvia et al., "Optimal Positioning of Mobile Platforms for Accurate
    #: Manipulation Operations", J. Comput. Commun. 7(5), 2019: on average above a decimetre at
    #: goals in realistic maps; Röwekämper et al., IROS 2012: a few millimetres only at taught-in
    #: spots with scan matching added) and about a degree in heading
    noise_xy_std_m: float = 0.05
    noise_yaw_std_rad: float = 0.02
    #: the error's correlation time: AMCL moves its particles with the odometry and updates only
    #: every update_min_d = 0.2 m, resampling every second update (its defaults), so its error
    #: wanders over metres of travel, not from scan to scan (a modelling choice, not a measurement)
    noise_tau_s: float = 2.0

    def validate(self, where: str, physics_rate_hz: float) -> None:
        if not 0 < self.rate_hz <= physics_rate_hz:
            raise VagnError(f"{where}: sim.localiser.rate_hz must be in (0, physics_rate_hz]")
        if self.noise_xy_std_m < 0 or self.noise_yaw_std_rad < 0:
            raise VagnError(f"{where}: sim.localiser noise standard deviations must be ≥ 0")
        if self.noise_tau_s <= 0:
            raise VagnError(f"{where}: sim.localiser.noise_tau_s must be positive")


@dataclass(frozen=True)
class SimConfig:
    """The built-in simulator: rates, sensors, global planner, demonstrator, and the robot's
    drifting odometry and localiser."""

    physics_rate_hz: float = 100.0
    scan_rate_hz: float = 20.0  #: one planning step (and one teleop command) per scan
    camera_rate_hz: float = 20.0
    odom_rate_hz: float = 50.0
    goal_tolerance_m: float = 0.3
    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    global_planner: GlobalPlannerConfig = field(default_factory=GlobalPlannerConfig)
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    localiser: LocaliserConfig = field(default_factory=LocaliserConfig)

    def validate(self, where: str) -> None:
        ticks = self.physics_rate_hz / self.scan_rate_hz
        if self.scan_rate_hz <= 0 or abs(ticks - round(ticks)) > 1e-9:
            raise VagnError(f"{where}: sim.physics_rate_hz must be a multiple of sim.scan_rate_hz")
        for name in ("camera_rate_hz", "odom_rate_hz"):
            rate = getattr(self, name)
            if rate <= 0 or rate > self.physics_rate_hz:
                raise VagnError(f"{where}: sim.{name} must be in (0, physics_rate_hz]")
        if self.lidar.num_beams < 1 or self.lidar.range_max_m <= self.lidar.range_min_m:
            raise VagnError(f"{where}: sim.lidar needs beams and range_max_m > range_min_m")
        h, w = self.camera.image_size
        if h < 8 or w < 8:
            raise VagnError(f"{where}: sim.camera.image_size must be at least 8×8")
        self.demonstrator.validate(where)
        self.odometry.validate(where)
        self.localiser.validate(where, self.physics_rate_hz)



@dataclass(frozen=True)
class PlannerConfig:
    """The local planner that is tuned and replayed, and its parameters that are not tuned,
    under their ROS names. Acceleration limits come from the robot section."""

    name: str = "trajectory_planner"  #: or "dwa_local_planner"
    #: TrajectoryPlannerROS in DWA mode, as the Jackal (BARN) runs it
    trajectory_planner: dict[str, float | bool] = field(
        default_factory=lambda: {
            "dwa": True, "min_vel_x": 0.1, "min_in_place_vel_theta": 0.314,
            "holonomic_robot": False, "escape_vel": -0.5, "sim_time": 1.7,
            "sim_granularity": 0.05, "angular_sim_granularity": 0.05, "meter_scoring": True,
            "controller_frequency": 20.0,
        }
    )
    dwa_local_planner: dict[str, float | bool] = field(
        default_factory=lambda: {
            "min_vel_x": 0.1, "sim_time": 1.7, "sim_granularity": 0.05,
            "angular_sim_granularity": 0.05, "controller_frequency": 20.0,
        }
    )

    def fixed(self, robot: RobotConfig) -> dict[str, float | bool]:
        """The non-tuned parameters handed to the planner model with every tuned set."""
        own = self.trajectory_planner if self.name == "trajectory_planner" else (
            self.dwa_local_planner
        )
        limits = {"acc_lim_x": robot.acc_lim_x_mps2, "acc_lim_theta": robot.acc_lim_theta_radps2}
        return {**own, **limits}

    def validate(self, where: str, robot: RobotConfig) -> None:
        if self.name not in ("trajectory_planner", "dwa_local_planner"):
            raise VagnError(
                f"{where}: planner.name must be trajectory_planner or dwa_local_planner, "
                f"got '{self.name}'"
            )
        from vagn.planners.params import space_for

        tuned = set(space_for(self.name).names)
        clash = sorted(tuned & set(self.fixed(robot)))
        if clash:
            raise VagnError(f"{where}: planner.{self.name}.{clash[0]} is a tuned parameter "
                            "(set its start in tune.start instead)")
        try:
            if self.name == "trajectory_planner":
                from vagn.planners.trajectory_planner import TpParams

                TpParams.from_params(dict(self.fixed(robot)))
            else:
                from vagn.planners.dwa import DwaParams

                DwaParams.from_params(dict(self.fixed(robot)))
        except VagnError as err:
            raise VagnError(f"{where}: planner.{self.name}: {err.message}") from None


AFFECTED_MAPS = ("local", "global", "both")


@dataclass(frozen=True)
class ClearCostmapRecoveryConfig:
    """clear_costmap_recovery/ClearCostmapRecovery's own parameters (~/<name>/...), ROS's
    defaults. Its reset_distance is not here: for the default recoveries move_base sets it
    itself (conservative_reset_dist_m; 4 × circumscribed_radius_m)."""

    #: the layers cleared, matched against each plugin's name after its last '/': ROS's default
    #: ["obstacles"] does not name the Jackal's "obstacles_layer", so there nothing is cleared
    layer_names: tuple[str, ...] = ("obstacles",)
    invert_area_to_clear: bool = False  #: clear inside the square instead of outside it
    force_updating: bool = False  #: update the costmap at once, not at its next update
    affected_maps: str = "both"  #: local, global or both

    def validate(self, where: str, key: str) -> None:
        if self.affected_maps not in AFFECTED_MAPS:
            raise VagnError(f"{where}: move_base.{key}.affected_maps must be one of "
                            f"{', '.join(AFFECTED_MAPS)}, got '{self.affected_maps}'")


@dataclass(frozen=True)
class RotateRecoveryConfig:
    """rotate_recovery/RotateRecovery's own parameters (~/rotate_recovery/...), ROS's defaults.
    Its velocity limits and tolerance it reads from ~/TrajectoryPlannerROS (the planner
    section, as move_base was launched: see `vagn.planners.recovery`)."""

    sim_granularity_rad: float = 0.017  #: the footprint check's step over the turn left
    frequency: float = 20.0  #: Hz: velocity commands while it turns

    def validate(self, where: str) -> None:
        if self.sim_granularity_rad <= 0 or self.frequency <= 0:
            raise VagnError(f"{where}: move_base.rotate_recovery.sim_granularity_rad and "
                            "frequency must be positive")


@dataclass(frozen=True)
class MoveBaseConfig:
    """move_base's own parameters (ROS names, with units), as the Jackal/BARN
    move_base_params.yaml sets them; where it leaves one, ROS Noetic's default. What they do
    in the closed loop is `vagn.planners.move_base`."""

    controller_frequency: float = 20.0  #: Hz: executeCycle's rate
    controller_patience_s: float = 15.0  #: failed control cycles this long: recoveries
    planner_frequency: float = 20.0  #: Hz (ROS default 0: plan only when asked to)
    planner_patience_s: float = 5.0  #: failed global planning this long: recoveries
    max_planning_retries: int = -1  #: failed plans allowed before recoveries; -1: no limit
    oscillation_timeout_s: float = 0.0  #: 0: off; else not moving oscillation_distance_m ...
    oscillation_distance_m: float = 0.5  #: ... for this long starts the recoveries
    recovery_behavior_enabled: bool = True  #: false: abort at once when the patience is spent
    clearing_rotation_allowed: bool = True  #: false: the default recoveries do not rotate
    conservative_reset_dist_m: float = 3.0  #: conservative_reset keeps this square around the robot
    #: move_base's own ~local_costmap/circumscribed_radius parameter (not the footprint's):
    #: aggressive_reset keeps a square of 4 × this around the robot
    circumscribed_radius_m: float = 0.46
    conservative_reset: ClearCostmapRecoveryConfig = field(
        default_factory=ClearCostmapRecoveryConfig)
    aggressive_reset: ClearCostmapRecoveryConfig = field(
        default_factory=ClearCostmapRecoveryConfig)
    rotate_recovery: RotateRecoveryConfig = field(default_factory=RotateRecoveryConfig)

    def validate(self, where: str) -> None:
        if self.controller_frequency <= 0 or self.planner_frequency < 0:
            raise VagnError(f"{where}: move_base.controller_frequency must be positive and "
                            "planner_frequency ≥ 0")
        for name in ("controller_patience_s", "planner_patience_s", "oscillation_timeout_s",
                     "oscillation_distance_m", "conservative_reset_dist_m",
                     "circumscribed_radius_m"):
            if getattr(self, name) < 0:
                raise VagnError(f"{where}: move_base.{name} must be ≥ 0")
        self.conservative_reset.validate(where, "conservative_reset")
        self.aggressive_reset.validate(where, "aggressive_reset")
        self.rotate_recovery.validate(where)


@dataclass(frozen=True)
class WorldConfig:
    """The world rebuilt from a demo's own scans (`vagn.sim.rebuilt`): an occupancy grid at the
    local costmap's resolution, mapped as an occupancy mapper does (per cell, the returns that
    ended in it and the rays that passed through it), and the returns themselves."""

    #: returns farther than this are not mapped, and a +inf reading (no return) clears cells up
    #: to it: the local costmap's raytrace range (3 m) plus 2 m for rollouts that leave the
    #: demonstrated path; far returns are also the ones a heading error of the pose moves most
    #: (0.01 rad moves a return at 5 m by 5 cm, a cell)
    max_range_m: float = 5.0
    #: a cell is occupied when more than this fraction of the rays that reached it ended in it
    #: (gmapping's occ_thresh): a person or a door that was there for a moment is passed
    #: through far more often than it was hit, and the wall behind is not
    occupied_ratio: float = 0.25
    #: ... and at least this many returns ended in it: one stray return is not a wall
    min_hits: int = 2
    #: the returns in occupied cells are kept, one (their mean) per square of this side: an
    #: order of magnitude finer than the clearances at stake (0.09 m past nonhostile bins) and
    #: about the lidar's range noise (0.01 m in the simulator, 0.03 m for a VLP-16)
    point_spacing_m: float = 0.01
    #: fewer scans with a return within max_range_m than this: the world cannot be rebuilt
    min_scans: int = 20

    def validate(self, where: str) -> None:
        if self.max_range_m <= 0 or self.point_spacing_m <= 0:
            raise VagnError(f"{where}: world.max_range_m and world.point_spacing_m must be "
                            "positive")
        if not 0.0 <= self.occupied_ratio < 1.0:
            raise VagnError(f"{where}: world.occupied_ratio must lie in [0, 1), got "
                            f"{self.occupied_ratio:g}")
        if self.min_hits < 1 or self.min_scans < 1:
            raise VagnError(f"{where}: world.min_hits and world.min_scans must be ≥ 1")


@dataclass(frozen=True)
class HarnessConfig:
    """The evaluation harness's own rules around a closed-loop trial (`vagn evaluate`): not
    move_base's, nor the robot's. A robot whose centre has stayed within `stall_distance_m` of
    one spot for `stall_timeout_s` is given up on (the trial ends as a timeout, flagged
    stalled), which saves simulating the rest of a trial that will not finish."""

    stall_timeout_s: float | None = 15.0  #: None: never given up on before the time limit
    stall_distance_m: float = 0.05

    def validate(self, where: str) -> None:
        if self.stall_timeout_s is not None and self.stall_timeout_s <= 0:
            raise VagnError(f"{where}: harness.stall_timeout_s must be positive (or null)")
        if self.stall_distance_m < 0:
            raise VagnError(f"{where}: harness.stall_distance_m must be ≥ 0")


@dataclass(frozen=True)
class ClosedLoopWeights:
    """The closed-loop objective's weights (`vagn.tune.closed_loop`): fixed before any result
    is reported, not tuned to the targets."""

    path: float = 1.0  #: per m of mean distance between the driven and demonstrated paths
    speed: float = 1.0  #: per unit of the H-weighted (v, ω) difference matched by progress
    clearance: float = 1.0  #: per m of clearance difference from the demonstrator's
    unknown: float = 1.0  #: times the share of the rollout's ticks in unknown space
    not_arrived: float = 2.0  #: times the share of the stretch's length not driven
    collision: float = 100.0  #: per collided rollout, unweighted: a collision never wins

    def validate(self, where: str) -> None:
        for name, value in dataclasses.asdict(self).items():
            if not (value >= 0 and math.isfinite(value)):
                raise VagnError(f"{where}: tune.closed_loop.weights.{name} must be ≥ 0")


@dataclass(frozen=True)
class ClosedLoopTuneConfig:
    """The refinement of each context's Eq. 1 set by driving move_base's loop in the world
    rebuilt from the demo (`vagn.tune.closed_loop`, `vagn.tune.refine`)."""

    enabled: bool = False  #: off: `vagn tune` writes exactly the Eq. 1 library
    #: what the refinement moves (None: `tune.free`, all eight); the others keep Eq. 1's
    #: values. Moving only the weights and the berth (occdist_scale, path/goal_distance_bias,
    #: inflation_radius) was tried on the default demo: the search then fitted its training
    #: starts as much and lost on the held-out ones in every context (issue 21's note)
    free: tuple[str, ...] | None = None
    budget: int = 300  #: candidate sets per context (each driven from every training start)
    popsize: int = 16
    sigma0: float = 0.15  #: of each box's width: a refinement around Eq. 1's optimum
    start_every_s: float = 2.0  #: a start at each segment's first step, then this often
    horizon_s: float = 3.0  #: a rollout's demonstrated stretch, at most (see extension) ...
    past_obstacle_s: float = 0.5  #: ... extended to this long past a closest approach in it
    obstacle_clearance_m: float = 0.8  #: a closest approach: a local minimum of the
    #: demonstrator's clearance below this
    min_start_s: float = 1.0  #: a start needs this much of its segment ahead of it
    holdout_every: int = 3  #: of a context's starts, every this-many-th (the 2nd, 5th, ...)
    #: is held out: the final set is selected on them
    finalists: int = 5  #: the best sets of the search, tried on the held-out starts
    time_factor: float = 2.0  #: a rollout's time limit: this × the demonstrator's time on
    time_slack_s: float = 1.0  #: the stretch, plus this
    stall_timeout_s: float = 1.5  #: a rollout that moved less than 5 cm for this long ends
    clearance_cap_m: float = 1.0  #: clearances are compared up to this (open space beyond)
    scan_noise_std_m: float = 0.0  #: range noise added to the rebuilt world's scans
    #: each start driven from this many states: the demonstrated one and the others moved by
    #: a draw of ±perturb_xy_m (each axis) and ±perturb_yaw_rad, the same for every candidate;
    #: its loss their mean (1: the demonstrated state alone)
    perturbations: int = 1
    perturb_xy_m: float = 0.05
    perturb_yaw_rad: float = 0.05
    weights: ClosedLoopWeights = field(default_factory=ClosedLoopWeights)

    def validate(self, where: str) -> None:
        w = f"{where}: tune.closed_loop"
        if self.budget < 1 or self.popsize < 2 or not 0 < self.sigma0 <= 1:
            raise VagnError(f"{w}: budget ≥ 1, popsize ≥ 2 and 0 < sigma0 ≤ 1 are required")
        if min(self.start_every_s, self.horizon_s, self.min_start_s, self.time_factor,
               self.clearance_cap_m, self.obstacle_clearance_m) <= 0:
            raise VagnError(f"{w}: start_every_s, horizon_s, min_start_s, time_factor, "
                            "clearance_cap_m and obstacle_clearance_m must be positive")
        if min(self.past_obstacle_s, self.time_slack_s, self.scan_noise_std_m) < 0 or (
                self.stall_timeout_s <= 0):
            raise VagnError(f"{w}: past_obstacle_s, time_slack_s and scan_noise_std_m must "
                            "be ≥ 0, stall_timeout_s > 0")
        if self.perturbations < 1 or self.perturb_xy_m < 0 or self.perturb_yaw_rad < 0:
            raise VagnError(f"{w}: perturbations ≥ 1, perturb_xy_m ≥ 0 and perturb_yaw_rad ≥ 0 "
                            "are required")
        if self.holdout_every < 2 or self.finalists < 1:
            raise VagnError(f"{w}: holdout_every ≥ 2 and finalists ≥ 1 are required")
        self.weights.validate(where)


@dataclass(frozen=True)
class TuneConfig:
    """CMA-ES per context (Eq. 1): which parameters, their boxes, the loss weights, the budget."""

    #: tuned by CMA-ES (None: all of the planner's tunable parameters); the others stay at start
    free: tuple[str, ...] | None = None
    #: boxes replacing the built-in ones (APPLD's), e.g. {max_vel_x: [0.2, 1.5]}
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: starting values replacing the configured defaults (the Jackal/BARN set)
    start: dict[str, float] = field(default_factory=dict)
    weight_v: float = 1.0  #: H's entry for the linear-velocity error, (m/s)⁻²
    weight_w: float = 0.25  #: H's entry for the turn-rate error, (rad/s)⁻²
    budget: int = 1000  #: objective evaluations per context (a parameter set over its steps)
    popsize: int = 16  #: CMA-ES draws per generation (its default for 8 parameters: 10)
    sigma0: float = 0.3  #: initial step size, as a fraction of each box's width
    min_steps: int = 30  #: a context with fewer steps ...
    too_few_steps: str = "error"  #: ... is an error, or ("default") keeps the defaults, flagged
    closed_loop: ClosedLoopTuneConfig = field(default_factory=ClosedLoopTuneConfig)

    def free_names(self, planner: str) -> tuple[str, ...]:
        from vagn.planners.params import space_for

        return tuple(self.free) if self.free is not None else tuple(space_for(planner).names)

    def closed_loop_free(self, planner: str) -> tuple[str, ...]:
        """What the closed-loop refinement moves: `closed_loop.free`, else `free_names`."""
        cl = self.closed_loop.free
        return tuple(cl) if cl is not None else self.free_names(planner)

    def validate(self, where: str, planner: str) -> None:
        from vagn.planners.params import space_for

        space = space_for(planner)
        names = set(space.names)
        for label, keys in (("free", self.free or ()), ("bounds", self.bounds),
                            ("start", self.start)):
            unknown = sorted(set(keys) - names)
            if unknown:
                raise VagnError(f"{where}: tune.{label}: unknown {planner} parameter "
                                f"'{unknown[0]}' (tunable: {', '.join(space.names)})")
        try:
            space.with_bounds(dict(self.bounds), dict(self.start))
        except VagnError as err:
            raise VagnError(f"{where}: tune: {err.message}") from None
        if self.budget < 1 or self.popsize < 2 or not 0 < self.sigma0 <= 1 or self.min_steps < 1:
            raise VagnError(f"{where}: tune.budget ≥ 1, tune.popsize ≥ 2, 0 < tune.sigma0 ≤ 1 "
                            "and tune.min_steps ≥ 1 are required")
        if self.weight_v < 0 or self.weight_w < 0 or self.weight_v + self.weight_w == 0:
            raise VagnError(f"{where}: tune.weight_v and tune.weight_w must be ≥ 0, not both 0")
        if self.free is not None and not self.free:
            raise VagnError(f"{where}: tune.free must name at least one parameter (or be null)")
        if self.too_few_steps not in ("error", "default"):
            raise VagnError(f"{where}: tune.too_few_steps must be 'error' or 'default'")
        self.closed_loop.validate(where)
        unknown = sorted(set(self.closed_loop.free or ()) - names)
        if unknown:
            raise VagnError(f"{where}: tune.closed_loop.free: unknown {planner} parameter "
                            f"'{unknown[0]}' (tunable: {', '.join(space.names)})")
        if self.closed_loop.free is not None and not self.closed_loop.free:
            raise VagnError(f"{where}: tune.closed_loop.free must name at least one parameter "
                            "(or be null)")


@dataclass(frozen=True)
class AugmentConfig:
    """Training-time jitter for outdoor images (each a ± fraction, crops in pixels)."""

    brightness: float = 0.25
    contrast: float = 0.2
    colour: float = 0.05  #: per-channel gain: kept small, since bins differ only in colour
    crop_px: int = 6  #: random shift of up to this many pixels (edges replicated)
    shadow: float = 0.4  #: a random vertical band (a shadow, a sunlit wall) scaled by 1 ± this


@dataclass(frozen=True)
class ContextConfig:
    """The context predictor: the network's input, its training (Eq. 2), the runtime policy."""

    input_size: tuple[int, int] = (96, 120)  #: network input H × W (images are resized to it)
    scan_beams: int = 180  #: VG: the scan is min-pooled to this many beams
    scan_clip_m: float = 5.0  #: ranges (and +inf, NaN) clipped here, then scaled to [0, 1]
    epochs: int = 40
    batch_size: int = 32
    learning_rate: float = 0.001
    weight_decay: float = 0.0001
    val_fraction: float = 0.2  #: a contiguous block inside every segment
    guard_steps: int = 5  #: frames between training and validation blocks, used by neither
    patience: int = 8  #: early stopping: epochs without a lower validation loss
    refit: bool = True  #: export a model trained again on every frame up to the best epoch
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    #: memory: the network also sees the frame from this far back along the odometry's path
    #: (metres of travel; 0: the paper's single-frame networks). The context is where the robot
    #: stands, the camera sees 0.7–3 m ahead: at a context's end the current frame alone cannot
    #: tell (CN's last frames show no cement), the frame from a metre back can.
    memory_m: float = 0.95
    #: the distances back the runtime can meet: at 5 Hz and up to 1.5 m/s the entry nearest to
    #: memory_m lies within ±0.15 m of it. Training draws the distance from this range; the
    #: runtime uses no entry outside it.
    memory_range_m: tuple[float, float] = (0.8, 1.1)
    #: an entry older than this is not used (the robot stopped, turned on the spot or backed
    #: up): the predictor then runs as at the start, with the current frame as the past one
    memory_max_age_s: float = 3.0
    #: training: this share of the frames sees the current frame as the past one (the start,
    #: odometry lost)
    memory_missing_p: float = 0.15
    rate_hz: float = 5.0  #: runtime: predictions per second (the paper's 5 Hz)
    #: M: a marginal new context (confidence at the threshold) must win this many consecutive
    #: predictions; a more confident one fewer (`fast_confidence`)
    hysteresis_frames: int = 3
    confidence_threshold: float = 0.6  #: below it the predictor is unsure
    unsure_hold_s: float = 2.0  #: T: while unsure keep the current set this long, then defaults
    #: from this confidence on one prediction of a new context switches to it; between the
    #: threshold and it a prediction counts 1/M … 1 of a switch, linearly (`vagn.runtime.policy`).
    #: On demos of unseen seeds the shipped models' predictions past a context change are
    #: marginal for a frame or two, then near 1, while their wrong ones inside a segment are
    #: marginal; 0.85 was chosen on seed 7 (0.8–0.85 best there, V and VG alike). None: the
    #: fixed M-frame hysteresis ((M − 1) / rate_hz = 0.4 s on every switch)
    fast_confidence: float | None = 0.85

    def validate(self, where: str) -> None:
        h, w = self.input_size
        if h < 16 or w < 16:
            raise VagnError(f"{where}: context.input_size must be at least 16×16 (four 2× "
                            f"poolings), got {h}×{w}")
        if self.scan_beams < 16 or self.scan_clip_m <= 0:
            raise VagnError(f"{where}: context.scan_beams ≥ 16 (two 2× poolings, then a "
                            "quarter of what is left behind the robot) and "
                            "context.scan_clip_m > 0 are required")
        if self.epochs < 1 or self.batch_size < 1 or self.learning_rate <= 0 or self.patience < 1:
            raise VagnError(f"{where}: context.epochs, batch_size, patience ≥ 1 and "
                            "learning_rate > 0 are required")
        if not 0 < self.val_fraction < 0.5 or self.guard_steps < 0:
            raise VagnError(f"{where}: context.val_fraction must lie in (0, 0.5) and "
                            "guard_steps be ≥ 0")
        if self.rate_hz <= 0 or self.hysteresis_frames < 1 or self.unsure_hold_s < 0:
            raise VagnError(f"{where}: context.rate_hz > 0, hysteresis_frames ≥ 1 and "
                            "unsure_hold_s ≥ 0 are required")
        if not 0 <= self.confidence_threshold < 1:
            raise VagnError(f"{where}: context.confidence_threshold must lie in [0, 1)")
        lo, hi = self.memory_range_m
        if self.memory_m < 0 or (self.memory_m > 0 and not 0 < lo <= self.memory_m <= hi):
            raise VagnError(f"{where}: context.memory_m must be 0 (single frame) or lie inside "
                            f"context.memory_range_m (0 < low ≤ memory_m ≤ high), got "
                            f"{self.memory_m:g} and [{lo:g}, {hi:g}]")
        if self.memory_max_age_s <= 0 or not 0 <= self.memory_missing_p < 1:
            raise VagnError(f"{where}: context.memory_max_age_s must be > 0 and "
                            "memory_missing_p lie in [0, 1)")
        if self.fast_confidence is not None and not (
                self.confidence_threshold < self.fast_confidence <= 1):
            raise VagnError(f"{where}: context.fast_confidence must lie in "
                            f"(confidence_threshold, 1] = ({self.confidence_threshold:g}, 1], "
                            f"got {self.fast_confidence:g}; or be null (the fixed M-frame "
                            "hysteresis)")


@dataclass(frozen=True)
class RuntimeConfig:
    """The robot node (`vagn export` writes these into the bundle's runtime.yaml)."""

    move_base: str = "/move_base"  #: move_base's namespace: its planner and costmap servers
    image_topic: str = "/camera/image_raw"  #: a name ending in /compressed: CompressedImage
    scan_topic: str = "/front/scan"  #: VG models: the LaserScan
    #: memory models (context.memory_m > 0): nav_msgs/Odometry, whose positions give the
    #: distance travelled (a Jackal's robot_localization EKF publishes /odometry/filtered)
    odom_topic: str = "/odometry/filtered"
    image_timeout_s: float = 1.0  #: no image (VG: no scan) this long: the default set
    #: odometry older than this: the memory is not used (single-frame mode). Not the image
    #: timeout: a frame's past is chosen by distance, and a stale distance picks the wrong past
    #: frame (v · age off); 0.5 s takes odometry down to ~4 Hz (a Jackal's EKF gives 50 Hz)
    odom_timeout_s: float = 0.5
    min_reconfigure_interval_s: float = 0.5  #: at most one update per server this often
    server_timeout_s: float = 5.0  #: how long to wait for a server (then retried)
    restore_default_on_exit: bool = True  #: put the default set back when the node stops
    nav2_inflation_layer: str = "inflation_layer"  #: the Nav2 local costmap's plugin name

    def validate(self, where: str) -> None:
        if (not self.move_base.startswith("/") or not self.image_topic or not self.scan_topic
                or not self.odom_topic):
            raise VagnError(f"{where}: runtime.move_base must be an absolute ROS name and the "
                            "topics (image_topic, scan_topic, odom_topic) must be given")
        if (self.image_timeout_s <= 0 or self.min_reconfigure_interval_s < 0
                or self.server_timeout_s <= 0 or self.odom_timeout_s <= 0):
            raise VagnError(f"{where}: runtime.image_timeout_s > 0, odom_timeout_s > 0, "
                            "server_timeout_s > 0 and min_reconfigure_interval_s ≥ 0 are "
                            "required")
        if not self.nav2_inflation_layer:
            raise VagnError(f"{where}: runtime.nav2_inflation_layer must be given")


@dataclass(frozen=True)
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    topics: TopicsConfig = field(default_factory=TopicsConfig)
    ingest: IngestConfig = field(default_factory=IngestConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    local_costmap: LocalCostmapConfig = field(default_factory=LocalCostmapConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    move_base: MoveBaseConfig = field(default_factory=MoveBaseConfig)
    harness: HarnessConfig = field(default_factory=HarnessConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    tune: TuneConfig = field(default_factory=TuneConfig)
    context: ContextConfig = field(default_factory=ContextConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)
    source: str = "<defaults>"

    @classmethod
    def from_yaml(cls, path: str | Path | None = None) -> Config:
        """Load and validate a config file (`configs/jackal.yaml` when `path` is None)."""
        if path is None:
            if not DEFAULT_CONFIG.is_file():  # an installed package without the source tree
                return cls()
            path = DEFAULT_CONFIG
        path = Path(path)
        return cls.from_dict(read_yaml(path, "config") or {}, where=str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "<config>") -> Config:
        if not isinstance(data, dict):
            raise VagnError(f"{where}: the top level must be a mapping")
        data = {k: v for k, v in data.items() if k != "source"}
        config = _build(cls, data, where, prefix="")
        config = dataclasses.replace(config, source=where)
        config.robot.validate(where)
        config.ingest.validate(where)
        config.segment.validate(where)
        config.sim.validate(where)
        config.local_costmap.validate(where)
        config.planner.validate(where, config.robot)
        config.move_base.validate(where)
        config.harness.validate(where)
        config.world.validate(where)
        config.tune.validate(where, config.planner.name)
        config.context.validate(where)
        config.runtime.validate(where)
        return config

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for manifests); tuples become lists."""
        data = _plain(dataclasses.asdict(self))
        assert isinstance(data, dict)
        return data

    def with_overrides(self, **sections: Any) -> Config:
        """A copy with some fields of some sections replaced, e.g. `topics={"scan": "/x"}`;
        nested sections take nested mappings (`sim={"camera": {"compressed": True}}`) and
        `None` values leave a field as it is."""
        return _replace_nested(self, sections)


def _replace_nested(obj: Any, values: dict[str, Any]) -> Any:
    changes = {}
    for name, value in values.items():
        if value is None:
            continue
        current = getattr(obj, name)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            value = _replace_nested(current, value)
        changes[name] = value
    return dataclasses.replace(obj, **changes)


def read_yaml(path: Path, what: str) -> Any:
    """A YAML file's data (`yaml.safe_load`), or a one-line error naming the file: every
    config, course, segments and library file is read through here."""
    if not path.is_file():
        raise VagnError(f"{what} not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise VagnError(f"{path}: not valid YAML ({err})") from None


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


T = TypeVar("T")


def _build(cls: type[T], data: Any, where: str, prefix: str) -> T:
    """Build dataclass `cls` from `data`, rejecting unknown keys and wrong types."""
    if not isinstance(data, dict):
        raise VagnError(f"{where}: '{prefix.rstrip('.') or 'config'}' must be a mapping")
    assert dataclasses.is_dataclass(cls)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise VagnError(
            f"{where}: unknown key '{prefix}{unknown[0]}' (known: {', '.join(sorted(fields))})"
        )
    kwargs = {
        name: _coerce(hints[name], value, where, f"{prefix}{name}") for name, value in data.items()
    }
    return cls(**kwargs)


def _coerce(hint: Any, value: Any, where: str, key: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, where, prefix=key + ".")  # type: ignore[arg-type]
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        for i, alternative in enumerate(inner):  # the first alternative that fits
            try:
                return _coerce(alternative, value, where, key)
            except VagnError:
                if i == len(inner) - 1:
                    raise
        raise AssertionError("unreachable")
    if origin is dict:
        if not isinstance(value, dict):
            raise VagnError(f"{where}: '{key}' must be a mapping")
        return {
            _coerce(args[0], k, where, key): _coerce(args[1], v, where, f"{key}.{k}")
            for k, v in value.items()
        }
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise VagnError(f"{where}: '{key}' must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, where, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise VagnError(f"{where}: '{key}' must have {len(args)} entries, got {len(value)}")
        return tuple(
            _coerce(a, v, where, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value))
        )
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise VagnError(f"{where}: '{key}' must be a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise VagnError(f"{where}: '{key}' must be an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise VagnError(f"{where}: '{key}' must be true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise VagnError(f"{where}: '{key}' must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {hint!r} for {key}")
