"""Simulator speed: closed-loop steps per second with lidar + camera, and writing the demo bag.

A closed-loop step is one planning step: the controller's command (here the demonstrator's),
the physics ticks with collision checks, a 720-beam scan and a rendered camera frame. The
baseline for the step rate is the same loop without the camera (lidar only), so the ratio shows
what rendering costs; the baseline for writing the bag is the same demonstration without
writing anything. Single-threaded numpy (one core), the issue's target: ≥ 200 steps/s at the
default image size.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import tempfile
import time
from pathlib import Path

from common import best_of, figure

from vagn.config import Config
from vagn.sim.course import Course
from vagn.sim.demonstrator import Demonstrator, demonstrator_path
from vagn.sim.simulate import demonstrate, simulate
from vagn.sim.world import Simulator

STEPS = 400


def closed_loop_steps_per_s(config: Config, render: bool,
                            image_size: tuple[int, int] | None = None) -> float:
    course = Course.from_yaml()
    sim = Simulator(course, config, render=render, image_size=image_size)
    path = demonstrator_path(course, config.robot, config.sim.demonstrator, sim.plan,
                             command_dt_s=sim.step_dt_s, physics_dt_s=sim.physics_dt_s)

    def run() -> None:
        import numpy as np

        driver = Demonstrator(path, config.sim.demonstrator, config.robot, sim.step_dt_s,
                              np.random.default_rng(0))
        obs = sim.reset(0)
        for _ in range(STEPS):
            obs = sim.step(*driver.command(obs.state)).observation

    return STEPS / best_of(3, run)


def main() -> None:
    config = Config.from_yaml()
    lidar_only = closed_loop_steps_per_s(config, render=False)
    default = closed_loop_steps_per_s(config, render=True)
    paper = closed_loop_steps_per_s(config, render=True, image_size=(256, 320))
    print(f"closed loop, {STEPS} steps: lidar only {lidar_only:.0f} steps/s, "
          f"+ camera {config.sim.camera.image_size} {default:.0f} steps/s, "
          f"+ camera 256x320 {paper:.0f} steps/s")

    course = Course.from_yaml()
    start = time.perf_counter()
    demonstrate(Simulator(course, config), 0)
    no_write = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        result = simulate(Path(tmp) / "demo.bag", config=config, seed=0)
        write = time.perf_counter() - start
        size_mb = result.bag.stat().st_size / 1e6
    print(f"default demo bag: {result.demonstration.num_steps} steps, {size_mb:.0f} MB, "
          f"{write:.2f} s (the same run without writing: {no_write:.2f} s)")
    figure("sim_steps_per_s", default, "steps/s", baseline=lidar_only)
    figure("sim_steps_per_s_256x320", paper, "steps/s", baseline=lidar_only)
    figure("sim_write_default_bag_s", write, "s", baseline=no_write)


if __name__ == "__main__":
    main()
